"""The teaching notebooks in notebooks/ run top to bottom and are committed without outputs."""

import sys
import time
from pathlib import Path

# The test extra installs these; a missing one is a broken install, not a skip.
import nbclient  # noqa: E402
import nbformat  # noqa: E402
import pytest

NOTEBOOK_DIR = Path(__file__).resolve().parent.parent / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
#: Notebooks whose widgets must be displayed (ipywidgets is in the test extra): the
#: cell that shows them also moves each slider and checks that the figure is redrawn.
WIDGET_OUTPUTS = {"03_disturbance_observer.ipynb": ("application/vnd.jupyter.widget-view+json",)}


def test_notebooks_exist():
    assert NOTEBOOKS, f"no notebooks in {NOTEBOOK_DIR}"


def test_kernel_is_this_python():
    """The "python3" kernel runs the interpreter running the tests (e.g. the venv's)."""
    nb = nbformat.v4.new_notebook()
    nb.cells.append(nbformat.v4.new_code_cell("import sys; print(sys.prefix)"))
    nbclient.NotebookClient(nb, kernel_name="python3", timeout=120).execute()
    assert nb.cells[0].outputs[0]["text"].strip() == sys.prefix


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_is_committed_cleared(path):
    nb = nbformat.read(path, as_version=4)
    for i, cell in enumerate(nb.cells):
        if cell.cell_type == "code":
            assert cell.get("execution_count") is None, f"{path.name} cell {i}: execution_count set"
            assert cell.get("outputs") == [], f"{path.name} cell {i}: has outputs"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_runs(path):
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(
        nb, kernel_name="python3", timeout=120,
        resources={"metadata": {"path": str(NOTEBOOK_DIR)}},
    )
    start = time.perf_counter()
    client.execute()  # raises CellExecutionError on the first failing cell
    elapsed = time.perf_counter() - start
    print(f"\n{path.name}: executed in {elapsed:.1f} s")
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
              if o.get("output_type") == "error"]
    assert not errors, f"{path.name}: {errors[0].get('ename')}: {errors[0].get('evalue')}"
    for mime in WIDGET_OUTPUTS.get(path.name, ()):
        shown = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
                 if mime in o.get("data", {})]
        assert shown, f"{path.name}: no {mime} output: the widget path did not run"
