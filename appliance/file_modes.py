"""File modes of what the CLI writes: outputs anyone may read, a config that keeps its owners.

``tempfile.mkstemp`` creates 0600 files, so a ``molt track`` output was unreadable by others and
``sudo molt calibrate ... --out /etc/molt/molt.toml`` left a config the ``molt`` user could not
read (the service exited 2 and stayed down). The writers call these on the temporary file just
before renaming it into place.
"""
import grp
import os
import stat
from pathlib import Path
from typing import Optional

OUTPUT_MODE = 0o644
CONFIG_MODE = 0o640
SERVICE_GROUP = "molt"


def make_output_readable(tmp_path: str) -> None:
    """An output file (shot.json, X3D): 0644."""
    os.chmod(tmp_path, OUTPUT_MODE)


def _group_id(name: str) -> Optional[int]:
    try:
        return grp.getgrnam(name).gr_gid
    except KeyError:
        return None


def match_config_mode(tmp_path: str, target: Path) -> None:
    """A config about to replace ``target``: the mode, group (and, as root, owner) of the file it
    replaces; a new file is 0640, and root:molt when root writes it and the group exists."""
    try:
        st = os.stat(str(target))
    except FileNotFoundError:
        st = None
    if st is not None:
        os.chmod(tmp_path, stat.S_IMODE(st.st_mode))
        uid = st.st_uid if os.geteuid() == 0 else -1
        try:
            os.chown(tmp_path, uid, st.st_gid)
        except PermissionError:  # not in that group: the mode is kept, the group is ours
            pass
        return
    os.chmod(tmp_path, CONFIG_MODE)
    gid = _group_id(SERVICE_GROUP)
    if os.geteuid() == 0 and gid is not None:
        os.chown(tmp_path, 0, gid)


__all__ = ["make_output_readable", "match_config_mode", "OUTPUT_MODE", "CONFIG_MODE"]
