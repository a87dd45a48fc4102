"""Set-up and measures that several water and two-phase scenes share (not a scene itself).

``water_box`` lays water in an open tank (the tank and the dam break) with ghost or
generalised walls, ``wall_lattice`` lays the wall particles around a box (the gas box and
the tank), ``ghost_box_search`` sizes the search of a walled box (every water and two-phase
box), ``check_water_terms`` validates the dissipation options of a water configuration, and
``interpenetrated`` counts the particles that crossed into another fluid (the two-phase
scenes).  A scene imports these from here, never from a sibling scene.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from .. import kernels
from .. import native as compiled_pairs
from .. import neighbours as nb
from ..boundaries import FLUID, WALL, Plane, Walls, sized_for
from ..eos import Cole
from ..scene import Scene
from ..state import Params, Particles

__all__ = [
    "check_water_terms",
    "ghost_box_search",
    "wall_lattice",
    "water_box",
    "interpenetrated",
]

WATER_WALLS = ("ghost", "adami")


def check_water_terms(cfg) -> None:
    """The dissipation options of a water configuration: alpha, delta and nu."""
    if cfg.alpha < 0:
        raise ValueError(f"alpha must be >= 0, got alpha={cfg.alpha}")
    if cfg.delta is not None and not cfg.delta >= 0:
        raise ValueError(f"delta must be >= 0 (or None: off), got delta={cfg.delta}")
    if cfg.nu is not None and not cfg.nu >= 0:
        raise ValueError(f"nu must be >= 0 (or None: off), got nu={cfg.nu}")


def ghost_box_search(extent: tuple[float, ...], h: float, kern, kind: str = "grid",
                     native: bool = False):  # fmt: skip
    """The search (``kind``: ``neighbours.choose``) and ghost reach of a box [0, extent] with
    ghost walls: cut-off 1.3 x the kernel support (room for h to vary), skin h / 2, the box
    padded by the images.  ``native``: the grid search's list built by the compiled pass."""
    r_cut = kern.support * h * 1.3
    skin = 0.5 * h
    reach = r_cut + skin
    pad = 2 * reach + 2 * kern.support * h
    search = nb.GridNeighbours(
        lo=(-pad,) * len(extent), hi=tuple(e + pad for e in extent), r_cutoff=r_cut, skin=skin,
        native=native,
    )  # fmt: skip
    return nb.choose(search, kind), reach


def wall_lattice(cells: tuple[int, ...], spacing: float, layers: int, open_top: bool = False):
    """The points of a lattice of cell centres (``spacing``) in ``layers`` layers around the
    box [0, cells[k] spacing] on every axis k; with ``open_top`` none above the box (the last
    axis).  The box's own cells hold the fluid on the same lattice."""
    axes = [(np.arange(-layers, c + layers) + 0.5) * spacing for c in cells]
    if open_top:
        axes[-1] = (np.arange(-layers, cells[-1]) + 0.5) * spacing
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, len(cells))
    inside = np.all((pts > 0) & (pts < np.asarray(cells) * spacing), axis=1)
    return pts[~inside]


