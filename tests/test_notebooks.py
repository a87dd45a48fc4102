"""Every notebook executes, at its small size, so none can silently break."""

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

# 04 first: at its small size it fits the wall on the problem that test_calibrate's `jsph
# calibrate --wall` fits two minutes into the other worker; done by then, the shared disk
# cache serves that test its compiles (measured one after the other: 55 -> 30 s)
FIRST = "04_calibrate_walls.ipynb"
NOTEBOOKS = sorted(
    (Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"),
    key=lambda p: (p.name != FIRST, p.name),
)


def test_there_are_notebooks():
    assert len(NOTEBOOKS) >= 2


SLOW = {
    "02_calibrate_viscosity.ipynb",
    "03_pipe_shock_tube.ipynb",
    "04_calibrate_walls.ipynb",
    "06_calibrate_family.ipynb",
}  # minutes: run with --slow (CI does)


@pytest.mark.parametrize(
    "path",
    [pytest.param(p, marks=pytest.mark.slow) if p.name in SLOW else p for p in NOTEBOOKS],
    ids=lambda p: p.name,
)
@pytest.mark.slow
def test_notebook_executes(path, tmp_path):
    nb = nbformat.read(path, as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), "stale outputs"
    client = nbclient.NotebookClient(
        nb, timeout=900, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    client.execute()
