#!/usr/bin/env python3
"""The memory-budget benchmark (issue 35): `vobench reproduce --jobs 6` on the data the
project carries, with `--memory-budget 6G`, with no budget (`none`) and at the default budget,
one after another in one session. For each run: the peak resident size of the whole process
tree (vobench and the children it starts to measure Table 7's memory alone), sampled every
10 ms from /proc, and the wall time. Writes results/memory-budget/bench.json and summary.md.

The peak is sampled rather than read from the kernel's high-water mark because the sweep
resets that mark at every job (to measure each job's own memory), so the process's VmHWM and
its rusage ru_maxrss at exit hold only the last job's peak.

Usage: scripts/bench-memory-budget.py [--jobs 6] [--budgets 6G,none,default]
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


def descendants(pid):
    """pid and every process below it, through /proc/*/task/*/children."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        try:
            for task in os.listdir(f"/proc/{p}/task"):
                with open(f"/proc/{p}/task/{task}/children") as f:
                    todo.extend(int(c) for c in f.read().split())
        except OSError:
            pass
    return out


def tree_rss_bytes(pid):
    total = 0
    for p in descendants(pid):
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
    start = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    peak = 0
    lines = []
    os.set_blocking(proc.stdout.fileno(), False)
    while proc.poll() is None:
        peak = max(peak, tree_rss_bytes(proc.pid))
        chunk = proc.stdout.read()
        if chunk:
            lines.append(chunk)
        time.sleep(0.01)
    wall = time.monotonic() - start
    rest = proc.stdout.read()
    if rest:
        lines.append(rest)
    text = "".join(lines)
    if proc.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({proc.returncode}):\n{text[-3000:]}")
    memory_line = next((l for l in text.splitlines() if l.startswith("memory ")), None)
    sweep_line = next((l for l in text.splitlines() if l.startswith("sweep ")), None)
    return {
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
    ap.add_argument("--budgets", default="6G,none,default")
    ap.add_argument("--out", default=str(ROOT / "results" / "memory-budget"))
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
        for k, budget in enumerate(args.budgets.split(",")):
            r = run(vobench, args.jobs, budget, Path(tmp) / f"run-{k}")
            print(json.dumps(r), flush=True)
            runs.append(r)
    by = {r["budget"]: r for r in runs}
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
    if "none" in by:
        for r in runs:
            r["wall_vs_no_budget"] = round(r["wall_s"] / by["none"]["wall_s"], 3)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench.json").write_text(json.dumps(result, indent=2) + "\n")
    rows = [
        "| budget | peak RSS of the process tree (GiB) | wall (s) | wall / no budget | vobench's memory line |",
        "|---|---|---|---|---|",
    ]
    for r in runs:
        rows.append(
            f"| {r['budget']} | {r['peak_rss_gib']:.2f} | {r['wall_s']:.1f} | "
            f"{r.get('wall_vs_no_budget', float('nan')):.3f} | {r['memory_line'] or '-'} |"
        )
    m = result["machine"]
    (out / "summary.md").write_text(
        f"# `vobench reproduce --jobs {args.jobs}` under memory budgets\n\n"
        f"Measured by `scripts/bench-memory-budget.py` at {result['commit']} on {m['cpu']}, "
        f"{m['cores']} cores, {m['mem_total_gib']} GiB ({m['mem_available_gib']} GiB available). "
        "Runs one after another; the peak is the process tree's resident size sampled every "
        "10 ms.\n\n" + "\n".join(rows) + "\n"
    )
    print((out / "summary.md").read_text())


if __name__ == "__main__":
    main()
