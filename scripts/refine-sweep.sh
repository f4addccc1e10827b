#!/bin/sh
# The adaptive-subdivision measurements of docs/first-pass.md ("Adaptive
# subdivision"): renders the built-in scene at the reference's size with the given
# render flags for each seed, and prints shots, first-pass seconds, elements, and the
# image error against a path-traced REFERENCE, whole and in the band along the
# contact lines (`metrics --contact-band`).
#
#   sh scripts/refine-sweep.sh ESPELHO REFERENCE.exr [OUT] [SEEDS] [render flags...]
#
# SEEDS is a quoted list ("0 1 2 3 4 5"). ESPELHO may be an older build: the metrics
# are always taken by the espelho of this checkout (target/release/espelho).
set -eu
bin=${1:?usage: refine-sweep.sh ESPELHO REFERENCE.exr [OUT] [SEEDS] [flags...]}
reference=${2:?}
out=${3:-out/refine-sweep}
seeds=${4:-0 1 2 3 4 5}
shift 4 2>/dev/null || shift $#
here=$(dirname "$0")/..
metrics=$here/target/release/espelho
. "$(dirname "$0")/reference-size.sh"
size=$(reference_size "$metrics" "$reference")
mkdir -p "$out"
echo "| seed | shots | first pass s | elements | relMSE | band | rest |"
echo "|---:|---:|---:|---:|---:|---:|---:|"
for seed in $seeds; do
    dir=$out/$seed
    "$bin" render --width ${size% *} --height ${size#* } --seed "$seed" --out "$dir" "$@" >/dev/null 2>&1
    python3 - "$dir" "$seed" "$metrics" "$reference" "$here/scenes/cornell/cornell.toml" <<'PY'
import json, subprocess, sys
d, seed, b, ref, scene = sys.argv[1:6]
r = json.load(open(d + '/report.json'))
f = r['first_pass']
m = json.loads(subprocess.run([b, 'metrics', d + '/image.exr', ref, '--contact-band', scene],
                              capture_output=True).stdout)
band = m['contact_band']
print(f"| {seed} | {f['shots']} | {f['seconds']:.2f} | {r['mesh']['elements']} | "
      f"{m['metrics']['overall']['rel_mse']:.5f} | {band['band']['overall']['rel_mse']:.5f} | "
      f"{band['rest']['overall']['rel_mse']:.5f} |")
PY
done
