#!/bin/sh
# The patch-size sweep of docs/first-pass.md ("Patches"): renders the built-in scene
# at the reference's size with each patch edge (in diffuse element edges; 0: every
# element shoots) and each seed, and prints shots, first-pass seconds, visibility
# rays per shot and the image error against a path-traced REFERENCE.
#
#   sh scripts/patch-sweep.sh ESPELHO REFERENCE.exr [OUT] [FACTORS] [SEEDS] [render flags...]
#
# FACTORS and SEEDS are quoted lists ("0 2 3 4 6", "1 2 3").
set -eu
bin=${1:?usage: patch-sweep.sh ESPELHO REFERENCE.exr [OUT] [FACTORS] [SEEDS] [flags...]}
reference=${2:?}
out=${3:-out/patch-sweep}
factors=${4:-0 2 3 4 6}
seeds=${5:-1 2 3}
shift 5 2>/dev/null || shift $#
. "$(dirname "$0")/reference-size.sh"
size=$(reference_size "$bin" "$reference")
mkdir -p "$out"
echo "| patch edge (element edges) | seed | patches | shots | first pass s | rays per shot | residual | relMSE |"
echo "|---:|---:|---:|---:|---:|---:|---:|---:|"
for factor in $factors; do
    for seed in $seeds; do
        dir=$out/$factor-$seed
        # The built-in scene's diffuse edge is its [meshing] max_edge (the report says it).
        edge=$("$bin" render --width 8 --height 8 --max-shots 1 --out "$out/probe" >/dev/null 2>&1 &&
            python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['settings']['meshing']['max_edge'])" "$out/probe/report.json")
        "$bin" render --width ${size% *} --height ${size#* } --seed "$seed" \
            --patch-edge "$(python3 -c "print($factor * $edge)")" --out "$dir" "$@" >/dev/null 2>&1
        python3 - "$dir" "$factor" "$seed" "$bin" "$reference" <<'PY'
import json, subprocess, sys
d, factor, seed, b, ref = sys.argv[1:6]
r = json.load(open(d + '/report.json'))
f = r['first_pass']
m = json.loads(subprocess.run([b, 'metrics', d + '/image.exr', ref], capture_output=True).stdout)
print(f"| {factor} | {seed} | {r['mesh']['patches']} | {f['shots']} | {f['seconds']:.2f} | "
      f"{f['visibility_rays'] / f['shots']:.0f} | {f['residual']:.2e} | {m['metrics']['overall']['rel_mse']:.5f} |")
PY
    done
done
