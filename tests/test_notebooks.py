"""Every notebook runs top to bottom (at a small size), so none can rot."""
import nbformat
import pytest
from nbclient import NotebookClient

from .paths import REPO

NOTEBOOKS = sorted((REPO / "notebooks").glob("*.ipynb"))


def test_there_is_a_notebook_per_domain():
    assert {p.stem for p in NOTEBOOKS} == {"nbody", "iphyre", "phyre"}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_and_shows_its_pictures(path, tmp_path, monkeypatch):
    monkeypatch.setenv("NFF_NOTEBOOK_SMALL", "1")
    monkeypatch.setenv("NFF_NOTEBOOK_OUT", str(tmp_path))
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    images = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if "image/png" in o.get("data", {})]
    assert len(images) >= 2, f"{path.name} showed {len(images)} pictures"
    assert sorted(p.name for p in tmp_path.glob("*.png"))  # the pictures it drew
