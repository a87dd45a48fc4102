import xml.etree.ElementTree as ET

import h5py
import numpy as np

from jsph import io
from jsph.scenes import shock_tube as st


def test_hdf5_and_xdmf_are_consistent(tmp_path):
    res = st.run(st.DEFAULT.replace(t_end=0.01), out=tmp_path)
    h5 = tmp_path / "shock_tube.h5"
    xdmf = tmp_path / "shock_tube.xdmf"
    assert h5.exists() and xdmf.exists()
    data = io.read_frames(h5)
    n_frames = len(res["frames"])
    assert data["t"].shape == (n_frames,)
    np.testing.assert_array_equal(data["xyz"][..., 0], data["x"][..., 0])
    np.testing.assert_array_equal(data["xyz"][..., 1:], 0.0)
    root = ET.parse(xdmf).getroot()
    grids = root.findall("./Domain/Grid/Grid")
    assert len(grids) == n_frames
    times = [float(g.find("Time").get("Value")) for g in grids]
    np.testing.assert_allclose(times, data["t"])
    with h5py.File(h5, "r") as f:
        for item in root.iter("DataItem"):
            if item.get("Format") != "HDF":
                continue
            fname, path = item.text.strip().split(":")
            assert fname == h5.name
            assert path.lstrip("/") in f, path
            declared = tuple(int(d) for d in item.get("Dimensions").split())
            assert f[path].shape == declared, (path, f[path].shape, declared)
        # each hyperslab selects one frame of the right extent
        for slab in root.iter("DataItem"):
            if slab.get("ItemType") != "HyperSlab":
                continue
            sel, src = list(slab)
            nums = np.array(sel.text.split(), int).reshape(3, -1)
            shape = f[src.text.split(":")[1]].shape
            assert np.all(nums[0] + nums[2] <= np.array(shape))
            assert tuple(int(d) for d in slab.get("Dimensions").split()) == tuple(nums[2][1:])
