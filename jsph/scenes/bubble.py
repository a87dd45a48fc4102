"""The 2D rising bubble of Hysing et al. (2009), test cases 1 and 2 (issue #8, two phases).

A bubble of radius 0.25 centred at (0.5, 0.5) rises in [0, 1] x [0, 2] under g = 0.98:
case 1 has densities 1000 / 100, viscosities 10 / 1 and surface tension 24.5; case 2
1000 / 1, 10 / 0.1 and 1.96.  Top and bottom walls are no-slip, the sides free-slip (ghost
images).  Both fluids are weakly compressible (Cole EOS with a common background pressure
p_b); the scene uses the interface forms of the pressure, continuity and viscous terms
(Hu & Adams 2006) and Brackbill's surface force with Adami's normalised curvature.

Measured per frame: the bubble's centroid y_c, its rise velocity V_c (volume-weighted
means over the light particles), its circularity (perimeter of the circle of the bubble's
area over the perimeter of the particles' convex hull, grown by half a spacing: a convex
estimate, fair while the bubble is convex, as in case 1; divided by its value at t = 0, as
the hull of a lattice circle is not the circle), the interpenetrated count.
Compared with the benchmark's reference values shipped in ``jsph/data``.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from .. import integrate, io, kernels, plot
from .. import neighbours as nb
from ..boundaries import Plane, Walls, sized_for
from ..eos import Cole, Phases
from ..scene import Scene
from ..state import Params, Particles
from .common import ghost_box_search, interpenetrated

__all__ = ["Bubble", "CASES", "reference", "build", "measure", "run"]

HEAVY, LIGHT = 0, 1
DATA = Path(__file__).resolve().parents[1] / "data" / "hysing2009_rising_bubble.json"
CASES = {1: (1000.0, 100.0, 10.0, 1.0, 24.5), 2: (1000.0, 1.0, 10.0, 0.1, 1.96)}


def reference(case: int) -> dict:
    """The benchmark's reference values of a case: {group: {c_min, t_c_min, V_c_max, ...}}."""
    data = json.loads(DATA.read_text())["reference_values"][f"case{case}"]
    return {
        k: v for k, v in data.items() if isinstance(v, dict) and isinstance(v.get("c_min"), float)
    }


