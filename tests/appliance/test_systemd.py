"""The installed unit: systemd-analyze verify and security, the settings the daemon relies on, and
the versions: the unit itself runs on systemd 237 (JetPack 4.6), newer hardening comes in
drop-ins installed only where systemd knows them."""
import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
UNIT = ROOT / "systemd" / "molt.service"
DROPIN_DIR = ROOT / "systemd" / "molt.service.d"
DROPINS_SH = ROOT / "deploy" / "systemd-dropins.sh"
EXEC = "/opt/molt/venv/bin/molt"
NANO_SYSTEMD = 237   # JetPack 4.6 (Ubuntu 18.04)

# The systemd release that introduced each directive the unit or a drop-in uses (systemd's NEWS
# and systemd.directives(7)). A directive missing here fails the test: look it up, add it.
DIRECTIVE_SINCE = {
    "Description": 1, "Documentation": 1, "Wants": 1, "After": 1, "WantedBy": 1,
    "Type": 1, "NotifyAccess": 1, "ExecStart": 1, "Restart": 1, "RestartSec": 1, "KillMode": 1,
    "TimeoutStartSec": 188, "TimeoutStopSec": 188, "WatchdogSec": 183, "RestartPreventExitStatus": 189,
    "User": 1, "Group": 1, "SupplementaryGroups": 1, "Environment": 1, "UMask": 1, "LimitNOFILE": 1,
    "PrivateTmp": 1, "CapabilityBoundingSet": 1, "DeviceAllow": 1, "DevicePolicy": 1,
    "NoNewPrivileges": 187, "SystemCallFilter": 187, "SystemCallErrorNumber": 187,
    "SystemCallArchitectures": 200, "RestrictAddressFamilies": 211, "ProtectHome": 214,
    "AmbientCapabilities": 229, "RestrictRealtime": 231, "MemoryDenyWriteExecute": 231,
    "ProtectSystem": 214, "ProtectKernelTunables": 232, "ProtectKernelModules": 232,
    "ProtectControlGroups": 232, "RemoveIPC": 232, "RestrictNamespaces": 233, "LockPersonality": 235,
    "StateDirectory": 235, "StateDirectoryMode": 235, "CacheDirectory": 235, "CacheDirectoryMode": 235,
    "ConfigurationDirectory": 235, "ConfigurationDirectoryMode": 235,
    "PrivateMounts": 239, "ProtectHostname": 242, "RestrictSUIDSGID": 242, "ProtectKernelLogs": 244,
    "ProtectClock": 245, "ProtectProc": 247, "PrivateIPC": 248,
}
# Values newer than their directive: ProtectSystem=strict came with 232.
VALUE_SINCE = {("ProtectSystem", "strict"): 232}
# Syscall groups by the release that introduced them (@system-service: 239, hence its spelling out).
GROUP_SINCE = {"@default": 231, "@io-event": 231, "@ipc": 231, "@keyring": 231, "@network-io": 231,
               "@process": 231, "@privileged": 231, "@resources": 231, "@basic-io": 233, "@file-system": 233,
               "@system-service": 239}

needs_analyze = pytest.mark.skipif(shutil.which("systemd-analyze") is None,
                                   reason="systemd-analyze is not installed (Debian package 'systemd')")


def settings(path=UNIT):
    out = {}
    section = None
    for line in Path(path).read_text().splitlines():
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


def _dropins():
    return sorted(DROPIN_DIR.glob("hardening-v*.conf"))


def _since(key, value):
    assert key in DIRECTIVE_SINCE, f"{key}: add its minimum systemd version to DIRECTIVE_SINCE"
    return max(DIRECTIVE_SINCE[key], VALUE_SINCE.get((key, value.strip()), 0))


def test_the_unit_uses_only_what_systemd_237_knows():
    too_new = [(k, v, _since(k, v)) for (_, k), vs in settings().items() for v in vs if _since(k, v) > NANO_SYSTEMD]
    assert not too_new, f"move these to a systemd/molt.service.d/hardening-vNNN.conf drop-in: {too_new}"
    groups = [w for v in settings()[("Service", "SystemCallFilter")] for w in v.lstrip("~").split() if w.startswith("@")]
    assert groups and all(GROUP_SINCE[g] <= NANO_SYSTEMD for g in groups), groups
    assert "@system-service" not in groups


def test_each_dropin_needs_the_version_in_its_name():
    assert [p.name for p in _dropins()], "no hardening drop-ins"
    for path in _dropins():
        needs = int(re.match(r"hardening-v(\d+)\.conf$", path.name).group(1))
        assert needs > NANO_SYSTEMD, f"{path.name}: 237 knows everything in it; put it in the unit"
        versions = [_since(k, v) for (_, k), vs in settings(path).items() for v in vs]
        assert versions and max(versions) == needs, (path.name, versions)


