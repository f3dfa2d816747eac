"""vobench.trajectory on the carried KITTI poses and small TUM / EuRoC / KITTI-13 fixtures."""

from __future__ import annotations

import math

import numpy as np
import pytest

import vobench
from vobench._trajectory import quaternion_to_rotation
from conftest import DATA, REPO

KITTI06 = REPO / "crates" / "vo-dataset" / "testdata" / "kitti" / "poses" / "06.txt"


def test_kitti_carried_poses():
    t = vobench.trajectory(KITTI06)
    assert t.format == "kitti" and t.timestamps is None and t.frame_indices is None
    assert t.poses.shape == (11, 4, 4) and t.poses.dtype == np.float64
    assert np.allclose(t.poses[:, 3], [0, 0, 0, 1])
    # line 2 of 06.txt: 9.999995e-01 7.196824e-04 -6.870876e-04 -1.401751e-02 ... 1.198998e+00
    assert t.poses[1, 0, 0] == pytest.approx(9.999995e-01)
    assert t.poses[1, 0, 1] == pytest.approx(7.196824e-04)
    assert t.poses[1, 0, 3] == pytest.approx(-1.401751e-02)
    assert t.poses[1, 2, 3] == pytest.approx(1.198998)
    assert np.allclose(t.poses[0], np.eye(4), atol=1e-9)
    assert len(t) == 11 and t.positions.shape == (11, 3)


def test_tum_quaternions_against_hand_computed_rotations():
    t = vobench.trajectory(DATA / "trajectory.tum")
    assert t.format == "tum"
    assert t.timestamps.tolist() == [0.0, 0.1, 0.25]
    assert np.allclose(t.poses[0], np.eye(4))
    # 90 degrees about z: x -> y, y -> -x
    rz = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]], float)
    assert np.allclose(t.poses[1, :3, :3], rz, atol=1e-12)
    assert t.poses[1, :3, 3].tolist() == [1.0, 2.0, 3.0]
    # 180 degrees about x (qx = 1, qw = 0): diag(1, -1, -1)
    assert np.allclose(t.poses[2, :3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-12)


def test_quaternion_general_case():
    # 120 degrees about (1, 1, 1)/sqrt(3): the cyclic permutation x -> y -> z -> x
    half = math.radians(120) / 2
    s = math.sin(half) / math.sqrt(3)
    r = quaternion_to_rotation(s, s, s, math.cos(half))
    assert np.allclose(r, [[0, 0, 1], [1, 0, 0], [0, 1, 0]], atol=1e-12)


def test_euroc_ground_truth_csv():
    t = vobench.trajectory(DATA / "groundtruth-euroc.csv")
    assert t.format == "euroc" and t.poses.shape == (3, 4, 4)
    assert t.timestamps[0] == pytest.approx(1403715273.262142976)
    assert t.timestamps[1] - t.timestamps[0] == pytest.approx(0.050000128, abs=1e-6)
    assert t.poses[0, :3, 3].tolist() == [0.878895, 2.1834, 0.948427]
    # q (w x y z) = (0.069433, -0.824237, -0.106942, -0.551702)
    expected = quaternion_to_rotation(-0.824237, -0.106942, -0.551702, 0.069433)
    assert np.allclose(t.poses[0, :3, :3], expected)
    r = t.poses[0, :3, :3]
    assert np.allclose(r @ r.T, np.eye(3), atol=1e-9) and np.linalg.det(r) == pytest.approx(1.0)
    w, x, y, z = 0.069433, -0.824237, -0.106942, -0.551702
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    assert r[0, 1] == pytest.approx(2 * (x * y - w * z))


def test_kitti13_keeps_frame_indices():
    t = vobench.trajectory(DATA / "trajectory.kitti13")
    assert t.format == "kitti13" and t.frame_indices.tolist() == [0, 2, 5]
    assert t.poses[1, :3, 3].tolist() == [0.5, 0.0, 1.25]
    assert np.allclose(t.poses[2, :3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]])


@pytest.mark.parametrize(
    "text, message",
    [
        ("0 0 0 0 0 0 0 1\n0.1 0 0 0 0 0 0 2\n", ":2: quaternion norm 2.0 is not 1"),
        ("1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 x 1 0\n", ":2: not a number: 'x'"),
        ("1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1\n", ":2: expected 12 numbers (kitti format), found 11"),
        ("# c\n1 2 3\n", ":2: 3 numbers: not a known trajectory format"),
        ("2 0 0 0 0 0 0 0 0 0 0 0 0\n", ":1: rotation block is not a rotation matrix"),
        ("3 1 0 0 0 0 1 0 0 0 0 1 0\n1 1 0 0 0 0 1 0 0 0 0 1 0\n", ":2: frame index 1 is before"),
        ("1.0 0 0 0 0 0 0 1\n0.5 0 0 0 0 0 0 1\n", ":2: stamp 0.5 is before"),
    ],
)
def test_errors_name_file_and_line(tmp_path, text, message):
    p = tmp_path / "t.txt"
    p.write_text(text)
    with pytest.raises(vobench.VobenchError) as e:
        vobench.trajectory(p)
    assert f"{p}{message}" in str(e.value), str(e.value)


def test_euroc_errors(tmp_path):
    p = tmp_path / "data.csv"
    p.write_text(
        "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z []\n"
        "1403715273262142976,0,0,0,1,0,0,0\n"
        "1403715273262142976,0,0,0,1,0,0,0\n"
    )
    with pytest.raises(vobench.VobenchError, match=r"data.csv:3: timestamp .* is not after"):
        vobench.trajectory(p)
    p.write_text("1403715273262142976,0,0,0,2,0,0,0\n")
    with pytest.raises(vobench.VobenchError, match=r"data.csv:1: quaternion .* has norm 2.0000, not 1"):
        vobench.trajectory(p)