@dataclass(frozen=True)
class Bubble:
    """Hysing's case, particles across the unit width, the sound speed of the heavy fluid
    (``c_factor`` sqrt(g H)), the light fluid's (None: the same stiffness B), the background
    pressure (in units of rho1 g H), artificial viscosity alpha, density diffusion delta."""

    case: int = 1
    n: int = 40
    g: float = 0.98
    c_factor: float = 10.0
    c_light_ratio: float | None = None
    p_b_factor: float = 0.05
    alpha: float = 0.0  # the physical viscosity damps; alpha 0.02 slowed the rise (n=20: -5 %)
    delta: float | None = 0.1  # n=20: V_c max 0.195 without, 0.216 with (reference 0.2417)
    t_end: float = 3.0
    frames: int = 61
    eta: float = 1.2
    dtype: str = "float64"
    search: str = "grid"  # 2D/3D neighbour search: "grid" (jsph's) or "jax-md"

    def references(self) -> dict:
        """The benchmark's reference values of this case (``reference``)."""
        return reference(self.case)

    def validate(self) -> None:
        nb.check_search(self.search)
        if self.case not in CASES:
            raise ValueError(f"case must be 1 or 2, got {self.case}")
        if self.n < 8:
            raise ValueError(f"need at least 8 particles across, got n={self.n}")
        for name in ("g", "c_factor", "t_end", "eta"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {name}={getattr(self, name)}")
        if self.c_light_ratio is not None and not self.c_light_ratio > 0:
            raise ValueError(f"c_light_ratio must be positive, got {self.c_light_ratio}")
        if self.p_b_factor < 0 or self.alpha < 0:
            raise ValueError("p_b_factor and alpha must be >= 0")
        if self.delta is not None and not self.delta >= 0:
            raise ValueError(f"delta must be >= 0 (or None: off), got {self.delta}")
        if self.frames < 2:
            raise ValueError(f"frames must be >= 2, got {self.frames}")

    @property
    def fluids(self) -> tuple[float, float, float, float, float]:
        """rho1, rho2, mu1, mu2, sigma."""
        return CASES[self.case]

    @property
    def spacing(self) -> float:
        return 1.0 / self.n

    def eoses(self) -> Phases:
        rho1, rho2, *_ = self.fluids
        c1 = self.c_factor * float(np.sqrt(self.g * 2.0))
        ratio = np.sqrt(rho1 / rho2) if self.c_light_ratio is None else self.c_light_ratio
        p_b = self.p_b_factor * rho1 * self.g * 2.0
        return Phases((
            Cole(rho0=rho1, c0=c1, gamma=7.0, p_b=p_b),
            Cole(rho0=rho2, c0=float(ratio * c1), gamma=7.0, p_b=p_b),
        ))  # fmt: skip


def _rest_pressure(cfg: Bubble, x: np.ndarray, light: np.ndarray) -> np.ndarray:
    """Hydrostatic in the heavy fluid; inside the bubble the heavy fluid's pressure at its
    centre, plus the Laplace jump sigma / R, plus the light fluid's own weight."""
    rho1, rho2, _, _, sigma = cfg.fluids
    p_b = cfg.eoses().eoses[0].p_b
    p = p_b + rho1 * cfg.g * (2.0 - x[:, 1])
    inside = p_b + rho1 * cfg.g * 1.5 + sigma / 0.25 - rho2 * cfg.g * (x[:, 1] - 0.5)
    return np.where(light, inside, p)


def build(cfg: Bubble):
    """Scene, particles, params and search of the rising bubble."""
    cfg.validate()
    dtype = jnp.dtype(cfg.dtype)
    s = cfg.spacing
    xs, ys = (np.arange(cfg.n) + 0.5) * s, (np.arange(2 * cfg.n) + 0.5) * s
    x = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1).reshape(-1, 2)
    light = np.linalg.norm(x - [0.5, 0.5], axis=1) < 0.25
    phase = np.where(light, LIGHT, HEAVY)
    phases = cfg.eoses()
    p0 = _rest_pressure(cfg, x, light)
    rho = np.where(light, phases.eoses[1].density(p0), phases.eoses[0].density(p0))
    kern = kernels.CubicSpline()
    h = cfg.eta * s
    search, reach = ghost_box_search((1.0, 2.0), h, kern, cfg.search)
    particles = Particles.create(
        x=jnp.asarray(x, dtype),
        v=jnp.zeros(x.shape, dtype),
        rho=jnp.asarray(rho, dtype),
        e=0.0,
        m=jnp.asarray(rho * s * s, dtype),
        h=h,
        phase=phase,
    )
    surfaces = (
        Plane(0, 0.0, 1), Plane(0, 1.0, -1),
        Plane(1, 0.0, 1, no_slip=True), Plane(1, 2.0, -1, no_slip=True),
    )  # fmt: skip
    walls = Walls(surfaces=surfaces, ghost=True, ghost_capacity=len(x), ghost_reach=reach)
    walls = sized_for(walls, x, factor=2.0)
    scene = Scene(
        dim=2,
        kernel=kern,
        eos=phases,
        density="continuity",
        h_mode="constant",
        energy=False,
        viscosity=cfg.alpha > 0,
        laminar=True,
        surface_tension=True,
        delta_sph=cfg.delta is not None,
        cfl=0.3,
        walls=walls,
        gravity=(0.0, -cfg.g),
    )
    rho1, rho2, mu1, mu2, sigma = cfg.fluids
    params = Params(
        alpha=jnp.asarray(cfg.alpha, dtype),
        beta=jnp.asarray(0.0, dtype),
        nu=jnp.asarray([mu1 / rho1, mu2 / rho2], dtype),
        sigma=jnp.asarray(sigma, dtype),
        delta=jnp.asarray(0.0 if cfg.delta is None else cfg.delta, dtype),
    )
    return scene, particles, params, search


