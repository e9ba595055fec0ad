import os
import socket
import uuid

import pytest

from appliance.daemon.sdnotify import Notifier, watchdog_interval_s


def _bind(tmp_path, abstract):
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.settimeout(2.0)
    if abstract:
        name = "molt-test-" + uuid.uuid4().hex
        s.bind("\0" + name)
        return s, "@" + name
    path = str(tmp_path / "notify.sock")
    s.bind(path)
    return s, path


@pytest.mark.parametrize("abstract", [False, True])
def test_messages_reach_a_real_socket(tmp_path, abstract):
    s, name = _bind(tmp_path, abstract)
    try:
        n = Notifier(name)
        assert n.enabled
        assert n.ready("camera ok")
        msg = s.recv(4096).decode()
        lines = msg.split("\n")
        assert lines[0] == "READY=1"
        assert f"MAINPID={os.getpid()}" in lines
        assert "STATUS=camera ok" in lines
        assert n.watchdog()
        assert s.recv(4096) == b"WATCHDOG=1"
        assert n.stopping("bye\nnow")
        assert s.recv(4096) == b"STOPPING=1\nSTATUS=bye now"
        # READY is sent once only
        assert not n.ready()
    finally:
        s.close()


def test_env_variable_is_used(tmp_path, monkeypatch):
    s, name = _bind(tmp_path, False)
    try:
        monkeypatch.setenv("NOTIFY_SOCKET", name)
        n = Notifier()
        assert n.status("x")
        assert s.recv(100) == b"STATUS=x"
    finally:
        s.close()


def test_noop_without_socket(monkeypatch):
    monkeypatch.delenv("NOTIFY_SOCKET", raising=False)
    n = Notifier()
    assert not n.enabled
    assert n.ready() is False
    assert n.watchdog() is False


def test_missing_socket_does_not_raise(tmp_path):
    n = Notifier(str(tmp_path / "absent.sock"))
    assert n.watchdog() is False
    assert n.watchdog() is False


def test_bad_assignment_rejected(tmp_path):
    n = Notifier(str(tmp_path / "absent.sock"))
    with pytest.raises(ValueError, match="KEY=VALUE"):
        n.notify("READY")


def test_watchdog_interval(monkeypatch):
    monkeypatch.delenv("WATCHDOG_PID", raising=False)
    monkeypatch.delenv("WATCHDOG_USEC", raising=False)
    assert watchdog_interval_s() is None
    monkeypatch.setenv("WATCHDOG_USEC", "30000000")
    assert watchdog_interval_s() == pytest.approx(15.0)
    monkeypatch.setenv("WATCHDOG_PID", str(os.getpid() + 1))
    assert watchdog_interval_s() is None
    monkeypatch.setenv("WATCHDOG_PID", str(os.getpid()))
    assert watchdog_interval_s() == pytest.approx(15.0)
    monkeypatch.setenv("WATCHDOG_USEC", "soon")
    assert watchdog_interval_s() is None


def test_a_full_socket_never_blocks(tmp_path):
    s, name = _bind(tmp_path, False)
    try:
        n = Notifier(name)
        sent = [n.watchdog() for _ in range(500)]  # nobody reads: the queue fills up
        assert sent[0] and not all(sent)
    finally:
        s.close()
