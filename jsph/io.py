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
    /kind     [N]         0 fluid, 1 wall particle, 2 buffer, 3 spare (at the first frame)
    /phase    [N]         which fluid (scenes of several phases only)
    /xyz      [F, N, 3]   positions padded with zeros to 3 components (for XDMF readers)
    /v3       [F, N, 3]   velocities padded likewise
    /state/   raw leap-frog state per frame, for ``--restart`` (see ``read_state``):
              rho, h [F, N] (the carried values, not re-summed), dv [F, N, d], de, drho,
              crossed, through, m, kind, mobile [F, N] (through open ends kinds change,
              and the XDMF takes these); dt_next, steps, dt_min, reflections, spawned,
              removed [F]
    attrs     ``config`` (JSON, written first), ``summary`` (JSON of the run's measured
              numbers, written when the run completes)

Frames are appended one at a time (``FrameWriter``) and the file is closed after each, so
a run killed part-way leaves every completed frame readable.

Next to it, ``<name>.xdmf`` describes the frames as a temporal collection of point clouds
(Polyvertex topology) with every field attached, so ParaView or VisIt open them directly.
"""

from __future__ import annotations

import json
from pathlib import Path
from xml.sax.saxutils import quoteattr

import h5py
import numpy as np

__all__ = [
    "FrameWriter",
    "write_frames",
    "read_frames",
    "read_state",
    "write_xdmf",
    "FRAME_FIELDS",
]

FRAME_FIELDS = ("x", "v", "rho", "p", "e", "h")


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items() if k not in ("final", "frames")}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    return obj


class FrameWriter:
    """Frames appended to ``path`` one at a time, each written, flushed and the file closed.

    A run killed part-way leaves a readable file holding every completed frame.  With
    ``state`` dicts (see ``integrate.state_of``), ``/state`` holds the raw leap-frog state
    of each frame, from which ``read_state`` lets a run continue (``--restart``).

    Parameters
    ----------
    path : the ``.h5`` file.
    config : a JSON-able dict stored at once as the ``config`` attribute (a killed run keeps it).
    keep : if given, open the existing file and keep only its first ``keep`` frames (a
        restart from frame ``keep - 1`` that continues the same file).
    """

    def __init__(self, path, *, config: dict | None = None, keep: int | None = None):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if keep is None:
            with h5py.File(self.path, "w") as f:
                if config is not None:
                    f.attrs["config"] = json.dumps(_jsonable(config))
            self.n = 0
        else:
            with h5py.File(self.path, "a") as f:
                for name in _framed(f):
                    f[name].resize(keep, axis=0)
                if "summary" in f.attrs:
                    del f.attrs["summary"]
            self.n = keep

    @classmethod
    def for_run(cls, path, *, config: dict, restart: dict | None = None) -> FrameWriter:
        """The writer of a run's frames: a new file, or, for a restart (``read_state``) from
        this same file, the file with its frames before the restart frame kept (the run
        writes that frame again as its first)."""
        same = restart is not None and Path(restart["path"]).resolve() == Path(path).resolve()
        return cls(path, config=config, keep=restart["frame"] if same else None)

    def append(self, frame: dict, state: dict | None = None, *, xdmf: bool = True) -> None:
        """Write one frame (a dict as ``integrate.frame`` gives) and, optionally, its state;
        ``xdmf`` rewrites the XDMF description (so a killed run's file opens too)."""
        rows = {"t": np.asarray(frame["t"], float)}
        rows.update({k: np.asarray(frame[k]) for k in FRAME_FIELDS})
        for k, src in (("xyz", "x"), ("v3", "v")):
            a = np.asarray(frame[src])
            rows[k] = np.concatenate([a, np.zeros((a.shape[0], 3 - a.shape[1]), a.dtype)], 1)
        if state is not None:
            rows.update({f"state/{k}": np.asarray(v) for k, v in state.items()})
        with h5py.File(self.path, "a") as f:
            if "m" not in f:
                f.create_dataset("m", data=np.asarray(frame["m"]))
                f.create_dataset("mobile", data=np.asarray(frame["mobile"]).astype(np.int8))
                kind = frame.get("kind", np.zeros(len(frame["m"]), np.int8))
                f.create_dataset("kind", data=np.asarray(kind).astype(np.int8))
                if "phase" in frame:
                    f.create_dataset("phase", data=np.asarray(frame["phase"]).astype(np.int8))
            for k, a in rows.items():
                if a.dtype == bool:
                    a = a.astype(np.int8)
                if k not in f:
                    big = a.ndim > 0
                    f.create_dataset(
                        k,
                        shape=(0,) + a.shape,
                        maxshape=(None,) + a.shape,
                        dtype=a.dtype,
                        chunks=(1,) + a.shape if big else (256,),
                        compression="gzip" if big else None,
                    )
                d = f[k]
                d.resize(self.n + 1, axis=0)
                d[self.n] = a
            f.flush()
        self.n += 1
        if xdmf:
            write_xdmf(self.path)

    def finish(self, meta: dict) -> Path:
        """Store the run's summary (JSON) and return the path."""
        with h5py.File(self.path, "a") as f:
            f.attrs["summary"] = json.dumps(_jsonable(meta))
        return self.path


def _framed(f) -> list[str]:
    """Names of the per-frame datasets ([F, ...]) of an open frames file."""
    names = ["t", *FRAME_FIELDS, "xyz", "v3"]
    if "state" in f:
        names += [f"state/{k}" for k in f["state"]]
    return [k for k in names if k in f]


def write_frames(out, name: str, frames: list[dict], meta: dict | None = None) -> Path:
    """Write frames (dicts with t, x, v, rho, p, e, h, m, mobile) to ``out/name.h5`` at once."""
    w = FrameWriter(Path(out) / f"{name}.h5")
    for fr in frames:
        w.append(fr, xdmf=False)
    write_xdmf(w.path)
    return w.finish(meta) if meta is not None else w.path


def read_state(path, frame: int = -1) -> dict:
    """The raw state of one frame of a file written with states (for a restart).

    Returns a dict of numpy arrays: t, x, v, e, m, mobile, kind and every field that
    ``integrate.state_of`` saved under /state (``rho`` and ``h`` are the raw, not the
    re-summed, values), the
    frame index ``frame`` (non-negative), ``path`` and ``config`` (dict, or None).
    """
    with h5py.File(path, "r") as f:
        if "state" not in f:
            raise ValueError(f"{path} holds no restart state (written without it)")
        n_frames = f["state/steps"].shape[0]
        if n_frames == 0:
            raise ValueError(f"{path} holds no complete frame to restart from")
        i = frame if frame >= 0 else n_frames + frame
        if not 0 <= i < n_frames:
            raise ValueError(f"{path} has frames 0..{n_frames - 1}, got frame={frame}")
        out = {k: f[k][i] for k in ("t", "x", "v", "e")}
        out.update({k: f[k][()] for k in ("m", "mobile", "kind")})
        out.update({k: f[f"state/{k}"][i] for k in f["state"]})  # a saved m (walls) wins
        out["frame"] = i
        out["path"] = str(path)
        out["config"] = json.loads(f.attrs["config"]) if "config" in f.attrs else None
    return out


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
        info = {k: (f[k].shape, f[k].dtype) for k in f if isinstance(f[k], h5py.Dataset)}
        if "state" in f:
            info.update({f"state/{k}": (f["state"][k].shape, f["state"][k].dtype)
                         for k in ("m", "mobile", "kind") if k in f["state"]})  # fmt: skip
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
        for k in ("m", "mobile", "kind") + (("phase",) if "phase" in info else ()):
            if f"state/{k}" in info:  # per frame (open ends change kinds, walls their m)
                attrs.append(
                    f'<Attribute Name="{k}" AttributeType="Scalar" Center="Node">'
                    f"{_slab(name, f'state/{k}', i, *info[f'state/{k}'])}</Attribute>"
                )
                continue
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
    tmp = out.with_suffix(".xdmf.tmp")
    tmp.write_text(xml)
    tmp.replace(out)  # atomic: a killed run never leaves half a file
    return out


def read_frames(path) -> dict[str, np.ndarray]:
    """Every dataset of a frames file as numpy arrays (``state`` a dict; ``summary``, ``config``
    dicts where present)."""
    with h5py.File(path, "r") as f:
        data = {k: f[k][()] for k in f if isinstance(f[k], h5py.Dataset)}
        if "state" in f:
            data["state"] = {k: f["state"][k][()] for k in f["state"]}
        for key in ("summary", "config"):
            if key in f.attrs:
                data[key] = json.loads(f.attrs[key])
    return data
