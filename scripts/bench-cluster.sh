#!/usr/bin/env bash
# The cluster benchmark: on the local single-node Slurm cluster (scripts/slurm-local.sh),
#  1. overhead: the small sweep of the cluster CLI test (carried frames, the five detectors, VO)
#     as a 4-task array against
#     `vobench sweep --jobs 2`, side by side, REPEATS times alternating;
#  2. prediction: bench-configs/paper.json run locally with --jobs 2 (its records fit the cost
#     model), then as 2 shards on the 2 cores with those costs: predicted task loads and
#     makespan against the measured ones.
# Writes results/cluster/ (records of the paper runs, plan, and bench.json with every figure).
# Run it on a quiet machine:  scripts/bench-cluster.sh [REPEATS]
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
REPEATS=${1:-3}
OUT="$ROOT/results/cluster"
WORK=$(mktemp -d /tmp/vobench-bench-cluster.XXXXXX)
STATE="$WORK/slurm"
export VOBENCH_SLURM_DIR="$STATE"

cargo build --release -q -p vobench
VOBENCH="$ROOT/target/release/vobench"
scripts/slurm-local.sh start >/dev/null
trap 'scripts/slurm-local.sh stop >/dev/null; rm -rf "$WORK"' EXIT
export SLURM_CONF="$STATE/slurm.conf"

now() { date +%s.%N; }
wait_gone() { while [ -n "$(squeue -h -j "$1")" ]; do sleep 0.2; done; }
submit_and_wait() { # submit_and_wait OUTPUT-OF-SUBMIT → waits for its jobs
    local array merge
    array=$(sed -n 's/^array job  \([0-9]*\).*/\1/p' <<<"$1" | paste -sd, -)
    merge=$(sed -n 's/^merge job  \([0-9]*\).*/\1/p' <<<"$1")
    wait_gone "$array,$merge"
}

cat >"$WORK/small.json" <<EOF
{
  "name": "cluster-small",
  "seed": 3,
  "datasets": [{ "name": "kitti", "kitti_root": "$ROOT/crates/vo-dataset/testdata/kitti", "sequence": "06",
                 "first": 0, "last": 10,
                 "scenes": [{ "label": "a", "frames": [0] }, { "label": "b", "frames": [5] }, { "label": "c", "frames": [10] }] }],
  "detectors": [{ "detector": "fast" }, { "detector": "gftt" }, { "detector": "orb" }, { "detector": "brisk" }, { "detector": "kaze" }],
  "resolutions": ["native"],
  "degradations": [{ "kind": "none" }, { "kind": "blur", "sigma": 2.0 }],
  "vo": { "enabled": true, "resolutions": ["native"] }
}
EOF

local_s=(); cluster_s=()
for r in $(seq 1 "$REPEATS"); do
    t0=$(now)
    "$VOBENCH" sweep "$WORK/small.json" --jobs 2 --out "$WORK/local-$r" >/dev/null
    local_s+=("$(echo "$(now) - $t0" | bc)")
    t0=$(now)
    sub=$("$VOBENCH" slurm submit "$WORK/small.json" --out "$WORK/cluster-$r" --tasks 4 --max-running 2 --costs "$WORK/local-1/records.jsonl")
    submit_and_wait "$sub"
    cluster_s+=("$(echo "$(now) - $t0" | bc)")
    [ -f "$WORK/cluster-$r/summary.json" ] || { echo "bench-cluster: the merge of run $r failed" >&2; exit 1; }
    echo "overhead run $r: local --jobs 2 ${local_s[-1]} s, 4-task array ${cluster_s[-1]} s"
done

# The paper's config: locally (its records are the cost model), then as 2 shards.
t0=$(now)
"$VOBENCH" sweep bench-configs/paper.json --jobs 2 --out "$WORK/paper-local" >/dev/null
paper_local_s=$(echo "$(now) - $t0" | bc)
"$VOBENCH" sweep bench-configs/paper.json --plan --shards 2 --costs "$WORK/paper-local/records.jsonl" >"$WORK/paper-plan.txt"
t0=$(now)
sub=$("$VOBENCH" slurm submit bench-configs/paper.json --out "$WORK/paper-cluster" --tasks 2 --costs "$WORK/paper-local/records.jsonl")
submit_and_wait "$sub"
paper_cluster_s=$(echo "$(now) - $t0" | bc)
[ -f "$WORK/paper-cluster/summary.json" ] || { echo "bench-cluster: the paper merge failed" >&2; exit 1; }

mkdir -p "$OUT"
cp "$WORK/paper-local/records.jsonl" "$OUT/paper-local-records.jsonl"
cp "$WORK/paper-cluster/plan.json" "$OUT/paper-2-shards-plan.json"
cp "$WORK/paper-plan.txt" "$OUT/paper-2-shards-plan.txt"
cat "$WORK"/paper-cluster/slurm/logs/task-*.out >"$OUT/paper-2-shards-task-logs.txt"
python3 - "$OUT" "$paper_local_s" "$paper_cluster_s" "${local_s[*]}" "${cluster_s[*]}" <<'EOF'
import json, re, statistics, sys, platform
out, paper_local, paper_cluster, local, cluster = sys.argv[1:]
local = [float(x) for x in local.split()]; cluster = [float(x) for x in cluster.split()]
plan = json.load(open(f"{out}/paper-2-shards-plan.json"))
predicted = [0.0, 0.0]
for j in plan["jobs"]:
    predicted[j["shard"]] += j["cost_s"]
measured = {}
for line in open(f"{out}/paper-2-shards-task-logs.txt"):
    m = re.search(r"shard (\d+)/2: .* in ([0-9.]+) s", line)
    if m:
        measured[int(m.group(1))] = float(m.group(2))
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
bench = {
    "machine": {"cpu": cpu, "cores": len([l for l in open("/proc/cpuinfo") if l.startswith("processor")])},
    "overhead": {
        "local_jobs2_s": local, "array_4_tasks_s": cluster,
        "median_ratio": statistics.median(cluster) / statistics.median(local),
    },
    "paper_2_shards": {
        "local_jobs2_wall_s": float(paper_local),
        "cluster_wall_s_submit_to_merge": float(paper_cluster),
        "predicted_task_s": predicted, "predicted_makespan_s": max(predicted),
        "measured_task_s": [measured.get(0), measured.get(1)],
        "measured_makespan_s": max(v for v in measured.values()),
        "costs": plan["costs"],
    },
}
json.dump(bench, open(f"{out}/bench.json", "w"), indent=2)
print(json.dumps(bench, indent=2))
EOF