def _circularity(x: np.ndarray, area: float, grow: float) -> float:
    from scipy.spatial import ConvexHull

    hull = ConvexHull(x)
    perimeter = hull.area + 2 * np.pi * grow  # 2D: .area is the perimeter
    return float(2 * np.sqrt(np.pi * area) / perimeter)


def measure(cfg: Bubble, fr: dict) -> dict:
    """Centroid, rise velocity, circularity and interpenetrated count of one frame."""
    light = fr["phase"] == LIGHT
    vol = fr["m"][light] / fr["rho"][light]
    y = fr["x"][light, 1]
    return {
        "t": fr["t"],
        "y_c": float(np.sum(vol * y) / np.sum(vol)),
        "V_c": float(np.sum(vol * fr["v"][light, 1]) / np.sum(vol)),
        "circularity": _circularity(fr["x"][light], float(np.sum(vol)), 0.5 * cfg.spacing),
        "interpenetrated": interpenetrated(fr["x"], fr["phase"], 2 * cfg.eta * cfg.spacing),
        "area": float(np.sum(vol)),
    }


def compare(cfg: Bubble, rows: list[dict]) -> dict:
    """V_c max and its time, c min and its time, y_c at t = 3, against each reference."""
    t = np.array([r["t"] for r in rows])
    v = np.array([r["V_c"] for r in rows])
    c = np.array([r["circularity"] for r in rows])
    yc = np.array([r["y_c"] for r in rows])
    sph = {
        "V_c_max": float(v.max()), "t_V_c_max": float(t[v.argmax()]),
        "c_min": float(c.min()), "t_c_min": float(t[c.argmin()]),
        "y_c_t3": float(np.interp(3.0, t, yc)) if t[-1] >= 3.0 - 1e-9 else None,
    }  # fmt: skip
    key_v = "V_c_max" if cfg.case == 1 else "V_c_max1"
    out = {"sph": sph, "errors": {}}
    for group, ref in reference(cfg.case).items():
        err = {"V_c_max": sph["V_c_max"] / ref[key_v] - 1}
        if cfg.case == 1:
            err["c_min"] = sph["c_min"] / ref["c_min"] - 1
        if sph["y_c_t3"] is not None:
            err["y_c_t3"] = sph["y_c_t3"] / ref["y_c_t3"] - 1
        out["errors"][group] = err
    return out


def run(cfg: Bubble = Bubble(), *, out=None, progress=None) -> dict:
    """Run the rising bubble; with ``out`` write the frames (HDF5 + XDMF) and a figure."""
    t0 = time.perf_counter()
    scene, p, params, search = build(cfg)
    res = integrate.run(
        scene, p, params, t_end=cfg.t_end, search=search, progress=progress,
        frame_dt=cfg.t_end / (cfg.frames - 1),
    )  # fmt: skip
    rows = [measure(cfg, fr) for fr in res.frames]
    c0 = rows[0]["circularity"]
    for r in rows:  # the hull of a lattice circle is not the circle: c(0) < 1 (0.96 at n=20)
        r["circularity_raw"] = r["circularity"]
        r["circularity"] = r["circularity_raw"] / c0
    summary = {
        "n_particles": p.n,
        "n_light": int(np.sum(np.asarray(p.phase) == LIGHT)),
        **res.speed(p.n),
        "interpenetrated": max(r["interpenetrated"] for r in rows),
        "area_change": max(abs(r["area"] / rows[0]["area"] - 1) for r in rows),
        "rows": rows,
        "comparison": compare(cfg, rows),
        "config": dataclasses.asdict(cfg),
        "total_s": time.perf_counter() - t0,
    }
    if out is not None:
        summary["files"] = {
            "hdf5": str(io.write_frames(out, f"bubble_case{cfg.case}", res.frames, meta=summary)),
            "figure": str(plot.bubble_figure(out, cfg, res.frames, rows)),
        }
    return summary | {"final": res.frames[-1]}
