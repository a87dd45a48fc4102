"""Water at rest in a tank, 2D, against p = rho0 g (H - y) (issue #8, first part).

Water (Cole's EOS, eq. 13, c0 = ``c_factor`` sqrt(2 g H)) fills [0, W] x [0, H] on a square
lattice; ghost walls at x = 0, x = W and y = 0, the top is free.  Continuity density
(eq. 7), no energy equation, artificial viscosity alpha (beta = 0), gravity -g along y.
The initial density is hydrostatic: rho = rho0 (1 + rho0 g (H - y) / B)^(1/gamma).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from .. import integrate, kernels
from .. import neighbours as nb
from ..boundaries import Plane, Walls
from ..eos import Cole
from ..scene import Scene
from ..state import Params, Particles

__all__ = ["Tank", "build", "run", "pressure_error"]


@dataclass(frozen=True)
class Tank:
    """Width, height, particles across, g, rho0, the sound-speed factor, alpha, end time."""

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
    dtype: str = "float64"

    def validate(self) -> None:
        if self.n < 4:
            raise ValueError(f"need at least 4 particles across, got n={self.n}")
        for name in ("width", "height", "g", "rho0", "c_factor", "t_end", "eta"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {name}={getattr(self, name)}")
        if self.alpha < 0:
            raise ValueError(f"alpha must be >= 0, got alpha={self.alpha}")
        if self.frames < 2:
            raise ValueError(f"frames must be >= 2, got {self.frames}")

    @property
    def c0(self) -> float:
        return self.c_factor * float(np.sqrt(2 * self.g * self.height))


def build(cfg: Tank):
    """Scene, particles, params and search of the tank."""
    cfg.validate()
    dtype = jnp.dtype(cfg.dtype)
    s = cfg.width / cfg.n
    ny = int(round(cfg.height / s))
    xs = (np.arange(cfg.n) + 0.5) * s
    ys = (np.arange(ny) + 0.5) * s
    x = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1).reshape(-1, 2)
    eos = Cole(rho0=cfg.rho0, c0=cfg.c0, gamma=7.0)
    p_h = cfg.rho0 * cfg.g * (cfg.height - x[:, 1])
    rho = cfg.rho0 * (1 + p_h / eos.b) ** (1 / eos.gamma)
    m = cfg.rho0 * s * s  # lattice cell mass at the reference density
    kern = kernels.CubicSpline()
    h = cfg.eta * s
    r_cut = kern.support * h * 1.3
    skin = 0.5 * h
    reach = r_cut + skin
    particles = Particles.create(
        x=jnp.asarray(x, dtype),
        v=jnp.zeros(x.shape, dtype),
        rho=jnp.asarray(rho, dtype),
        e=0.0,
        m=m,
        h=h,
    )
    walls = Walls(
        surfaces=(Plane(0, 0.0, 1), Plane(0, cfg.width, -1), Plane(1, 0.0, 1)),
        ghost=True,
        ghost_capacity=len(x),
        ghost_reach=reach,
    )
    scene = Scene(
        dim=2,
        kernel=kern,
        eos=eos,
        density="continuity",
        h_mode="constant",
        energy=False,
        viscosity=True,
        cfl=0.3,
        walls=walls,
        gravity=(0.0, -cfg.g),
    )
    pad = 2 * reach + 2 * kern.support * h
    search = nb.GridNeighbours(
        lo=(-pad, -pad), hi=(cfg.width + pad, 1.5 * cfg.height + pad), r_cutoff=r_cut, skin=skin
    )
    params = Params(alpha=jnp.asarray(cfg.alpha, dtype), beta=jnp.asarray(0.0, dtype))
    return scene, particles, params, search


def pressure_error(cfg: Tank, fr: dict, depth_margin: float = 0.1) -> float:
    """Mean |p - rho0 g (H - y)| / (rho0 g H) over the interior (a margin from walls and top)."""
    x, y = fr["x"][:, 0], fr["x"][:, 1]
    mg = depth_margin * cfg.height
    inner = (x > mg) & (x < cfg.width - mg) & (y > mg) & (y < cfg.height - mg)
    ref = cfg.rho0 * cfg.g * (cfg.height - y[inner])
    return float(np.mean(np.abs(fr["p"][inner] - ref)) / (cfg.rho0 * cfg.g * cfg.height))


def run(cfg: Tank = Tank(), *, progress=None) -> dict:
    t0 = time.perf_counter()
    scene, p, params, search = build(cfg)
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
        ke = float(0.5 * np.sum(fr["m"] * np.sum(fr["v"] ** 2, 1)))
        rows.append({"t": fr["t"], "p_err": pressure_error(cfg, fr), "kinetic": ke})
    return {
        "n_particles": p.n,
        "steps": res.steps,
        "wall_s": res.wall_s,
        "s_per_step": res.wall_s / max(res.steps, 1),
        "leaked": res.leaked,
        "rows": rows,
        "pressure_error": max(r["p_err"] for r in rows[1:]),
        "config": dataclasses.asdict(cfg),
        "total_s": time.perf_counter() - t0,
        "final": res.frames[-1],
    }
