"""The installed unit: systemd-analyze verify and security, and the settings the daemon relies on."""
import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
UNIT = ROOT / "systemd" / "molt.service"
EXEC = "/opt/molt/venv/bin/molt"

needs_analyze = pytest.mark.skipif(shutil.which("systemd-analyze") is None,
                                   reason="systemd-analyze is not installed (Debian package 'systemd')")


def settings():
    out = {}
    section = None
    for line in UNIT.read_text().splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        if line.startswith("["):
            section = line.strip("[]")
            continue
        key, _, value = line.partition("=")
        out.setdefault((section, key), []).append(value)
    return out


def test_unit_declares_what_the_daemon_relies_on():
    s = settings()
    one = {k: v[-1] for k, v in s.items()}
    assert one[("Service", "Type")] == "notify"
    assert int(one[("Service", "WatchdogSec")]) >= 10
    assert one[("Service", "Restart")] == "on-failure"
    assert one[("Service", "User")] == "molt"
    assert set(one[("Service", "SupplementaryGroups")].split()) == {"video", "dialout"}
    assert one[("Service", "StateDirectory")] == "molt"
    assert one[("Service", "CacheDirectory")] == "molt"
    envs = s[("Service", "Environment")]
    assert "NUMBA_CACHE_DIR=/var/cache/molt/numba" in envs
    assert one[("Service", "ExecStart")].startswith(EXEC + " run")
    # the JIT needs writable+executable memory
    assert ("Service", "MemoryDenyWriteExecute") not in s or one[("Service", "MemoryDenyWriteExecute")] == "no"
    assert one[("Install", "WantedBy")] == "multi-user.target"


def _verify(tmp_path, text):
    # verify insists that ExecStart exists: point it at a stand-in, nothing else changes.
    fake = tmp_path / "molt"
    fake.write_text("#!/bin/sh\nexit 0\n")
    fake.chmod(0o755)
    assert text.count(EXEC) == 1
    unit = tmp_path / "molt.service"
    unit.write_text(text.replace(EXEC, str(fake)))
    return subprocess.run(["systemd-analyze", "verify", "--man=no", str(unit)], capture_output=True, text=True,
                          timeout=60, cwd=str(tmp_path))


@needs_analyze
def test_systemd_analyze_verify_is_clean(tmp_path):
    r = _verify(tmp_path, UNIT.read_text())
    complaints = [ln for ln in (r.stdout + r.stderr).splitlines() if "molt.service" in ln]
    assert r.returncode == 0 and not complaints, r.stdout + r.stderr


@needs_analyze
def test_verify_would_catch_a_typo(tmp_path):
    r = _verify(tmp_path, UNIT.read_text().replace("WatchdogSec=", "WatchdogSecs="))
    assert "Unknown key" in r.stdout + r.stderr


@needs_analyze
def test_systemd_analyze_security_rates_it_well():
    r = subprocess.run(["systemd-analyze", "security", "--offline=true", "--no-pager", str(UNIT)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    m = re.search(r"Overall exposure level for molt\.service: ([0-9.]+) (\w+)", r.stdout)
    assert m, r.stdout[-2000:]
    # 'OK' is below 4.0 on systemd's scale; we hold ourselves to 2.0
    assert float(m.group(1)) <= 2.0, r.stdout
