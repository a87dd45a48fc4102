"""Hagen-Poiseuille flow: water entering a 3D pipe through a velocity inlet, leaving through a
pressure outlet.

The pipe (radius R along z, z in [0, L]) is laid on rings (``common.ring_lattice``, the wall
surface on r = R) and has no-slip generalised walls (Adami, Hu & Adams 2012: wall particles
with the fluid's pressure extrapolated, and its velocity continued through the wall by a
least-squares parabola, ``boundaries.no_slip_fit``; ``Pipe(no_slip=True)``).  At z = 0 an
inlet buffer imposes the mean velocity U on the entering water (a plug, or with
``inlet="parabolic"`` the developed profile); at z = L an outlet buffer imposes the pressure
``p_out`` and takes the fluid's velocity (zero gradient) (``jsph.openings``).  Cole's EOS
(eq. 13) with c0 = ``c_factor`` x the centre-line speed 2U, summation density (eq. 6),
Morris's laminar viscosity nu = 2 R U / Re, no artificial viscosity, no energy equation.
The water starts as a plug at U and p_out, or in the exact developed flow.

The developed flow is exact (Hagen 1839, Poiseuille 1840): u(r) = 2 U (1 - r^2 / R^2) and
dp/dz = -8 mu U / R^2.  A weakly compressible fluid carries the mass flux G = rho U, not the
volume flux, down the pipe, and with mu = rho nu the gradient is dp/dz = -8 nu G / R^2: the
same all along the pipe even where the density has changed by a few per cent, so ``run``
compares the measured gradient with the flux it measures in the same window (and with the
inlet's rho0 U).  The window lies beyond the entrance length (Durst et al. 2005:
L_e / D = (0.619^1.6 + (0.0567 Re)^1.6)^(1 / 1.6)) and a kernel support before the outlet.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from .. import integrate, io, kernels, plot
from .. import native as compiled_pairs
from .. import neighbours as nb
from ..boundaries import BUFFER, FLUID, SPARE, WALL, Pipe, Walls
from ..eos import Cole
from ..openings import OpenEnd, Openings
from ..scene import Scene
from ..state import Params, Particles
from .common import ring_lattice

__all__ = ["Poiseuille", "INLETS", "build", "run", "exact_velocity", "entrance_length"]

INLETS = ("plug", "parabolic")


@dataclass(frozen=True)
class Poiseuille:
    """A pipe flow and the scheme that solves it.

    Parameters
    ----------
    radius, length : the pipe (R, L).
    n : particles across the diameter (spacing 2R / n).
    u_mean : the inlet's mean velocity U; ``re`` the Reynolds number 2 R U / nu.
    rho0 : the water's reference density.
    c_factor : c0 / (2 U), the sound speed over the centre-line speed.
    p_out : the outlet's pressure in units of the exact pressure drop over the pipe (the
        pressure stays positive all along it).
    inlet : ``"plug"`` (U across the inlet, and the water starts as a plug at p_out: the
        profile develops along the pipe and in time) or ``"parabolic"`` (the developed
        profile at the inlet, and the water starts in the exact developed flow, velocity and
        pressure: whether the scheme holds it).
    t_end : in units of R^2 / nu (the slowest viscous mode decays as exp(-5.8 nu t / R^2)).
    window : the measured section, (start, end) in units of the diameter from the inlet;
        None: from 1.5 entrance lengths (at least one diameter) to a kernel support before
        the outlet.
    frames : the frames kept (and written with ``out``).
    samples : the states sampled over the run, evenly in time; those in the last
        ``average`` of it are averaged.  The pipe's acoustic modes (a velocity inlet and a
        pressure outlet reflect them) swing the pressure gradient in the window by tens of
        per cent at a period of about 2 L / c: the samples must be several per period
        (with 21 frames over 2 R^2 / nu they fell about once a period and the average
        missed by 19 %, against 9 % with 200, n = 8).
    average : the last fraction of the run whose samples the measures average.
    delta : with the continuity density, the density diffusion's delta (Molteni &
        Colagrossi 2009; None: off).
    density : ``"summation"`` (eq. 6, the default) or ``"continuity"`` (eq. 7, with
        ``delta``): with the continuity density the particles crowded behind the inlet
        without its density rising (the fluid's SPH volume sum m / rho there 10 % above the
        pipe's), and the pipe filled up (spare slots spent by t = 2 R^2 / nu, n = 8); the
        summation density counts them.
    """

    radius: float = 0.5
    length: float = 3.0
    n: int = 12
    u_mean: float = 1.0
    re: float = 10.0
    rho0: float = 1.0
    c_factor: float = 10.0
    p_out: float = 1.0
    inlet: str = "plug"
    t_end: float = 2.0
    frames: int = 21
    samples: int = 200
    window: tuple[float, float] | None = None
    average: float = 0.5
    delta: float | None = None
    density: str = "summation"
    eta: float = 1.3
    cfl: float = 0.3
    dtype: str = "float64"
    search: str = "grid"  # 3D neighbour search: "grid" (jsph's) or "jax-md"
    spare: int | None = None

    def validate(self) -> None:
        nb.check_search(self.search)
        for name in ("radius", "length", "u_mean", "re", "rho0", "c_factor", "t_end", "eta",
                     "cfl", "average"):  # fmt: skip
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {name}={getattr(self, name)}")
        if self.n < 6 or self.n % 2:
            raise ValueError(
                f"n (particles across the pipe) must be even (rings of particles fill the "
                f"radius) and at least 6, got n={self.n}"
            )
        if self.inlet not in INLETS:
            raise ValueError(f"inlet must be one of {INLETS}, got {self.inlet!r}")
        if not self.p_out >= 0:
            raise ValueError(f"p_out must be >= 0 (units of the pressure drop), got {self.p_out}")
        if self.average > 1:
            raise ValueError(f"average is a fraction of the run, got {self.average}")
        if self.frames < 2 or self.samples < self.frames - 1:
            raise ValueError(
                f"need frames >= 2 and samples >= frames - 1, got {self.frames}, {self.samples}"
            )
        if self.density not in ("summation", "continuity"):
            raise ValueError(f"density must be 'summation' or 'continuity', got {self.density!r}")
        if self.delta is not None and self.density != "continuity":
            raise ValueError("delta (density diffusion) needs density='continuity'")
        if self.delta is not None and not self.delta >= 0:
            raise ValueError(f"delta must be >= 0 (or None: off), got delta={self.delta}")
        if self.spare is not None and not self.spare >= 0:
            raise ValueError(f"spare must be a count >= 0, got spare={self.spare}")
        lo, hi = self.measured
        if not 0 <= lo < hi <= self.length:
            raise ValueError(
                f"the measured window {lo:g}..{hi:g} must lie in the pipe 0..{self.length:g} "
                f"(lengthen the pipe, or give window=(start, end) in diameters)"
            )

    @property
    def spacing(self) -> float:
        return 2 * self.radius / self.n

    @property
    def nu(self) -> float:
        return 2 * self.radius * self.u_mean / self.re

    @property
    def gradient(self) -> float:
        """The exact -dp/dz at the inlet's mass flux rho0 U: 8 nu rho0 U / R^2."""
        return 8 * self.nu * self.rho0 * self.u_mean / self.radius**2

    @property
    def time_scale(self) -> float:
        return self.radius**2 / self.nu

    @property
    def support(self) -> float:
        return kernels.CubicSpline().support * self.eta * self.spacing

    @property
    def measured(self) -> tuple[float, float]:
        """The measured window (z from, z to)."""
        d = 2 * self.radius
        if self.window is not None:
            return self.window[0] * d, self.window[1] * d
        start = d * max(1.0, 1.5 * entrance_length(self.re))
        return start, self.length - 1.5 * self.support

    def eos(self) -> Cole:
        p_b = self.p_out * self.gradient * self.length
        return Cole(rho0=self.rho0, c0=self.c_factor * 2 * self.u_mean, gamma=7.0, p_b=p_b)


def entrance_length(re: float) -> float:
    """The laminar entrance length over the diameter (Durst et al. 2005, J. Fluids Eng.
    127, 1154): (0.619^1.6 + (0.0567 Re)^1.6)^(1 / 1.6)."""
    return (0.619**1.6 + (0.0567 * re) ** 1.6) ** (1 / 1.6)


def exact_velocity(cfg: Poiseuille, r, u_mean: float | None = None) -> np.ndarray:
    """The developed axial velocity 2 U (1 - r^2 / R^2), U = ``u_mean`` (the config's)."""
    u = cfg.u_mean if u_mean is None else u_mean
    return 2 * u * (1 - (np.asarray(r) / cfg.radius) ** 2)


def spare_for(cfg: Poiseuille, n_per_length: float) -> int:
    """The spare slots the run needs: the water the pipe takes in as its pressure rises
    (the exact drop's compression, twice over), plus three buffers' worth (inflow and
    outflow a step or a chunk apart), plus 64."""
    compress = cfg.gradient * cfg.length / (cfg.rho0 * (2 * cfg.c_factor * cfg.u_mean) ** 2)
    depth = buffer_depth(cfg)
    return int(2 * compress * n_per_length * cfg.length + 3 * n_per_length * depth) + 64


def buffer_depth(cfg: Poiseuille) -> float:
    """Each buffer's depth: a whole number of spacings, at least 1.2 kernel supports (the
    fluid at the plane has its full support)."""
    return math.ceil(1.2 * cfg.support / cfg.spacing) * cfg.spacing


def build(cfg: Poiseuille):
    """The Scene, Particles, Params and neighbour search of the pipe flow."""
    cfg.validate()
    dtype = jnp.dtype(cfg.dtype)
    s, R, L = cfg.spacing, cfg.radius, cfg.length
    kern = kernels.CubicSpline()
    h = cfg.eta * s
    supp = cfg.support
    depth = buffer_depth(cfg)
    pts, wall, vol, wall_vol = ring_lattice(-depth, L + depth, s, R, 1.05 * supp)
    z = pts[:, 2]
    inside = (z >= 0) & (z < L)
    fluid, inlet, outlet = pts[inside], pts[z < 0], pts[z >= L]
    vol = np.concatenate([vol[inside], vol[z < 0], vol[z >= L]])
    eos = cfg.eos()
    n_per_length = len(fluid) / L
    n_spare = cfg.spare if cfg.spare is not None else spare_for(cfg, n_per_length)
    reach_cut = supp * 1.05
    skin = 0.5 * h
    reach = reach_cut + skin
    pad = R + 1.05 * supp + 2 * reach
    openings = Openings(
        ends=(
            OpenEnd(axis=2, position=0.0, side=1, depth=depth, velocity=(0.0, 0.0, cfg.u_mean),
                    radius=R if cfg.inlet == "parabolic" else None),
            OpenEnd(axis=2, position=L, side=-1, depth=depth, pressure=eos.p_b),
        ),
        park=pad + 4 * reach, gap=4 * reach,
    )  # fmt: skip
    spare = openings.parked_np(n_spare, 3)
    x = np.concatenate([fluid, inlet, outlet, spare, wall])
    kind = np.concatenate([
        np.full(len(fluid), FLUID), np.full(len(inlet) + len(outlet), BUFFER),
        np.full(n_spare, SPARE), np.full(len(wall), WALL),
    ])  # fmt: skip
    v = np.zeros_like(x)
    water = (kind == FLUID) | (kind == BUFFER)
    rho = np.full(len(x), cfg.rho0)
    if cfg.inlet == "plug":
        v[water, 2] = cfg.u_mean
    else:  # the developed flow, the pressure falling from p_out + drop to p_out
        v[water, 2] = exact_velocity(cfg, np.hypot(x[water, 0], x[water, 1]))
        rho[water] = eos.density(eos.p_b + cfg.gradient * (L - x[water, 2]))
    m = rho * np.concatenate([vol, np.full(n_spare, s**3), wall_vol])
    particles = Particles.create(
        x=jnp.asarray(x, dtype), v=jnp.asarray(v, dtype), rho=jnp.asarray(rho, dtype),
        e=0.0, m=jnp.asarray(m, dtype), h=h, mobile=kind == FLUID, kind=kind,
    )  # fmt: skip
    walls = Walls(surfaces=(Pipe(radius=R, axis=2, no_slip=True),), dynamic=True, extrapolate=True)
    scene = Scene(
        dim=3, kernel=kern, eos=eos, density=cfg.density, h_mode="constant", energy=False,
        viscosity=False, laminar=True, cfl=cfg.cfl, walls=walls, openings=openings,
        delta_sph=cfg.delta is not None,
    )  # fmt: skip
    scene = dataclasses.replace(scene, native=compiled_pairs.covers(None, scene))
    zpad = depth + 2 * reach
    search = nb.GridNeighbours(
        lo=(-pad, -pad, -zpad), hi=(pad, pad, L + zpad), r_cutoff=reach_cut, skin=skin,
        native=compiled_pairs.resolve(None),
    )  # fmt: skip
    search = nb.choose(search, cfg.search, park_rows=True)  # spare slots wait outside the box
    params = Params(
        alpha=jnp.asarray(0.0, dtype), beta=jnp.asarray(0.0, dtype),
        nu=jnp.asarray(cfg.nu, dtype), delta=jnp.asarray(cfg.delta or 0.0, dtype),
    )  # fmt: skip
    return scene, particles, params, search


def sample(cfg: Poiseuille, fr: dict) -> dict:
    """What ``measure`` needs of a frame: the window's fluid particles' r, u_z, z, p, rho,
    the window's mass flux sum m v_z / (pi R^2 (z1 - z0)), and its -dp/dz (a least-squares
    line through the particles' pressures)."""
    lo, hi = cfg.measured
    z = fr["x"][:, 2]
    w = (fr["kind"] == FLUID) & (z >= lo) & (z < hi)
    x = fr["x"][w]
    flux = np.sum(fr["m"][w] * fr["v"][w, 2]) / (math.pi * cfg.radius**2 * (hi - lo))
    p = fr["p"][w]
    slope = np.polyfit(x[:, 2], p, 1)[0] if len(p) > 2 else float("nan")
    return {
        "t": fr["t"], "r": np.hypot(x[:, 0], x[:, 1]), "u": fr["v"][w, 2], "z": x[:, 2],
        "p": p, "rho": fr["rho"][w], "flux": float(flux), "gradient": float(-slope),
    }  # fmt: skip


def measure(cfg: Poiseuille, samples: list[dict]) -> dict:
    """The developed flow in the window, pooled over ``samples`` (``sample`` of frames).

    * The profile: the mean axial velocity in rings half a spacing wide, against the exact
      profile's mean over the same particles, for the measured mean velocity U_w = G / rho
      (and for the inlet's U); ``profile_l2`` is the area-weighted L2 error of the rings'
      means over the exact one's norm.  ``scatter`` is the particles' rms deviation from
      their ring's mean, over 2 U (the noise, not an error of the mean).
    * The pressure gradient: a least-squares line through the particles' pressures against
      z, against the exact 8 nu G / R^2 (G the mass flux measured in the window), and
      against 8 nu rho0 U / R^2.  ``gradient_error_sem``: the standard error of the mean
      gradient over the exact one, from the means of 5 blocks of consecutive samples.
    """
    r, u, z, p, rho = (np.concatenate([s[k] for s in samples]) for k in ("r", "u", "z", "p", "rho"))
    flux = float(np.mean([s["flux"] for s in samples]))  # G = rho U through the window
    lo, hi = cfg.measured
    u_w = flux / float(np.mean(rho))
    edges = np.arange(0.0, cfg.radius + 1e-9, 0.5 * cfg.spacing)
    band = np.clip(np.digitize(r, edges) - 1, 0, len(edges) - 2)
    nb_ = len(edges) - 1
    counts = np.maximum(np.bincount(band, minlength=nb_), 1)
    u_ring = np.bincount(band, u, nb_) / counts
    ring_area = np.pi * (edges[1:] ** 2 - edges[:-1] ** 2)
    present = np.bincount(band, minlength=nb_) > 0

    def l2(u_ref):
        ue = np.bincount(band, exact_velocity(cfg, np.minimum(r, cfg.radius), u_ref), nb_) / counts
        a = ring_area[present]
        err = np.sqrt(np.sum(a * (u_ring - ue)[present] ** 2) / np.sum(a * ue[present] ** 2))
        return float(err), ue

    err, ue = l2(u_w)
    slope, _ = np.polyfit(z, p, 1)
    exact_flux = 8 * cfg.nu * flux / cfg.radius**2
    # the mean's uncertainty: the spread of the means of 5 blocks of consecutive samples
    # (the samples are correlated over the acoustic period, single ones are not independent)
    each = np.asarray([s["gradient"] for s in samples])
    blocks = [b.mean() for b in np.array_split(each, 5) if len(b)]
    sem = float(np.std(blocks, ddof=1) / np.sqrt(len(blocks))) if len(blocks) > 1 else float("nan")
    return {
        "window": [lo, hi],
        "profile_l2": err,
        "profile_l2_inlet_u": l2(cfg.u_mean)[0],
        "scatter": float(np.sqrt(np.mean((u - u_ring[band]) ** 2)) / (2 * cfg.u_mean)),
        "u_window": u_w,
        "rho_window": float(np.mean(rho)),
        "mass_flux": flux,
        "gradient": float(-slope),
        "gradient_exact": exact_flux,
        "gradient_error": float(-slope / exact_flux - 1),
        "gradient_error_sem": sem / exact_flux,
        "gradient_exact_inlet": cfg.gradient,
        "gradient_error_inlet": float(-slope / cfg.gradient - 1),
        "profile": {
            "r": (0.5 * (edges[1:] + edges[:-1]))[present].tolist(),
            "u": u_ring[present].tolist(),
            "u_exact": ue[present].tolist(),
        },
        "samples": int(len(u)),
    }


def run(cfg: Poiseuille = Poiseuille(), *, out=None, progress=None) -> dict:
    """Run the pipe to ``t_end`` (units of R^2 / nu); the developed flow's measures, averaged
    over the ``samples`` taken in the last ``average`` of the run (evenly in time)."""
    t0 = time.perf_counter()
    scene, p, params, search = build(cfg)
    t_end = cfg.t_end * cfg.time_scale
    every = max(1, round(cfg.samples / (cfg.frames - 1)))  # a kept frame per this many
    taken: list[dict] = []
    frames: list[dict] = []
    history = []

    def on_frame(fr: dict, _state: dict) -> None:
        s = sample(cfg, fr)
        history.append({"t": s["t"], "u_window": s["flux"] / float(np.mean(s["rho"])),
                        "u_max": float(np.max(s["u"])), "gradient": s["gradient"]})  # fmt: skip
        if fr["t"] >= t_end * (1 - cfg.average) - 1e-12:
            taken.append(s)
        if len(history) % every == 1 or every == 1 or fr["t"] >= t_end * (1 - 1e-12):
            frames.append(fr)

    # chunks short enough to take a sample about every t_end / samples (a sample is taken
    # at the first chunk end past it; the CFL step is about 0.3 h / c)
    dt = cfg.cfl * cfg.eta * cfg.spacing / scene.eos.c0
    chunk = int(np.clip(0.5 * t_end / cfg.samples / dt, 1, 20))
    res = integrate.run(
        scene, p, params, t_end=t_end, search=search, progress=progress, keep_frames=False,
        frame_dt=t_end / cfg.samples, on_frame=on_frame, chunk=chunk,
    )  # fmt: skip
    summary = {
        "n_particles": p.n,
        "n_fluid": int(np.sum(np.asarray(p.kind) == FLUID)),
        **res.speed(p.n),
        **measure(cfg, taken),
        "samples_averaged": len(taken),
        "spawned": res.spawned,
        "removed": res.removed,
        "crossed": res.crossed,
        "history": history,
        "config": dataclasses.asdict(cfg),
        "total_s": time.perf_counter() - t0,
    }
    if out is not None:
        summary["files"] = {
            "hdf5": str(io.write_frames(out, "poiseuille", frames, meta=summary)),
            "figure": str(plot.poiseuille_figure(out, [(f"n = {cfg.n}", cfg, summary)])),
        }
    return summary | {"final": frames[-1]}
