#!/bin/sh
# A/B of the first pass of two builds on one scene (docs/first-pass.md): renders
# with OLD and NEW in turn, ROUNDS times each (alternating, so that a slow spell of
# a shared host falls on both), at the reference's size, and prints per-round first-
# pass seconds and the medians, with shots, visibility rays per shot and the image
# error against a path-traced REFERENCE (relMSE and FLIP, from `espelho metrics`).
# Extra flags after the fifth argument go to both renders.
#
#   sh scripts/ab-first-pass.sh OLD/espelho NEW/espelho REFERENCE.exr [ROUNDS] [OUT] [render flags...]
set -eu
old=${1:?usage: ab-first-pass.sh OLD NEW REFERENCE.exr [ROUNDS] [OUT] [flags...]}
new=${2:?}
reference=${3:?}
rounds=${4:-5}
out=${5:-out/ab-first-pass}
shift 5 2>/dev/null || shift $#
size=$(python3 -c "
import json,subprocess,sys
r=json.loads(subprocess.run([sys.argv[1],'metrics',sys.argv[2],sys.argv[2]],capture_output=True).stdout)
print(r['width'], r['height'])" "$new" "$reference")
set -- --width ${size% *} --height ${size#* } "$@"
mkdir -p "$out"

field() { python3 -c "import json,sys; r=json.load(open(sys.argv[1]))['first_pass']; print(r[sys.argv[2]])" "$1" "$2"; }
score() { "$new" metrics "$1" "$reference" | python3 -c "import json,sys; m=json.load(sys.stdin); print('%.5f %.4f' % (m['metrics']['overall']['rel_mse'], m['flip_mean']))"; }

echo "| round | build | first pass s | shots | rays per shot | relMSE | FLIP |"
echo "|---:|---|---:|---:|---:|---:|---:|"
for i in $(seq 1 "$rounds"); do
    for build in old new; do
        if [ "$build" = old ]; then bin=$old; else bin=$new; fi
        dir=$out/$build-$i
        "$bin" render "$@" --out "$dir" >/dev/null 2>&1
        r=$dir/report.json
        seconds=$(field "$r" seconds); shots=$(field "$r" shots); rays=$(field "$r" visibility_rays)
        printf '| %s | %s | %.2f | %s | %.0f | %s |\n' "$i" "$build" "$seconds" "$shots" \
            "$(python3 -c "print($rays / $shots)")" "$(score "$dir/image.exr" | sed 's/ / | /')"
        echo "$build $seconds" >> "$out/seconds.txt"
    done
done
python3 - "$out/seconds.txt" "$rounds" <<'PY'
import sys, statistics
rows = [l.split() for l in open(sys.argv[1]).read().split('\n') if l]
rows = rows[-2 * int(sys.argv[2]):]
old = [float(s) for b, s in rows if b == 'old']; new = [float(s) for b, s in rows if b == 'new']
ratios = sorted(o / n for o, n in zip(old, new))
print(f"\nmedian first pass: old {statistics.median(old):.2f} s, new {statistics.median(new):.2f} s; "
      f"old/new per round {', '.join(f'{r:.2f}' for r in ratios)} (median {statistics.median(ratios):.2f})")
PY
