"""The ``vobench`` command line from Python: :func:`run`, :func:`sweep`, :func:`eval`.

Each runs the binary (:func:`vobench.find_binary`) in a subprocess, lets it write its JSON
(``--stats``, ``--json``, the run folder's ``summary.json``) and returns that JSON parsed. A
failing command raises :class:`vobench.VobenchError` with the CLI's error message,
``exit_code`` and ``stderr``.
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import tempfile
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Union

from ._binary import find_binary
from ._errors import VobenchError

__all__ = ["run", "sweep", "eval", "call", "supports_external_detectors"]

PathLike = Union[str, "os.PathLike[str]"]
Command = Union[str, Sequence[str]]


def _error_message(stderr: str, stdout: str) -> str:
    """The CLI's own message: its ``error:`` lines, else the end of its output."""
    lines = stderr.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("error:"):
            rest = [line[len("error:"):].strip()]
            for more in lines[i + 1:]:
                if not more.strip() or more.startswith("For more information"):
                    break
                rest.append(more.strip())
            return " ".join(rest)
    tail = [l for l in (stderr or stdout).splitlines() if l.strip()]
    return " ".join(tail[-5:]) if tail else "(no output)"


def call(
    args: Sequence[Any],
    *,
    cwd: Optional[PathLike] = None,
    env: Optional[Dict[str, str]] = None,
    timeout: Optional[float] = None,
) -> subprocess.CompletedProcess:
    """Run ``vobench ARGS...`` and return the finished process (text stdout and stderr).

    Raises:
        VobenchError: the binary is not found, cannot start, times out, or exits non-zero
            (``str(e)``: ``vobench SUBCOMMAND: <the CLI's error message>``).
    """
    binary = find_binary()
    argv = [str(binary)] + [os.fspath(a) if isinstance(a, os.PathLike) else str(a) for a in args]
    try:
        proc = subprocess.run(
            argv,
            cwd=None if cwd is None else os.fspath(cwd),
            env=env,
            stdin=subprocess.DEVNULL,
            capture_output=True,
            text=True,
            timeout=timeout,
        )
    except OSError as e:
        raise VobenchError(f"cannot run {binary}: {e}") from None
    except subprocess.TimeoutExpired as e:
        err = e.stderr.decode() if isinstance(e.stderr, bytes) else (e.stderr or "")
        raise VobenchError(f"vobench {' '.join(argv[1:2])}: timed out after {timeout} s", stderr=err) from None
    if proc.returncode != 0:
        sub = argv[1] if len(argv) > 1 else ""
        raise VobenchError(
            f"vobench {sub}: {_error_message(proc.stderr, proc.stdout)}",
            exit_code=proc.returncode,
            stderr=proc.stderr,
        )
    return proc


def _read_json(path: Path, what: str) -> Any:
    try:
        with path.open("r", encoding="utf-8") as f:
            return json.load(f)
    except FileNotFoundError:
        raise VobenchError(f"vobench did not write {what} ({path})") from None
    except json.JSONDecodeError as e:
        raise VobenchError(f"{path}:{e.lineno}: {what} is not JSON: {e.msg}") from None


def _command_string(command: Command) -> str:
    if isinstance(command, str):
        return command
    return shlex.join([os.fspath(c) for c in command])


def run(
    *,
    detector: str,
    out: PathLike,
    kitti: Optional[PathLike] = None,
    sequence: Optional[str] = None,
    first: Optional[int] = None,
    last: Optional[int] = None,
    config: Optional[PathLike] = None,
    detector_command: Optional[Command] = None,
    extra_args: Sequence[Any] = (),
    cwd: Optional[PathLike] = None,
    timeout: Optional[float] = None,
) -> Dict[str, Any]:
    """``vobench run``: the stereo odometry on a sequence; returns its ``--stats`` JSON.

    Args:
        detector: ``fast``, ``orb``, ..., or ``external:NAME``.
        out: the trajectory file to write (KITTI format).
        kitti, sequence, first, last: ``--kitti``, ``--sequence``, ``--first``, ``--last``
            (default: the KITTI 06 excerpt the checkout carries, all its frames).
        config: an odometry configuration (``--config``).
        detector_command: for ``external:NAME``: the detector's command, a string (split as
            a POSIX shell would) or a list of words (joined with :func:`shlex.join`), passed
            as ``--detector-command``.
        extra_args: further arguments (``["--descriptor", "orb", "--step", "2"]``).
        cwd: the working directory of ``vobench`` (relative paths resolve against it).
        timeout: seconds before the run is killed (``None``: no limit).

    Returns:
        The stats file's JSON: ``dataset``, ``config``, ``summary``, ``accuracy``, ``frames``
        (per-frame records), ``peak_memory_mb``, ``notes``, ...
    """
    args: List[Any] = ["run", "--detector", detector, "--out", out]
    if kitti is not None:
        args += ["--kitti", kitti]
    if sequence is not None:
        args += ["--sequence", sequence]
    if first is not None:
        args += ["--first", int(first)]
    if last is not None:
        args += ["--last", int(last)]
    if config is not None:
        args += ["--config", config]
    if detector_command is not None:
        args += ["--detector-command", _command_string(detector_command)]
    with tempfile.TemporaryDirectory(prefix="vobench-run-") as tmp:
        stats = Path(tmp) / "stats.json"
        args += ["--stats", stats]
        args += list(extra_args)
        call(args, cwd=cwd, timeout=timeout)
        return _read_json(stats, "the run's stats")


