"""Owners' side: the installer's --rollback (a fake systemctl on PATH, a prefix in tmp), and a
fresh clone's `make dist` tarball installing into a clean Python 3.8 venv with the Nano lock and
serving the viewer (X_ITE and Swagger UI inside: no npm needed where it is installed)."""
import os
import shutil
import socket
import subprocess
import tarfile
import time
from pathlib import Path

import httpx
import pytest

ROOT = Path(__file__).resolve().parents[2]
INSTALL = ROOT / "deploy" / "install.sh"


def _fake_systemctl(tmp_path):
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    log = tmp_path / "systemctl.log"
    tool = bin_dir / "systemctl"
    tool.write_text(f'#!/bin/sh\necho "$@" >> {log}\n')
    tool.chmod(0o755)
    return bin_dir, log


def _release(folder, version):
    (folder / "bin").mkdir(parents=True)
    molt = folder / "bin" / "molt"
    molt.write_text(f'#!/bin/sh\necho "molt {version}"\n')
    molt.chmod(0o755)


@pytest.mark.skipif(os.geteuid() != 0, reason="install.sh runs as root only")
def test_rollback_swaps_the_releases_and_restarts(tmp_path):
    prefix = tmp_path / "opt"
    _release(prefix / "venv", "0.2.0")
    _release(prefix / "venv.previous", "0.1.0")
    bin_dir, log = _fake_systemctl(tmp_path)
    env = dict(os.environ, MOLT_PREFIX=str(prefix), PATH=f"{bin_dir}:{os.environ['PATH']}")
    r = subprocess.run(["bash", str(INSTALL), "--rollback"], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "rolled back to molt 0.1.0" in r.stdout
    assert subprocess.run([str(prefix / "venv" / "bin" / "molt")], capture_output=True, text=True).stdout == "molt 0.1.0\n"
    assert (prefix / "venv.previous" / "bin" / "molt").read_text().count("0.2.0") == 1
    assert log.read_text().splitlines() == ["restart molt.service"]
    # and forward again
    r = subprocess.run(["bash", str(INSTALL), "--rollback"], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "rolled back to molt 0.2.0" in r.stdout
    # nothing to roll back to: an error that says so, nothing touched, no restart
    shutil.rmtree(prefix / "venv.previous")
    r = subprocess.run(["bash", str(INSTALL), "--rollback"], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "no previous release" in r.stderr
    assert log.read_text().splitlines() == ["restart molt.service"] * 2
    r = subprocess.run(["bash", str(INSTALL), "--rollbak"], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "unknown option --rollbak" in r.stderr


def test_installer_keeps_the_previous_release_and_restarts_on_upgrade():
    text = INSTALL.read_text()
    keep = text.index('mv "$VENV" "$PREFIX/venv.previous"')
    fresh = text.index('"$PYTHON" -m venv "$VENV"')
    assert keep < fresh  # the old venv is moved aside before the new one is made
    assert "systemctl is-active --quiet molt.service" in text and "systemctl restart molt.service" in text


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _run(cmd, **kw):
    r = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if r.returncode != 0 and any(w in r.stderr for w in ("ENOTFOUND", "EAI_AGAIN", "NewConnectionError",
                                                           "Temporary failure in name resolution")):
        pytest.skip(f"package registry unreachable: {r.stderr.strip().splitlines()[-1]}")
    assert r.returncode == 0, (cmd, r.stdout[-2000:], r.stderr[-3000:])
    return r


@pytest.mark.network
@pytest.mark.slow
def test_fresh_clone_dist_installs_in_python38_and_serves_the_viewer(tmp_path):
    py38 = shutil.which("python3.8")
    if py38 is None or shutil.which("npm") is None or shutil.which("git") is None:
        pytest.skip("needs python3.8, npm and git")
    clone = tmp_path / "clone"
    _run(["git", "clone", "--quiet", str(ROOT), str(clone)], timeout=300)
    _run(["make", "-C", str(clone), "dist"], timeout=900)
    tarballs = list((clone / "dist").glob("molt-*.tar.gz"))
    assert len(tarballs) == 1
    with tarfile.open(tarballs[0]) as tf:
        names = tf.getnames()
    top = names[0].split("/")[0]
    for inside in ("appliance/static/vendor/x_ite/x_ite.min.js", "appliance/static/vendor/swagger-ui/swagger-ui-bundle.js",
                   "deploy/install.sh", "deploy/requirements-nano.txt", "pyproject.toml"):
        assert f"{top}/{inside}" in names, inside
    assert not any("/.git/" in n or "node_modules" in n for n in names)
    # on the box: unpack, a clean 3.8 venv, the lock, molt without resolving anything
    box = tmp_path / "box"
    box.mkdir()
    with tarfile.open(tarballs[0]) as tf:
        tf.extractall(box)
    src = box / top
    venv = tmp_path / "venv"
    _run([py38, "-m", "venv", str(venv)], timeout=300)
    pip = [str(venv / "bin" / "python"), "-m", "pip", "install", "--quiet"]
    _run(pip + ["--only-binary=:all:", "-r", str(src / "deploy" / "requirements-nano.txt")], timeout=1800)
    _run(pip + ["--no-deps", str(src)], timeout=600)
    version = _run([str(venv / "bin" / "molt"), "--version"], timeout=120).stdout.strip()
    assert version.startswith("molt ")
    port = _free_port()
    env = dict(os.environ, MOLT_CONFIG="/dev/null", NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    env.pop("PYTHONPATH", None)
    proc = subprocess.Popen([str(venv / "bin" / "molt"), "run", "--source", "synth:carom", "--state-dir",
                             str(tmp_path / "state"), "--listen", f"127.0.0.1:{port}"], cwd=str(tmp_path),
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        url = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 600
        while True:
            try:
                page = httpx.get(url + "/", timeout=5)
                break
            except httpx.HTTPError:
                assert proc.poll() is None, proc.stderr.read().decode()[-3000:]
                assert time.monotonic() < deadline, "the installed molt never served HTTP"
                time.sleep(1.0)
        assert page.status_code == 200 and "<x3d-canvas" in page.text
        assert httpx.get(url + "/static/vendor/x_ite/x_ite.min.js", timeout=30).status_code == 200
        assert httpx.get(url + "/docs", timeout=30).status_code == 200
        assert httpx.get(url + "/static/vendor/swagger-ui/swagger-ui-bundle.js", timeout=30).status_code == 200
        assert httpx.get(url + "/livez", timeout=30).json()["ok"] is True
        # the installed package is the tarball's, not this checkout
        where = _run([str(venv / "bin" / "python"), "-c", "import appliance; print(appliance.__file__)"],
                     env=env, cwd=str(tmp_path), timeout=120).stdout
        assert where.startswith(str(venv))
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        proc.stderr.close()
