#!/bin/sh
# The MPI figures of docs/mpi.md: the path tracer's and the first pass's time on
# 1 and 2 ranks of one thread each (and more where the machine has the cores),
# against one process on every core, and the bytes the first pass sends per shot
# against the receiving vertices. Medians of REPEAT runs, each configuration run
# in turn so that the host's noise falls on all alike.
#
#   sh scripts/mpi-study.sh [OUT_DIR] [REPEAT]
#
# Needs `sh scripts/setup.sh --mpi`. Prints Markdown tables; the raw reports stay in OUT_DIR.
set -eu
cd "$(dirname "$0")/.."
out="${1:-target/mpi-study}"
repeat="${2:-3}"
cores="$(nproc)"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
cargo build --release --features mpi >&2
bin="target/release/espelho"
mkdir -p "$out"
conference="scenes/conference-room/conference.toml"

# run NAME RANKS THREADS ARGS…: one render into OUT/NAME-rRANKS-tTHREADS-K.
run() {
    name="$1"; ranks="$2"; threads="$3"; shift 3
    for k in $(seq "$repeat"); do
        dir="$out/$name-r$ranks-t$threads-$k"
        rm -rf "$dir"
        if [ "$ranks" -eq 0 ]; then
            "$bin" render "$@" --threads "$threads" --out "$dir" 2>/dev/null
        else
            mpirun -np "$ranks" "$bin" render "$@" --threads "$threads" --out "$dir" 2>/dev/null
        fi
    done
}

ranks_list="1 2"
[ "$cores" -gt 2 ] && ranks_list="1 2 $cores"
for ranks in $ranks_list; do
    run path "$ranks" 1 --mode path --width 256 --height 256 --spp 64
    run first "$ranks" 1 --mode radiosity --width 32 --height 32 --spp 1
    run conference "$ranks" 1 "$conference" --mode radiosity --width 32 --height 20 --spp 1 --max-shots 40 --refine 0
done
# One process on every core, the yardstick of a single machine.
run path 0 "$cores" --mode path --width 256 --height 256 --spp 64
run first 0 "$cores" --mode radiosity --width 32 --height 32 --spp 1
run conference 0 "$cores" "$conference" --mode radiosity --width 32 --height 20 --spp 1 --max-shots 40 --refine 0
# Bytes per shot against receivers: the built-in scene at three element edges, the Conference Room.
for edge in 60 30 15; do
    dir="$out/bytes-builtin-$edge"
    rm -rf "$dir"
    mpirun -np 2 "$bin" render --max-edge "$edge" --mode radiosity --width 16 --height 16 --spp 1 --max-shots 50 --refine 0 --threads 1 --out "$dir" 2>/dev/null
done
dir="$out/bytes-conference"
rm -rf "$dir"
mpirun -np 2 "$bin" render "$conference" --mode radiosity --width 16 --height 10 --spp 1 --max-shots 20 --refine 0 --threads 1 --out "$dir" 2>/dev/null

python3 - "$out" "$repeat" "$cores" <<'PY'
import json, statistics, sys, glob, os
out, repeat, cores = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
def reports(pattern):
    return [json.load(open(p)) for p in sorted(glob.glob(os.path.join(out, pattern, "report.json")))]
def seconds(r, name):
    return r["seconds"] if name == "path" else r["first_pass"]["seconds"]
host = os.uname().nodename
print(f"Machine: {cores} cores ({host}); medians of {repeat} runs.\n")
print("| work | configuration | seconds | speed-up over 1 rank | bytes sent |")
print("|---|---|---|---|---|")
labels = {"path": "path tracer, built-in scene, 256² at 64 spp",
          "first": "first pass, built-in scene, to residual 1e-3 (refinement included)",
          "conference": "first pass, Conference Room, 40 shots"}
for name in ["path", "first", "conference"]:
    configs = sorted({os.path.basename(p).rsplit("-", 1)[0] for p in glob.glob(os.path.join(out, name + "-r*"))},
                     key=lambda c: (int(c.split("-r")[1].split("-")[0]), c))
    base = None
    for c in configs:
        rs = reports(c + "-*")
        t = statistics.median(seconds(r, name) for r in rs)
        ranks, threads = c.split("-r")[1].split("-t")
        label = f"{threads} threads, one process" if ranks == "0" else f"{ranks} rank{'s' if ranks != '1' else ''} × 1 thread"
        if ranks == "1":
            base = t
        speedup = f"{base / t:.2f}×" if base else ""
        sent = rs[0]["ranks"]["bytes_sent"]
        print(f"| {labels[name]} | {label} | {t:.2f} | {speedup} | {sent} |")
print()
print("| scene | receiving vertices | shots | bytes sent per shot (2 ranks) | per receiver |")
print("|---|---|---|---|---|")
for d in sorted(glob.glob(os.path.join(out, "bytes-*"))):
    r = json.load(open(os.path.join(d, "report.json")))
    v, shots, sent = r["mesh"]["receiver_vertices"], r["first_pass"]["shots"], r["ranks"]["bytes_sent"]
    edge = r["settings"]["mesh"]["max_edge"]
    print(f"| {r['scene']} (edge {edge:g}) | {v} | {shots} | {sent / shots:.0f} | {sent / shots / v:.1f} |")
PY
