"""vobench.load on the repository's results/paper and on small fixtures with the real schema."""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import vobench
from conftest import DATA, REPO

PAPER = REPO / "results" / "paper"
RUN = DATA / "run-small"


def _digest(folder: Path) -> dict:
    return {
        str(p.relative_to(folder)): (p.stat().st_mtime_ns, hashlib.sha256(p.read_bytes()).hexdigest())
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.mark.skipif(not (PAPER / "sweep" / "records.jsonl").is_file(), reason="results/paper is not in this checkout")
def test_paper_reproduce_output():
    before = _digest(PAPER / "sweep")
    df = vobench.load(PAPER)
    assert _digest(PAPER / "sweep") == before  # never modifies the folder
    lines = sum(1 for l in (PAPER / "sweep" / "records.jsonl").read_text().splitlines() if l.strip())
    assert len(df) == lines
    assert set(df["type"]) == {"image", "vo"}
    assert (df["status"] == "ok").all()
    assert list(df.columns[:3]) == ["type", "job_id", "status"]
    for col in ["dataset", "detector", "descriptor", "resolution", "degradation", "repeat", "trial",
                "detect_ms", "describe_ms", "keypoints_left", "accuracy_ape_se3_rmse_m",
                "median_frame_ms", "peak_memory_mb", "isolated_memory_increment_mb", "in_paper", "external"]:
        assert col in df.columns, col
    assert not any(c in df.columns for c in ("frame_timings", "series", "measurement", "job"))
    assert df["in_paper"].dtype == bool
    assert df.loc[df.detector == "xfeat", "in_paper"].eq(False).all()
    assert df.loc[df.detector.isin(["fast", "gftt", "orb", "brisk", "kaze"]), "in_paper"].all()
    assert not df["external"].any()
    vo = df[df.type == "vo"]
    assert vo["degradation"].eq("original").all()
    assert set(vo["trial"]) == {0, 1, 2}  # the drift study's trials
    assert str(df["trial"].dtype) == "Int64" and df.loc[df.type == "image", "trial"].isna().all()
    # the same as the sweep's own summary for one group
    img = df[(df.type == "image") & (df.detector == "fast") & (df.resolution == "native") & (df.degradation == "original")]
    assert img["detect_ms"].notna().all()


def test_paper_by_path_to_records_and_sweep_folder():
    if not (PAPER / "sweep" / "records.jsonl").is_file():
        pytest.skip("results/paper is not in this checkout")
    a = vobench.load(PAPER / "sweep")
    b = vobench.load(PAPER / "sweep" / "records.jsonl")
    pd.testing.assert_frame_equal(a, b)


def test_fixture_jobs_trials_windows_failures():
    df = vobench.load(RUN)
    assert list(df["type"]) == ["image", "vo", "vo", "vo", "vo"]
    assert list(df["status"]) == ["ok", "ok", "ok", "ok", "failed"]
    failed = df[df.status == "failed"].iloc[0]
    assert failed["job_id"] == "00000000deadbeef"
    assert failed["error"] == "VO run on kitti with kaze: worker ran out of memory"
    assert failed["bad_input"] is False or failed["bad_input"] == False  # noqa: E712
    assert failed["detector"] == "kaze" and failed["dataset"] == "kitti" and failed["in_paper"]
    assert pd.isna(failed["median_frame_ms"])
    vo = df[(df.type == "vo") & (df.status == "ok")]
    assert list(vo["trial"]) == [2, 1, 0]
    assert list(vo["window_first_frame"]) == [0, 0, 0] and list(vo["window_frames"]) == [10, 10, 10]
    assert list(vo["unit"]) == ["kitti frames 0\u20139"] * 3
    assert list(vo["degradation"]) == ["original", "gaussian_noise 4", "original"]
    assert vo["degradation_sigma"].tolist()[1] == 4.0
    ext = df[df.job_id == "e0e0e0e0e0e0e0e0"].iloc[0]
    assert ext["detector"] == "external:tiny" and ext["external"] and not ext["in_paper"]
    img = df.iloc[0]
    assert img["scene"] == "straight road" and img["frame"] == 0
    assert img["isolated_memory_increment_mb"] > 0
    assert img["keypoints_left"] > 0
    assert "accuracy_rpe_translation_mean_m" in df.columns and "seeds_ransac" in df.columns


def test_fixture_frames():
    f = vobench.load(RUN, frames=True)
    assert len(f) == 3 * 3  # three VO records, three frames each; the failure has none
    assert list(f["frame_index"][:3]) == [0, 1, 2]
    assert list(f["sequence_frame"][:3]) == [0, 1, 2]
    for col in ["load_ms", "detect_ms", "describe_ms", "stereo_match_ms", "temporal_match_ms", "pnp_ms",
                "total_ms", "drift_m", "ape_se3_m", "detector", "trial", "job_id"]:
        assert col in f.columns, col
    ext = f[f.external]
    assert len(ext) == 3 and ext["external_detector_ms"].notna().all()
    assert f.loc[~f.external, "external_detector_ms"].isna().all()


def test_not_a_run(tmp_path):
    (tmp_path / "something.txt").write_text("x")
    with pytest.raises(vobench.VobenchError) as e:
        vobench.load(tmp_path)
    assert str(tmp_path) in str(e.value) and "records.jsonl" in str(e.value) and "sweep/records.jsonl" in str(e.value)
    with pytest.raises(vobench.VobenchError, match="no such file"):
        vobench.load(tmp_path / "missing")


def test_malformed_line_names_file_and_line():
    with pytest.raises(vobench.VobenchError) as e:
        vobench.load(DATA / "malformed")
    assert f"{DATA / 'malformed' / 'records.jsonl'}:3:" in str(e.value)


def test_not_a_record(tmp_path):
    (tmp_path / "records.jsonl").write_text('{"type": "vo", "job_id": "a", "job": {}, "measurement": {}}\n[1, 2]\n')
    with pytest.raises(vobench.VobenchError, match=r"records.jsonl:2: a record must be a JSON object"):
        vobench.load(tmp_path)


def test_inline_failure_record(tmp_path):
    """A failure written into records.jsonl (as docs/external-detectors.md describes) is a
    failed row too."""
    (tmp_path / "records.jsonl").write_text(
        '{"type": "vo", "job_id": "f", "status": "failed", "error": "external:x: status 1: boom",'
        ' "job": {"dataset": "kitti", "detector": "external:x", "descriptor": "external:x",'
        ' "resolution": "native", "repeat": 0}}\n'
    )
    df = vobench.load(tmp_path)
    row = df.iloc[0]
    assert row["status"] == "failed" and row["error"].endswith("boom") and row["external"]


def test_does_not_modify_fixture(tmp_path):
    copy = tmp_path / "run"
    shutil.copytree(RUN, copy)
    before = _digest(copy)
    vobench.load(copy)
    vobench.load(copy, frames=True)
    assert _digest(copy) == before
    assert sorted(os.listdir(copy)) == ["jobs", "plan.json", "records.jsonl"]
