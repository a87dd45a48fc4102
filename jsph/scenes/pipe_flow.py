"""Stratified water-steam flow in a horizontal 3D pipe, against the exact two-layer solution
and the Taitel-Dukler momentum balance.

A periodic section z in [0, L] of a pipe of radius R along z (``common.ring_lattice``, the
wall surface on r = R): water fills the bottom ``holdup`` of the cross-section, steam the
rest, gravity -g along y holds them stratified, and an imposed pressure gradient
G = -dp/dz (``Scene.drive``) drives both.  Each phase has its own particles, Cole EOS and
viscosity (the Hu-Adams interface forms of ``physics``, continuity density); the pipe wall
is no-slip ghost images (each image a copy of its source's phase, so the wall shows each
fluid its own viscosity), the ends periodic (``Plane(period=L)``).  Both fluids start at rest
with hydrostatic pressure.  The viscosities are scaled up (laminar flow at these sizes): a
real geothermal line is turbulent, so this checks the solver on the laminar stratified
regime, where the momentum balances are exact, not the correlations on a real line.

The developed flow is ``stratified.two_layer``'s (the Poisson problem of the cross-section
with the viscosity jump at the flat interface).  A periodic section fixes the holdup (the
fill) and the gradient and measures the flow rates; the run then reports it both ways:

* the flow rates Q_L, Q_G (volume fluxes) against the exact ones at the fill's holdup and
  the imposed G, and the axial velocity over the cross-section against the exact field;
* for the measured flow rates, the holdup and gradient that the exact solution gives
  (``stratified.for_flow_rates``) and that Taitel & Dukler's stratified balance with laminar
  friction factors gives (``stratified.taitel_dukler``), against the fill's and the imposed
  ones: the designer's question (flow rates in, holdup and pressure gradient out).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from .. import integrate, io, kernels, plot, stratified
from .. import neighbours as nb
from ..boundaries import Pipe, Plane, Walls, sized_for
from ..scene import Scene
from ..state import Params, Particles
from .common import interpenetrated, ring_lattice, water_under_steam

__all__ = ["PipeFlow", "build", "run", "measure"]

WATER, STEAM = 0, 1


@dataclass(frozen=True)
class PipeFlow:
    """A periodic section of a horizontal pipe with stratified water and steam.

    Parameters
    ----------
    radius, length : the pipe's R and the periodic section's length L.
    n : particles across the diameter (even: rings of particles fill the radius).
    holdup : the water's share of the cross-section (the fill).
    rho_water, rho_steam, mu_water, mu_steam : densities (kg/m^3), dynamic viscosities (Pa s).
    drive : the imposed G = -dp/dz (Pa/m).
    g : gravity (m/s^2), along -y.
    c_factor : each phase's sound speed over its largest exact velocity (the water's at least
        c_factor sqrt(2 g depth), the steam's at least the ideal gas's at p_b).
    p_b_factor : the background pressure p_b over rho_water g depth.  A higher one slows
        the steam: at 12 across without density diffusion its flow rate came out -1.1 % at
        0.01, -3.8 % at 0.05 and -6.0 % at 0.25 of the exact one (the water's +2.2 %,
        +1.0 %, +1.0 %) (the 2D channel's steam is 20 % slow at 0.5).
    t_end : end time (s).  The slowest viscous mode decays over about R^2 / (5.8 nu_water).
    frames : frames kept (and written with ``out``).
    average : the last share of the run that the measures average over.
    delta : Molteni & Colagrossi's density diffusion within each phase (None: off).  At 16
        across it took the velocity field's L2 error from 9.5 % to 4.6 %, the steam's
        density drift over the run from +3.8 % to +1.3 % and the wall crossings from 59 to
        0; without it the steam slowed over time (its flow rate -5.0 % at t = 3 s, +3.1 %
        with it).
    """

    radius: float = 0.5
    length: float = 0.5
    n: int = 12
    holdup: float = 0.5
    rho_water: float = 1000.0
    rho_steam: float = 20.0
    mu_water: float = 100.0
    mu_steam: float = 10.0
    drive: float = 800.0
    g: float = 9.81
    c_factor: float = 10.0
    p_b_factor: float = 0.01
    t_end: float = 3.0
    frames: int = 31
    average: float = 0.2
    delta: float | None = 0.1  # density diffusion within each phase (None: off)
    eta: float = 1.2
    dtype: str = "float64"
    search: str = "grid"  # 2D/3D neighbour search: "grid" (jsph's) or "jax-md"

    def validate(self) -> None:
        nb.check_search(self.search)
        if self.n < 8 or self.n % 2:
            raise ValueError(f"n (particles across the pipe) must be even and >= 8, got {self.n}")
        for name in ("radius", "length", "rho_water", "rho_steam", "mu_water", "mu_steam",
                     "drive", "g", "c_factor", "p_b_factor", "t_end", "eta"):  # fmt: skip
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {name}={getattr(self, name)}")
        if not 0.05 <= self.holdup <= 0.95:
            raise ValueError(f"holdup must lie in [0.05, 0.95], got {self.holdup}")
        if not self.rho_steam < self.rho_water:
            raise ValueError("the steam must be lighter than the water")
        if self.frames < 2:
            raise ValueError(f"frames must be >= 2, got {self.frames}")
        if self.delta is not None and not self.delta >= 0:
            raise ValueError(f"delta must be >= 0 (or None: off), got delta={self.delta}")
        if not 0 < self.average <= 1:
            raise ValueError(f"average is a share of the run in (0, 1], got {self.average}")
        reach = 1.3 * kernels.CubicSpline().support * self.eta * self.spacing + 0.5 * self.h
        if self.length < reach:  # images come from within one period of each end
            raise ValueError(
                f"the periodic section (length={self.length:g}) must be at least the "
                f"search's reach ({reach:.3g}): lengthen it or raise n"
            )

    @property
    def spacing(self) -> float:
        return 2 * self.radius / self.n

    @property
    def h(self) -> float:
        return self.eta * self.spacing

    @property
    def depth(self) -> float:
        """The water's depth at the fill's holdup."""
        return stratified.depth_for_holdup(self.radius, self.holdup)

    @property
    def p_b(self) -> float:
        return self.p_b_factor * self.rho_water * self.g * self.depth

    def exact(self, holdup: float | None = None) -> stratified.TwoLayer:
        """The exact developed flow at the imposed gradient and ``holdup`` (the fill's)."""
        depth = self.depth if holdup is None else stratified.depth_for_holdup(self.radius, holdup)
        return stratified.two_layer(self.radius, depth, self.mu_water, self.mu_steam, self.drive)

    def sound_speeds(self, exact: stratified.TwoLayer | None = None) -> tuple[float, float]:
        """The water's and the steam's c0 (``exact``: the developed flow, default the fill's)."""
        ex = self.exact() if exact is None else exact
        liquid = ex.y[None, :] < ex.depth - self.radius
        u_w, u_s = float(np.max(ex.u * liquid)), float(np.max(ex.u * ~liquid))
        c_w = self.c_factor * max(float(np.sqrt(2 * self.g * self.depth)), u_w)
        c_s = max(float(np.sqrt(1.4 * self.p_b / self.rho_steam)), self.c_factor * u_s)
        return c_w, c_s


def build(cfg: PipeFlow):
    """Scene, particles, params and search of the pipe section."""
    cfg.validate()
    dtype = jnp.dtype(cfg.dtype)
    s, R, L = cfg.spacing, cfg.radius, cfg.length
    kern = kernels.CubicSpline()
    h = cfg.h
    x, _, vol, _ = ring_lattice(0.0, L, s, R, s)  # (the one wall ring is not used: images)
    c_w, c_s = cfg.sound_speeds()
    phases, phase, rho = water_under_steam(
        x[:, 1], cfg.depth - R, R, cfg.rho_water, cfg.rho_steam, c_w, c_s, cfg.g, cfg.p_b
    )
    particles = Particles.create(
        x=jnp.asarray(x, dtype), v=jnp.zeros(x.shape, dtype), rho=jnp.asarray(rho, dtype),
        e=0.0, m=jnp.asarray(rho * vol, dtype), h=h, phase=phase,
    )  # fmt: skip
    r_cut = 1.3 * kern.support * h
    skin = 0.5 * h
    reach = r_cut + skin
    walls = Walls(
        surfaces=(Pipe(radius=R, axis=2, no_slip=True), Plane(2, 0.0, 1, period=L),
                  Plane(2, L, -1, period=L)),
        ghost=True, ghost_reach=reach,
    )  # fmt: skip
    walls = sized_for(walls, x, factor=1.5, extra=64)
    scene = Scene(
        dim=3, kernel=kern, eos=phases, density="continuity", h_mode="constant",
        energy=False, viscosity=False, laminar=True, cfl=0.3, walls=walls,
        gravity=(0.0, -cfg.g, 0.0), drive=(0.0, 0.0, cfg.drive), delta_sph=cfg.delta is not None,
    )  # fmt: skip
    pad = R + 2 * reach + 2 * kern.support * h
    zpad = 2 * reach + 2 * kern.support * h
    search = nb.GridNeighbours(lo=(-pad, -pad, -zpad), hi=(pad, pad, L + zpad), r_cutoff=r_cut,
                               skin=skin)  # fmt: skip
    search = nb.choose(search, cfg.search)
    params = Params(
        alpha=jnp.asarray(0.0, dtype),
        beta=jnp.asarray(0.0, dtype),
        nu=jnp.asarray([cfg.mu_water / cfg.rho_water, cfg.mu_steam / cfg.rho_steam], dtype),
        delta=jnp.asarray(cfg.delta or 0.0, dtype),
    )
    return scene, particles, params, search


def flows(cfg: PipeFlow, fr: dict, vol0: np.ndarray) -> dict:
    """A frame's volume fluxes Q = sum V0 v_z / L of each phase and the water's share of the
    volume (the holdup), each particle standing for its volume at the start, V0 = m / rho
    then (``vol0``): the incompressible flow's volume, as the mass flux over the density at
    rest.  (The SPH volume m / rho drifts with the continuity density: the steam's mean
    density rose 3.8 % over 3 s at 16 across, in a section whose volume is fixed, and its
    sum V v fell with it.)  Also each phase's mean density."""
    water = fr["phase"] == WATER
    q = vol0 * fr["v"][:, 2] / cfg.length
    return {"t": float(fr["t"]), "q_water": float(np.sum(q[water])),
            "q_steam": float(np.sum(q[~water])),
            "holdup": float(np.sum(vol0[water]) / np.sum(vol0)),
            "rho_water": float(np.mean(fr["rho"][water])),
            "rho_steam": float(np.mean(fr["rho"][~water]))}  # fmt: skip


def measure(cfg: PipeFlow, frames: list[dict], vol0: np.ndarray) -> dict:
    """The developed flow over ``frames`` (their mean): flow rates and the velocity field
    against the exact solution at the fill's holdup, and the exact and Taitel-Dukler holdup
    and gradient for the measured flow rates (module docstring; ``vol0``: ``flows``).

    ``field_l2`` is the L2 error of the axial velocity over the cross-section: the particles'
    u_z against the exact u at their (x, y), over the exact's norm (particles weighted by
    volume, pooled over the frames)."""
    each = [flows(cfg, fr, vol0) for fr in frames]
    q_w = float(np.mean([e["q_water"] for e in each]))
    q_s = float(np.mean([e["q_steam"] for e in each]))
    holdup = float(np.mean([e["holdup"] for e in each]))
    ex = cfg.exact(holdup)
    x = np.concatenate([fr["x"] for fr in frames])
    u = np.concatenate([fr["v"][:, 2] for fr in frames])
    vol = np.concatenate([vol0 for _ in frames])
    ue = ex.velocity(x[:, 0], x[:, 1])
    field = float(np.sqrt(np.sum(vol * (u - ue) ** 2) / np.sum(vol * ue**2)))
    back = stratified.for_flow_rates(cfg.radius, q_w, q_s, cfg.mu_water, cfg.mu_steam)
    td = stratified.taitel_dukler(cfg.radius, q_w, q_s, cfg.mu_water, cfg.mu_steam)
    td_fill = stratified.taitel_dukler(cfg.radius, ex.q_l, ex.q_g, cfg.mu_water, cfg.mu_steam)
    area = np.pi * cfg.radius**2
    return {
        "holdup": holdup,
        "q_water": q_w, "q_steam": q_s,
        "q_water_exact": ex.q_l, "q_steam_exact": ex.q_g,
        "q_water_error": q_w / ex.q_l - 1, "q_steam_error": q_s / ex.q_g - 1,
        "superficial_water": q_w / area, "superficial_steam": q_s / area,
        "field_l2": field,
        "reynolds_water": cfg.rho_water * (ex.q_l / area) * 2 * cfg.radius / cfg.mu_water,
        "reynolds_steam": cfg.rho_steam * (ex.q_g / area) * 2 * cfg.radius / cfg.mu_steam,
        "exact_for_flow_rates": {
            "holdup": back.holdup, "gradient": back.gradient,
            "holdup_error": back.holdup / holdup - 1,
            "gradient_error": back.gradient / cfg.drive - 1,
        },
        "taitel_dukler": {
            "holdup": td["holdup"], "gradient": td["gradient"],
            "holdup_error": td["holdup"] / holdup - 1,
            "gradient_error": td["gradient"] / cfg.drive - 1,
            # the model itself, fed the exact flow rates at the fill (no SPH in it)
            "holdup_error_exact_rates": td_fill["holdup"] / ex.holdup - 1,
            "gradient_error_exact_rates": td_fill["gradient"] / cfg.drive - 1,
        },
    }  # fmt: skip


def summarise(cfg: PipeFlow, frames: list[dict]) -> dict:
    """``measure`` over the frames of the last ``average`` of the run, each frame's flows
    (``history``), the phases' density drift over the run (the last frame's mean density
    over the first's, less 1) and the particles that crossed into the other phase."""
    vol0 = frames[0]["m"] / frames[0]["rho"]
    late = [fr for fr in frames if fr["t"] >= cfg.t_end * (1 - cfg.average) - 1e-12]
    radius = kernels.CubicSpline().support * cfg.h
    history = []
    for fr in frames:
        row = flows(cfg, fr, vol0)
        row["interpenetrated"] = interpenetrated(fr["x"], fr["phase"], radius)
        history.append(row)
    first, last = history[0], history[-1]
    return {
        **measure(cfg, late, vol0),
        "frames_averaged": len(late),
        "interpenetrated": max(r["interpenetrated"] for r in history),
        "density_drift_water": last["rho_water"] / first["rho_water"] - 1,
        "density_drift_steam": last["rho_steam"] / first["rho_steam"] - 1,
        "drive": cfg.drive,
        "history": history,
    }


def run(cfg: PipeFlow = PipeFlow(), *, out=None, progress=None) -> dict:
    """Run the section to ``t_end``; the developed flow's measures over the last ``average``
    of the run (``measure``) and each frame's flow rates."""
    t0 = time.perf_counter()
    scene, p, params, search = build(cfg)
    res = integrate.run(
        scene, p, params, t_end=cfg.t_end, search=search, progress=progress,
        frame_dt=cfg.t_end / (cfg.frames - 1),
    )  # fmt: skip
    summary = {
        "n_particles": p.n,
        "n_water": int(np.sum(np.asarray(p.phase) == WATER)),
        **res.speed(p.n),
        **summarise(cfg, res.frames),
        "config": dataclasses.asdict(cfg),
        "total_s": time.perf_counter() - t0,
    }
    fin = res.frames[-1]
    if out is not None:
        summary["files"] = {
            "hdf5": str(io.write_frames(out, "pipe_flow", res.frames, meta=summary)),
            "figure": str(plot.pipe_flow_figure(out, cfg, fin, summary)),
        }
    return summary | {"final": fin}
