"""Water at rest in a tank, 2D or 3D, against p = rho0 g (H - y).

Water (Cole's EOS, eq. 13, c0 = ``c_factor`` sqrt(2 g H)) fills [0, W]^(d-1) x [0, H] on a
square lattice; walls on the sides and the bottom (ghost, or ``boundary="adami"``), the top is free
(``common.water_box``, which the dam break shares).  y stands for the vertical axis, the last one.

The lattice with the hydrostatic density is not the discrete equilibrium: left alone, the
column rings in its quarter-wave acoustic mode (period 4 H / c0) at about 1.5 % of rho0 g H,
and alpha = 0.1 damps that mode in about 10 s.  So the run first settles for ``settle``
seconds with a damping -v / tau (tau = H / (4 c0)), then starts the measured run from rest
at t = 0 (measured, 2D 20 x 20: largest error 1.59 % -> 0.77 %; 3D 16^3: 2.40 % -> 1.23 %).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from .. import integrate, io, plot
from .. import neighbours as nb
from ..boundaries import FLUID
from .common import WATER_WALLS, check_water_terms, water_box

__all__ = ["Tank", "build", "run", "pressure_error"]


@dataclass(frozen=True)
class Tank:
    """Width, height, particles across, g, rho0, the sound-speed factor, alpha, end time;
    ``dim`` 2 or 3 (in 3D the tank is ``width`` deep too and gravity acts along z)."""

    width: float = 1.0
    height: float = 1.0
    n: int = 20
    g: float = 9.81
    rho0: float = 1000.0
    c_factor: float = 10.0
    alpha: float = 0.1
    t_end: float = 1.0
    frames: int = 11
    eta: float = 1.2
    dim: int = 2
    delta: float | None = None  # density diffusion coefficient (None: off)
    nu: float | None = None  # laminar kinematic viscosity in m^2/s (None: off)
    settle: float = 0.2  # seconds of damped settling before the measured run (0: none)
    dtype: str = "float64"
    search: str = "grid"  # 2D/3D neighbour search: "grid" (jsph's) or "jax-md"
    boundary: str = "ghost"  # "ghost" (mirror images) or "adami" (generalised wall particles)
    # jsph's compiled pair sums and grid search (jsph.native): None (auto) wherever they build
    # and cover the terms, True (refuses terms they do not cover) or False (XLA's path)
    native: bool | None = None

    def validate(self) -> None:
        nb.check_search(self.search)
        if self.boundary not in WATER_WALLS:
            raise ValueError(f"boundary must be one of {WATER_WALLS}, got {self.boundary!r}")
        if self.settle < 0:
            raise ValueError(f"settle must be >= 0 seconds, got {self.settle}")
        if self.dim not in (2, 3):
            raise ValueError(f"the tank is 2D or 3D, got dim={self.dim}")
        if self.n < 4:
            raise ValueError(f"need at least 4 particles across, got n={self.n}")
        for name in ("width", "height", "g", "rho0", "c_factor", "t_end", "eta"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {name}={getattr(self, name)}")
        check_water_terms(self)
        if self.frames < 2:
            raise ValueError(f"frames must be >= 2, got {self.frames}")

    @property
    def c0(self) -> float:
        return self.c_factor * float(np.sqrt(2 * self.g * self.height))


def build(cfg: Tank):
    """Scene, particles, params and search of the tank."""
    cfg.validate()
    across = (cfg.width,) * (cfg.dim - 1)
    return water_box(
        dim=cfg.dim,
        fluid=across + (cfg.height,),
        tank=across,
        spacing=cfg.width / cfg.n,
        g=cfg.g,
        rho0=cfg.rho0,
        c0=cfg.c0,
        alpha=cfg.alpha,
        eta=cfg.eta,
        dtype=cfg.dtype,
        delta=cfg.delta,
        nu=cfg.nu,
        search=cfg.search,
        boundary=cfg.boundary,
        native=cfg.native,
    )


def pressure_error(cfg: Tank, fr: dict, depth_margin: float = 0.1) -> float:
    """Mean |p - rho0 g (H - y)| / (rho0 g H) over the interior (a margin from walls and top)."""
    xs, y = fr["x"][:, :-1], fr["x"][:, -1]
    mg = depth_margin * cfg.height
    inner = np.all((xs > mg) & (xs < cfg.width - mg), axis=1) & (y > mg) & (y < cfg.height - mg)
    ref = cfg.rho0 * cfg.g * (cfg.height - y[inner])
    return float(np.mean(np.abs(fr["p"][inner] - ref)) / (cfg.rho0 * cfg.g * cfg.height))


def _late_mean(frames: list[dict], t_end: float) -> dict:
    """Per-particle x and p averaged over the frames of the second half of a run."""
    late = [fr for fr in frames if fr["t"] >= 0.5 * t_end]
    return {k: np.mean([fr[k] for fr in late], axis=0) for k in ("x", "p")}


def run(cfg: Tank = Tank(), *, out=None, progress=None) -> dict:
    """Run the tank; with ``out`` write the frames (HDF5 + XDMF) and a figure there."""
    t0 = time.perf_counter()
    scene, p, params, search = build(cfg)
    if cfg.settle > 0:  # relax into the discrete equilibrium, v damped with tau = H / (4 c0)
        damped = dataclasses.replace(scene, damping=cfg.height / (4 * cfg.c0))
        p = integrate.run(damped, p, params, t_end=cfg.settle, search=search).particles
        p = p._replace(v=p.v * 0, t=p.t * 0)
    res = integrate.run(
        scene,
        p,
        params,
        t_end=cfg.t_end,
        search=search,
        progress=progress,
        frame_dt=cfg.t_end / (cfg.frames - 1),
    )
    rows = []
    for fr in res.frames:  # pressure error and kinetic energy of every frame
        ke = integrate.total_energy(fr["m"], fr["v"], fr["e"], fr["mobile"])  # e = 0 here
        rows.append({"t": fr["t"], "p_err": pressure_error(cfg, fr), "kinetic": ke})
    summary = {
        "n_particles": p.n,
        "n_fluid": int(np.sum(np.asarray(p.kind) == FLUID)),  # without wall particles
        **res.speed(p.n),
        "rows": rows,
        "pressure_error": max(r["p_err"] for r in rows[1:]),
        # the column rings in its quarter-wave acoustic mode (period 4 H / c0): the error of
        # each particle's pressure and position averaged over the second half of the run is
        # that of the state it rings about
        "pressure_error_time_mean": pressure_error(cfg, _late_mean(res.frames, cfg.t_end)),
        "config": dataclasses.asdict(cfg),
        "total_s": time.perf_counter() - t0,
        "sound_crossings": cfg.t_end * cfg.c0 / cfg.height,
    }
    if out is not None:
        summary["files"] = {
            "hdf5": str(io.write_frames(out, f"tank{cfg.dim}d", res.frames, meta=summary)),
            "figure": str(plot.tank_figure(out, cfg, res.frames[-1], rows)),
        }
    return summary | {"final": res.frames[-1]}
