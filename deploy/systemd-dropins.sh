#!/usr/bin/env bash
# The drop-ins for molt.service on this systemd: usage  systemd-dropins.sh VERSION [SOURCE_URL]
# Prints one path a line: every systemd/molt.service.d/hardening-vNNN.conf with NNN <= VERSION
# (a directive older systemd does not know is only a warning there, but a missing syscall group
# can stop the service), and csi.conf when SOURCE_URL is a csi: camera. deploy/install.sh
# installs what it prints; tests/appliance/test_systemd.py runs it for 237, 245 and 252.
set -euo pipefail
version="${1:?usage: systemd-dropins.sh VERSION [SOURCE_URL]}"
url="${2:-}"
case "$version" in ''|*[!0-9]*) echo "systemd-dropins.sh: VERSION must be a number (got '$version')" >&2; exit 2;; esac
dir="$(cd "$(dirname "${BASH_SOURCE[0]}")/../systemd/molt.service.d" && pwd)"
for dropin in "$dir"/hardening-v*.conf; do
    needs="${dropin##*-v}"
    needs="${needs%.conf}"
    if [ "$version" -ge "$needs" ]; then
        echo "$dropin"
    fi
done
case "$url" in
    csi:*) echo "$dir/csi.conf";;
esac
