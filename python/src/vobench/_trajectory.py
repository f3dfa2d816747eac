"""Trajectory files as 4x4 poses: KITTI, KITTI-13, TUM and EuRoC's ground-truth CSV.

The formats are those of ``docs/data.md`` ("Trajectory formats"), read as vobench's reader
(``vo_dataset::trajectory``) reads them:

- ``kitti``: 12 numbers a line, the row-major 3x4 ``[R | t]``; line i is frame i;
- ``kitti13``: a frame index (a whole number, increasing from line to line), then the 12;
- ``tum``: ``t tx ty tz qx qy qz qw`` (seconds; the quaternion's norm within 1e-3 of 1);
- ``euroc``: ``state_groundtruth_estimate0/data.csv``: ``t [ns], px, py, pz, qw, qx, qy,
  qz[, ...]``, further columns ignored, read as seconds.

Blank lines and lines starting with ``#`` are skipped; numbers are separated by whitespace or
commas. The format is detected from the column count (12, 13, 8) unless given; an EuRoC CSV by
its header (``p_RS_R_x``) or a first field of 16 or more digits.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import List, NamedTuple, Optional, Union

import numpy as np

from ._errors import VobenchError

__all__ = ["Trajectory", "trajectory", "quaternion_to_rotation", "FORMATS"]

FORMATS = ("kitti", "kitti13", "tum", "euroc")

_TUM_NORM_TOLERANCE = 1e-3
_EUROC_NORM_TOLERANCE = 1e-2
_ROTATION_TOLERANCE = 1e-3
_SPLIT = re.compile(r"[\s,]+")


class Trajectory(NamedTuple):
    """Poses read from a trajectory file."""

    poses: np.ndarray
    """(N, 4, 4) float64 homogeneous poses (the file's frame: camera-to-world for KITTI)."""
    timestamps: Optional[np.ndarray]
    """(N,) float64 seconds (TUM, EuRoC), or ``None`` (KITTI)."""
    format: str
    """``kitti``, ``kitti13``, ``tum`` or ``euroc``."""
    frame_indices: Optional[np.ndarray] = None
    """(N,) int64 frame numbers of a ``kitti13`` file (its first column), else ``None``."""

    def __len__(self) -> int:  # type: ignore[override]
        return int(self.poses.shape[0])

    @property
    def positions(self) -> np.ndarray:
        """(N, 3) translations."""
        return self.poses[:, :3, 3]


def quaternion_to_rotation(qx: float, qy: float, qz: float, qw: float) -> np.ndarray:
    """The 3x3 rotation of a unit quaternion (normalised first; Hamilton convention, as TUM,
    EuRoC and Eigen/nalgebra use)."""
    q = np.array([qw, qx, qy, qz], dtype=np.float64)
    n = np.linalg.norm(q)
    if n == 0:
        raise ValueError("zero quaternion")
    w, x, y, z = q / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _error(path: Path, line: int, message: str) -> VobenchError:
    return VobenchError(f"{path}:{line}: {message}")


def _looks_like_euroc(lines: List[str]) -> bool:
    for line in lines:
        t = line.strip()
        if not t:
            continue
        if t.startswith("#"):
            if "p_RS_R_x" in t:
                return True
            continue
        fields = [f.strip() for f in t.split(",")]
        return len(fields) >= 8 and len(fields[0]) >= 16 and fields[0].isdigit()
    return False


def _pose(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    p = np.eye(4)
    p[:3, :3] = rotation
    p[:3, 3] = translation
    return p


def _read_euroc(path: Path, lines: List[str]) -> Trajectory:
    poses, stamps = [], []
    previous_ns: Optional[int] = None
    for i, raw in enumerate(lines, start=1):
        t = raw.strip()
        if not t or t.startswith("#"):
            continue
        fields = [f.strip() for f in t.split(",")]
        if len(fields) < 8:
            raise _error(path, i, f"{len(fields)} fields, expected at least 8 (t [ns], p xyz, q wxyz)")
        if not fields[0].isdigit():
            raise _error(path, i, f"timestamp: {fields[0]!r} is not a whole number of nanoseconds")
        ns = int(fields[0])
        values = []
        for k in range(1, 8):
            try:
                v = float(fields[k])
            except ValueError:
                v = float("nan")
            if not np.isfinite(v):
                raise _error(path, i, f"field {k + 1}: {fields[k]!r} is not a finite number")
            values.append(v)
        px, py, pz, qw, qx, qy, qz = values
        norm = float(np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz))
        if abs(norm - 1) > _EUROC_NORM_TOLERANCE:
            raise _error(path, i, f"quaternion (w x y z) = ({qw}, {qx}, {qy}, {qz}) has norm {norm:.4f}, not 1")
        if previous_ns is not None and ns <= previous_ns:
            raise _error(path, i, f"timestamp {ns} is not after the previous row's {previous_ns}: rows must be in time order")
        previous_ns = ns
        poses.append(_pose(quaternion_to_rotation(qx, qy, qz, qw), np.array([px, py, pz])))
        stamps.append(ns / 1e9)
    return Trajectory(_stack(poses), np.array(stamps, dtype=np.float64), "euroc")


def _stack(poses: List[np.ndarray]) -> np.ndarray:
    return np.array(poses, dtype=np.float64).reshape(len(poses), 4, 4)


def trajectory(path: Union[str, "os.PathLike[str]"], format: Optional[str] = None) -> Trajectory:
    """Read a trajectory file.

    Args:
        path: the file.
        format: ``kitti``, ``kitti13``, ``tum`` or ``euroc``; detected when ``None``.

    Raises:
        VobenchError: an unreadable file, an unknown format, or a bad line (naming the file and
            the line: too few or too many numbers, not a number, a rotation block that is not a
            rotation, a quaternion whose norm is not 1, a decreasing stamp or frame index).
    """
    p = Path(path)
    if format is not None and format not in FORMATS:
        raise VobenchError(f"unknown trajectory format {format!r} (kitti, kitti13, tum, euroc)")
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as e:
        raise VobenchError(f"{p}: cannot read: {e.strerror or e}") from None
    except UnicodeDecodeError:
        raise VobenchError(f"{p}: not a text file") from None
    lines = text.splitlines()
    if format == "euroc" or (format is None and _looks_like_euroc(lines)):
        return _read_euroc(p, lines)

    fmt = format
    columns = {"kitti": 12, "kitti13": 13, "tum": 8}
    poses: List[np.ndarray] = []
    stamps: List[float] = []
    indices: List[int] = []
    for i, raw in enumerate(lines, start=1):
        t = raw.strip()
        if not t or t.startswith("#"):
            continue
        tokens = [tok for tok in _SPLIT.split(t) if tok]
        try:
            numbers = [float(tok) for tok in tokens]
        except ValueError:
            bad = next(tok for tok in tokens if not _is_float(tok))
            raise _error(p, i, f"not a number: {bad!r}") from None
        if not all(np.isfinite(numbers)):
            bad = next(tok for tok, v in zip(tokens, numbers) if not np.isfinite(v))
            raise _error(p, i, f"non-finite number {bad!r}")
        if fmt is None:
            fmt = {12: "kitti", 13: "kitti13", 8: "tum"}.get(len(numbers))
            if fmt is None:
                raise _error(p, i, f"{len(numbers)} numbers: not a known trajectory format (12 kitti, 13 kitti13, 8 tum)")
        if len(numbers) != columns[fmt]:
            raise _error(p, i, f"expected {columns[fmt]} numbers ({fmt} format), found {len(numbers)}")
        if fmt == "tum":
            stamp, tx, ty, tz, qx, qy, qz, qw = numbers
            norm = float(np.sqrt(qx * qx + qy * qy + qz * qz + qw * qw))
            if abs(norm - 1) > _TUM_NORM_TOLERANCE:
                raise _error(p, i, f"quaternion norm {norm} is not 1")
            if stamps and stamp < stamps[-1]:
                raise _error(p, i, f"stamp {stamp} is before the previous one ({stamps[-1]})")
            stamps.append(stamp)
            poses.append(_pose(quaternion_to_rotation(qx, qy, qz, qw), np.array([tx, ty, tz])))
        else:
            if fmt == "kitti13":
                index = numbers[0]
                if not (index >= 0 and float(index).is_integer() and index <= 2**53):
                    raise _error(p, i, f"frame index {index} is not a whole number from 0 to 2^53 (kitti13: the first column is the frame index)")
                if indices and int(index) == indices[-1]:
                    raise _error(p, i, f"frame index {int(index)} repeats the previous pose line's: each frame may have one pose")
                if indices and int(index) < indices[-1]:
                    raise _error(p, i, f"frame index {int(index)} is before the previous pose line's ({indices[-1]}): frame indices must increase")
                indices.append(int(index))
                numbers = numbers[1:]
            m = np.array(numbers, dtype=np.float64).reshape(3, 4)
            r = m[:, :3]
            if not (
                np.allclose(r.T @ r, np.eye(3), atol=_ROTATION_TOLERANCE)
                and abs(np.linalg.det(r) - 1) < _ROTATION_TOLERANCE
            ):
                raise _error(p, i, "rotation block is not a rotation matrix")
            poses.append(_pose(r, m[:, 3]))
    return Trajectory(
        _stack(poses),
        np.array(stamps, dtype=np.float64) if fmt == "tum" else None,
        fmt or format or "kitti",
        np.array(indices, dtype=np.int64) if fmt == "kitti13" else None,
    )


def _is_float(token: str) -> bool:
    try:
        float(token)
        return True
    except ValueError:
        return False
