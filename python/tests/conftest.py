"""Shared fixtures: the repository root, the vobench binary, marker skips."""

from __future__ import annotations

import functools
import os
import subprocess
from pathlib import Path
from typing import Optional

import pytest

TESTS = Path(__file__).resolve().parent
PYTHON = TESTS.parent
REPO = PYTHON.parent
DATA = TESTS / "data"
DETECTORS = TESTS / "detectors"
EXAMPLES = PYTHON / "examples"


@functools.lru_cache(maxsize=None)
def binary() -> Optional[Path]:
    """The vobench binary, or None (with the reason printed by the skip)."""
    import vobench

    try:
        return vobench.find_binary()
    except vobench.VobenchError:
        return None


@functools.lru_cache(maxsize=None)
def has_external() -> bool:
    b = binary()
    if b is None:
        return False
    out = subprocess.run([str(b), "run", "--help"], capture_output=True, text=True, timeout=30)
    return "--detector-command" in out.stdout


def pytest_collection_modifyitems(config, items):
    no_binary = pytest.mark.skip(
        reason="SKIPPED LOUDLY: the vobench binary was not found: set VOBENCH=/path/to/target/release/vobench "
        "(or put vobench on PATH) to run the CLI tests"
    )
    no_external = pytest.mark.skip(
        reason="the vobench binary has no --detector external: support yet (`vobench run --help` lacks "
        "--detector-command): the Rust side of docs/external-detectors.md has not landed"
    )
    for item in items:
        if "needs_binary" in item.keywords or "needs_external" in item.keywords:
            if binary() is None:
                item.add_marker(no_binary)
                continue
        if "needs_external" in item.keywords and not has_external():
            item.add_marker(no_external)


def pytest_report_header(config):
    b = binary()
    if b is None:
        return "vobench binary: NOT FOUND (CLI tests skip; set VOBENCH)"
    return f"vobench binary: {b} (external detectors: {'yes' if has_external() else 'no'})"


@pytest.fixture
def repo() -> Path:
    return REPO


@pytest.fixture
def env_with_package() -> dict:
    """An environment whose PYTHONPATH finds the package (also when not installed)."""
    env = dict(os.environ)
    src = str(PYTHON / "src")
    env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


@pytest.fixture
def fake_vobench(tmp_path, monkeypatch) -> Path:
    """VOBENCH pointing to tests/detectors/fake_vobench.py: a stand-in harness for
    `run --detector external:`, so the Python side is tested end to end before the Rust side
    lands. The package is put on PYTHONPATH for the detectors it starts."""
    import sys

    wrapper = tmp_path / "fake-bin" / "vobench"
    wrapper.parent.mkdir()
    wrapper.write_text(f'#!/bin/sh\nexec "{sys.executable}" "{DETECTORS / "fake_vobench.py"}" "$@"\n')
    wrapper.chmod(0o755)
    monkeypatch.setenv("VOBENCH", str(wrapper))
    src = str(PYTHON / "src")
    monkeypatch.setenv("PYTHONPATH", src + (os.pathsep + os.environ["PYTHONPATH"] if os.environ.get("PYTHONPATH") else ""))
    return wrapper