def water_box(
    *,
    dim: int,
    fluid: tuple[float, ...],
    tank: tuple[float, ...],
    spacing: float,
    g: float,
    rho0: float,
    c0: float,
    alpha: float,
    eta: float,
    dtype: str,
    delta: float | None = None,
    nu: float | None = None,
    headroom: float = 1.5,
    at_rest: bool = True,
    search: str = "grid",
    boundary: str = "ghost",
    native: bool | None = None,
):
    """Water on a lattice filling [0, fluid[k]] on every axis, in an open-topped tank.

    The last axis is vertical (gravity -g along it).  Walls stand at 0 and ``tank[k]`` on
    each horizontal axis k and at 0 on the vertical one; the top is free.  ``boundary``:
    ``"ghost"`` (mirror images) or ``"adami"`` (generalised walls: wall particles on the
    fluid's lattice, as deep as the kernel support, up to ``headroom`` x the water's height,
    with the water's pressure extrapolated, ``Walls.extrapolate``).  ``at_rest``: the water
    stays near its layout, so ghost image slots are sized for it
    (``boundaries.sized_for``); otherwise every image type gets one slot per particle.
    ``search``: the neighbour search (``neighbours.choose``).  ``native``: jsph's compiled
    pair sums and grid search (``jsph.native``; None: wherever they build).
    Cole's EOS (eq. 13), continuity density (eq. 7), no energy equation, artificial
    viscosity alpha (beta = 0); with ``delta`` the density diffusion, with ``nu`` the
    laminar viscosity.  The initial density is hydrostatic,
    rho = rho0 (1 + rho0 g (H - z) / B)^(1/gamma), with H = fluid[-1].  Returns the scene,
    particles, params and search.
    """
    dt_ = jnp.dtype(dtype)
    axes = [(np.arange(int(round(f / spacing))) + 0.5) * spacing for f in fluid]
    x = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, dim)
    eos = Cole(rho0=rho0, c0=c0, gamma=7.0)
    p_h = rho0 * g * (fluid[-1] - x[:, -1])
    rho = rho0 * (1 + p_h / eos.b) ** (1 / eos.gamma)
    m = rho0 * spacing**dim  # lattice cell mass at the reference density
    kern = kernels.CubicSpline()
    h = eta * spacing
    extent = tuple(tank[: dim - 1]) + (headroom * fluid[-1],)
    compiled = compiled_pairs.resolve(native)
    search, reach = ghost_box_search(extent, h, kern, search, compiled)
    if boundary not in WATER_WALLS:
        raise ValueError(f"boundary must be one of {WATER_WALLS}, got {boundary!r}")
    kind = np.full(len(x), FLUID)
    if boundary == "adami":
        cells = tuple(int(round(e / spacing)) for e in extent[:-1])
        for k, c in enumerate(cells):  # the wall lattice continues the fluid's to the plane
            if abs(c * spacing - extent[k]) > 1e-9 * extent[k]:
                raise ValueError(
                    f"generalised walls need the tank's side {extent[k]:g} to be a whole "
                    f"number of spacings ({spacing:g}); it is {extent[k] / spacing:g}"
                )
        cells += (int(np.ceil(extent[-1] / spacing)),)
        wall = wall_lattice(cells, spacing, int(np.ceil(kern.support * h / spacing)), True)
        x = np.concatenate([x, wall])
        rho = np.concatenate([rho, np.full(len(wall), rho0)])  # extrapolated from the first step
        kind = np.concatenate([kind, np.full(len(wall), WALL)])
    particles = Particles.create(
        x=jnp.asarray(x, dt_),
        v=jnp.zeros(x.shape, dt_),
        rho=jnp.asarray(rho, dt_),
        e=0.0,
        m=m,
        h=h,
        mobile=kind == FLUID,
        kind=kind,
    )
    surfaces = []
    for k in range(dim - 1):
        surfaces += [Plane(k, 0.0, 1), Plane(k, tank[k], -1)]
    surfaces.append(Plane(dim - 1, 0.0, 1))
    if boundary == "adami":
        walls = Walls(surfaces=tuple(surfaces), dynamic=True, extrapolate=True)
    else:
        walls = Walls(
            surfaces=tuple(surfaces), ghost=True, ghost_capacity=len(x), ghost_reach=reach
        )
        if at_rest:
            walls = sized_for(walls, x)
    scene = Scene(
        dim=dim,
        kernel=kern,
        eos=eos,
        density="continuity",
        h_mode="constant",
        energy=False,
        viscosity=True,
        cfl=0.3,
        walls=walls,
        gravity=(0.0,) * (dim - 1) + (-g,),
        delta_sph=delta is not None,
        laminar=nu is not None,
    )
    scene = dataclasses.replace(scene, native=compiled_pairs.covers(native, scene))
    params = Params(
        alpha=jnp.asarray(alpha, dt_),
        beta=jnp.asarray(0.0, dt_),
        delta=jnp.asarray(0.0 if delta is None else delta, dt_),
        nu=jnp.asarray(0.0 if nu is None else nu, dt_),
    )
    return scene, particles, params, search


def interpenetrated(x: np.ndarray, phase: np.ndarray, radius: float, share: float = 0.75) -> int:
    """Particles of which more than ``share`` of the neighbours within ``radius`` belong to
    other phases: particles that crossed into another fluid.  (A particle on a curved
    interface can have over half of its neighbours in the other fluid, as on the staircase
    of a lattice circle 5 spacings in radius, hence 0.75, not 0.5.)"""
    from scipy.spatial import cKDTree

    pairs = cKDTree(x).query_pairs(radius, output_type="ndarray")
    if len(pairs) == 0:
        return 0
    a, b = pairs[:, 0], pairs[:, 1]
    other = (phase[a] != phase[b]).astype(np.int64)
    n = len(x)
    n_other = np.bincount(a, other, n) + np.bincount(b, other, n)
    n_all = np.bincount(a, minlength=n) + np.bincount(b, minlength=n)
    return int(np.sum(n_other > share * n_all))
