"""vobench from Python.

- :func:`vobench.detector.serve`: write an external detector in Python (the
  ``vobench-detector`` protocol, ``docs/external-detectors.md``);
- :func:`load`: a run's records as a :class:`pandas.DataFrame`;
- :func:`trajectory`: a KITTI, KITTI-13, TUM or EuRoC trajectory file as 4x4 poses;
- :func:`run`, :func:`sweep`, :func:`eval`: the ``vobench`` command line, returning its JSON;
- :func:`find_binary`: where the ``vobench`` binary is.

The submodules load on first use, so a detector (``from vobench.detector import serve``)
imports numpy only, not pandas.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ._errors import VobenchError
from ._binary import find_binary

__version__ = "0.1.0"

_LAZY = {
    "load": ".records",
    "PAPER_DETECTORS": ".records",
    "Trajectory": "._trajectory",
    "trajectory": "._trajectory",
    "run": ".cli",
    "sweep": ".cli",
    "eval": ".cli",
    "detector": ".detector",
    "records": ".records",
    "cli": ".cli",
}

__all__ = ["VobenchError", "find_binary", "__version__", *_LAZY]

if TYPE_CHECKING:  # for type checkers and IDEs: the names as if imported eagerly
    from . import cli, detector, records
    from .cli import eval, run, sweep
    from .records import PAPER_DETECTORS, load
    from ._trajectory import Trajectory, trajectory


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'vobench' has no attribute {name!r}")
    mod = importlib.import_module(module, __name__)
    value = mod if name in ("detector", "records", "cli") else getattr(mod, name)
    globals()[name] = value
    return value


def __dir__() -> list:
    return sorted(set(globals()) | set(_LAZY))
