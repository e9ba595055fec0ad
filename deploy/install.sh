#!/usr/bin/env bash
# Install molt on a Jetson Nano running JetPack 4.6 (Ubuntu 18.04, aarch64), from a checkout of
# this repository on the Nano (or copied to it). Run as root:  sudo deploy/install.sh
#
# What it does, in order (each step is safe to repeat):
#   1. system packages: python3.8 with venv, avahi; the box named $MOLT_HOSTNAME (default
#      molt-table-1; keep the current name with MOLT_HOSTNAME=keep), so phones reach it at
#      http://molt-table-1.local:8080/ through avahi
#   2. the molt user, in the video (cameras) and dialout (serial panel) groups
#   3. /opt/molt/venv: a Python 3.8 venv with the pinned lock (aarch64 wheels only), then molt
#   4. the viewer's JavaScript (X_ITE), built by `make viewer` or taken from npm if node is here
#   5. /etc/molt/molt.toml from deploy/molt.toml.example (an existing file keeps its settings),
#      0640 root:molt: it may hold the admin token
#   6. the systemd unit, the hardening drop-ins this systemd knows (molt.service.d/hardening-vNNN
#      .conf where systemd >= NNN; JetPack 4.6 has 237), csi.conf for a csi: camera, avahi
#   7. `molt warmup` as the molt user into the unit's NUMBA_CACHE_DIR: every kernel compiled, so
#      the service arms in seconds at boot and no shot waits for the JIT
#   8. systemctl enable --now molt, or restart it when it was already running (an upgrade)
#
# An upgrade keeps the release it replaces in /opt/molt/venv.previous; `sudo deploy/install.sh
# --rollback` swaps the two back and restarts molt (run it again to return to the newer one).
# From a release tarball (`make dist`: the viewer built in) nothing needs npm.
set -euo pipefail

SRC="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PREFIX="${MOLT_PREFIX:-/opt/molt}"
VENV="$PREFIX/venv"
CONF_DIR=/etc/molt
STATE_DIR=/var/lib/molt
CACHE_DIR=/var/cache/molt
PYTHON="${MOLT_PYTHON:-python3.8}"
SKIP_WARMUP="${MOLT_SKIP_WARMUP:-0}"
# The cache the service compiles into and loads from: read from the unit, so the two agree.
NUMBA_DIR="$(sed -n 's/^Environment=NUMBA_CACHE_DIR=//p' "$SRC/systemd/molt.service")"
BOX_NAME="${MOLT_HOSTNAME:-molt-table-1}"

say() { printf 'molt install: %s\n' "$*"; }
die() { printf 'molt install: error: %s\n' "$*" >&2; exit 1; }

[ "$(id -u)" -eq 0 ] || die "run as root (sudo $0)"

if [ "${1:-}" = "--rollback" ]; then
    [ -x "$PREFIX/venv.previous/bin/molt" ] || die "no previous release in $PREFIX/venv.previous to roll back to"
    rm -rf "$PREFIX/venv.swap"
    [ -d "$VENV" ] && mv "$VENV" "$PREFIX/venv.swap"
    mv "$PREFIX/venv.previous" "$VENV"
    [ -d "$PREFIX/venv.swap" ] && mv "$PREFIX/venv.swap" "$PREFIX/venv.previous"
    say "rolled back to $("$VENV/bin/molt" --version 2>/dev/null || echo 'the previous release') (the other one is in $PREFIX/venv.previous)"
    systemctl restart molt.service
    say "molt restarted"
    exit 0
elif [ -n "${1:-}" ]; then
    die "unknown option $1 (only --rollback)"
fi
[ "$(uname -m)" = aarch64 ] || say "warning: this is $(uname -m), not the Nano's aarch64; continuing"
[ -f "$SRC/pyproject.toml" ] && [ -f "$SRC/deploy/requirements-nano.txt" ] || die "$SRC is not a molt checkout"
case "$NUMBA_DIR" in
    "$CACHE_DIR"/*) ;;
    *) die "systemd/molt.service: NUMBA_CACHE_DIR=$NUMBA_DIR is not under the unit's CacheDirectory $CACHE_DIR" ;;
esac

say "1/8 system packages"
if command -v apt-get >/dev/null 2>&1; then
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq python3.8 python3.8-venv python3.8-dev avahi-daemon v4l-utils >/dev/null
fi
if [ "$BOX_NAME" != keep ] && [ "$(hostname)" != "$BOX_NAME" ]; then
    printf '%s' "$BOX_NAME" | grep -Eq '^[a-z0-9]([a-z0-9-]{0,61}[a-z0-9])?$' \
        || die "MOLT_HOSTNAME=$BOX_NAME is not a valid host name (a-z, 0-9, '-', at most 63)"
    hostnamectl set-hostname "$BOX_NAME"
    if grep -q '^127\.0\.1\.1' /etc/hosts; then
        sed -i "s/^127\.0\.1\.1.*/127.0.1.1\t$BOX_NAME/" /etc/hosts
    else
        printf '127.0.1.1\t%s\n' "$BOX_NAME" >> /etc/hosts
    fi
    systemctl restart avahi-daemon 2>/dev/null || true
    say "the box is now named $BOX_NAME (http://$BOX_NAME.local:8080/)"
