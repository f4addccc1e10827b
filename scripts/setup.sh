#!/bin/sh
# Installs what espelho needs beyond Rust: Debian's Embree 3 (libembree-dev,
# 3.13.5 on Debian 12), a C++ compiler (g++, for the FLIP metric's C++ source),
# and with --tests also Debian's Chromium, which the test
# suite uses to check that compare's report.html renders, and with --mpi
# OpenMPI and libclang for the `mpi` feature. Does nothing for what
# is already there. Fails loudly when something cannot be installed: the Embree
# backend is not optional, and the tests never skip.
#
# It also writes .cargo/config.toml (untracked) to build espelho's own code for
# x86-64-v3 (AVX2, FMA, BMI) when this machine's CPU has all of it: the same
# results to the bit, about a tenth faster (docs/performance.md, 2026-12-24).
# Embree chooses its own instructions at run time either way.
set -eu
# Options first: a bad one changes nothing.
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
root="$(cd "$(dirname "$0")/.." && pwd)"
config="$root/.cargo/config.toml"
marker="# written by scripts/setup.sh"
v3=yes
if [ "$(uname -m)" = x86_64 ] && [ -r /proc/cpuinfo ]; then
    flags="$(grep -m1 '^flags' /proc/cpuinfo || true)"
    for f in avx avx2 bmi1 bmi2 f16c fma abm movbe xsave; do
        case " $flags " in *" $f "*) ;; *) v3=no ;; esac
    done
else
    v3=no
fi
if [ ! -e "$config" ] || grep -q "^$marker" "$config"; then
    if [ "$v3" = yes ]; then
        mkdir -p "$root/.cargo"
        printf '%s: this CPU has x86-64-v3 (AVX2, FMA, BMI)\n[target.x86_64-unknown-linux-gnu]\nrustflags = ["-C", "target-cpu=x86-64-v3"]\n' "$marker" > "$config"
    else
        rm -f "$config"
    fi
fi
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
