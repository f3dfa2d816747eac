#!/usr/bin/env python3
"""The memory-budget benchmark (issue 35): `vobench reproduce --jobs 6` on the data the
project carries, with `--memory-budget 6G`, with no budget (`none`) and at the default budget,
one after another in one session. For each run: the peak resident size of the whole process
tree (vobench and the children it starts to measure Table 7's memory alone), sampled every
10 ms from /proc, and the wall time. Writes results/memory-budget/bench.json and summary.md.

Children are counted once they run their own program (see descendants()). The peak is
sampled rather than read from the kernel's high-water mark because the sweep
resets that mark at every job (to measure each job's own memory), so the process's VmHWM and
its rusage ru_maxrss at exit hold only the last job's peak.

Usage: scripts/bench-memory-budget.py [--jobs 6] [--budgets none,6G,none,6G,default]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PAGE = os.sysconf("SC_PAGE_SIZE")


def cmdline(pid):
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return f.read()
    except OSError:
        return None


def descendants(pid):
    """pid and every process below it, through /proc/*/task/*/children. A child that has not
    yet called exec is left out: spawned with CLONE_VM (posix_spawn) it shares its parent's
    memory, and /proc shows it the parent's resident size, which would count twice; it is
    told by its command line, still the parent's."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        try:
            for task in os.listdir(f"/proc/{p}/task"):
                with open(f"/proc/{p}/task/{task}/children") as f:
                    for c in f.read().split():
                        if cmdline(int(c)) != cmdline(p):
                            todo.append(int(c))
        except OSError:
            pass
    return out


def tree_rss_bytes(pid):
    return tree_rss_bytes_of(descendants(pid))


def tree_rss_bytes_of(pids):
    total = 0
    for p in pids:
        try:
            with open(f"/proc/{p}/statm") as f:
                total += int(f.read().split()[1]) * PAGE
        except OSError:
            pass
    return total


def run(vobench, jobs, budget, out_dir):
    cmd = [str(vobench), "reproduce", "--jobs", str(jobs), "--out", str(out_dir), "--allow-dirty"]
    if budget != "default":
        cmd += ["--memory-budget", budget]
    log_path = Path(str(out_dir) + ".log")
    start = time.monotonic()
    with open(log_path, "w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
        peak = 0
        timeline = []
        while proc.poll() is None:
            rss = tree_rss_bytes(proc.pid)
            main_rss = tree_rss_bytes_of([proc.pid])
            peak = max(peak, rss)
            t = time.monotonic() - start
            if not timeline or t - timeline[-1][0] >= 0.25:
                timeline.append((round(t, 2), round(main_rss / 2**20), round(rss / 2**20)))
            time.sleep(0.01)
    wall = time.monotonic() - start
    text = log_path.read_text(errors="replace")
    if proc.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({proc.returncode}):\n{text[-3000:]}")
    memory_line = next((l for l in text.splitlines() if l.startswith("memory ")), None)
    sweep_line = next((l for l in text.splitlines() if l.startswith("sweep ")), None)
    return {
        "timeline_s_main_mb_tree_mb": timeline,
        "budget": budget,
        "command": " ".join(cmd[1:]),
        "wall_s": round(wall, 1),
        "peak_rss_gib": round(peak / 2**30, 3),
        "memory_line": memory_line,
        "sweep_line": sweep_line,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--jobs", type=int, default=6)
    ap.add_argument("--budgets", default="none,6G,none,6G,default")
    ap.add_argument("--out", default=str(ROOT / "results" / "memory-budget"))
    ap.add_argument("--work", help="keep the runs' folders here (default: a temporary folder)")
    args = ap.parse_args()
    subprocess.run(["cargo", "build", "--release", "-q", "-p", "vobench"], cwd=ROOT, check=True)
    vobench = ROOT / "target" / "release" / "vobench"
    cpu = next(
        (l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")),
        "?",
    )
    with open("/proc/meminfo") as f:
        mem = {l.split(":")[0]: int(l.split()[1]) for l in f}
    runs = []
    with tempfile.TemporaryDirectory(prefix="vobench-bench-memory-") as tmp:
        if args.work:
            tmp = args.work
            Path(tmp).mkdir(parents=True, exist_ok=True)
        for k, budget in enumerate(args.budgets.split(",")):
            r = run(vobench, args.jobs, budget, Path(tmp) / f"run-{k}")
            print(json.dumps({k: v for k, v in r.items() if not k.startswith("timeline")}), flush=True)
            runs.append(r)
    result = {
        "machine": {
            "cpu": cpu,
            "cores": os.cpu_count(),
            "mem_total_gib": round(mem["MemTotal"] / 2**20, 1),
            "mem_available_gib": round(mem["MemAvailable"] / 2**20, 1),
        },
        "commit": subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
        ).stdout.strip(),
        "jobs": args.jobs,
        "runs": runs,
    }
    # Repeated budgets (alternated, as in --budgets none,6G,none,6G: the machine's speed drifts
    # over minutes) are compared by their mean wall time.
    order = list(dict.fromkeys(r["budget"] for r in runs))
    per_budget = {}
    for b in order:
        walls = [r["wall_s"] for r in runs if r["budget"] == b]
        per_budget[b] = {
            "runs": len(walls),
            "wall_mean_s": round(sum(walls) / len(walls), 1),
            "peak_rss_max_gib": max(r["peak_rss_gib"] for r in runs if r["budget"] == b),
        }
    if "none" in per_budget:
        for b in per_budget.values():
            b["wall_vs_no_budget"] = round(b["wall_mean_s"] / per_budget["none"]["wall_mean_s"], 3)
    result["per_budget"] = per_budget
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench.json").write_text(json.dumps(result, indent=2) + "\n")
    rows = [
        "| budget | runs | peak RSS of the process tree, largest (GiB) | wall, mean (s) | wall / no budget |",
        "|---|---|---|---|---|",
    ]
    for b, v in per_budget.items():
        rows.append(
            f"| {b} | {v['runs']} | {v['peak_rss_max_gib']:.2f} | {v['wall_mean_s']:.1f} | "
            f"{v.get('wall_vs_no_budget', float('nan')):.3f} |"
        )
    rows += ["", "| run | budget | peak RSS (GiB) | wall (s) | vobench's memory line |", "|---|---|---|---|---|"]
    for k, r in enumerate(runs):
        rows.append(
            f"| {k + 1} | {r['budget']} | {r['peak_rss_gib']:.2f} | {r['wall_s']:.1f} | {r['memory_line'] or '-'} |"
        )
    m = result["machine"]
    (out / "summary.md").write_text(
        f"# `vobench reproduce --jobs {args.jobs}` under memory budgets\n\n"
        f"Measured by `scripts/bench-memory-budget.py` at {result['commit']} on {m['cpu']}, "
        f"{m['cores']} cores, {m['mem_total_gib']} GiB ({m['mem_available_gib']} GiB available). "
        "Runs one after another, in the order below; the peak is the process tree's resident "
        "size sampled every 10 ms.\n\n" + "\n".join(rows) + "\n"
    )
    print((out / "summary.md").read_text())


if __name__ == "__main__":
    main()