fi
command -v "$PYTHON" >/dev/null 2>&1 || die "$PYTHON not found (JetPack 4.6: apt-get install python3.8 python3.8-venv)"
"$PYTHON" -c 'import sys; sys.exit(0 if sys.version_info[:2] >= (3, 8) else 1)' || die "$PYTHON is older than 3.8"

say "2/8 user molt (groups video, dialout)"
if ! id molt >/dev/null 2>&1; then
    useradd --system --home-dir "$STATE_DIR" --no-create-home --shell /usr/sbin/nologin --user-group molt
fi
usermod -a -G video,dialout molt

say "3/8 venv in $VENV with the pinned lock"
mkdir -p "$PREFIX"
if [ -x "$VENV/bin/molt" ]; then
    # an upgrade: the release in use is kept whole for --rollback, the new one gets a fresh venv
    rm -rf "$PREFIX/venv.previous"
    mv "$VENV" "$PREFIX/venv.previous"
    say "kept the previous release in $PREFIX/venv.previous (deploy/install.sh --rollback)"
fi
[ -x "$VENV/bin/python" ] || "$PYTHON" -m venv "$VENV"
"$VENV/bin/python" -m pip install --quiet --upgrade "pip<25"
"$VENV/bin/python" -m pip install --quiet --only-binary=:all: -r "$SRC/deploy/requirements-nano.txt"

say "4/8 the viewer's JavaScript"
if [ ! -d "$SRC/appliance/static/vendor/x_ite" ]; then
    if command -v npm >/dev/null 2>&1; then
        make -C "$SRC" viewer
    else
        die "appliance/static/vendor/x_ite is missing and npm is not installed: run 'make viewer' on a development machine and copy the checkout again"
    fi
fi
# The dependencies come from the lock only: install molt itself without resolving anything.
"$VENV/bin/python" -m pip install --quiet --no-deps --no-build-isolation "$SRC" 2>/dev/null \
    || "$VENV/bin/python" -m pip install --quiet --no-deps "$SRC"
"$VENV/bin/molt" --help >/dev/null

say "5/8 configuration in $CONF_DIR"
install -d -m 0755 "$CONF_DIR"
if [ ! -f "$CONF_DIR/molt.toml" ]; then
    install -m 0640 -o root -g molt "$SRC/deploy/molt.toml.example" "$CONF_DIR/molt.toml"
    say "wrote $CONF_DIR/molt.toml (the camera is v4l2:/dev/video0; set [source] url for another)"
else
    # Readable by the service, never by everyone (the admin token).
    chgrp molt "$CONF_DIR/molt.toml"
    chmod g+r,o-rwx "$CONF_DIR/molt.toml"
    say "kept the existing $CONF_DIR/molt.toml (group molt, not world-readable)"
fi
# Refuse to install a unit that would not start: the config must validate.
"$VENV/bin/molt" config check "$CONF_DIR/molt.toml" || die "$CONF_DIR/molt.toml is not valid (the line above names the key)"

say "6/8 systemd unit and avahi service"
install -d -o molt -g molt -m 0750 "$STATE_DIR" "$CACHE_DIR" "$NUMBA_DIR"
install -m 0644 "$SRC/systemd/molt.service" /etc/systemd/system/molt.service
DROPINS=/etc/systemd/system/molt.service.d
SYSTEMD_VERSION="$(systemctl --version | awk 'NR == 1 { print $2 }')"
case "$SYSTEMD_VERSION" in ''|*[!0-9]*) die "cannot read the systemd version from 'systemctl --version'";; esac
SOURCE_URL="$(MOLT_CONFIG="$CONF_DIR/molt.toml" "$VENV/bin/python" -c \
    'from appliance.config import load_config; print(load_config(None, required=True).source.url)')"
install -d -m 0755 "$DROPINS"
rm -f "$DROPINS"/hardening-v*.conf "$DROPINS"/csi.conf
"$SRC/deploy/systemd-dropins.sh" "$SYSTEMD_VERSION" "$SOURCE_URL" | while read -r dropin; do
    install -m 0644 "$dropin" "$DROPINS/"
done
say "systemd $SYSTEMD_VERSION, source $SOURCE_URL: drop-ins $(cd "$DROPINS" && ls -- *.conf 2>/dev/null | tr '\n' ' ')"
if [ -d /etc/avahi/services ]; then
    install -m 0644 "$SRC/deploy/avahi/molt.service" /etc/avahi/services/molt.service
fi
systemctl daemon-reload

say "7/8 compiling every kernel into $NUMBA_DIR (minutes on the Nano; seconds when already cached)"
if [ "$SKIP_WARMUP" != 1 ]; then
    # As the user the service runs as, with its cache and its config: the service then loads
    # these kernels at start (before it arms) instead of compiling them.
    runuser -u molt -- env NUMBA_CACHE_DIR="$NUMBA_DIR" MOLT_CONFIG="$CONF_DIR/molt.toml" \
        "$VENV/bin/molt" warmup --config "$CONF_DIR/molt.toml" \
        || say "warning: molt warmup failed (see above); the service compiles those kernels at start, before it arms"
fi

say "8/8 starting molt"
if systemctl is-active --quiet molt.service; then
    systemctl enable molt.service
    systemctl restart molt.service   # an upgrade: the running daemon is the old code until restarted
    say "molt restarted on $("$VENV/bin/molt" --version)"
else
    systemctl enable --now molt.service
fi
say "done: the viewer is at http://$(hostname).local:8080/ (journalctl -u molt -f for the log)"
