"""deploy/: the example config documents every key with its default, the install script is sound,
and the Nano's lock is pinned, complete and resolves to aarch64 wheels for Python 3.8."""
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from pydantic import BaseModel

from appliance.config import MoltConfig, load_config

ROOT = Path(__file__).resolve().parents[2]
DEPLOY = ROOT / "deploy"
EXAMPLE = DEPLOY / "molt.toml.example"
LOCK = DEPLOY / "requirements-nano.txt"
INSTALL = DEPLOY / "install.sh"


def _leaves(model, prefix=()):
    for name in type(model).model_fields:
        value = getattr(model, name)
        if isinstance(value, BaseModel):
            yield from _leaves(value, prefix + (name,))
        else:
            yield prefix + (name,), value


def _sections(text):
    """section name -> its lines (commented headers count: optional sections are shown commented)."""
    out, current = {}, None
    for line in text.splitlines():
        m = re.match(r"^#?\s*\[\[?([a-z_.]+)\]\]?", line)
        if m:
            current = m.group(1)
            out.setdefault(current, [])
        elif current is not None:
            out[current].append(line)
    return out


def test_example_config_is_valid_and_equals_the_defaults():
    assert load_config(str(EXAMPLE)) == MoltConfig()


def test_example_config_documents_every_key():
    sections = _sections(EXAMPLE.read_text())
    missing = []
    for path, default in _leaves(MoltConfig()):
        section, key = ".".join(path[:-1]), path[-1]
        lines = sections.get(section) or []
        if isinstance(default, (dict, list)) or (default is None and key in ("balls", "colours", "display_rgb")):
            # tables and arrays of tables are shown as their own (commented) sections
            if f"{section}.{key}" in sections:
                continue
        if not any(re.match(rf"^#?\s*{key}\s*=", ln) for ln in lines):
            missing.append(".".join(path))
    assert not missing, f"{EXAMPLE.name} does not document: {', '.join(missing)}"


def test_example_shows_defaults_next_to_commented_keys():
    text = EXAMPLE.read_text()
    for path, default in _leaves(MoltConfig()):
        if default is None:
            line = next((ln for ln in text.splitlines() if re.match(rf"^#\s*{path[-1]}\s*=", ln)), None)
            if line is not None and path[0] not in ("game", "lens", "baize"):
                assert "default" in line.lower(), f"{'.'.join(path)}: say what the default (none) means: {line}"


def test_install_script_parses_and_installs_what_the_unit_expects():
    assert subprocess.run(["bash", "-n", str(INSTALL)], capture_output=True).returncode == 0
    text = INSTALL.read_text()
    unit = (ROOT / "systemd" / "molt.service").read_text()
    assert "set -euo pipefail" in text
    assert "requirements-nano.txt" in text and "--only-binary=:all:" in text
    assert "python3.8" in text and "-m venv" in text
    assert "video,dialout" in text and "useradd" in text
    assert "molt.toml.example" in text and "/etc/molt/molt.toml" in unit
    assert "NUMBA_CACHE_DIR=" in text and "NUMBA_CACHE_DIR=/var/cache/molt/numba" in unit
    assert "ExecStart=/opt/molt/venv/bin/molt" in unit and 'PREFIX="${MOLT_PREFIX:-/opt/molt}"' in text
    assert "systemctl enable --now molt" in text and "avahi" in text
    assert "x_ite" in text  # the viewer's JavaScript
    # the config may hold the admin token: the service's group reads it, nobody else
    assert 'install -m 0640 -o root -g molt "$SRC/deploy/molt.toml.example"' in text and "o-rwx" in text
    if shutil.which("shellcheck"):
        r = subprocess.run(["shellcheck", "-S", "warning", str(INSTALL)], capture_output=True, text=True)
        assert r.returncode == 0, r.stdout


def test_install_warms_the_cache_the_unit_loads_as_the_service_user():
    text = INSTALL.read_text()
    unit = (ROOT / "systemd" / "molt.service").read_text()
    env = dict(ln[len("Environment="):].split("=", 1) for ln in unit.splitlines() if ln.startswith("Environment="))
    line = next(ln for ln in text.splitlines() if ln.startswith("NUMBA_DIR="))
    got = subprocess.run(["bash", "-c", f'SRC="{ROOT}"; {line}; printf %s "$NUMBA_DIR"'], capture_output=True,
                         text=True).stdout
    assert got == env["NUMBA_CACHE_DIR"] and got.startswith("/var/cache/molt/")  # under CacheDirectory=molt
    warm = text[text.index('say "7/8'):text.index('say "8/8')]
    assert "runuser -u molt --" in warm and 'NUMBA_CACHE_DIR="$NUMBA_DIR"' in warm
    assert '"$VENV/bin/molt" warmup --config "$CONF_DIR/molt.toml"' in warm and "ExecStart=/opt/molt/venv/bin/molt" in unit
    assert text.index('say "7/8') < text.rindex("systemctl enable --now molt")  # warm before the service starts


