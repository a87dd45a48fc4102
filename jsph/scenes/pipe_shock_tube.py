"""The seed paper's 3D shock tube: the Liu & Liu Riemann problem along a pipe with walls.

Layout (z is the pipe axis, the diaphragm at z = 0, the pipe z in [-0.6, 0.6]):

* fluid particles on three rings about the axis next to the wall, and inside them a
  face-centred-cubic core (``layout="cored"``, the default).  The rings
  (``common.ring_lattice``): R a whole number of ring spacings on each side, the last fluid
  ring half a spacing inside r = R and the wall's first ring half a spacing outside it, so
  the wall surface is smooth and exactly at R.  The core (``common.pipe_lattice``) fills
  the disc inside the rings at their number density; it has the lattice's symmetry that
  rings lack near the axis, so gas at rest there stays at rest.  The left has 4x the number
  density of the right (the 4:1 density ratio of the 1D problem: a_R / a_L near 4^(1/3),
  the planes spaced to make up the rest), each particle's mass its point's volume times
  rho, matched so that the summation density at the start is the prescribed one
  (``common.matched_masses``).  ``layout="rings"`` lays rings all the way in;
  ``layout="fcc"`` lays face-centred-cubic lattices cut at r = R, all of one mass: in each
  plane the points nearest the axis are fluid, as many as fill the disc pi R^2 at one per
  s^3, so the fluid's volume ends at r = R and its mean density is the given one;
* beyond each end, as deep as the kernel support, a layer of fixed fluid particles in the
  initial state (as the 1D ``ends="fixed"``), or with ``adami`` and ``lj`` alone a plate of
  the wall's own particles;
* wall particles (for ``lj``, ``dynamic`` and ``adami``, the generalised wall of Adami et
  al. 2012, ``Walls.extrapolate``): the next lattice points (rings) outwards, as thick as the
  kernel support for ``dynamic`` and ``adami`` and two spacings for ``lj`` alone; with
  ``adami`` and any ``lj`` on the left's (finer) lattice along the whole pipe
  (``wall_lattice``); ``ghost`` mirrors the fluid across r = R and needs no wall particles
  (and reflects particles that cross r = R, counting them).  With the backstop on, the end
  planes z = +-L reflect particles back into the pipe (fixed end layers alone let them
  through).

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
from .common import matched_masses, pipe_lattice, ring_lattice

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
LAYOUTS = ("cored", "rings", "fcc")
OUTER_RINGS = 3  # the "cored" layout's rings: deeper than the wall's kernel reaches (2.4 s)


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
    wall_lattice : where the particles of the generalised (``adami``) and LJ walls sit:
        ``"fine"`` (the default), the left's (finer) lattice along the whole pipe, each
        wall particle of its side's density (mass rho s_L^3), so that the left gas
        streaming past the diaphragm meets no gaps wider than its own spacing; ``"sides"``,
        each side's own lattice continued outwards (the right's gaps let 40 of 4 956
        particles of the left gas beyond r = R at scale 0.1 with ``adami``; with ``lj``,
        230 by t = 0.012, and the run stopped).  With ``adami`` and ``lj`` alone the ends
        are closed by plates of wall particles on the same lattice, instead of fixed fluid
        layers (through which LJ-walled gas at rest streamed with the backstop off: 27 of
        3 000 particles by t = 0.1).
    layout : ``"cored"`` (the default): the ``"rings"`` layout's three outer rings
        (``OUTER_RINGS``) with an FCC core inside them at the rings' number density, its
        planes a quarter cube off the diaphragm and the ends (rings throughout where the
        core would be under two spacings across: both sides at scale 0.1, the right below
        the default size).  Against ``"rings"`` at the default size with generalised
        walls, the core's L1 against the 1D run's falls from 1.47, 0.98, 1.56, 0.81x (rho,
        v, p, e) to 1.09, 0.67, 1.22, 0.74x, and nothing crosses r = R with either; where
        the core's cut edge meets the first ring the matched masses stand at 0.36-1.52 of
        the lattice's, which costs time steps (729 against 598).  The end layers are rings
        throughout.  ``"rings"``: each side on rings about the axis (``common.ring_lattice``:
        R a whole number of radial spacings, the wall surface r = R between the last
        fluid ring and the first wall ring, each particle's mass its point's volume times
        rho); the left's rings R / k_L apart with planes as far apart,
        the right's R / k_R with k_R = k_L / 4^(1/3) rounded and planes spaced for the 4:1
        number-density ratio (``ring_spacings``).  ``"fcc"``: face-centred-cubic lattices
        cut at r = R, all particles of one mass (``common.pipe_lattice``); the cut leaves
        the wall's inner surface rough at the scale of a spacing, and outer-ring gas at rest
        settles into its hollows (859 of 50 068 beyond r = R by t = 0.2 at the default size
        with generalised walls).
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
    layout: str = "cored"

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
        if self.layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {LAYOUTS}, got {self.layout!r}")
        if self.wall_lattice not in WALL_LATTICES:
            raise ValueError(
                f"wall_lattice must be one of {WALL_LATTICES}, got {self.wall_lattice!r}"
            )
        if self.dtype not in ("float32", "float64"):
            raise ValueError(f"dtype must be float32 or float64, got {self.dtype!r}")
        s_r = self.fcc_spacings()[1]
        if self.radius < 2 * s_r:
            raise ValueError(
                f"radius={self.radius} holds under two right-hand spacings ({s_r:.3g}): "
                "raise the particle count or the radius"
            )
        if not -self.length < self.window[0] < self.window[1] < self.length:
            raise ValueError(f"window must lie inside the pipe, got {self.window}")

    def spacings(self) -> tuple[float, float]:
        """(s_L, s_R): the cube root of the volume per particle on each side, of the layout."""
        if self.layout == "fcc":
            return self.fcc_spacings()
        (a_l, z_l), (a_r, z_r) = self.ring_spacings()
        return (a_l * a_l * z_l) ** (1 / 3), (a_r * a_r * z_r) ** (1 / 3)

    def ring_spacings(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """((a_L, z_L), (a_R, z_R)): the ring layout's radial (and arc) spacing and its
        planes' axial spacing on each side.

        a_L = R / k_L with k_L the whole number nearest R / s_L (``fcc_spacings``), planes
        as far apart (rounded so that whole planes fill the length); a_R = R / k_R with k_R
        nearest k_L / ratio^(1/3) (ratio = rho_L / rho_R), and z_R such that a_R^2 z_R =
        ratio a_L^2 z_L: the sides' number densities stand in the density ratio, as with
        equal masses, though k_R is a whole number.
        """
        s_l, _ = self.fcc_spacings()
        R, L = self.radius, self.length
        ratio = self.left[0] / self.right[0]
        k_l = max(round(R / s_l), 2)
        k_r = max(round(k_l / ratio ** (1 / 3)), 2)
        a_l, a_r = R / k_l, R / k_r
        z_l = L / max(round(L / a_l), 1)
        z_r = ratio * a_l * a_l * z_l / (a_r * a_r)
        z_r = L / max(round(L / z_r), 1)
        return (a_l, z_l), (a_r, z_r)

    def fcc_spacings(self) -> tuple[float, float]:
        """(s_L, s_R) of the FCC layout: the cube root of the volume per particle that puts
        ``n_fluid`` x ``scale`` particles in the pipe at the density ratio."""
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
    groups = []  # (points, rho, e, h, mobile, kind, mass): scalars or one per point
    # the generalised wall: on the finest fluid lattice (the left's) along the whole pipe,
    # and closing the ends too (else fixed fluid); the other walls continue each side's
    fine = bool(tr & {"adami", "lj"}) and cfg.wall_lattice == "fine"
    ends = "adami" in tr or tr == {"lj"}
    cap_l, cap_r = kern.support * h_l * 1.1, kern.support * h_r * 1.1
    if cfg.layout == "fcc":
        a_l, a_r = s_l * 4 ** (1 / 3), s_r * 4 ** (1 / 3)
        z_l, z_r = -a_l / 4, a_r / 4  # lattice planes a quarter cube off the diaphragm

        def lattice(z0, z1, s, depth, origin_z):
            fluid, wall = pipe_lattice(z0, z1, s, R, depth, origin_z)
            return fluid, wall, np.full(len(fluid), s**3), np.full(len(wall), s**3)

        sides = {  # side: (its spacing, its lattice of (z0, z1, wall depth))
            "l": (s_l, lambda z0, z1, d: lattice(z0, z1, s_l, d, z_l)),
            "r": (s_r, lambda z0, z1, d: lattice(z0, z1, s_r, d, z_r)),
        }
        spans = {"l": (-L - cap_l, -L), "r": (L, L + cap_r)}
    else:
        (ra_l, rz_l), (ra_r, rz_r) = cfg.ring_spacings()

        cored = cfg.layout == "cored"

        def rings(a, az, side):
            def lay(z0, z1, d):
                fluid, wall, vf, vw = ring_lattice(z0, z1, a, R, d, s_z=az, spread_axis=True)
                k_c = round(R / a) - OUTER_RINGS  # the core's radius, in ring spacings
                if not cored or k_c < 2 or z0 < -L or z1 > L:
                    # (a core under two spacings across is not a lattice; the end layers stay
                    # rings: an FCC core continued beyond the end leaves hollows by its cut
                    # edge at the end plane that gas at rest settles into, 2-10 particles
                    # beyond it by t = 0.2 in the default pipe at rest)
                    return fluid, wall, vf, vw
                r_c = k_c * a
                # inside the outer rings an FCC core of the rings' number density, its planes
                # a quarter cube off the diaphragm and off the ends: stretched along z by f
                # (within 0.2 % of 1 at the default size) so that L is a whole number of its
                # planes' spacings.  The left's plane at -a_c / 4 is the one that follows the
                # right's at +a_c / 4 in the lattice's ABAB stacking: of equal spacings the
                # two sides are one lattice
                keep = np.hypot(fluid[:, 0], fluid[:, 1]) > r_c
                s_c = (a * a * az) ** (1 / 3)
                a_c = s_c * 4 ** (1 / 3)
                f = L / (max(round(2 * L / a_c), 1) * a_c / 2)
                origin = a_c / 4 if side > 0 else -3 * a_c / 4
                core = pipe_lattice(z0 / f, z1 / f, s_c, r_c, 0.0, origin)[0]
                core[:, 2] *= f
                fluid = np.concatenate([core, fluid[keep]])
                vf = np.concatenate([np.full(len(core), f * s_c**3), vf[keep]])
                return fluid, wall, vf, vw

            return lay

        sides = {"l": (s_l, rings(ra_l, rz_l, -1)), "r": (s_r, rings(ra_r, rz_r, 1))}
        # the end layers in whole planes (of the fine lattice's planes where that lays them)
        dz_r = rz_l if fine else rz_r
        spans = {"l": (-L - math.ceil(cap_l / rz_l) * rz_l, -L),
                 "r": (L, L + math.ceil(cap_r / dz_r) * dz_r)}  # fmt: skip

    def add(side, z0, z1, rho, p_gas, h, mobile):
        s, lay = sides[side]
        depth = thick * (h if layered else s) if layered or "lj" in tr else 0.0
        e = p_gas / ((cfg.gamma - 1) * rho)
        fluid, wall, vf, vw = lay(z0, z1, depth)
        inner, vi = fluid, vf  # the walls' lattice's points inside r = R
        if fine and side == "r":  # the right's walls on the left's (finer) lattice
            inner, wall, vi, vw = sides["l"][1](z0, z1, depth)
        # wall particles of this side's density and h on the walls' lattice: mass rho V
        if not mobile and ends:  # an end plate: the wall model across the disc as well
            groups.append((inner, rho, e, h, False, WALL, rho * vi))
        else:
            groups.append((fluid, rho, e, h, mobile, FLUID, rho * vf))
        if depth > 0:
            groups.append((wall, rho, e, h, False, WALL, rho * vw))

    add("l", -L, 0.0, rl, pl, h_l, True)
    add("r", 0.0, L, rr, pr, h_r, True)
    add("l", *spans["l"], rl, pl, h_l, False)
    add("r", *spans["r"], rr, pr, h_r, False)
    # order: fluid (mobile, then fixed ends), then walls
    groups.sort(key=lambda g: (g[5], not g[4]))
    x = np.concatenate([g[0] for g in groups])

    def per(i):
        return np.concatenate([np.broadcast_to(g[i], (len(g[0]),)) for g in groups])

    rho, e, h, mobile, kind, mass = per(1), per(2), per(3), per(4).astype(bool), per(5), per(6)
    if cfg.layout != "fcc":
        # the moving gas's masses such that its summation density at the start is
        # the prescribed one: the rings near the axis stand closer than a spacing.  Not
        # within a kernel's reach of the diaphragm (the jump the summation smooths is the
        # problem's) or of the ends, nor where the wall is not particles deep enough to complete the
        # kernel (ghost images, LJ's two spacings): there the gas keeps its lattice masses
        free = (kind == FLUID) & mobile & (np.abs(x[:, 2]) > supp) & (np.abs(x[:, 2]) < L - supp)
        if not layered:
            free &= np.hypot(x[:, 0], x[:, 1]) < R - supp
        mass, _ = matched_masses(x, mass, h, rho, free, kern, 3)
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
