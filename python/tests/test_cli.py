"""The CLI wrappers against the real binary (VOBENCH), skipped loudly without it."""

from __future__ import annotations

import json
import shlex
import sys
from pathlib import Path

import pytest

import vobench
from conftest import DETECTORS, EXAMPLES, REPO

KITTI = REPO / "crates" / "vo-dataset" / "testdata" / "kitti"
POSES = KITTI / "poses" / "06.txt"


@pytest.mark.needs_binary
def test_eval_carried_poses_against_themselves():
    result = vobench.eval(POSES, POSES, align="se3")
    assert result["pairs"] == 11
    assert result["ape"]["translation_m"]["rmse"] == pytest.approx(0.0, abs=1e-9)
    assert result["alignment"]["mode"] == "se3"


@pytest.mark.needs_binary
def test_eval_missing_file_raises(tmp_path):
    with pytest.raises(vobench.VobenchError) as e:
        vobench.eval(tmp_path / "missing.txt", POSES)
    err = e.value
    assert err.exit_code not in (None, 0)
    assert "missing.txt" in str(err) and str(err).startswith("vobench eval: ")
    assert "error:" in err.stderr


@pytest.mark.needs_binary
def test_run_builtin_detector(tmp_path):
    stats = vobench.run(detector="fast", out=tmp_path / "traj.txt", kitti=KITTI, sequence="06", first=0, last=2)
    assert stats["summary"]["frames"] == 3 and stats["summary"]["median_frame_ms"] > 0
    assert len(stats["frames"]) == 3
    assert (tmp_path / "traj.txt").read_text().count("\n") == 3
    t = vobench.trajectory(tmp_path / "traj.txt")
    assert t.poses.shape == (3, 4, 4)


@pytest.mark.needs_binary
def test_run_bad_detector_raises(tmp_path):
    with pytest.raises(vobench.VobenchError) as e:
        vobench.run(detector="bogus", out=tmp_path / "t.txt")
    assert e.value.exit_code == 2 and "unknown detector" in str(e.value)


@pytest.mark.needs_binary
def test_sweep_tiny(tmp_path):
    config = {
        "name": "tiny",
        "seed": 7,
        "datasets": [{"kitti_root": str(KITTI), "sequence": "06", "first": 0, "last": 2,
                      "scenes": [{"label": "straight road", "frames": [0]}]}],
        "detectors": [{"detector": "fast"}],
        "resolutions": ["native"],
        "degradations": [{"kind": "none"}],
        "vo": {"enabled": True, "resolutions": ["native"]},
    }
    (tmp_path / "configs").mkdir()
    path = tmp_path / "configs" / "tiny.json"
    path.write_text(json.dumps(config))
    summary = vobench.sweep(path, out=tmp_path / "run", jobs=1)
    assert summary["run"] == "tiny" and summary["records"] == 2
    df = vobench.load(tmp_path / "run")
    assert sorted(df["type"]) == ["image", "vo"] and (df["status"] == "ok").all()
    # without out=: the CLI's default folder, read from its output
    summary2 = vobench.sweep(path, jobs=1, cwd=tmp_path)
    assert summary2["records"] == 2
    assert (tmp_path / "results" / "tiny" / "summary.json").is_file()


def test_missing_binary_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setenv("VOBENCH", str(tmp_path / "nope"))
    with pytest.raises(vobench.VobenchError, match="VOBENCH=.* is not an executable"):
        vobench.find_binary()


@pytest.mark.needs_external
@pytest.mark.parametrize("script", ["tiny_detector.py", "orb_detector.py"])
def test_run_external_example_detector(tmp_path, script):
    if script == "orb_detector.py":
        pytest.importorskip("cv2")
    name = {"tiny_detector.py": "external:tiny", "orb_detector.py": "external:orb-python"}[script]
    stats = vobench.run(
        detector=name,
        detector_command=[sys.executable, str(EXAMPLES / script)],
        out=tmp_path / "traj.txt",
        kitti=KITTI,
        first=0,
        last=3,
    )
    assert len(stats["frames"]) == 4


@pytest.mark.needs_external
def test_run_external_detector_failure_raises(tmp_path):
    with pytest.raises(vobench.VobenchError) as e:
        vobench.run(
            detector="external:test-fail",
            detector_command=[sys.executable, str(DETECTORS / "modes.py"), "fail"],
            out=tmp_path / "traj.txt",
            kitti=KITTI, first=0, last=1,
        )
    assert e.value.exit_code != 0
    assert "always fails" in str(e.value)  # the detector's own status-1 message


# ---------------------------------------------------------------------------------------------
# The external path end to end against a stand-in harness (tests/detectors/fake_vobench.py)


def test_run_external_through_fake_harness(fake_vobench, tmp_path):
    # a script path with a space: the list is joined with shlex.join and split back
    spaced = tmp_path / "my detectors"
    spaced.mkdir()
    script = spaced / "tiny detector.py"
    script.write_text((EXAMPLES / "tiny_detector.py").read_text())
    assert vobench.cli.supports_external_detectors()
    stats = vobench.run(detector="external:tiny", detector_command=[sys.executable, str(script)],
                        out=tmp_path / "traj.txt", first=0, last=2)
    assert stats["detector_command"] == [sys.executable, str(script)]
    assert stats["summary"]["frames"] == 3 and stats["summary"]["mean_keypoints_left"] > 50
    assert all(f["external_detector_ms"] > 0 for f in stats["frames"])


def test_run_external_failure_through_fake_harness(fake_vobench, tmp_path):
    with pytest.raises(vobench.VobenchError) as e:
        vobench.run(detector="external:test-fail",
                    detector_command=f"{shlex.quote(sys.executable)} {shlex.quote(str(DETECTORS / 'modes.py'))} fail",
                    out=tmp_path / "traj.txt")
    assert e.value.exit_code == 1
    assert "RuntimeError: this detector always fails" in str(e.value)


@pytest.mark.needs_external
def test_a_detector_that_finds_nothing_loses_frames_and_the_run_goes_on(tmp_path):
    pytest.importorskip("cv2")
    # Frames 0-2 (images 0-5) tracked, frames 3-5 find nothing.
    stats = vobench.run(
        detector="external:orb-then-nothing",
        detector_command=[sys.executable, str(DETECTORS / "orb_then_nothing.py"), "6"],
        out=tmp_path / "traj.txt",
        kitti=KITTI, first=0, last=5,
    )
    frames = stats["frames"]
    assert [f["status"] for f in frames[:3]] == ["initial", "ok", "ok"]
    assert all(f["status"] == "lost" and f["keypoints_left"] == 0 for f in frames[3:]), frames[3:]
    assert len((tmp_path / "traj.txt").read_text().splitlines()) == 6
