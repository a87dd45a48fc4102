"""The seed paper's 3D shock tube: the Liu & Liu Riemann problem along a pipe with walls.

Layout (z is the pipe axis, the diaphragm at z = 0, the pipe z in [-0.6, 0.6]):

* fluid particles on face-centred-cubic lattices, all of one mass; the left lattice has 4x
  the number density of the right one (the 4:1 density ratio of the 1D problem), so the
  spacing ratio is 4^(1/3) in 3D.  (A literal 4:1 spacing ratio with equal masses would be
  a 64:1 density ratio.)  In each lattice plane the points nearest the axis are fluid, as
  many as fill the disc pi R^2 at one per s^3 (s = (m / rho)^(1/3), the local spacing), so
  the fluid's volume ends at the wall surface r = R and its mean density is the given one;
* beyond each end, a layer of fixed fluid particles in the initial state (as the 1D
  ``ends="fixed"``), as deep as the kernel support, so the ends neither expand nor leak;
* wall particles (for ``lj``, ``dynamic`` and ``adami``, the generalised wall of Adami et
  al. 2012, ``Walls.extrapolate``): the next lattice points outwards, as thick as the
  kernel support for ``dynamic`` and ``adami`` and two spacings for ``lj`` alone; ``ghost``
  mirrors the fluid across r = R and needs no wall particles (and reflects particles that
  cross r = R, counting them).  With every treatment the end planes z = +-L reflect
  particles back into the pipe (the fixed end layers alone let them through at the wall).

``run`` integrates to t = 0.2 and measures L1 errors against the exact 1D solution on
|z| <= 0.4, for all fluid particles and for the core r < R / 2, and the velocity plateau
between contact and shock against the exact u*.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from .. import exact, integrate, kernels, native
from .. import neighbours as nb
from ..boundaries import FLUID, WALL, Pipe, Plane, Walls
from ..eos import IdealGas
from ..scene import Scene
from ..state import Params, Particles
from . import shock_tube as st
from .common import pipe_lattice

__all__ = [
    "PipeShockTube",
    "BOUNDARIES",
    "build",
    "run",
    "from_dict",
    "reference_1d",
    "core_mask",
    "frame_fields",
]

BOUNDARIES = ("ghost", "dynamic", "adami", "lj", "lj+ghost", "lj+dynamic")
WALL_LATTICES = ("sides", "fine")


@dataclass(frozen=True)
class PipeShockTube:
    """The pipe shock tube and the scheme that solves it.

    Parameters
    ----------
    boundary : wall treatment, one of ``BOUNDARIES`` (``+`` combines two).
    n_fluid : the number of moving fluid particles aimed at (the lattice spacing follows);
        ``scale`` multiplies it.
    radius : pipe radius R (diameter 2R).
    left, right, gamma, length, t_end, window : the problem (as ``ShockTube``).
    kernel, eta, alpha, beta, eps, cfl : the scheme; h = eta (m / rho)^(1/3), adaptive.
    wall_d, wall_r0 : eq. (12) strength D and range r0 (r0 in units of the left spacing).
    backstop : True: particles that cross the end planes (and, with ghost walls, r = R) in
        a step are put back by specular reflection and counted (``reflections``); False:
        nothing puts them back, so ``leaked`` counts what the wall model let out; None
        (the default): on with ghost walls, which need it (their mirror force vanishes as
        a particle reaches its own image), off with the others.  Either way ``crossed``
        counts the particles that went beyond a wall surface before any backstop acted: a
        wall model holds with ``crossed`` 0.
    skin : neighbour-list skin in units of the largest h.
    wall_lattice : where the generalised wall's (``adami``) particles sit: ``"fine"``
        (the default), the left's (finer) lattice along the whole pipe, each wall particle
        of its side's density (mass rho s_L^3), so that the left gas streaming past the
        diaphragm meets no gaps wider than its own spacing; ``"sides"``, each side's own
        lattice continued outwards (the right's gaps let 40 of 4 956 particles of the left
        gas beyond r = R at scale 0.1).  With ``adami`` the ends are closed by plates of
        wall particles on the same lattice, instead of fixed fluid layers.
    native : jsph's compiled neighbour search (``GridNeighbours(native=True)``: the same
        lists, a rebuild about 15x faster) and compiled pair sums (``Scene.native``: every
        wall model's terms, LJ's eq. 12 and the generalised walls' extrapolation
        included).  None (the default): both wherever they build here (a C++ compiler
        present), XLA's otherwise.
    """

    boundary: str = "adami"
    n_fluid: int = 50_000
    scale: float = 1.0
    radius: float = 0.02
    left: tuple[float, float, float] = (1.0, 0.0, 1.0)
    right: tuple[float, float, float] = (0.25, 0.0, 0.1795)
    gamma: float = 1.4
    length: float = 0.6
    t_end: float = 0.2
    window: tuple[float, float] = (-0.4, 0.4)
    kernel: str = "cubic"
    eta: float = 1.2
    alpha: float = 1.0
    beta: float = 1.0
    eps: float = 0.1
    cfl: float = 0.3
    wall_d: float = 1.0
    wall_r0: float = 1.0
    skin: float = 0.75
    dtype: str = "float64"
    native: bool | None = None
    search: str = "grid"  # 2D/3D neighbour search: "grid" (jsph's) or "jax-md"
    backstop: bool | None = None
    wall_lattice: str = "fine"

    def reference(self) -> st.ShockTube:
        """The 1D Riemann problem of this tube, on the same window (for exact profiles)."""
        return st.ShockTube(left=self.left, right=self.right, gamma=self.gamma, window=self.window)

    def core_mask(self, x) -> np.ndarray:
        """``core_mask``: the particles with r < R / 2."""
        return core_mask(self, x)

    def frame_fields(self, fr: dict) -> dict:
        """rho, v (axial), p, e of a frame (``frame_fields``)."""
        return frame_fields(fr)

    def replace(self, **changes) -> PipeShockTube:
        return dataclasses.replace(self, **changes)

    def validate(self) -> None:
        """Reject bad input with a message naming the field and value (before compiling)."""
        nb.check_search(self.search)
        if self.boundary not in BOUNDARIES:
            raise ValueError(f"boundary must be one of {BOUNDARIES}, got {self.boundary!r}")
        st.ShockTube(left=self.left, right=self.right, gamma=self.gamma).validate()
        for name in ("radius", "length", "t_end", "scale", "eta", "wall_r0"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {name}={getattr(self, name)}")
        for name in ("alpha", "beta", "eps", "wall_d", "skin"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {name}={getattr(self, name)}")
        if not 0 < self.cfl <= 1:
            raise ValueError(f"cfl must be in (0, 1], got cfl={self.cfl}")
        if self.n_fluid * self.scale < 100:
            raise ValueError(
                f"n_fluid x scale must be at least 100, got {self.n_fluid * self.scale:g}"
            )
        kernels.get(self.kernel)
        if self.wall_lattice not in WALL_LATTICES:
            raise ValueError(
                f"wall_lattice must be one of {WALL_LATTICES}, got {self.wall_lattice!r}"
            )
        if self.dtype not in ("float32", "float64"):
            raise ValueError(f"dtype must be float32 or float64, got {self.dtype!r}")
        s_r = self.spacings()[1]
        if self.radius < 2 * s_r:
            raise ValueError(
                f"radius={self.radius} holds under two right-hand spacings ({s_r:.3g}): "
                "raise the particle count or the radius"
            )
        if not -self.length < self.window[0] < self.window[1] < self.length:
            raise ValueError(f"window must lie inside the pipe, got {self.window}")

    def spacings(self) -> tuple[float, float]:
        """(s_L, s_R): the cube root of the volume per particle on each side."""
        n = self.n_fluid * self.scale
        ratio = self.left[0] / self.right[0]  # number-density ratio (equal masses)
        vol = self.length * math.pi * self.radius**2
        v_l = vol * (1 + 1 / ratio) / n
        return v_l ** (1 / 3), (v_l * ratio) ** (1 / 3)

    def to_1d(self) -> st.ShockTube:
        """The 1D problem at the same axial resolution and scheme (spacing s_L, s_R)."""
        s_l, _ = self.spacings()
        nl = round(self.length / s_l)
        return st.ShockTube(
            left=self.left,
            right=self.right,
            gamma=self.gamma,
            length=self.length,
            t_end=self.t_end,
            window=self.window,
            n_left=nl,
            kernel=self.kernel,
            h=None,
            eta=self.eta,
            alpha=self.alpha,
            beta=self.beta,
            eps=self.eps,
            dt=None,
            cfl=self.cfl,
            ends="fixed",
            dtype=self.dtype,
            native=False if self.native is False else None,  # XLA's path stays XLA's
        )

    @property
    def backstop_on(self) -> bool:
        """Whether the backstop acts (``backstop``, or by default with ghost walls only)."""
        return "ghost" in self.treatments if self.backstop is None else self.backstop

    @property
    def treatments(self) -> set[str]:
        return set(self.boundary.split("+"))


def build(cfg: PipeShockTube):
    """The Scene, Particles, Params and neighbour search of a pipe shock tube."""
    cfg.validate()
    dtype = jnp.float64 if cfg.dtype == "float64" else jnp.float32
    kern = kernels.get(cfg.kernel)
    s_l, s_r = cfg.spacings()
    (rl, _, pl), (rr, _, pr) = cfg.left, cfg.right
    h_l, h_r = cfg.eta * s_l, cfg.eta * s_r
    supp = kern.support * max(h_l, h_r)  # the largest interaction radius at t = 0
    R, L = cfg.radius, cfg.length
    tr = cfg.treatments
    layered = bool(tr & {"dynamic", "adami"})  # wall layers as deep as the kernel support
    thick = kern.support * 1.05 if layered else 2.0  # in h, or in spacings
    groups = []  # (points, rho, e, h, mobile, kind, mass)
    a_l, a_r = s_l * 4 ** (1 / 3), s_r * 4 ** (1 / 3)
    z_l, z_r = -a_l / 4, a_r / 4  # lattice planes a quarter cube off the diaphragm
    # the generalised wall: on the finest fluid lattice (the left's) along the whole pipe,
    # and closing the ends too (else fixed fluid); the other walls continue each side's
    fine = "adami" in tr and cfg.wall_lattice == "fine"
    ends = "adami" in tr

    def add(z0, z1, s, rho, p_gas, h, mobile, origin_z):
        depth = thick * (h if layered else s) if layered or "lj" in tr else 0.0
        fluid, wall = pipe_lattice(z0, z1, s, R, depth, origin_z)
        sw, inner = s, fluid  # the walls' lattice spacing, and its points inside r = R
        if fine and s != s_l:
            sw = s_l
            inner, wall = pipe_lattice(z0, z1, sw, R, depth, z_l)
        e = p_gas / ((cfg.gamma - 1) * rho)
        # wall particles of this side's density and h on the walls' lattice: mass rho sw^3
        w = (rho, e, h, False, WALL, rho * sw**3)
        if not mobile and ends:  # an end plate: the wall model across the disc as well
            groups.append((inner, *w))
        else:
            groups.append((fluid, rho, e, h, mobile, FLUID, rho * s**3))
        if depth > 0:
            groups.append((wall, *w))

    cap_l, cap_r = kern.support * h_l * 1.1, kern.support * h_r * 1.1
    add(-L, 0.0, s_l, rl, pl, h_l, True, z_l)
    add(0.0, L, s_r, rr, pr, h_r, True, z_r)
    add(-L - cap_l, -L, s_l, rl, pl, h_l, False, z_l)
    add(L, L + cap_r, s_r, rr, pr, h_r, False, z_r)
    # order: fluid (mobile, then fixed ends), then walls
    groups.sort(key=lambda g: (g[5], not g[4]))
    x = np.concatenate([g[0] for g in groups])

    def per(i):
        return np.concatenate([np.full(len(g[0]), g[i]) for g in groups])

    rho, e, h, mobile, kind, mass = per(1), per(2), per(3), per(4).astype(bool), per(5), per(6)
    particles = Particles.create(
        x=jnp.asarray(x, dtype),
        v=jnp.zeros(x.shape, dtype),
        rho=jnp.asarray(rho, dtype),
        e=jnp.asarray(e, dtype),
        m=jnp.asarray(mass, dtype),
        h=jnp.asarray(h, dtype),
        mobile=mobile,
        kind=kind,
    )
    skin = cfg.skin * max(h_l, h_r)
    # headroom for h growing where the gas expands, and (LJ walls alone) where the
    # truncated kernel leaves the near-wall density deficient
    r_cut = supp * (1.3 if layered or "ghost" in tr else 2.0)
    search_reach = r_cut + skin
    walls = None
    # the end planes reflect (the fixed end layers alone let particles through at the
    # wall); the pipe wall itself reflects only with ghost walls
    surfaces = (
        Pipe(radius=R, axis=2),
        Plane(axis=2, position=-L, side=1),
        Plane(axis=2, position=L, side=-1),
    )
    ghost = "ghost" in tr
    if ghost:
        near = (R - np.hypot(x[:, 0], x[:, 1]) < search_reach) & (kind == FLUID)
        cap = int(near.sum() * 1.25) + 64
    walls = Walls(
        surfaces=surfaces,
        lj="lj" in tr,
        dynamic=layered,
        extrapolate="adami" in tr,
        ghost=ghost,
        ghost_capacity=cap if ghost else 0,
        ghost_reach=search_reach if ghost else 0.0,
        reflect=((0, 1, 2) if ghost else (1, 2)) if cfg.backstop_on else (),
    )
    scene = Scene(
        dim=3,
        kernel=kern,
        eos=IdealGas(gamma=cfg.gamma),
        density="summation",
        h_mode="adaptive",
        eta=cfg.eta,
        energy=True,
        viscosity=True,
        dt=None,
        cfl=cfg.cfl,
        walls=walls,
    )
    # the compiled search wherever it builds (auto) or asked for; the compiled sums with it
    # where they cover the scene (auto), or asked for: then what they lack is refused by name
    compiled = native.resolve(cfg.native)
    scene = dataclasses.replace(scene, native=native.covers(cfg.native, scene))
    once = scene.native  # the compiled sums evaluate each pair once (GridNeighbours.mirror)
    pad = R + 2 * search_reach + 2 * supp
    zpad = L + max(cap_l, cap_r) + 2 * search_reach
    search = nb.GridNeighbours(
        lo=(-pad, -pad, -zpad), hi=(pad, pad, zpad), r_cutoff=r_cut, skin=skin,
        native=compiled, mirror=once,
    )  # fmt: skip
    search = nb.choose(search, cfg.search)

    def c(v):
        return jnp.asarray(v, dtype)

    params = Params(
        alpha=c(cfg.alpha),
        beta=c(cfg.beta),
        eps=c(cfg.eps),
        wall_d=c(cfg.wall_d),
        wall_r0=c(cfg.wall_r0 * s_l),
    )
    return scene, particles, params, search


def from_dict(config: dict) -> PipeShockTube:
    """The ``PipeShockTube`` of a stored configuration (``dataclasses.asdict``, via JSON)."""
    return st.from_dict(config, PipeShockTube)


def core_mask(cfg: PipeShockTube, x) -> np.ndarray:
    """Particles inside the imaginary pipe of half the diameter (r < R / 2)."""
    x = np.asarray(x)
    return np.hypot(x[:, 0], x[:, 1]) < cfg.radius / 2


def frame_fields(fr: dict) -> dict:
    """rho, v (the axial component), p, e of a frame."""
    return {"rho": fr["rho"], "v": fr["v"][:, 2], "p": fr["p"], "e": fr["e"]}


def errors(cfg: PipeShockTube, fr: dict) -> dict:
    """L1 on the window (all fluid and core), and the velocity plateau against u*."""
    ref = cfg.reference()
    z = fr["x"][:, 2]
    mob = fr["mobile"] & (fr["kind"] == FLUID)
    core = mob & core_mask(cfg, fr["x"])
    got = frame_fields(fr)
    out = {}
    for name, sel in (("l1_all", mob), ("l1_core", core)):
        l1 = st.window_l1(ref, z, sel, got, fr["t"])
        out[name] = {k: float(v) for k, v in l1.items()}
    star = exact.star_state(cfg.left, cfg.right, cfg.gamma)
    rho_r, u_r = cfg.right[0], cfg.right[1]
    s_shock = (star.rho_r * star.u - rho_r * u_r) / (star.rho_r - rho_r)  # Rankine-Hugoniot
    zc, zs = star.u * fr["t"], s_shock * fr["t"]
    a, b = zc + 0.2 * (zs - zc), zs - 0.2 * (zs - zc)
    band = core & (z >= a) & (z <= b)
    u_mean = float(np.mean(fr["v"][band, 2])) if band.any() else None
    out["plateau"] = {
        "u_star": star.u,
        "u_core_mean": u_mean,
        "rel_error": None if u_mean is None else abs(u_mean - star.u) / abs(star.u),
        "z_range": [a, b],
        "n": int(band.sum()),
    }
    return out


def reference_1d(cfg: PipeShockTube) -> dict:
    """L1 of the 1D run at the same axial resolution and scheme."""
    res = st.run(cfg.to_1d())
    return {"l1": res["l1"], "n_left": cfg.to_1d().counts()[0], "steps": res["steps"]}


def run(
    cfg: PipeShockTube = PipeShockTube(),
    *,
    out=None,
    progress=None,
    frames: int = 11,
    chunk: int = 10,
    with_1d: bool = True,
    restart: dict | None = None,
) -> dict:
    """Run the pipe shock tube and measure it (see the module docstring).

    With ``out``, frames go to ``out/pipe_shock_tube.h5`` as they are taken, with the raw
    state of each; ``restart`` (``io.read_state`` of such a file) continues that state to
    ``cfg.t_end``, its frames appended to the same file when ``out`` is its folder.

    Returns a dict with ``n_particles``, ``n_boundary``, ``n_ghost_slots``, ``steps``,
    ``compile_s``, ``wall_s``, ``s_per_step``, ``particle_steps_per_s``, ``leaked``,
    ``l1_core``, ``l1_all``, ``plateau``, ``rebuilds``, ``reallocations`` and, with
    ``with_1d``, ``l1_1d`` with the core-to-1D ratios; the final frame under ``"final"``.
    """
    t0 = time.perf_counter()
    cfg.validate()
    exact.star_state(cfg.left, cfg.right, cfg.gamma)
    scene, particles, params, search = build(cfg)
    writer = None
    if out is not None:
        from .. import io, plot

        path = Path(out) / "pipe_shock_tube.h5"
        writer = io.FrameWriter.for_run(path, config=dataclasses.asdict(cfg), restart=restart)
    try:
        res = integrate.run(
            scene,
            particles,
            params,
            t_end=cfg.t_end,
            search=search,
            chunk=chunk,
            progress=progress,
            keep_frames=True,
            frame_dt=cfg.t_end / max(frames - 1, 1),
            on_frame=writer.append if writer is not None else None,
            resume=restart,
        )
    except integrate.SimulationError as err:
        if writer is not None and err.frames:  # a picture of where it stood
            last = err.frames[-1]
            stopped = {"leaked": err.leaked, **errors(cfg, last)}
            fig = plot.pipe_figure(out, cfg, last, stopped)
            err.args = (
                f"{err}; {err.leaked} particles had leaked by then; frames to "
                f"t={last['t']:.4g} in {writer.path}, figure {fig}",
            )
        raise
    final = res.frames[-1]
    kind, mob = final["kind"], final["mobile"]
    n_mob = int(mob.sum())
    summary = {
        "boundary": cfg.boundary,
        "n_particles": int(np.sum(kind == FLUID)),
        "n_mobile": n_mob,
        "n_boundary": int(np.sum(kind == WALL)),
        "n_ghost_slots": scene.walls.n_ghost,
        "spacing": list(cfg.spacings()),
        "steps": res.steps,
        "t_end": final["t"],
        "compile_s": res.compile_s,
        "wall_s": res.wall_s,
        "s_per_step": res.wall_s / max(res.steps, 1),
        "particle_steps_per_s": n_mob * res.steps / max(res.wall_s, 1e-12),
        "leaked": res.leaked,
        "crossed": res.crossed,
        "reflections": res.reflections,
        "backstop": cfg.backstop_on,
        "rebuilds": res.rebuilds,
        "reallocations": res.reallocations,
        "dtype": cfg.dtype,
        # where the pair sums ran (the search: native_search)
        "backend": res.backend,
        "native_search": getattr(search, "native", False),
        "search": res.search,
        "native_sums": scene.native,
        **errors(cfg, final),
        "config": dataclasses.asdict(cfg),
    }
    if with_1d:
        ref = reference_1d(cfg)
        summary["l1_1d"] = ref["l1"]
        summary["n_1d_left"] = ref["n_left"]
        summary["core_over_1d"] = {k: summary["l1_core"][k] / ref["l1"][k] for k in st.FIELDS}
    summary["total_s"] = time.perf_counter() - t0
    summary["final"] = final
    if out is not None:
        summary["files"] = {
            "hdf5": str(writer.finish(summary)),
            "figure": str(plot.pipe_figure(out, cfg, final, summary)),
        }
    return summary