@pytest.mark.parametrize("version,url,expected", [
    (237, "v4l2:/dev/video0", []),
    (245, "v4l2:/dev/video0", ["hardening-v239.conf", "hardening-v242.conf", "hardening-v244.conf",
                               "hardening-v245.conf"]),
    (252, "csi:0", ["hardening-v239.conf", "hardening-v242.conf", "hardening-v244.conf", "hardening-v245.conf",
                    "hardening-v247.conf", "hardening-v248.conf", "csi.conf"]),
])
def test_the_installer_picks_the_dropins_this_systemd_knows(version, url, expected):
    r = subprocess.run(["bash", str(DROPINS_SH), str(version), url], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stderr
    assert [Path(p).name for p in r.stdout.split()] == expected
    install = (ROOT / "deploy" / "install.sh").read_text()
    assert "systemd-dropins.sh" in install and "systemctl --version" in install


def test_the_csi_dropin_opens_what_libargus_needs():
    s = settings(DROPIN_DIR / "csi.conf")
    assert s[("Service", "PrivateTmp")] == ["no"]                  # /tmp/argus_socket
    allowed = " ".join(s[("Service", "DeviceAllow")])
    assert "/dev/nvmap" in allowed and "/dev/nvhost-ctrl" in allowed
    assert max(_since(k, v) for (_, k), vs in s.items() for v in vs) <= NANO_SYSTEMD


def test_unit_bounds_files_and_start_up():
    one = {k: v[-1] for k, v in settings().items()}
    assert int(one[("Service", "LimitNOFILE")]) >= 8192
    # READY=1 no longer waits for the camera: a finite start timeout, long enough for a cold JIT.
    assert one[("Service", "TimeoutStartSec")] != "infinity" and int(one[("Service", "TimeoutStartSec")]) >= 300


def _expand(group, seen=None):
    """The syscalls a group holds on this machine's systemd (nested groups followed)."""
    out = set()
    r = subprocess.run(["systemd-analyze", "syscall-filter", group], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    for line in r.stdout.splitlines():
        word = line.strip()
        if not word or word.startswith("#") or word == group:
            continue
        if word.startswith("@"):
            out |= _expand(word)
        elif re.match(r"^[a-z_0-9]+$", word):
            out.add(word)
    return out


@needs_analyze
def test_the_spelled_out_filter_allows_what_system_service_does():
    """On this machine's systemd, the unit's allow-list is @system-service less what it then denies."""
    allow, deny = set(), set()
    for value in settings()[("Service", "SystemCallFilter")]:
        target = deny if value.startswith("~") else allow
        for word in value.lstrip("~").split():
            target |= _expand(word) if word.startswith("@") else {word}
    wanted = _expand("@system-service") - deny
    assert not (wanted - allow), f"missing from the allow-list: {sorted(wanted - allow)}"
    assert not ((allow - deny) - wanted), f"allowed beyond @system-service: {sorted((allow - deny) - wanted)}"


def _with_dropins(tmp_path):
    """The unit with every drop-in merged into it (what a systemd >= 248 runs with a csi: camera)."""
    text = UNIT.read_text()
    for path in _dropins() + [DROPIN_DIR / "csi.conf"]:
        section = None
        for line in path.read_text().splitlines():
            if line.startswith("[") or not line.strip() or line.startswith("#"):
                section = line.strip("[]") if line.startswith("[") else section
                continue
            marker = f"[{section}]\n"
            text = text.replace(marker, marker + line + "\n", 1)
    return text


@needs_analyze
def test_unit_with_every_dropin_verifies_and_rates_well(tmp_path):
    text = _with_dropins(tmp_path)
    r = _verify(tmp_path, text)
    complaints = [ln for ln in (r.stdout + r.stderr).splitlines() if "molt.service" in ln]
    assert r.returncode == 0 and not complaints, r.stdout + r.stderr
    merged = tmp_path / "rated" / "molt.service"
    merged.parent.mkdir()
    merged.write_text(text)
    r = subprocess.run(["systemd-analyze", "security", "--offline=true", "--no-pager", str(merged)],
                       capture_output=True, text=True, timeout=60)
    m = re.search(r"Overall exposure level for molt\.service: ([0-9.]+) (\w+)", r.stdout)
    assert m and float(m.group(1)) <= 2.0, r.stdout[-2000:]
