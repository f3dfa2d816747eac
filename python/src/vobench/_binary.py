"""Finding the ``vobench`` binary."""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Iterable, Iterator, Optional

from ._errors import VobenchError

_RELATIVE = Path("target") / "release" / "vobench"


def _upward(start: Path) -> Iterator[Path]:
    start = start.resolve()
    yield start
    yield from start.parents


def _checkout_binary(starts: Iterable[Path]) -> Optional[Path]:
    """``target/release/vobench`` of the first checkout (a folder with ``Cargo.toml`` and
    ``crates/``) found upward from any of ``starts``."""
    for start in starts:
        for d in _upward(start):
            if (d / "Cargo.toml").is_file() and (d / "crates").is_dir():
                candidate = d / _RELATIVE
                if candidate.is_file() and os.access(candidate, os.X_OK):
                    return candidate
                break  # the nearest checkout decides; its binary is not built
    return None


def find_binary() -> Path:
    """The ``vobench`` binary to run.

    In this order: ``$VOBENCH`` (which must then exist: a set but wrong variable is an error,
    not a reason to fall back); ``vobench`` on ``PATH``; ``target/release/vobench`` of a
    checkout found upward from the current directory, then from this package's location (an
    editable install inside the checkout).

    Raises:
        VobenchError: nothing found, with how to set it.
    """
    env = os.environ.get("VOBENCH")
    if env:
        p = Path(env).expanduser()
        if p.is_file() and os.access(p, os.X_OK):
            return p.resolve()
        found = shutil.which(env)
        if found:
            return Path(found)
        raise VobenchError(
            f"VOBENCH={env!r} is not an executable file; set VOBENCH to the vobench binary "
            "(e.g. target/release/vobench after `cargo build --release`)"
        )
    on_path = shutil.which("vobench")
    if on_path:
        return Path(on_path)
    found_in_checkout = _checkout_binary([Path.cwd(), Path(__file__).parent])
    if found_in_checkout:
        return found_in_checkout
    raise VobenchError(
        "the vobench binary was not found: not in $VOBENCH, not `vobench` on PATH, and no "
        "checkout with target/release/vobench above the current directory or the package. "
        "Build it with `cargo build --release` in the checkout and set "
        "VOBENCH=/path/to/checkout/target/release/vobench (or put it on PATH)"
    )
