"""Stratified water-steam flow in a 2D channel driven by a pressure gradient (issue #8).

A periodic section [0, L] x [0, H] of a horizontal channel between two no-slip plates:
water fills the lower ``depth``, steam the rest, gravity holds them stratified, and an
imposed pressure gradient G = -dp/dx (``Scene.drive``) drives both.  Each phase has its own
particles, EOS (water Cole, steam the ideal gas at p_b) and viscosity (the interface forms
of ``physics``).  Periodic ends in x (``Plane(period=L)``).  No density diffusion: with
delta-SPH (0.1) the flow never settled, the water's flow rate wandering between -15 % and
-30 % of the exact one up to t = 12 s at 10 across, against -2 % to +3 % without it
(measured; Molteni's term diffuses the hydrostatic density gradient, which the walls'
images, copies of their sources' density, do not carry).

The laminar steady state is exact: a parabola in each layer, joined by continuity of
velocity and of shear stress at the interface (``exact_profile``).  The run reports the
velocity profile against it, the flow rates, and, as the geothermal designer's check, the
pressure gradient that the Lockhart-Martinelli correlation (laminar-laminar, C = 5) would
predict for the same flow rates, against the imposed G.  The viscosities are scaled up
(laminar flow at these sizes); the real geothermal line is turbulent, so this validates the
solver on the stratified regime's exact solution, not the correlation on a real line.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from .. import integrate, io, kernels, plot
from .. import neighbours as nb
from ..scene import Scene
from ..state import Params, Particles
from .common import interpenetrated, periodic_channel, water_under_steam

__all__ = ["Channel", "build", "exact_profile", "lockhart_martinelli", "run"]

WATER, STEAM = 0, 1


@dataclass(frozen=True)
class Channel:
    """Channel height H and section length L, water depth, particles across H, the two
    fluids (density, dynamic viscosity), the drive G, gravity, background pressure, end."""

    height: float = 1.0
    length: float = 0.5
    depth: float = 0.5
    n: int = 20
    rho_water: float = 1000.0
    rho_steam: float = 5.0
    mu_water: float = 100.0
    mu_steam: float = 10.0
    drive: float = 80.0  # G = -dp/dx in Pa/m
    g: float = 9.81
    c_factor: float = 10.0  # c_water = c_factor * max(sqrt(2 g depth), largest exact u)
    p_b_factor: float = 0.05  # p_b = p_b_factor rho_water g depth (0.5: steam 20 % slow)
    t_end: float = 4.0
    frames: int = 21
    eta: float = 1.2
    dtype: str = "float64"
    search: str = "grid"  # 2D/3D neighbour search: "grid" (jsph's) or "jax-md"

    def exact_profile(self, y) -> np.ndarray:
        """The exact steady velocity u(y) (``exact_profile``)."""
        return exact_profile(self, y)

    def validate(self) -> None:
        nb.check_search(self.search)
        if self.n < 8:
            raise ValueError(f"need at least 8 particles across the channel, got n={self.n}")
        for name in ("height", "length", "rho_water", "rho_steam", "mu_water", "mu_steam",
                     "g", "c_factor", "p_b_factor", "t_end", "eta"):  # fmt: skip
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {name}={getattr(self, name)}")
        if not 0 < self.depth < self.height:
            raise ValueError(f"depth must lie in (0, height={self.height}), got {self.depth}")
        if not self.rho_steam < self.rho_water:
            raise ValueError("the steam must be lighter than the water")
        if self.frames < 2:
            raise ValueError(f"frames must be >= 2, got {self.frames}")

    @property
    def spacing(self) -> float:
        return self.height / self.n

    @property
    def p_b(self) -> float:
        return self.p_b_factor * self.rho_water * self.g * self.depth

    def sound_speeds(self) -> tuple[float, float]:
        """The water's and the steam's c0."""
        u = float(np.max(exact_profile(self, np.linspace(0, self.height, 201))))
        c_w = self.c_factor * max(float(np.sqrt(2 * self.g * self.depth)), u)
        c_s = max(float(np.sqrt(1.4 * self.p_b / self.rho_steam)), self.c_factor * u)
        return c_w, c_s


def exact_profile(cfg: Channel, y) -> np.ndarray:
    """The laminar steady velocity u(y) of the two layers between no-slip plates.

    In layer k, mu_k u'' = -G, so u = -G y^2 / (2 mu_k) + a_k y + b_k; u(0) = u(H) = 0,
    u and mu u' continuous at y = d.
    """
    g, d, h = cfg.drive, cfg.depth, cfg.height
    m1, m2 = cfg.mu_water, cfg.mu_steam
    # unknowns a1, a2, b2 (b1 = 0):
    #   -G d^2/(2 m1) + a1 d = -G d^2/(2 m2) + a2 d + b2          (velocity)
    #   m1 (-G d / m1 + a1) = m2 (-G d / m2 + a2)  ->  m1 a1 = m2 a2  (stress)
    #   -G h^2/(2 m2) + a2 h + b2 = 0                              (top wall)
    a = np.array([[d, -d, -1.0], [m1, -m2, 0.0], [0.0, h, 1.0]])
    rhs = np.array([g * d * d / (2 * m1) - g * d * d / (2 * m2), 0.0, g * h * h / (2 * m2)])
    a1, a2, b2 = np.linalg.solve(a, rhs)
    y = np.asarray(y, float)
    low = -g * y**2 / (2 * m1) + a1 * y
    high = -g * y**2 / (2 * m2) + a2 * y + b2
    return np.where(y < d, low, high)


def lockhart_martinelli(cfg: Channel, q_water: float, q_steam: float) -> dict:
    """The two-phase pressure gradient that Lockhart & Martinelli's correlation gives for
    the flow rates per unit width q (laminar liquid and gas, C = 5), with each phase's
    single-phase gradient taken for the whole channel (plane Poiseuille, 12 mu q / H^3):
    X^2 = G_L / G_G, phi_L^2 = 1 + C / X + 1 / X^2, G_LM = phi_L^2 G_L."""
    h3 = cfg.height**3
    g_l = 12 * cfg.mu_water * q_water / h3
    g_g = 12 * cfg.mu_steam * q_steam / h3
    x = float(np.sqrt(g_l / g_g))
    phi2 = 1 + 5 / x + 1 / x**2
    return {"X": x, "phi_L2": phi2, "G_L": g_l, "G_G": g_g, "G_LM": phi2 * g_l}


def build(cfg: Channel):
    """Scene, particles, params and search of the channel section."""
    cfg.validate()
    dtype = jnp.dtype(cfg.dtype)
    s = cfg.spacing
    kern = kernels.CubicSpline()
    h = cfg.eta * s
    x, walls, search = periodic_channel(cfg.length, cfg.height, s, h, kern, cfg.search,
                                        no_slip=True)  # fmt: skip
    c_w, c_s = cfg.sound_speeds()
    phases, phase, rho = water_under_steam(
        x[:, 1], cfg.depth, cfg.height, cfg.rho_water, cfg.rho_steam, c_w, c_s, cfg.g, cfg.p_b
    )
    particles = Particles.create(
        x=jnp.asarray(x, dtype), v=jnp.zeros(x.shape, dtype), rho=jnp.asarray(rho, dtype),
        e=0.0, m=jnp.asarray(rho * s * s, dtype), h=h, phase=phase,
    )  # fmt: skip
    scene = Scene(
        dim=2, kernel=kern, eos=phases, density="continuity", h_mode="constant",
        energy=False, viscosity=False, laminar=True, cfl=0.3, walls=walls,
        gravity=(0.0, -cfg.g), drive=(cfg.drive, 0.0),
    )  # fmt: skip
    params = Params(
        alpha=jnp.asarray(0.0, dtype),
        beta=jnp.asarray(0.0, dtype),
        nu=jnp.asarray([cfg.mu_water / cfg.rho_water, cfg.mu_steam / cfg.rho_steam], dtype),
    )
    return scene, particles, params, search


def profile(cfg: Channel, fr: dict) -> tuple[np.ndarray, np.ndarray]:
    """Mean u of the particles in each row band (one spacing high): band centres, u."""
    y, u = fr["x"][:, 1], fr["v"][:, 0]
    band = np.clip((y / cfg.spacing).astype(int), 0, cfg.n - 1)
    yc = (np.arange(cfg.n) + 0.5) * cfg.spacing
    counts = np.bincount(band, minlength=cfg.n)
    return yc, np.bincount(band, u, minlength=cfg.n) / np.maximum(counts, 1)


def run(cfg: Channel = Channel(), *, out=None, progress=None) -> dict:
    """Run the channel to ``t_end``; the profile, flow rates and gradients at the end."""
    t0 = time.perf_counter()
    scene, p, params, search = build(cfg)
    res = integrate.run(
        scene, p, params, t_end=cfg.t_end, search=search, progress=progress,
        frame_dt=cfg.t_end / (cfg.frames - 1),
    )  # fmt: skip
    radius = scene.kernel.support * cfg.eta * cfg.spacing
    fin = res.frames[-1]
    yc, u = profile(cfg, fin)
    ue = exact_profile(cfg, yc)
    water = yc < cfg.depth
    q_w, q_s = float(np.sum(u[water]) * cfg.spacing), float(np.sum(u[~water]) * cfg.spacing)
    qe_w = float(np.sum(ue[water]) * cfg.spacing)
    qe_s = float(np.sum(ue[~water]) * cfg.spacing)
    history = []
    for fr in res.frames:
        _, uf = profile(cfg, fr)
        ip = interpenetrated(fr["x"], fr["phase"], radius)
        history.append({"t": fr["t"], "u_max": float(uf.max()), "interpenetrated": ip})
    lm = lockhart_martinelli(cfg, q_w, q_s)
    summary = {
        "n_particles": p.n,
        **res.speed(p.n),
        "interpenetrated": max(r["interpenetrated"] for r in history),
        "profile": {"y": yc.tolist(), "u": u.tolist(), "u_exact": ue.tolist()},
        "profile_error": float(np.max(np.abs(u - ue)) / np.max(ue)),
        "q_water": q_w, "q_steam": q_s, "q_water_exact": qe_w, "q_steam_exact": qe_s,
        "drive": cfg.drive,
        "lockhart_martinelli": lm,
        "lm_over_drive": lm["G_LM"] / cfg.drive,
        "history": history,
        "config": dataclasses.asdict(cfg),
        "total_s": time.perf_counter() - t0,
    }  # fmt: skip
    if out is not None:
        summary["files"] = {
            "hdf5": str(io.write_frames(out, "channel", res.frames, meta=summary)),
            "figure": str(plot.channel_figure(out, cfg, fin, summary)),
        }
    return summary | {"final": fin}
