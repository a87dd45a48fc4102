"""HDF5 output of particle frames.

Layout of ``<out>/<name>.h5`` (all particles, all saved frames; N is fixed over a run)::

    /t        [F]         time of each frame
    /x        [F, N, d]   positions
    /v        [F, N, d]   velocities
    /rho      [F, N]      density
    /p        [F, N]      pressure
    /e        [F, N]      specific internal energy
    /h        [F, N]      smoothing length
    /m        [N]         mass
    /mobile   [N]         1 for moving particles, 0 for fixed ones (end layers, walls)
    /kind     [N]         0 fluid, 1 wall particle
    /xyz      [F, N, 3]   positions padded with zeros to 3 components (for XDMF readers)
    /v3       [F, N, 3]   velocities padded likewise
    attrs     ``summary`` (JSON of the run's measured numbers and its configuration)

Next to it, ``<name>.xdmf`` describes the frames as a temporal collection of point clouds
(Polyvertex topology) with every field attached, so ParaView or VisIt open them directly.
"""

from __future__ import annotations

import json
from pathlib import Path
from xml.sax.saxutils import quoteattr

import h5py
import numpy as np

__all__ = ["write_frames", "read_frames", "write_xdmf", "FRAME_FIELDS"]

FRAME_FIELDS = ("x", "v", "rho", "p", "e", "h")


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items() if k not in ("final", "frames")}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    return obj


def write_frames(out, name: str, frames: list[dict], meta: dict | None = None) -> Path:
    """Write frames (dicts with t, x, v, rho, p, e, h, m, mobile) to ``out/name.h5``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.h5"
    with h5py.File(path, "w") as f:
        f.create_dataset("t", data=np.array([fr["t"] for fr in frames]))
        for k in FRAME_FIELDS:
            f.create_dataset(k, data=np.stack([fr[k] for fr in frames]), compression="gzip")
        for k, src in (("xyz", "x"), ("v3", "v")):
            a = np.stack([fr[src] for fr in frames])
            pad = np.zeros(a.shape[:2] + (3 - a.shape[2],), a.dtype)
            f.create_dataset(k, data=np.concatenate([a, pad], axis=2), compression="gzip")
        f.create_dataset("m", data=frames[-1]["m"])
        f.create_dataset("mobile", data=frames[-1]["mobile"].astype(np.int8))
        kind = frames[-1].get("kind", np.zeros(len(frames[-1]["m"]), np.int8))
        f.create_dataset("kind", data=np.asarray(kind).astype(np.int8))
        if meta is not None:
            f.attrs["summary"] = json.dumps(_jsonable(meta))
    write_xdmf(path)
    return path


def _slab(h5name: str, dset: str, frame: int, shape: tuple, dtype) -> str:
    """An XDMF HyperSlab selecting frame ``frame`` of dataset [F, N(, C)]."""
    rest = shape[1:]
    rank = len(shape)
    start = " ".join([str(frame)] + ["0"] * (rank - 1))
    stride = " ".join(["1"] * rank)
    count = " ".join(["1"] + [str(r) for r in rest])
    prec = np.dtype(dtype).itemsize
    kind = "Float" if np.dtype(dtype).kind == "f" else "Int"
    dims = " ".join(str(r) for r in rest)
    return (
        f'<DataItem ItemType="HyperSlab" Dimensions="{dims}" Type="HyperSlab">'
        f'<DataItem Dimensions="3 {rank}" Format="XML">{start} {stride} {count}</DataItem>'
        f'<DataItem Dimensions="{" ".join(map(str, shape))}" NumberType="{kind}" '
        f'Precision="{prec}" Format="HDF">{h5name}:/{dset}</DataItem></DataItem>'
    )


def write_xdmf(h5path) -> Path:
    """Write ``<name>.xdmf`` next to a frames file: a temporal collection ParaView can open."""
    h5path = Path(h5path)
    with h5py.File(h5path, "r") as f:
        t = f["t"][()]
        n = f["rho"].shape[1]
        info = {k: (f[k].shape, f[k].dtype) for k in f}
    name = h5path.name
    grids = []
    for i, ti in enumerate(t):
        attrs = []
        for k in ("rho", "p", "e", "h"):
            attrs.append(
                f'<Attribute Name="{k}" AttributeType="Scalar" Center="Node">'
                f"{_slab(name, k, i, *info[k])}</Attribute>"
            )
        attrs.append(
            f'<Attribute Name="v" AttributeType="Vector" Center="Node">'
            f"{_slab(name, 'v3', i, *info['v3'])}</Attribute>"
        )
        for k in ("m", "mobile", "kind"):
            shape, dtype = info[k]
            kind = "Float" if np.dtype(dtype).kind == "f" else "Int"
            attrs.append(
                f'<Attribute Name="{k}" AttributeType="Scalar" Center="Node">'
                f'<DataItem Dimensions="{n}" NumberType="{kind}" '
                f'Precision="{np.dtype(dtype).itemsize}" Format="HDF">{name}:/{k}</DataItem>'
                "</Attribute>"
            )
        grids.append(
            f'<Grid Name={quoteattr(f"frame {i}")} GridType="Uniform">'
            f'<Time Value="{float(ti)!r}"/>'
            f'<Topology TopologyType="Polyvertex" NumberOfElements="{n}" NodesPerElement="1"/>'
            f'<Geometry GeometryType="XYZ">{_slab(name, "xyz", i, *info["xyz"])}</Geometry>'
            + "".join(attrs)
            + "</Grid>"
        )
    xml = (
        '<?xml version="1.0" ?>\n<Xdmf Version="3.0"><Domain>'
        '<Grid Name="particles" GridType="Collection" CollectionType="Temporal">\n'
        + "\n".join(grids)
        + "\n</Grid></Domain></Xdmf>\n"
    )
    out = h5path.with_suffix(".xdmf")
    out.write_text(xml)
    return out


def read_frames(path) -> dict[str, np.ndarray]:
    """Read every dataset of a frames file back as numpy arrays (and ``summary`` as a dict)."""
    with h5py.File(path, "r") as f:
        data = {k: f[k][()] for k in f}
        if "summary" in f.attrs:
            data["summary"] = json.loads(f.attrs["summary"])
    return data