def eval(  # noqa: A001 - the CLI's name
    gt: PathLike,
    est: PathLike,
    align: str = "se3",
    *,
    gt_format: Optional[str] = None,
    est_format: Optional[str] = None,
    delta: Optional[float] = None,
    delta_unit: Optional[str] = None,
    extra_args: Sequence[Any] = (),
    cwd: Optional[PathLike] = None,
    timeout: Optional[float] = None,
) -> Dict[str, Any]:
    """``vobench eval``: an estimate against ground truth; returns its ``--json`` figures.

    Args:
        gt, est: the trajectory files (KITTI, KITTI-13, TUM or EuRoC CSV).
        align: ``none``, ``se3``, ``sim3`` or ``scale`` (Umeyama). Note the CLI's own default
            is ``none``; this wrapper's is ``se3``.
        gt_format, est_format: the formats, when not detected.
        delta, delta_unit: the RPE step and its unit (``frames`` or ``m``).
        extra_args: further arguments (``["--align-first", "10"]``).

    Returns:
        The JSON: ``ape`` (``translation_m``, ``rotation_deg``: rmse, mean, ...), ``rpe``,
        ``alignment``, ``pairs``, ``gt_path_length_m``, ...
    """
    args: List[Any] = ["eval", "--gt", gt, "--est", est, "--align", align]
    if gt_format is not None:
        args += ["--gt-format", gt_format]
    if est_format is not None:
        args += ["--est-format", est_format]
    if delta is not None:
        args += ["--delta", delta]
    if delta_unit is not None:
        args += ["--delta-unit", delta_unit]
    with tempfile.TemporaryDirectory(prefix="vobench-eval-") as tmp:
        out = Path(tmp) / "eval.json"
        args += ["--json", out] + list(extra_args)
        call(args, cwd=cwd, timeout=timeout)
        return _read_json(out, "the evaluation's JSON")


def sweep(
    config: PathLike,
    out: Optional[PathLike] = None,
    jobs: Optional[int] = None,
    extra_args: Sequence[Any] = (),
    *,
    cwd: Optional[PathLike] = None,
    timeout: Optional[float] = None,
) -> Dict[str, Any]:
    """``vobench sweep CONFIG``: run a benchmark sweep; returns the run folder's ``summary.json``.

    Args:
        config: the sweep's configuration (``bench-configs/NAME.json``).
        out: the run folder (default: the config's ``output``, or ``../results/NAME`` beside
            the config, as the CLI decides; its path is read from the CLI's output).
        jobs: worker threads (``--jobs``; default: one per core).
        extra_args: further arguments (``["--resume"]``, ``["--exclusive-timing"]``).

    Returns:
        ``summary.json``: ``run``, ``records``, ``groups`` (per group its ``key``, ``count`` and
        ``means``). Load the records themselves with :func:`vobench.load` on the run folder.
    """
    args: List[Any] = ["sweep", config]
    if out is not None:
        args += ["--out", out]
    if jobs is not None:
        args += ["--jobs", int(jobs)]
    args += list(extra_args)
    proc = call(args, cwd=cwd, timeout=timeout)
    base = Path(cwd) if cwd is not None else Path.cwd()
    summary: Optional[Path] = None
    if out is not None:
        summary = base / Path(out) / "summary.json"
    else:
        for line in proc.stdout.splitlines():
            if line.startswith("summary "):
                summary = base / line[len("summary "):].strip()
                break
    if summary is None:
        raise VobenchError(
            "vobench sweep did not say where it wrote summary.json; pass out= to name the run folder",
            stderr=proc.stderr,
        )
    return _read_json(summary, "the sweep's summary")


def supports_external_detectors() -> bool:
    """Whether the binary's ``vobench run`` takes ``--detector-command`` (external detectors)."""
    try:
        proc = call(["run", "--help"], timeout=30)
    except VobenchError:
        return False
    return "--detector-command" in proc.stdout
