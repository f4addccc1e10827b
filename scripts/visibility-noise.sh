#!/bin/sh
# What the visibility rule costs in noise (docs/first-pass.md): solves the built-in
# scene (or SCENE) with `--visibility adaptive` and `--visibility full`, each with two
# seeds, and compares the solved meshes' vertex radiance with `espelho metrics`: a
# rule's seed-to-seed difference is its noise, and adaptive against full's other seed
# is what the rule changes beyond it. Prints a Markdown table.
#
#   sh scripts/visibility-noise.sh [OUT] [render flags...]
set -eu
out=${1:-out/visibility-noise}
[ $# -gt 0 ] && shift
espelho=${ESPELHO:-target/release/espelho}
mkdir -p "$out"
for v in adaptive full; do
    for seed in 0 1; do
        "$espelho" render --visibility "$v" --seed "$seed" --width 16 --height 16 --spp 1 "$@" \
            --out "$out/$v-$seed" >/dev/null 2>&1
    done
done
pass() { python3 -c "import json,sys; f=json.load(open(sys.argv[1]))['first_pass']; print('%.2f | %d | %.0f' % (f['seconds'], f['visibility_rays'], f['visibility_rays'] / f['shots']))" "$1/report.json"; }
compare() { "$espelho" metrics "$1/mesh.ply" "$2/mesh.ply" | python3 -c "import json,sys; m=json.load(sys.stdin)['metrics']['overall']; print('%.5f | %.2e' % (m['mean_abs_rel'], m['rel_mse']))"; }
echo "| visibility | first pass s | visibility rays | rays per shot |"
echo "|---|---:|---:|---:|"
for v in adaptive full; do echo "| $v | $(pass "$out/$v-0") |"; done
echo
echo "| vertex radiance | mean relative difference | relMSE |"
echo "|---|---:|---:|"
echo "| full, seed 0 against seed 1 | $(compare "$out/full-0" "$out/full-1") |"
echo "| adaptive, seed 0 against seed 1 | $(compare "$out/adaptive-0" "$out/adaptive-1") |"
echo "| adaptive seed 0 against full seed 1 | $(compare "$out/adaptive-0" "$out/full-1") |"
