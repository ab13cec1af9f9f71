"""The notebooks of ``notebooks/`` run top to bottom: a cell that raises fails the test.

Each notebook is executed in a fresh kernel by nbclient (MPLBACKEND=Agg, no display; the notebooks
switch to the inline backend themselves, so their figures come out as PNG outputs, which the test
checks), in the notebooks' folder as Jupyter runs it: two of them read the plan folders in
``notebooks/plans/``. The notebooks are stored without outputs; this test also fails if one was
committed with outputs.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
NAMES = ("map_planning", "posterior_uncertainty", "priors_and_kernels")
# The quick configuration takes ~5 min on 2 cores; the limit leaves room for a loaded CI runner.
CELL_TIMEOUT_S = 900


@pytest.mark.parametrize("name", NAMES)
def test_notebook_is_stored_without_outputs(name):
    book = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    code = [c for c in book.cells if c.cell_type == "code"]
    assert code, f"{name}: no code cells"
    dirty = [i for i, c in enumerate(code) if c.outputs or c.execution_count is not None]
    assert not dirty, f"{name}: code cells {dirty} carry outputs; strip them before committing"
    first, last = book.cells[0], book.cells[-1]
    assert first.cell_type == "markdown" and first.source.startswith("# ")
    assert last.cell_type == "markdown" and "showed" in last.source


RUNS = [
    pytest.param("map_planning", marks=pytest.mark.slow),
    pytest.param("posterior_uncertainty", marks=pytest.mark.slow),
    pytest.param("priors_and_kernels", marks=pytest.mark.slow),
]


@pytest.mark.parametrize("name", RUNS)
def test_notebook_runs_top_to_bottom(name, monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    book = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    client = nbclient.NotebookClient(
        book,
        timeout=CELL_TIMEOUT_S,
        kernel_name="python3",
        resources={"metadata": {"path": str(NOTEBOOKS)}},
    )
    before = sorted(NOTEBOOKS.rglob("*"))
    try:
        client.execute()
    except nbclient.exceptions.CellExecutionError as error:
        pytest.fail(f"{name}.ipynb raised in a cell:\n{error}")
    errors = [
        out
        for cell in book.cells
        if cell.cell_type == "code"
        for out in cell.outputs
        if out.get("output_type") == "error"
    ]
    assert not errors, f"{name}.ipynb: error outputs {errors}"
    # every figure reaches the reader as an image, not as "<Figure size ...>" text
    outputs = [o for c in book.cells if c.cell_type == "code" for o in c.outputs]
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    text_only = [o for o in outputs if "image/png" not in o.get("data", {})
                 and o.get("data", {}).get("text/plain", "").startswith("<Figure")]  # fmt: skip
    assert images and not text_only, f"{name}.ipynb: {len(text_only)} figures shown as text only"
    assert os.environ["MPLBACKEND"] == "Agg"
    # the notebooks read their folder and write nothing into it
    assert sorted(NOTEBOOKS.rglob("*")) == before, f"{name}.ipynb wrote into notebooks/"
