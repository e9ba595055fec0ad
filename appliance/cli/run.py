"""``molt run``: the daemon (capture, shot detection, tracking, store, HTTP viewer, panel).

Flags override the config file (``--config``, else $MOLT_CONFIG, else /etc/molt/molt.toml when
it exists, else the built-in defaults). The overridden config is validated like the file.
"""
import argparse
import logging
from typing import Any, Dict, Tuple

from appliance.config import CONFIG_ENV, DEFAULT_CONFIG_PATH, MoltConfig, load_config, parse_config
from appliance.errors import MoltError

log = logging.getLogger(__name__)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", "-c", metavar="FILE", help=f"config file (default ${CONFIG_ENV} or {DEFAULT_CONFIG_PATH})")
    p.add_argument("--source", metavar="URL", help="frame source: v4l2:/dev/video0, file:PATH, synth:snooker, ...")
    p.add_argument("--modality", "-m", metavar="M", help="game: blackball, carom or snooker")
    p.add_argument("--state-dir", metavar="DIR", help="where shots are stored (default /var/lib/molt)")
    p.add_argument("--listen", metavar="HOST:PORT", help="HTTP bind address (default 0.0.0.0:8080; port 0: any)")
    p.add_argument("--panel", metavar="URL", help="serial panel: a device path or a pyserial URL")
    p.add_argument("--exit-at-end", action="store_true",
                   help="exit once a finite source (a file) has ended and its last shot is stored")


def parse_listen(text: str) -> Tuple[str, int]:
    """'HOST:PORT' or '[V6]:PORT' -> (host, port); MoltError naming the value."""
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not (0 <= int(port) <= 65535):
        raise MoltError(f"--listen {text!r}: expected HOST:PORT with a port in 0..65535")
    host = host.strip("[]") or "0.0.0.0"
    return host, int(port)


def apply_overrides(cfg: MoltConfig, args: Any, where: str) -> MoltConfig:
    """The config with the command-line flags applied, validated again."""
    data: Dict[str, Any] = cfg.model_dump()
    if args.source:
        data["source"]["url"] = args.source
    if args.modality:
        data["game"]["modality"] = args.modality
    if args.state_dir:
        data["store"]["state_dir"] = args.state_dir
    if args.listen:
        host, port = parse_listen(args.listen)
        data["http"]["host"] = host
        if port:  # port 0 (any free port) is a run-time choice, not a config value
            data["http"]["port"] = port
    if args.panel:
        data["panel"]["port"] = args.panel
    return parse_config(data, f"{where} with command-line flags")


def run(args: Any) -> int:
    from appliance.daemon import Daemon
    cfg = load_config(args.config)
    cfg = apply_overrides(cfg, args, args.config or "config")
    port = parse_listen(args.listen)[1] if args.listen else None
    daemon = Daemon(cfg, exit_at_end=bool(getattr(args, "exit_at_end", False)), http_port=port)
    code = daemon.run()
    log.info("molt run: stopped (%s)", daemon.stop_reason or "exit")
    return code
