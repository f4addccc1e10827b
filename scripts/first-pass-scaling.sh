#!/bin/sh
# The first pass's scaling from one thread to two, as `espelho bench` times it (the
# built-in scene, 50 shots, mirror transport off, no refinement: links on), over many
# short runs. Each round renders with every build at one thread and then at two, one
# after the other, so that a slow spell of a shared host falls on both runs of a pair;
# the figure is the median over rounds of each pair's ratio. With it, the median of
# the pairs' work ratios (the shots' regions' thread-seconds of work at two threads
# over at one: how much slower the same work ran) and of what each pair would scale
# by were that work as fast as at one thread (docs/performance.md, 2026-12-24 night). `bench` takes the best of
# a few rounds of each column instead, which on a noisy host can read 1.4x or 2.2x for
# the same build (docs/traversal.md). Prints a line per build: the median first-pass
# milliseconds at one and at two threads, and the median of the pairs' ratios.
# Each render is a fresh process, whose first pass writes fresh memory (page faults,
# which both threads share); `bench` solves again and again in one process, on memory
# it has had before, so its times are shorter and its serial steps a larger share
# (its table "first pass by step" shows them).
#
#   sh scripts/first-pass-scaling.sh ROUNDS BUILD/espelho [BUILD/espelho ...]
set -eu
rounds=${1:?usage: first-pass-scaling.sh ROUNDS BUILD [BUILD ...]}
shift
[ $# -gt 0 ] || { echo "usage: first-pass-scaling.sh ROUNDS BUILD [BUILD ...]" >&2; exit 2; }
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for i in $(seq 1 "$rounds"); do
    b=0
    for bin in "$@"; do
        b=$((b + 1))
        for threads in 1 2; do
            "$bin" render --mirrors off --refine 0 --max-shots 50 --residual 0 --width 8 --height 8 --spp 1 \
                --threads "$threads" --out "$out/run" >/dev/null 2>&1
            python3 -c "import json,sys; f = json.load(open(sys.argv[3]))['first_pass']; p = f['shot_phases']
print(sys.argv[1], sys.argv[2], f['seconds'], p.get('region_seconds', 0), p.get('region_work_seconds', 0))" \
                "$b" "$threads" "$out/run/report.json" >> "$out/seconds.txt"
        done
    done
done
python3 - "$out/seconds.txt" "$@" <<'PY'
import sys, statistics
rows = [l.split() for l in open(sys.argv[1]) if l.strip()]
for b, name in enumerate(sys.argv[2:], start=1):
    # Each run: (solve seconds, seconds in the shots' regions, their thread-seconds of work).
    one = [tuple(map(float, r[2:])) for r in rows if r[0] == str(b) and r[1] == '1']
    two = [tuple(map(float, r[2:])) for r in rows if r[0] == str(b) and r[1] == '2']
    ratios = [o[0] / w[0] for o, w in zip(one, two)]
    q = statistics.quantiles(ratios, n=4) if len(ratios) > 1 else ratios * 3
    # At one thread's speed: the two-thread solve with its regions' time over the work's ratio.
    work = [w[2] / o[2] for o, w in zip(one, two) if o[2] > 0 and w[2] > 0]
    at_one = [o[0] / (w[0] - w[1] + w[1] * o[2] / w[2]) for o, w in zip(one, two) if o[2] > 0 and w[2] > 0]
    split = (f"; work ratio {statistics.median(work):.3f}, at 1 thread's speed {statistics.median(at_one):.3f}"
             if work and at_one else "")
    print(f"{name}: 1 thread {1e3 * statistics.median(r[0] for r in one):.1f} ms, "
          f"2 threads {1e3 * statistics.median(r[0] for r in two):.1f} ms "
          f"(medians of {len(one)}); scaling, median of the pairs {statistics.median(ratios):.3f} "
          f"(quartiles {q[0]:.3f}, {q[2]:.3f}){split}")
PY
