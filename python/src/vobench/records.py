"""A run's records (``records.jsonl``) as pandas tables.

A record (``crates/vo-harness/src/record.rs``) is one JSON object a line::

    {"type": "image" | "vo", "job_id": ..., "timing": "exclusive" | "concurrent",
     "wall_ms": ..., "own_memory_mb": ..., "job": {...}, "measurement": {...}}

A job that failed has no record; the sweep keeps its failure beside the records as
``jobs/<id>.failed.json`` (``{"job_id", "shard", "bad_input", "error"}``), and ``plan.json``
says what the job was. :func:`load` gives both, failures as rows with ``status == "failed"``.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Dict, Iterator, List, Mapping, Optional, Tuple, Union

import pandas as pd

from ._errors import VobenchError

__all__ = ["load", "PAPER_DETECTORS", "find_records", "degradation_label"]

PathLike = Union[str, "os.PathLike[str]"]

PAPER_DETECTORS = ("fast", "gftt", "orb", "brisk", "kaze")
"""The paper's five detectors (Budzan et al., Sensors 2025): the ``in_paper`` column."""

# The job's columns, in this order, before the measurements.
_JOB_ORDER = [
    "type",
    "job_id",
    "status",
    "error",
    "bad_input",
    "dataset",
    "scene",
    "frame",
    "detector",
    "descriptor",
    "resolution",
    "degradation",
    "degradation_index",
    "setting",
    "repeat",
    "trial",
    "unit",
    "window_index",
    "window_first_frame",
    "window_last_frame",
    "window_start",
    "window_frames",
    "in_paper",
    "external",
    "timing",
    "wall_ms",
    "own_memory_mb",
]

# Degradation labels, as the harness writes them (vo_config::Degradation::label and
# vo_harness::job::degradation_label for severity-grid levels).
_LABELS = {
    "none": "original",
    "salt_pepper": "noisy",
    "blur": "blurred",
    "barrel": "distorted",
    "contrast_up": "brightened",
    "contrast_down": "darkened",
    "gaussian_noise": "gaussian_noise",
    "motion_blur": "motion_blurred",
    "gamma": "gamma",
    "low_contrast": "low_contrast",
    "downscale": "downscaled",
    "jpeg": "jpeg",
}


def _rust_float(v: float) -> str:
    """A float as Rust's ``Display`` writes it: ``1`` for 1.0, ``0.5``, no exponent."""
    if float(v).is_integer():
        return str(int(v))
    text = repr(float(v))
    if "e" in text or "E" in text:
        text = format(float(v), ".17f").rstrip("0").rstrip(".")
    return text


def degradation_label(degradation: Optional[Mapping[str, Any]]) -> str:
    """The label the harness gives a VO job's degradation (``blur 2``, ``original``, ...)."""
    if not degradation:
        return "original"
    kind = degradation.get("kind", "none")
    level: Optional[float] = None
    name = kind
    if kind == "blur" and degradation.get("kernel_size", 0) == 0:
        level = degradation.get("sigma")
    elif kind == "salt_pepper":
        level = degradation.get("fraction")
    elif kind == "gaussian_noise":
        level = degradation.get("sigma")
    elif kind == "motion_blur":
        level = degradation.get("length_px")
    elif kind == "gamma":
        level = degradation.get("gamma")
    elif kind == "low_contrast":
        name, level = "contrast", degradation.get("factor")
    elif kind == "downscale":
        level = degradation.get("factor")
    elif kind == "jpeg" and degradation.get("quality") is not None:
        level = 100 - degradation["quality"]
    if level is not None:
        return f"{name} {_rust_float(level)}"
    return _LABELS.get(kind, str(kind))


def _detector_name(value: Any) -> Any:
    """``external:NAME`` for an external detector however it is written, else the name."""
    if isinstance(value, Mapping):
        name = value.get("name")
        if value.get("detector", "external") == "external" and name:
            return f"external:{name}"
        return json.dumps(value, sort_keys=True)
    return value


def find_records(path: PathLike) -> Path:
    """The ``records.jsonl`` of a run folder, a ``reproduce`` output (``sweep/records.jsonl``)
    or the file itself.

    Raises:
        VobenchError: no records there, naming the folder and the files looked for.
    """
    p = Path(path)
    if p.is_file():
        return p
    if not p.exists():
        raise VobenchError(f"{p}: no such file or folder (expected a vobench run folder)")
    for candidate in (p / "records.jsonl", p / "sweep" / "records.jsonl"):
        if candidate.is_file():
            return candidate
    raise VobenchError(
        f"{p} is not a vobench run folder: it has neither records.jsonl nor sweep/records.jsonl "
        "(a sweep's run folder, or a reproduce output, holds one)"
    )


