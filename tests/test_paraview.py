"""ParaView itself opens jsph's output: a shock tube, a pipe and a two-phase run, each read
headless by ``pvpython`` through its XDMF reader, must show the particles, the fields and the
time steps that jsph wrote (checked against jsph's own reader of the same HDF5 file).

Needs ParaView's Python (Debian: ``apt-get install paraview python3-paraview``; .ci/run
installs it); skipped with the reason where ``pvpython`` is absent.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from jsph import io

pytestmark = pytest.mark.slow


def _wait_for_install(status: Path, timeout_s: float = 1200.0) -> str | None:
    """Where .ci/run installs ParaView in the background: wait until it has finished (its
    status file holds "ok" or why it failed); the reason to skip, or None."""
    t0 = time.monotonic()
    while not status.exists() or not status.read_text().strip():
        if time.monotonic() - t0 > timeout_s:
            return f"ParaView's background install did not finish in {timeout_s:.0f} s"
        time.sleep(2.0)
    text = status.read_text().strip()
    return None if text == "ok" else text


@pytest.fixture(scope="module")
def pvpython() -> str:
    """The path of ``pvpython``, or the test skipped with the reason it is absent."""
    pending = os.environ.get("JSPH_PARAVIEW_INSTALL")
    if pending and (why := _wait_for_install(Path(pending))):
        pytest.skip(why)
    path = shutil.which("pvpython")
    if path is None:
        pytest.skip("ParaView's pvpython is not on PATH")
    return path


# ParaView's reader for XDMF 2 syntax (the HyperSlab items jsph writes): "XDMF Reader" in
# the GUI's reader list.  Its Xdmf3 readers ("Xdmf3 Reader S/T") read no points from these
# files in ParaView 5.11.
PROBE = textwrap.dedent(
    """
    import json, sys
    import paraview.simple as ps
    from paraview import servermanager as sm
    r = ps.XDMFReader(FileNames=[sys.argv[1]])
    times = r.TimestepValues
    times = list(times) if hasattr(times, "__len__") else [times]
    r.UpdatePipeline(times[-1])
    data = sm.Fetch(r)
    if data.IsA("vtkMultiBlockDataSet"):
        data = data.GetBlock(0)
    pd = data.GetPointData()
    arrays = {pd.GetArrayName(i): pd.GetArray(i).GetNumberOfComponents()
              for i in range(pd.GetNumberOfArrays())}
    rho = pd.GetArray("rho")
    last_rho = [rho.GetValue(i) for i in range(rho.GetNumberOfTuples())]
    print(json.dumps({"points": data.GetNumberOfPoints(), "arrays": arrays, "times": times,
                      "rho": last_rho}))
    """
)


def _paraview(pvpython: str, xdmf, tmp_path) -> dict:
    script = tmp_path / "probe.py"
    script.write_text(PROBE)
    r = subprocess.run([pvpython, str(script), str(xdmf)], capture_output=True, text=True,
                       timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def _jsph(*argv) -> None:
    r = subprocess.run([sys.executable, "-m", "jsph", *argv, "--quiet"], capture_output=True,
                       text=True, timeout=900)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]


@pytest.mark.parametrize(
    "name, argv, extra",
    [
        ("shock_tube", ["shock-tube", "--t-end", "0.05"], set()),
        (
            "pipe_shock_tube",
            ["pipe-shock-tube", "--scale", "0.08", "--t-end", "0.02", "--no-1d", "--frames", "3"],
            set(),
        ),  # fmt: skip
        ("layers", ["layers", "--n", "10", "--t-end", "0.02"], {"phase"}),
    ],
    ids=["shock-tube", "pipe", "two-phase"],
)
def test_paraview_reads_points_fields_and_times(pvpython, tmp_path, name, argv, extra):
    _jsph(*argv, "--out", str(tmp_path))
    ours = io.read_frames(tmp_path / f"{name}.h5")
    pv = _paraview(pvpython, tmp_path / f"{name}.xdmf", tmp_path)
    n = ours["x"].shape[1]
    assert pv["points"] == n
    assert {"rho", "p", "e", "h", "m", "mobile", "kind"} | extra <= set(pv["arrays"])
    assert pv["arrays"]["v"] == 3
    np.testing.assert_allclose(pv["times"], ours["t"], rtol=1e-12)
    np.testing.assert_allclose(pv["rho"], ours["rho"][-1], rtol=1e-12)
