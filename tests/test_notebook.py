"""The example notebook (docs/examples/plate_impact.ipynb) executes, and is kept without outputs."""

import pytest
from conftest import ROOT

NOTEBOOK = ROOT / "docs" / "examples" / "plate_impact.ipynb"


@pytest.mark.quick
def test_the_notebook_is_stored_without_outputs():
    import nbformat

    nb = nbformat.read(NOTEBOOK, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(not c.outputs and c.execution_count is None for c in code)


def test_the_example_notebook_runs(tmp_path):
    """Executed as Jupyter would (nbclient, an ipykernel), in a scratch directory: any cell's
    error fails the test (CellExecutionError); it prints its comparison and draws two figures."""
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert "acoustic-phase mean" in text and "FROTH experiment" in text
    images = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if "image/png" in o.get("data", {})]
    assert len(images) == 2
    assert (tmp_path / "plate_impact.h5").is_file()
