#!/usr/bin/env bash
# CI only: build a local stand-in for the official python:3.12-slim image, because no registry
# is reachable on the CI machines. Debian bookworm (debootstrap, apt over http) + this host's
# CPython 3.12 tree copied into /usr/local (same Debian 12 userland, so its shared libs match).
# Usage: DOCKER_HOST=... .ci/base-image.sh [tag]   (prints the tag; skips work when the tag exists)
set -euo pipefail
tag=${1:-${CI_BASE_IMAGE:-cerebra-ci/python:3.12-slim}}
mirror=${CI_DEBIAN_MIRROR:-http://deb.debian.org/debian}
log() { echo "[.ci/base-image] $*" >&2; }

if docker image inspect "$tag" >/dev/null 2>&1; then echo "$tag"; exit 0; fi

py=""
for cand in "${CI_PYTHON312_PREFIX:-}" "$(pyenv root 2>/dev/null)/versions/3.12.1" /root/.pyenv/versions/3.12.1; do
  [ -n "$cand" ] && [ -x "$cand/bin/python3.12" ] && { py=$cand; break; }
done
[ -n "$py" ] || { log "no CPython 3.12 tree found (set CI_PYTHON312_PREFIX)"; exit 1; }
command -v debootstrap >/dev/null || DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends debootstrap >&2

work=$(mktemp -d /tmp/cerebra-base.XXXXXX)
trap 'rm -rf "$work"' EXIT
root="$work/rootfs"
# The shared libraries the interpreter and its extension modules link (tkinter left out).
libs=ca-certificates,libssl3,libffi8,libsqlite3-0,libbz2-1.0,liblzma5,libncursesw6,libreadline8,libuuid1,zlib1g,libexpat1,libnsl2,libtirpc3,libcrypt1,netbase,tzdata
log "debootstrap bookworm ($mirror) into $root"
debootstrap --variant=minbase --include="$libs" bookworm "$root" "$mirror" >"$work/debootstrap.log" 2>&1 \
  || { tail -n 30 "$work/debootstrap.log" >&2; exit 1; }

log "copying CPython from $py"
tar -C "$py" -c --exclude='lib/python3.12/test' --exclude='lib/python3.12/idlelib' \
  --exclude='lib/python3.12/tkinter' --exclude='lib/python3.12/turtledemo' \
  --exclude='lib/python3.12/lib-dynload/_tkinter*' --exclude='lib/python3.12/site-packages/*' \
  --exclude='__pycache__' bin lib include | tar -C "$root/usr/local" -x
# pip came with site-packages (left out above, it also holds this host's CA hook): reinstall its own copy.
cp -a "$py/lib/python3.12/site-packages/pip" "$py"/lib/python3.12/site-packages/pip-*.dist-info \
  "$root/usr/local/lib/python3.12/site-packages/"
rm -f "$root"/usr/local/bin/{pip,pip3,pip3.12,idle*,2to3*,pydoc*}
for name in pip pip3 pip3.12; do
  printf '#!/bin/sh\nexec /usr/local/bin/python3.12 -m pip "$@"\n' >"$root/usr/local/bin/$name"
  chmod 755 "$root/usr/local/bin/$name"
done
ln -sf python3.12 "$root/usr/local/bin/python3"; ln -sf python3.12 "$root/usr/local/bin/python"
chroot "$root" ldconfig
chroot "$root" /usr/local/bin/python3.12 -c 'import ssl, sqlite3, ctypes, lzma, bz2, zlib, venv; print("python", __import__("sys").version)' >&2
chroot "$root" apt-get clean
rm -rf "$root"/var/lib/apt/lists/* "$root"/var/cache/apt/*.bin

log "docker import -> $tag"
tar -C "$root" -c . | docker import \
  --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
  --change 'ENV LANG=C.UTF-8' --change 'CMD ["python3"]' - "$tag" >/dev/null
echo "$tag"