def _read_jsonl(path: Path) -> Iterator[Tuple[int, Dict[str, Any]]]:
    try:
        f = path.open("r", encoding="utf-8")
    except OSError as e:
        raise VobenchError(f"{path}: cannot read: {e.strerror or e}") from None
    with f:
        for line_no, line in enumerate(f, start=1):
            text = line.strip()
            if not text:
                continue
            try:
                obj = json.loads(text)
            except json.JSONDecodeError as e:
                raise VobenchError(f"{path}:{line_no}: not a JSON record: {e.msg} (column {e.colno})") from None
            if not isinstance(obj, dict):
                raise VobenchError(f"{path}:{line_no}: a record must be a JSON object, got {type(obj).__name__}")
            if "job" not in obj and "job_id" not in obj:
                raise VobenchError(f"{path}:{line_no}: not a vobench record (no 'job' nor 'job_id')")
            yield line_no, obj


def _flatten(prefix: str, value: Any, out: Dict[str, Any]) -> None:
    """Scalars into ``out`` (nested dicts joined with ``_``); lists left out."""
    if isinstance(value, Mapping):
        for k, v in value.items():
            _flatten(f"{prefix}_{k}" if prefix else str(k), v, out)
    elif isinstance(value, (list, tuple)):
        return
    else:
        out[prefix] = value


def _job_columns(record_type: Optional[str], job: Mapping[str, Any]) -> Dict[str, Any]:
    row: Dict[str, Any] = {}
    for key, value in job.items():
        if key == "window":
            if isinstance(value, Mapping):
                for k, v in value.items():
                    row[f"window_{k}"] = v
            continue
        if key == "degradation" and not isinstance(value, str):
            row["degradation"] = degradation_label(value)
            if isinstance(value, Mapping):
                for k, v in value.items():
                    if k != "kind":
                        row[f"degradation_{k}"] = v
            continue
        if key == "detector":
            row[key] = _detector_name(value)
            continue
        if key == "descriptor":
            row[key] = _detector_name(value)
            continue
        _flatten(key, value, row)
    if record_type == "vo":
        row.setdefault("degradation", "original")
        row.setdefault("trial", 0)
        row.setdefault("setting", None)
        if "window_first_frame" in row:
            row["unit"] = f"{row.get('dataset')} frames {row['window_first_frame']}\u2013{row['window_last_frame']}"
        else:
            row["unit"] = row.get("dataset")
    detector = row.get("detector")
    row["in_paper"] = detector in PAPER_DETECTORS
    row["external"] = isinstance(detector, str) and detector.startswith("external:")
    return row


def _record_row(obj: Mapping[str, Any]) -> Dict[str, Any]:
    row = _job_columns(obj.get("type"), obj.get("job") or {})
    row["type"] = obj.get("type")
    row["job_id"] = obj.get("job_id")
    status = obj.get("status")
    failed = status not in (None, "ok") or "error" in obj
    row["status"] = (status or "failed") if failed else "ok"
    row["error"] = obj.get("error")
    for key in ("timing", "wall_ms", "own_memory_mb"):
        if key in obj:
            row[key] = obj[key]
    for key, value in obj.items():
        if key in ("type", "job_id", "job", "measurement", "status", "error", "timing", "wall_ms", "own_memory_mb"):
            continue
        _flatten(key, value, row)
    measurement = obj.get("measurement")
    if isinstance(measurement, Mapping):
        _flatten("", measurement, row)
    return row


def _plan_jobs(run_dir: Path) -> Dict[str, Dict[str, Any]]:
    plan = run_dir / "plan.json"
    if not plan.is_file():
        return {}
    try:
        with plan.open("r", encoding="utf-8") as f:
            data = json.load(f)
    except (OSError, json.JSONDecodeError):
        return {}
    return {j["id"]: j for j in data.get("jobs", []) if isinstance(j, dict) and "id" in j}


def _failure_rows(run_dir: Path, recorded: set) -> List[Dict[str, Any]]:
    jobs_dir = run_dir / "jobs"
    if not jobs_dir.is_dir():
        return []
    files = sorted(jobs_dir.glob("*.failed.json"))
    if not files:
        return []
    plan = _plan_jobs(run_dir)
    rows = []
    for path in files:
        try:
            with path.open("r", encoding="utf-8") as f:
                failure = json.load(f)
        except json.JSONDecodeError as e:
            raise VobenchError(f"{path}:{e.lineno}: not a failure record: {e.msg}") from None
        except OSError as e:
            raise VobenchError(f"{path}: cannot read: {e.strerror or e}") from None
        job_id = failure.get("job_id") or path.name[: -len(".failed.json")]
        if job_id in recorded:
            continue  # a later attempt succeeded
        entry = dict(plan.get(job_id, {}))
        kind = entry.pop("kind", None)
        for drop in ("id", "cost_s", "memory_mb", "shard", "follows", "frames"):
            entry.pop(drop, None)
        row = _job_columns(kind, entry)
        row.update(
            type=kind or "failure",
            job_id=job_id,
            status="failed",
            error=failure.get("error"),
            bad_input=failure.get("bad_input"),
        )
        shard = failure.get("shard")
        if isinstance(shard, Mapping):
            _flatten("shard", shard, row)
        rows.append(row)
    return rows


