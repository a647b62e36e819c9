"""The three notebooks: paired with their jupytext scripts, thin, and executed at a small size."""

from __future__ import annotations

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
jupytext = pytest.importorskip("jupytext")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
NAMES = ("paper_scenarios", "theorem1", "long_horizon")


def _sources(nb) -> list[tuple[str, str]]:
    return [(c.cell_type, c.source.strip()) for c in nb.cells]


@pytest.mark.parametrize("name", NAMES)
def test_notebook_is_paired_with_its_script(name: str) -> None:
    ipynb = jupytext.read(NOTEBOOKS / f"{name}.ipynb")
    script = jupytext.read(NOTEBOOKS / f"{name}.py")
    assert _sources(ipynb) == _sources(script), f"run: jupytext --sync notebooks/{name}.py"
    assert "py:percent" in ipynb.metadata["jupytext"]["formats"]


@pytest.mark.parametrize("name", NAMES)
def test_notebook_has_no_logic_of_its_own(name: str) -> None:
    code = "\n".join(c.source for c in jupytext.read(NOTEBOOKS / f"{name}.py").cells
                     if c.cell_type == "code")
    assert "import optnav" in code
    for keyword in ("def ", "class ", "lambda x: x"):
        assert keyword not in code, f"{name} defines its own {keyword.strip()}"


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_notebook_executes_at_small_size(name: str, monkeypatch) -> None:
    monkeypatch.setenv("OPTNAV_NOTEBOOK_SMALL", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    # no cell timeout: a slow (busy) machine must not fail the test
    client = nbclient.NotebookClient(nb, timeout=None, kernel_name="python3",
                                     resources={"metadata": {"path": str(NOTEBOOKS)}})
    client.execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
    images = sum(1 for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
                 if "image/png" in o.get("data", {}))
    assert images >= {"paper_scenarios": 7, "theorem1": 2, "long_horizon": 0}[name]