def _pins():
    pins = {}
    for line in LOCK.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        m = re.match(r"^([A-Za-z0-9_.\-]+)==([0-9][0-9A-Za-z.\-]*)$", line)
        assert m, f"{LOCK.name}: {line!r} is not pinned as name==version"
        pins[m.group(1).lower().replace("_", "-")] = m.group(2)
    return pins


def test_lock_pins_every_runtime_dependency_within_the_project_ranges():
    from packaging.requirements import Requirement
    from packaging.version import Version
    try:
        import tomllib
    except ImportError:  # pragma: no cover
        import tomli as tomllib
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    pins = _pins()
    env = {"python_version": "3.8", "python_full_version": "3.8.10", "sys_platform": "linux",
           "platform_machine": "aarch64", "implementation_name": "cpython", "os_name": "posix",
           "platform_system": "Linux", "platform_python_implementation": "CPython", "extra": ""}
    for d in deps:
        req = Requirement(d)
        if req.marker is not None and not req.marker.evaluate(env):
            continue
        name = req.name.lower().replace("_", "-")
        assert name in pins, f"{LOCK.name} lacks {req.name}"
        assert Version(pins[name]) in req.specifier, f"{name}=={pins[name]} is outside pyproject's {req.specifier}"


@pytest.mark.network
def test_lock_resolves_to_aarch64_wheels_for_python_38(tmp_path):
    cmd = [sys.executable, "-m", "pip", "download", "--quiet", "--only-binary=:all:", "--platform",
           "manylinux2014_aarch64", "--python-version", "3.8", "--implementation", "cp", "-r", str(LOCK),
           "-d", str(tmp_path)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    if r.returncode != 0 and re.search(r"NewConnectionError|Temporary failure in name resolution|Network is unreachable"
                                       r"|Max retries exceeded|ConnectTimeout", r.stderr):
        pytest.skip(f"package index unreachable: {r.stderr.strip().splitlines()[-1]}")
    assert r.returncode == 0, r.stderr[-3000:]
    wheels = sorted(p.name for p in tmp_path.iterdir())
    assert wheels and all(w.endswith(".whl") for w in wheels), wheels
    got = {}
    for w in wheels:
        name, version = w.split("-")[:2]
        got[name.lower().replace("_", "-")] = version
        tags = w[:-4].split("-")[-3:]
        assert tags[2] in ("any",) or "aarch64" in tags[2], f"{w} is not for aarch64"
        assert tags[0] in ("py3", "py2.py3", "cp38", "cp37") or tags[0].startswith("py3"), f"{w} is not for CPython 3.8"
    # the lock is complete: resolving it pulls in nothing that is not pinned, at its pin
    assert got == _pins()


def test_the_examples_placeholder_token_is_refused(tmp_path):
    from appliance.errors import MoltError
    text = EXAMPLE.read_text()
    line = next(ln for ln in text.splitlines() if ln.startswith("# admin_token"))
    uncommented = text.replace(line, line[2:].split("#")[0].rstrip())
    cfg = tmp_path / "molt.toml"
    cfg.write_text(uncommented)
    with pytest.raises(MoltError) as err:
        load_config(str(cfg))
    msg = str(err.value)
    assert str(cfg) in msg and "http.admin_token" in msg and "placeholder" in msg and "openssl rand" in msg
    cfg.write_text(text.replace(line, 'admin_token = "a-real-secret-0123456789"'))
    assert load_config(str(cfg)).http.admin_token == "a-real-secret-0123456789"


def test_an_installed_box_defaults_to_the_camera_and_says_when_it_is_synthetic(tmp_path):
    from types import SimpleNamespace

    from appliance.daemon import Daemon
    from appliance.http.api import status_dict
    from appliance.state import Status
    from appliance.store import ShotStore
    assert load_config(str(EXAMPLE)).source.url == "v4l2:/dev/video0" == MoltConfig().source.url
    cfg = load_config(str(EXAMPLE)).model_copy(update={"store": MoltConfig().store.model_copy(
        update={"state_dir": str(tmp_path / "s"), "min_free_bytes": 0})})
    d = Daemon(cfg, install_signals=False, serve_http=False)
    try:
        assert d.url == "v4l2:/dev/video0" and d.status.snapshot()["source"] == "v4l2:/dev/video0"
    finally:
        d.store.close()
    store = ShotStore(tmp_path / "t", min_free_bytes=0)
    try:
        for source, synthetic in (("synth:snooker", True), ("v4l2:/dev/video0", False)):
            svc = SimpleNamespace(store=store, status=Status(source=source), config=MoltConfig())
            assert status_dict(svc)["synthetic"] is synthetic
    finally:
        store.close()
