#!/usr/bin/env bash
# The cost of trials (issue 32): the wall time of a sweep of 10 RANSAC trials over that of
# 1 trial, for FAST and ORB on the shared KITTI 06 frames 0–50 (VO only, one worker, so the
# ratio is work, not parallelism). Trials share each frame's extraction (the sweep's extraction
# cache); the same 10 trials with the cache off (--extraction-cache-mb 0) are run too, and
# their records must equal the cached run's in every field but the timings.
# Writes results/trials-cost/bench.json and prints a table. Run it on a quiet machine:
#   scripts/bench-trials.sh [REPEATS]   (REPEATS rounds, alternating; default 3; about 6 min)
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
REPEATS=${1:-3}
KITTI="$ROOT/../shared/data/kitti"
[ -d "$KITTI/sequences/06" ] || { echo "bench-trials: needs $KITTI (../shared/data)" >&2; exit 2; }
OUT="$ROOT/results/trials-cost"
WORK=$(mktemp -d /tmp/vobench-bench-trials.XXXXXX)
trap 'rm -rf "$WORK"' EXIT

cargo build --release -q -p vobench
VOBENCH="$ROOT/target/release/vobench"

config() { # config DETECTOR TRIALS
    cat >"$WORK/$1-$2.json" <<EOF
{
  "name": "trials-$1-$2",
  "trials": $2,
  "datasets": [{ "name": "kitti06", "kitti_root": "$KITTI", "sequence": "06", "first": 0, "last": 50 }],
  "detectors": [{ "detector": "$1" }],
  "resolutions": ["native"],
  "degradations": [{ "kind": "none" }],
  "vo": { "enabled": true, "resolutions": ["native"] },
  "experiments": [{ "name": "vo", "per_image": false, "vo": true }]
}
EOF
    echo "$WORK/$1-$2.json"
}

sweep_s() { # sweep_s CONFIG OUT [FLAGS...] → the sweep's wall time (s), the process's start included
    local cfg=$1 out=$2 t0
    shift 2
    t0=$(date +%s.%N)
    "$VOBENCH" sweep "$cfg" --jobs 1 --out "$out" "$@" >/dev/null
    echo "$(date +%s.%N) - $t0" | bc
}

rows=()
for detector in fast orb; do
    one=$(config "$detector" 1)
    ten=$(config "$detector" 10)
    for r in $(seq 1 "$REPEATS"); do
        t1=$(sweep_s "$one" "$WORK/$detector-1-$r")
        t10=$(sweep_s "$ten" "$WORK/$detector-10-$r")
        t10u=$(sweep_s "$ten" "$WORK/$detector-10u-$r" --extraction-cache-mb 0)
        echo "$detector round $r: 1 trial $t1 s, 10 trials $t10 s (cache off: $t10u s)"
        rows+=("$detector $r $t1 $t10 $t10u")
    done
done

mkdir -p "$OUT"
printf '%s\n' "${rows[@]}" >"$WORK/rows.txt"
python3 - "$WORK" "$OUT/bench.json" "$(git describe --always --dirty)" <<'EOF'
import json, statistics, sys
from pathlib import Path

work, out, commit = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
TIMING = ("_ms", "cpu_percent", "peak_memory_mb")

def strip(v):
    """A record without its timings: what the cache must not change."""
    if isinstance(v, dict):
        return {k: strip(x) for k, x in v.items()
                if not k.endswith(TIMING) and k not in ("frame_timings", "timing", "wall_ms")}
    if isinstance(v, list):
        return [strip(x) for x in v]
    return v

def records(folder):
    lines = (folder / "records.jsonl").read_text().splitlines()
    return sorted((strip(json.loads(l)) for l in lines), key=lambda r: r["job_id"])

rows = [l.split() for l in (work / "rows.txt").read_text().splitlines() if l.strip()]
result = {"commit": commit, "frames": 51, "workers": 1, "detectors": {}}
for detector in sorted({r[0] for r in rows}):
    mine = [r for r in rows if r[0] == detector]
    one = statistics.median(float(r[2]) for r in mine)
    ten = statistics.median(float(r[3]) for r in mine)
    uncached = statistics.median(float(r[4]) for r in mine)
    same = all(records(work / f"{detector}-10-{r[1]}") == records(work / f"{detector}-10u-{r[1]}")
               for r in mine)
    result["detectors"][detector] = {
        "rounds": len(mine),
        "one_trial_s": one, "ten_trials_s": ten, "ten_trials_uncached_s": uncached,
        "ratio": ten / one, "ratio_uncached": uncached / one,
        "records_identical_without_timings": same,
    }
    print(f"{detector}: 1 trial {one:.2f} s, 10 trials {ten:.2f} s = {ten / one:.2f}x "
          f"(cache off: {uncached:.2f} s = {uncached / one:.2f}x); records identical: {same}")
    if not same:
        sys.exit(f"bench-trials: {detector}'s cached and uncached records differ")
out.write_text(json.dumps(result, indent=2) + "\n")
print(f"wrote {out}")
EOF
