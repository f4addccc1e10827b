#!/bin/sh
# The sweep behind the defaults of `--direct pixel` (docs/direct-light.md): renders
# the built-in scene at 128x128 under `--direct pixel` for each mesh edge and residual
# (and, at the end, each count of samples), and scores every image against a
# path-traced reference with `espelho metrics`. Prints a Markdown table.
#
#   target/release/espelho render --mode path --width 128 --height 128 --spp 16384 \
#       --seed 918273 --out out/reference-128
#   sh scripts/direct-sweep.sh out/reference-128/image.exr [OUT]
set -eu
reference=${1:?usage: direct-sweep.sh REFERENCE.exr [OUT]}
out=${2:-out/direct-sweep}
espelho=${ESPELHO:-target/release/espelho}
mkdir -p "$out"

# seconds of a phase from report.json, and relMSE against the reference
phase() { python3 -c "import json,sys; r=json.load(open(sys.argv[1])); print(sum(p['seconds'] for p in r['phases'] if p['name']==sys.argv[2]))" "$1" "$2"; }
relmse() { "$espelho" metrics "$1" "$reference" 2>/dev/null | python3 -c "import json,sys; print('%.5f' % json.load(sys.stdin)['metrics']['overall']['rel_mse'])"; }

run() { # name, then render flags
    name=$1; shift
    "$espelho" render --width 128 --height 128 --direct pixel "$@" --out "$out/$name" >/dev/null 2>&1
    r=$out/$name/report.json
    first=$(phase "$r" first_pass); view=$(phase "$r" view_pass)
    shots=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['first_pass']['shots'])" "$r")
    total=$(python3 -c "print('%.2f' % ($first + $view))")
    printf '| %s | %s | %.2f | %.2f | %s | %s |\n' "$*" "$shots" "$first" "$view" "$total" "$(relmse "$out/$name/image.exr")"
}

echo "| flags | shots | first pass s | view pass s | total s | relMSE |"
echo "|---|---:|---:|---:|---:|---:|"
for edge in 60 90 120 180; do
    mirror=$(python3 -c "print($edge / 3)")
    for residual in 3e-3 1e-2 3e-2; do
        run "e$edge-r$residual" --max-edge "$edge" --mirror-max-edge "$mirror" --residual "$residual" --spp 64
    done
done
for samples in "16 1" "16 4" "64 1" "64 4" "256 1"; do
    set -- $samples
    run "s$1-l$2" --max-edge 90 --mirror-max-edge 30 --residual 1e-2 --spp "$1" --light-samples "$2"
done
