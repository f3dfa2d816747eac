"""Executes examples/tour.ipynb with nbclient (kernel python3) in python/examples."""

from __future__ import annotations

import os

import pytest

from conftest import EXAMPLES, REPO

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("matplotlib")
pytest.importorskip("ipykernel")


@pytest.mark.skipif(not (REPO / "results" / "paper" / "sweep" / "records.jsonl").is_file(),
                    reason="results/paper is not in this checkout (the tour loads it)")
def test_tour_notebook_runs(tmp_path, monkeypatch):
    monkeypatch.setenv("VOBENCH_TOUR_OUT", str(tmp_path))
    # the kernel must find the package even when it is not installed
    src = str(REPO / "python" / "src")
    monkeypatch.setenv("PYTHONPATH", src + (os.pathsep + os.environ["PYTHONPATH"] if os.environ.get("PYTHONPATH") else ""))
    nb = nbformat.read(EXAMPLES / "tour.ipynb", as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(EXAMPLES)}}
    )
    client.execute()  # raises CellExecutionError on any error
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors
    # the table (as an HTML/text display) and the figure (a file)
    table = tmp_path / "detect_ms_by_resolution.csv"
    assert table.is_file() and "fast" in table.read_text() and "native" in table.read_text()
    table_cell = next(c for c in nb.cells if c.cell_type == "code" and "pivot_table" in c.source and "detect_ms" in c.source)
    assert any("text/html" in o.get("data", {}) for o in table_cell.outputs)
    figure = tmp_path / "keypoints_by_resolution.png"
    assert figure.is_file() and figure.stat().st_size > 10_000
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    last = nb.cells[-1].outputs
    text = "".join(o.get("text", "") for o in last)
    assert "skipped" in text or "frames" in text


def test_tour_notebook_serves_the_tiny_detector(tmp_path, monkeypatch, fake_vobench):
    """Part (d) for real, with the stand-in harness: the notebook's vobench.run starts
    tiny_detector.py and gets its stats back."""
    monkeypatch.setenv("VOBENCH_TOUR_OUT", str(tmp_path))
    nb = nbformat.read(EXAMPLES / "tour.ipynb", as_version=4)
    nb.cells = [c for c in nb.cells if c.cell_type == "code" and ("import vobench" in c.source or "external:tiny" in c.source)]
    client = nbclient.NotebookClient(nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(EXAMPLES)}})
    client.execute()
    text = "".join(o.get("text", "") for o in nb.cells[-1].outputs)
    assert "6 frames, 0 lost" in text, text
