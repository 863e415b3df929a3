"""The notebooks' code runs (cells in order, one namespace), so they cannot rot unnoticed."""

import json
from pathlib import Path

import matplotlib
import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


@pytest.mark.parametrize("notebook", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_code_runs(notebook, monkeypatch):
    matplotlib.use("Agg")
    cells = json.loads(notebook.read_text())["cells"]
    code = [("".join(c["source"])) for c in cells if c["cell_type"] == "code"]
    assert code, f"{notebook.name} has no code"
    monkeypatch.chdir(notebook.parent)  # notebooks open data/ relative to the repository, as in Jupyter
    namespace: dict = {"__name__": "__notebook__"}
    for n, source in enumerate(code):
        try:
            exec(compile(source, f"{notebook.name}[cell {n}]", "exec"), namespace)  # noqa: S102 - our own notebook
        except Exception as exc:  # name the failing cell
            raise AssertionError(f"{notebook.name}, code cell {n} failed: {exc!r}") from exc
    import matplotlib.pyplot as plt

    plt.close("all")
