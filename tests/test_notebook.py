"""The tutorial notebook runs as stored against the package as it is (on small sizes, set
in its cell tagged "parameters"), draws its figures, and is kept without outputs."""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parent.parent / "examples" / "design_your_cell.ipynb"
SMALL = """N_EVAL = 100
N_LINE_SEARCH = 40
N_PROJECTION = 10
RASTER = (12, 12)"""


@pytest.fixture(scope="module")
def stored():
    return nbformat.read(NOTEBOOK, as_version=4)


def test_notebook_is_stored_without_outputs(stored):
    nbformat.validate(stored)
    code = [c for c in stored.cells if c.cell_type == "code"]
    assert code and all(c.outputs == [] and c.execution_count is None for c in code)


def test_notebook_runs_on_small_sizes(stored, tmp_path, monkeypatch):
    nb = nbformat.from_dict(stored)
    params = [c for c in nb.cells if "parameters" in c.metadata.get("tags", [])]
    assert len(params) == 1
    names = {line.split("=")[0].strip() for line in params[0].source.splitlines() if "=" in line}
    assert names == {line.split("=")[0].strip() for line in SMALL.splitlines()}
    params[0].source = SMALL
    monkeypatch.setenv("TMPDIR", str(tmp_path))  # the notebook's work directory goes here
    NotebookClient(nb, timeout=300, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    kinds = [k for o in outputs for k in o.get("data", {})]
    assert kinds.count("image/png") >= 3, "the sensor, Algorithm 1 and projection figures"
    assert kinds.count("image/svg+xml") == 2, "the decision diagram and the circuit"
    text = "".join(o.get("text", "") for o in outputs)
    assert "closed-loop re-check equal: True" in text
    assert list(tmp_path.glob("my_cell_*/design/cell_logic.v")), "the hardware was written"
