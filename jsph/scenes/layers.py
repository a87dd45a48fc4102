"""Two fluids at rest in a closed box, the heavy one below (issue #8, two phases).

Water fills the lower ``depth`` of a box [0, W] x [0, H], a gas (steam at 10 bar by
default: 1000 : 5) the rest; ghost walls on all four sides, gravity -g along y.  Each phase
has its own particles (``Particles.phase``, 0 water, 1 gas) and its own Cole/Tait EOS
(``eos.Phases``) with a common background pressure ``p_b``; the scene uses the volume
forms of the continuity (Colagrossi & Landrini 2003) and pressure terms (Hu & Adams
2006) and, optionally,
the seed's penalty force between the phases.  The initial pressure is hydrostatic in each
phase and continuous across the interface.

What it measures: ``interpenetrated``, the particles whose neighbourhood is mostly the
other phase; the interface's height and flatness; the water's pressure against
p_b + p_gas(interface) + rho_w g (y_i - y); kinetic energy; leaked.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from .. import integrate, io, kernels, plot
from .. import neighbours as nb
from ..boundaries import Plane, Walls, sized_for
from ..eos import Cole, Phases
from ..scene import Scene
from ..state import Params, Particles
from .common import ghost_box_search, interpenetrated

__all__ = ["Layers", "build", "interpenetrated", "run"]

WATER, GAS = 0, 1


@dataclass(frozen=True)
class Layers:
    """Box width and height, water depth, particles across, the two fluids, the background
    pressure, artificial viscosity alpha, the penalty force (None: off), end time."""

    width: float = 1.0
    height: float = 1.0
    depth: float = 0.5
    n: int = 20
    g: float = 9.81
    rho_water: float = 1000.0
    rho_gas: float = 5.0  # saturated steam at 10 bar: 5.1 kg/m^3
    gamma_gas: float = 1.4
    c_factor: float = 10.0  # c_water = c_factor sqrt(2 g depth)
    c_gas_ratio: float | None = None  # c_gas / c_water (None: the ideal gas at p_b)
    p_b_factor: float = 0.5  # p_b = p_b_factor rho_water g depth
    alpha: float = 0.1
    penalty: float | None = None  # D of the penalty force, in units of g * spacing
    delta: float | None = None  # density diffusion within each phase (None: off)
    t_end: float = 0.5
    frames: int = 11
    eta: float = 1.2
    dtype: str = "float64"
    search: str = "grid"  # 2D/3D neighbour search: "grid" (jsph's) or "jax-md"

    def validate(self) -> None:
        nb.check_search(self.search)
        if self.n < 4:
            raise ValueError(f"need at least 4 particles across, got n={self.n}")
        for name in ("width", "height", "g", "rho_water", "rho_gas", "c_factor", "t_end",
                     "eta"):  # fmt: skip
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {name}={getattr(self, name)}")
        if not 0 < self.depth < self.height:
            raise ValueError(f"depth must lie in (0, height={self.height}), got {self.depth}")
        if not self.rho_gas < self.rho_water:
            raise ValueError(f"the gas must be lighter: rho_gas={self.rho_gas} >= rho_water")
        if not self.gamma_gas >= 1:
            raise ValueError(f"gamma_gas must be >= 1, got {self.gamma_gas}")
        if self.c_gas_ratio is not None and not self.c_gas_ratio > 0:
            raise ValueError(f"c_gas_ratio must be positive (or None), got {self.c_gas_ratio}")
        if self.alpha < 0:
            raise ValueError(f"alpha must be >= 0, got alpha={self.alpha}")
        if self.c_gas_ratio is None and not self.p_b_factor > 0:
            raise ValueError("the ideal gas at p_b (c_gas_ratio=None) needs p_b_factor > 0")
        if self.p_b_factor < 0:
            raise ValueError(f"p_b_factor must be >= 0, got {self.p_b_factor}")
        if self.delta is not None and not self.delta >= 0:
            raise ValueError(f"delta must be >= 0 (or None: off), got delta={self.delta}")
        if self.penalty is not None and not self.penalty >= 0:
            raise ValueError(f"penalty must be >= 0 (or None: off), got {self.penalty}")
        if self.frames < 2:
            raise ValueError(f"frames must be >= 2, got {self.frames}")

    @property
    def spacing(self) -> float:
        return self.width / self.n

    @property
    def c_water(self) -> float:
        return self.c_factor * float(np.sqrt(2 * self.g * self.depth))

    @property
    def p_b(self) -> float:
        return self.p_b_factor * self.rho_water * self.g * self.depth

    @property
    def c_gas(self) -> float:
        """The gas's sound speed: sqrt(gamma p_b / rho_gas) by default, which makes its Cole
        EOS the isentropic ideal gas p = p_b (rho / rho_gas)^gamma (B = p_b)."""
        if self.c_gas_ratio is not None:
            return self.c_gas_ratio * self.c_water
        return float(np.sqrt(self.gamma_gas * self.p_b / self.rho_gas))

    def eoses(self) -> Phases:
        water = Cole(rho0=self.rho_water, c0=self.c_water, gamma=7.0, p_b=self.p_b)
        gas = Cole(rho0=self.rho_gas, c0=self.c_gas, gamma=self.gamma_gas, p_b=self.p_b)
        return Phases((water, gas))

    def hydrostatic(self, y):
        """The pressure at rest: p_b + the weight of the gas above, and of the water below
        the interface."""
        h, d = self.height, self.depth
        gas = self.p_b + self.rho_gas * self.g * (h - np.maximum(y, d))
        return gas + self.rho_water * self.g * np.maximum(d - y, 0.0)


def build(cfg: Layers):
    """Scene, particles, params and search of the two layers."""
    cfg.validate()
    dtype = jnp.dtype(cfg.dtype)
    s = cfg.spacing
    ny = int(round(cfg.height / s))
    xs, ys = (np.arange(cfg.n) + 0.5) * s, (np.arange(ny) + 0.5) * s
    x = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1).reshape(-1, 2)
    phase = np.where(x[:, 1] < cfg.depth, WATER, GAS)
    phases = cfg.eoses()
    p0 = cfg.hydrostatic(x[:, 1])
    rho = np.where(phase == WATER, phases.eoses[0].density(p0), phases.eoses[1].density(p0))
    m = rho * s * s  # every particle the volume s^2 of its lattice cell
    kern = kernels.CubicSpline()
    h = cfg.eta * s
    search, reach = ghost_box_search((cfg.width, cfg.height), h, kern, cfg.search)
    particles = Particles.create(
        x=jnp.asarray(x, dtype),
        v=jnp.zeros(x.shape, dtype),
        rho=jnp.asarray(rho, dtype),
        e=0.0,
        m=jnp.asarray(m, dtype),
        h=h,
        phase=phase,
    )
    surfaces = (
        Plane(0, 0.0, 1), Plane(0, cfg.width, -1), Plane(1, 0.0, 1), Plane(1, cfg.height, -1),
    )  # fmt: skip
    walls = Walls(surfaces=surfaces, ghost=True, ghost_capacity=len(x), ghost_reach=reach)
    walls = sized_for(walls, x)
    scene = Scene(
        dim=2,
        kernel=kern,
        eos=phases,
        density="continuity",
        h_mode="constant",
        energy=False,
        viscosity=True,
        cfl=0.3,
        walls=walls,
        gravity=(0.0, -cfg.g),
        penalty=cfg.penalty is not None,
        delta_sph=cfg.delta is not None,
    )
    params = Params(
        alpha=jnp.asarray(cfg.alpha, dtype),
        beta=jnp.asarray(0.0, dtype),
        phase_d=jnp.asarray(0.0 if cfg.penalty is None else cfg.penalty * cfg.g * s, dtype),
        phase_r0=jnp.asarray(s, dtype),
        delta=jnp.asarray(0.0 if cfg.delta is None else cfg.delta, dtype),
    )
    return scene, particles, params, search


def _interface(cfg: Layers, fr: dict) -> tuple[float, float]:
    """Mean height and spread (max - min) of the topmost water particles of each column
    band one spacing wide."""
    x, y, ph = fr["x"][:, 0], fr["x"][:, 1], fr["phase"]
    band = np.clip((x / cfg.spacing).astype(int), 0, cfg.n - 1)
    tops = [y[(ph == WATER) & (band == k)].max() for k in range(cfg.n)
            if np.any((ph == WATER) & (band == k))]  # fmt: skip
    return float(np.mean(tops)), float(np.max(tops) - np.min(tops))


def pressure_error(cfg: Layers, fr: dict, margin: float = 0.1) -> float:
    """Mean |p - p_rest(y)| / (rho_w g depth) over the water away from walls and interface."""
    x, y = fr["x"][:, 0], fr["x"][:, 1]
    mg = margin * cfg.depth
    inner = (fr["phase"] == WATER) & (x > mg) & (x < cfg.width - mg)
    inner &= (y > mg) & (y < cfg.depth - mg)
    err = np.abs(fr["p"][inner] - cfg.hydrostatic(y[inner]))
    return float(np.mean(err) / (cfg.rho_water * cfg.g * cfg.depth))


def run(cfg: Layers = Layers(), *, out=None, progress=None) -> dict:
    """Run the two layers; with ``out`` write the frames (HDF5 + XDMF) and a figure there."""
    t0 = time.perf_counter()
    scene, p, params, search = build(cfg)
    res = integrate.run(
        scene, p, params, t_end=cfg.t_end, search=search, progress=progress,
        frame_dt=cfg.t_end / (cfg.frames - 1),
    )  # fmt: skip
    radius = scene.kernel.support * cfg.eta * cfg.spacing
    rows = []
    for fr in res.frames:
        level, spread = _interface(cfg, fr)
        rows.append({
            "t": fr["t"],
            "interpenetrated": interpenetrated(fr["x"], fr["phase"], radius),
            "interface": level,
            "interface_spread": spread,
            "p_err": pressure_error(cfg, fr),
            "kinetic": integrate.total_energy(fr["m"], fr["v"], fr["e"], fr["mobile"]),
            "gas_rho_range": [float(fr["rho"][fr["phase"] == GAS].min()),
                              float(fr["rho"][fr["phase"] == GAS].max())],
        })  # fmt: skip
    summary = {
        "n_particles": p.n,
        "n_water": int(np.sum(np.asarray(p.phase) == WATER)),
        "n_gas": int(np.sum(np.asarray(p.phase) == GAS)),
        **res.speed(p.n),
        "interpenetrated": max(r["interpenetrated"] for r in rows),
        "interface_drift": max(abs(r["interface"] - rows[0]["interface"]) for r in rows),
        "pressure_error": max(r["p_err"] for r in rows[1:]),
        "rows": rows,
        "config": dataclasses.asdict(cfg),
        "total_s": time.perf_counter() - t0,
    }
    if out is not None:
        summary["files"] = {
            "hdf5": str(io.write_frames(out, "layers", res.frames, meta=summary)),
            "figure": str(plot.layers_figure(out, cfg, res.frames[-1], rows)),
        }
    return summary | {"final": res.frames[-1]}
