"""The one error type the CLI turns into a one-line message and a non-zero exit."""


class MoltError(Exception):
    """A user-facing problem: the message names the file, key or value and what is allowed."""

    exit_code = 2
