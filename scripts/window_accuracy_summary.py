#!/usr/bin/env python3
"""Summarises scripts/window-accuracy.sh's runs: per data, detector and back-end the KITTI
errors, APE, end point, the window's fallbacks and rejected tracks, and the median frame time.
Writes OUT/summary.json and OUT/summary.md; reads OUT/runs/*.json (vobench run --stats)."""

import json
import sys
from pathlib import Path

DATA = [
    ("loop", "Synthetic loop (vobench synth --route loop, 1746 frames)"),
    ("highway", "Synthetic highway (vobench synth --route highway, 371 frames, no traffic)"),
    ("kitti06", "Shared KITTI 06, frames 0-50"),
    ("euroc", "Shared EuRoC V1_01_easy excerpt, standing still (95 pairs)"),
]
DETECTORS = ["fast", "gftt", "orb", "brisk", "kaze"]
BACKENDS = ["none", "window"]


def moved_m(trajectory):
    """How far the last estimated pose is from the first (KITTI 12-column poses): what a rig
    standing still must keep near zero."""
    rows = [list(map(float, line.split())) for line in trajectory.read_text().splitlines() if line]
    (a, b) = (rows[0], rows[-1])
    return sum((b[i] - a[i]) ** 2 for i in (3, 7, 11)) ** 0.5


def row(stats, trajectory):
    acc = stats["accuracy"]
    kitti = acc.get("kitti") or {}
    windows = [f["window"] for f in stats["frames"] if f.get("window")]
    return {
        "t_rel_percent": kitti.get("t_rel_percent"),
        "r_rel_deg_per_100m": kitti.get("r_rel_deg_per_100m"),
        "ape_se3_rmse_m": acc.get("ape_se3_rmse_m"),
        "end_point_error_percent": acc.get("end_point_error_percent"),
        "final_drift_m": acc.get("final_drift_m"),
        "rpe_translation_mean_m": acc.get("rpe_translation_mean_m"),
        "moved_m": moved_m(trajectory) if trajectory.exists() else None,
        "median_frame_ms": stats["summary"].get("median_frame_ms"),
        "lost_frames": stats["summary"].get("lost_frames"),
        "window_fallbacks": sum(1 for w in windows if w.get("fallback")) if windows else None,
        "window_rejected_tracks": sum(w.get("rejected_tracks", 0) for w in windows)
        if windows
        else None,
    }


def fmt(v, digits):
    return "—" if v is None else f"{v:.{digits}f}"


def main():
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "results/window-accuracy")
    summary = {}
    lines = ["# The sliding window per detector and back-end", "",
             "One run each (`scripts/window-accuracy.sh`). Frame times are medians of runs "
             "that shared two cores two at a time: the bench table of docs/performance.md "
             "times the back-ends in one quiet run. End point: the last pose's error against "
             "the ground truth's; moved: the last pose's distance from the first (a rig "
             "standing still should not move).", ""]
    for key, title in DATA:
        rows = {}
        for det in DETECTORS:
            for backend in BACKENDS:
                path = out / "runs" / f"{key}-{det}-{backend}.json"
                if path.exists():
                    rows[f"{det}-{backend}"] = row(
                        json.loads(path.read_text()), path.with_suffix(".txt")
                    )
        if not rows:
            continue
        summary[key] = rows
        lines += [f"## {title}", "",
                  "| detector | back-end | t_rel (%) | r_rel (deg/100 m) | APE SE(3) (m) | "
                  "end point (%) | end point (m) | " + ("moved (mm) | " if key == "euroc" else "")
                  + "frame (ms) | lost | window fallbacks | tracks taken out |",
                  "|---" * (12 if key == "euroc" else 11) + "|"]
        for name, r in rows.items():
            det, backend = name.rsplit("-", 1)
            lines.append(
                f"| {det.upper()} | {backend} | {fmt(r['t_rel_percent'], 3)} | "
                f"{fmt(r['r_rel_deg_per_100m'], 3)} | {fmt(r['ape_se3_rmse_m'], 4)} | "
                f"{fmt(r['end_point_error_percent'], 3)} | {fmt(r['final_drift_m'], 4)} | "
                + (f"{fmt(None if r['moved_m'] is None else 1e3 * r['moved_m'], 1)} | "
                   if key == "euroc" else "")
                + 
                f"{fmt(r['median_frame_ms'], 1)} | {r['lost_frames']} | "
                f"{'—' if r['window_fallbacks'] is None else r['window_fallbacks']} | "
                f"{'—' if r['window_rejected_tracks'] is None else r['window_rejected_tracks']} |")
        lines.append("")
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    (out / "summary.md").write_text("\n".join(lines))
    print(f"wrote {out / 'summary.md'} ({sum(len(r) for r in summary.values())} runs)")


if __name__ == "__main__":
    main()
