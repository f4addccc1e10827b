#!/bin/sh
# Installs what espelho needs beyond Rust: Debian's Embree 3 (libembree-dev,
# 3.13.5 on Debian 12), a C++ compiler (g++, for the FLIP metric's C++ source),
# and with --tests also Debian's Chromium, which the test
# suite uses to check that compare's report.html renders, and with --mpi
# OpenMPI and libclang for the `mpi` feature. Does nothing for what
# is already there. Fails loudly when something cannot be installed: the Embree
# backend is not optional, and the tests never skip.
set -eu
packages="libembree-dev g++"
for option in "$@"; do
    case "$option" in
        --tests) packages="$packages chromium" ;;
        # OpenMPI (mpirun, and its headers for rsmpi) and libclang, with which rsmpi
        # reads those headers: what `cargo build --features mpi` needs.
        --mpi) packages="$packages libopenmpi-dev openmpi-bin libclang-dev" ;;
        *) echo "espelho setup: unknown option $option (expected --tests or --mpi)" >&2; exit 2 ;;
    esac
done
missing=""
for p in $packages; do
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
        missing="$missing $p"
    fi
done
[ -z "$missing" ] && exit 0
echo "espelho setup: installing$missing with apt-get" >&2
if [ "$(id -u)" -eq 0 ]; then
    SUDO=""
elif command -v sudo >/dev/null 2>&1; then
    SUDO="sudo"
else
    echo "espelho setup:$missing missing and this user cannot install packages (not root, no sudo)" >&2
    exit 1
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
# shellcheck disable=SC2086
$SUDO apt-get install -y -q $missing
