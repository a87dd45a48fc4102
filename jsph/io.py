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
    /mobile   [N]         1 for fluid particles, 0 for fixed boundary particles
    attrs     ``summary`` (JSON of the run's measured numbers and its configuration)
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

__all__ = ["write_frames", "read_frames", "FRAME_FIELDS"]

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
        f.create_dataset("m", data=frames[-1]["m"])
        f.create_dataset("mobile", data=frames[-1]["mobile"].astype(np.int8))
        if meta is not None:
            f.attrs["summary"] = json.dumps(_jsonable(meta))
    return path


def read_frames(path) -> dict[str, np.ndarray]:
    """Read every dataset of a frames file back as numpy arrays (and ``summary`` as a dict)."""
    with h5py.File(path, "r") as f:
        data = {k: f[k][()] for k in f}
        if "summary" in f.attrs:
            data["summary"] = json.loads(f.attrs["summary"])
    return data
