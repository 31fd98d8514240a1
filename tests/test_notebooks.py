"""The notebooks in analysis/notebooks run top to bottom at smoke size (their full-size figures are in
docs/figures; the smoke run writes to out/notebooks-smoke). Executed as notebooks: jupytext reads the
percent-format script and nbclient runs it cell by cell in a fresh kernel, as `jupytext --execute` does."""
import pathlib

import jupytext
import nbclient
import pytest

NOTEBOOKS = sorted((pathlib.Path(__file__).resolve().parent.parent / "analysis" / "notebooks").glob("[0-9]*.py"))


def test_every_notebook_is_collected():
    assert [p.name[:2] for p in NOTEBOOKS] == ["01", "02", "03", "04", "05"]


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_at_smoke_size(path, monkeypatch):
    monkeypatch.setenv("AFCJAX_NOTEBOOK_SIZE", "smoke")
    notebook = jupytext.read(path)
    client = nbclient.NotebookClient(notebook, timeout=1200, kernel_name="python3",
                                     resources={"metadata": {"path": str(path.parent)}})
    client.execute()  # raises CellExecutionError with the failing cell's traceback
    outputs = "".join(o.get("text", "") for cell in notebook.cells for o in cell.get("outputs", []))
    assert "size smoke" in outputs  # the kernel saw the smoke switch