def _frame_rows(job_row: Mapping[str, Any], obj: Mapping[str, Any]) -> List[Dict[str, Any]]:
    m = obj.get("measurement") or {}
    timings = m.get("frame_timings") or []
    series = m.get("series") or {}
    per_frame_series = {
        k: v for k, v in series.items() if isinstance(v, list) and len(v) == len(timings) and k in ("drift_m", "ape_se3_m")
    }
    job_part = {k: job_row[k] for k in _JOB_ORDER if k in job_row}
    first = job_row.get("window_first_frame")
    rows = []
    for i, t in enumerate(timings):
        row = dict(job_part)
        row["frame_index"] = i
        if isinstance(first, int):
            row["sequence_frame"] = first + i
        if isinstance(t, Mapping):
            for k, v in t.items():
                _flatten(k, v, row)
        for k, v in per_frame_series.items():
            row[k] = v[i]
        rows.append(row)
    return rows


def _ordered(rows: List[Dict[str, Any]], leading: List[str]) -> pd.DataFrame:
    columns: List[str] = [c for c in leading if any(c in r for r in rows)]
    seen = set(columns)
    for r in rows:
        for c in r:
            if c not in seen:
                seen.add(c)
                columns.append(c)
    df = pd.DataFrame.from_records(rows, columns=columns)
    for c in ("in_paper", "external"):
        if c in df.columns:
            df[c] = df[c].astype(bool)
    # Whole-number job fields stay integers; where some rows lack them (a per-image job has
    # no trial, a VO job no frame) they are pandas' nullable Int64.
    for c in ("frame", "degradation_index", "repeat", "trial", "window_index", "window_first_frame",
              "window_last_frame", "window_start", "window_frames", "frame_index", "sequence_frame"):
        if c in df.columns:
            col = df[c]
            try:
                df[c] = col.astype("int64") if col.notna().all() else col.astype("Int64")
            except (TypeError, ValueError):
                pass
    return df


def load(run_dir: PathLike, *, frames: bool = False) -> pd.DataFrame:
    """A run's records as a table.

    Args:
        run_dir: a sweep's run folder (``records.jsonl`` in it), a ``reproduce`` output
            (``sweep/records.jsonl``), or a records file itself.
        frames: one row per VO frame instead of one per record.

    Returns:
        With ``frames=False``: one row per record (a job; the trials of a VO unit are jobs of
        their own, ``trial`` 0, 1, ...). Columns: ``type`` (``image``, ``vo``), ``job_id``,
        ``status`` (``ok``, or ``failed`` for a job whose failure the run folder keeps in
        ``jobs/<id>.failed.json``, with ``error`` and ``bad_input``), the job's fields
        (``dataset``, ``scene``, ``frame``, ``detector``, ``descriptor``, ``resolution``,
        ``degradation`` as the harness labels it plus its parameters as
        ``degradation_<param>``, ``setting``, ``repeat``, ``trial``, ``unit``, ``window_*``),
        ``in_paper`` (the detector is one of the paper's five), ``external``
        (``external:NAME``), ``timing``, ``wall_ms``, ``own_memory_mb``, then every scalar
        measurement under its record name, nested objects joined with ``_``
        (``accuracy_ape_se3_rmse_m``, ``isolated_memory_increment_mb``, ``seeds_ransac``).
        Names carry their units as the records do (``_ms``, ``_mb``, ``_m``, ``_deg``,
        ``_percent``); ``width``/``height`` are pixels; counts, ratios, ``precision``,
        ``repeatability`` and ``matching_score`` have none. Lists (per-frame timings, series)
        are left out.

        With ``frames=True``: one row per frame of each VO record: the job's columns,
        ``frame_index`` (0 = the run's first frame), ``sequence_frame`` (for a window: its
        number in the sequence), each stage's time (``load_ms``, ``detect_ms``,
        ``describe_ms``, ``stereo_match_ms``, ``temporal_match_ms``, ``pnp_ms``, ``total_ms``,
        and whatever else the records carry), and ``drift_m`` / ``ape_se3_m`` where the record
        has the series.

    Raises:
        VobenchError: not a run (no records file), naming the folder and what was looked for;
            a malformed line, naming the file and line.

    The folder is only read.
    """
    records_path = find_records(run_dir)
    rows: List[Dict[str, Any]] = []
    frame_rows: List[Dict[str, Any]] = []
    recorded = set()
    for line_no, obj in _read_jsonl(records_path):
        try:
            row = _record_row(obj)
        except (TypeError, AttributeError, ValueError) as e:
            raise VobenchError(f"{records_path}:{line_no}: malformed record: {e}") from None
        if row.get("job_id"):
            recorded.add(row["job_id"])
        if frames:
            if obj.get("type") == "vo":
                frame_rows.extend(_frame_rows(row, obj))
        else:
            rows.append(row)
    if frames:
        return _ordered(frame_rows, _JOB_ORDER + ["frame_index", "sequence_frame"])
    rows.extend(_failure_rows(records_path.parent, recorded))
    return _ordered(rows, _JOB_ORDER)
