from molt_core import __version__  # noqa: F401
