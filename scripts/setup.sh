#!/bin/sh
# Installs what espelho needs beyond Rust: Debian's Embree 3 (libembree-dev,
# 3.13.5 on Debian 12). Does nothing when it is already there. Fails loudly
# when it cannot be installed: the Embree backend is not optional.
set -eu
if dpkg-query -W -f='${Status}' libembree-dev 2>/dev/null | grep -q "install ok installed"; then
    exit 0
fi
echo "espelho setup: installing libembree-dev (Embree 3) with apt-get" >&2
if [ "$(id -u)" -eq 0 ]; then
    SUDO=""
elif command -v sudo >/dev/null 2>&1; then
    SUDO="sudo"
else
    echo "espelho setup: libembree-dev is missing and this user cannot install packages (not root, no sudo)" >&2
    exit 1
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
$SUDO apt-get install -y -q libembree-dev
