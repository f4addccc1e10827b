#!/bin/sh
# The traversal study, docs/traversal.md and its plots, in one command:
#
#     sh scripts/traversal-study.sh
#
# Generates three scenes of spheres (32 000, 320 000 and 1 024 000 triangles; needs
# python3), runs `espelho bench` on them, the built-in scene and the Conference Room
# with every backend below, and writes the plots and the tables of docs/traversal.md
# (between its `generated` markers; the reading around them is left as it is). About
# twenty minutes on two cores. The bench JSON files stay in target/study/.
set -eu
cd "$(dirname "$0")/.."
cargo build --release --quiet
bin=target/release/espelho
dir=target/study
mkdir -p "$dir"
backends=embree,embree-packet8,embree-stream,obvhs,bvh4
view="--width 256 --height 256 --spp 4 --skip-modes"
for n in 100 1000 3200; do
    [ -f "$dir/spheres-$n/spheres.toml" ] || python3 scripts/generate-spheres.py "$dir/spheres-$n" --spheres "$n"
done
"$bin" bench --backend "$backends" --shots 50 --repeat 9 $view --json "$dir/builtin.json"
"$bin" bench "$dir/spheres-100/spheres.toml" --backend "$backends" --shots 10 --repeat 5 $view --json "$dir/spheres-32k.json"
"$bin" bench scenes/conference-room/conference.toml --backend "$backends" --shots 4 --repeat 2 $view --json "$dir/conference.json"
"$bin" bench "$dir/spheres-1000/spheres.toml" --backend "$backends" --shots 4 --repeat 2 $view --json "$dir/spheres-320k.json"
"$bin" bench "$dir/spheres-3200/spheres.toml" --backend "$backends" --shots 2 --repeat 2 $view --json "$dir/spheres-1m.json"
"$bin" traversal-report "$dir/builtin.json" "$dir/spheres-32k.json" "$dir/conference.json" \
    "$dir/spheres-320k.json" "$dir/spheres-1m.json" --out docs --doc docs/traversal.md
