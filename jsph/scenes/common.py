"""Set-up and measures that several water and two-phase scenes share (not a scene itself).

``water_box`` lays water in an open tank (the tank and the dam break) with ghost or
generalised walls, ``wall_lattice`` lays the wall particles around a box (the gas box and
the tank), ``ghost_box_search`` sizes the search of a walled box (every water and two-phase
box), ``check_water_terms`` validates the dissipation options of a water configuration,
``interpenetrated`` counts the particles that crossed into another fluid (the two-phase
scenes), ``pipe_lattice`` (on ``fcc``) and ``ring_lattice`` lay a pipe's fluid and wall
particles (the pipe scenes), and ``matched_masses`` sets the masses of a lattice whose
summation density is off the prescribed one (the rings).  A scene imports these from here,
never from a sibling scene.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from .. import kernels
from .. import native as compiled_pairs
from .. import neighbours as nb
from ..boundaries import FLUID, WALL, Plane, Walls, sized_for
from ..eos import Cole, Phases
from ..scene import Scene
from ..state import Params, Particles

__all__ = [
    "check_water_terms",
    "ghost_box_search",
    "wall_lattice",
    "water_box",
    "interpenetrated",
    "water_under_steam",
    "fcc",
    "pipe_lattice",
    "ring_lattice",
    "matched_masses",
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


def periodic_channel(length: float, height: float, spacing: float, h: float, kern,
                     kind: str = "grid", *, no_slip: bool):  # fmt: skip
    """A periodic section [0, length] x [0, height] of a 2D channel: its lattice of cell
    centres (``spacing``; length and height whole numbers of it), the walls (periodic ends
    in x, plates at y = 0 and height with ghost images, no-slip or free-slip, image slots
    sized for the lattice) and the search (``ghost_box_search``).  Returns x, walls,
    search."""
    nx, ny = int(round(length / spacing)), int(round(height / spacing))
    xs, ys = (np.arange(nx) + 0.5) * spacing, (np.arange(ny) + 0.5) * spacing
    x = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1).reshape(-1, 2)
    search, reach = ghost_box_search((length, height), h, kern, kind)
    surfaces = (
        Plane(0, 0.0, 1, period=length), Plane(0, length, -1, period=length),
        Plane(1, 0.0, 1, no_slip=no_slip), Plane(1, height, -1, no_slip=no_slip),
    )  # fmt: skip
    walls = Walls(surfaces=surfaces, ghost=True, ghost_capacity=len(x), ghost_reach=reach)
    return x, sized_for(walls, x, factor=2.0), search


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


def fcc(lo, hi, a: float, origin=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Face-centred-cubic lattice points (cube side a, 4 points per cube) inside [lo, hi)."""
    base = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    lo, hi, origin = (np.asarray(v, float) for v in (lo, hi, origin))
    k0 = np.floor((lo - origin) / a) - 1
    k1 = np.ceil((hi - origin) / a) + 1
    grid = np.stack(
        np.meshgrid(*[np.arange(k0[d], k1[d]) for d in range(3)], indexing="ij"), -1
    ).reshape(-1, 1, 3)
    p = ((grid + base[None]) * a).reshape(-1, 3) + origin
    return p[np.all((p >= lo) & (p < hi), axis=1)]


def pipe_lattice(z0, z1, s, radius, depth, origin_z) -> tuple[np.ndarray, np.ndarray]:
    """Fluid and wall points of a pipe of ``radius`` along z, z in [z0, z1), on an FCC lattice
    of spacing ``s`` (one point per s^3) with a lattice plane at ``origin_z``.

    In each lattice plane (FCC planes are a/2 apart and hold 2 points per a^2) the points
    nearest the axis are fluid, exactly as many as fill the disc pi R^2 at that density
    (so the fluid's mean density is the prescribed one even when the pipe is a few spacings
    across); the next ones out to R + depth are wall points.
    """
    a = s * 4 ** (1 / 3)  # cube side: 4 points per a^3 = s^3 per point
    r_out = radius + depth + a
    pts = fcc([-r_out, -r_out, z0], [r_out, r_out, z1], a, origin=(-a / 4, -a / 4, origin_z))
    r = np.hypot(pts[:, 0], pts[:, 1])
    per_plane = int(round(np.pi * radius**2 / (a * a / 2)))
    layer = np.round((pts[:, 2] - origin_z) / (a / 2)).astype(int)
    fluid, wall = [], []
    for k in np.unique(layer):
        idx = np.nonzero(layer == k)[0]
        idx = idx[np.argsort(r[idx], kind="stable")]
        f = pts[idx[:per_plane]].copy()
        # the last few may lie a fraction of a spacing beyond r = R: mirror them inside
        rf = np.hypot(f[:, 0], f[:, 1])
        out = rf >= radius
        f[out, :2] *= ((2 * radius - rf[out]) / rf[out] * (1 - 1e-9))[:, None]
        fluid.append(f)
        rest = idx[per_plane:]
        wall.append(pts[rest[r[rest] < radius + depth]])
    return np.concatenate(fluid), np.concatenate(wall)


def ring_lattice(z0: float, z1: float, s: float, radius: float, depth: float,
                 s_z: float | None = None, spread_axis: bool = False):  # fmt: skip
    """Fluid and wall points of a pipe of ``radius`` along z, z in [z0, z1), on rings.

    Planes stand every ``s_z`` along z (``s`` unless given; at z0 + s_z / 2 + k s_z, as
    many as fit z1 - z0 rounded); in each, ring k at radius (k + 1/2) s holds
    round(2 pi r_k / s) points equally spaced (turned half a gap from plane to plane), the
    rings inside r = R fluid, those out to R + ``depth`` wall.  So the fluid fills the disc
    with the wall surface on r = R, between the last fluid ring and the first wall ring
    (``radius`` a whole number of spacings), as a plane wall's lattice does.  Returns the
    fluid points, the wall points, and each point's volume (its ring's share of the
    annulus, 2 pi r_k s s_z / N_k): one list per group.

    The innermost ring's three points stand 0.87 s apart, closer than the rest, so the
    summation density on the axis is 8 % high (cubic kernel, h = 1.2 s); ``spread_axis``
    moves that ring out to where its points stand as far apart as the next ring's
    (r_0 = 0.60 s: +2 % on the axis and the next ring), its volumes unchanged.
    """
    s_z = s if s_z is None else s_z
    zs = z0 + s_z * (0.5 + np.arange(int(round((z1 - z0) / s_z))))
    rings = (np.arange(int(np.ceil((radius + depth) / s - 0.5))) + 0.5) * s
    counts = [max(int(round(2 * np.pi * (k + 0.5))), 3) for k in range(len(rings))]
    if spread_axis and len(rings) > 1:  # chord of ring 0's triangle = ring 1's arc spacing
        rings[0] = 2 * np.pi * rings[1] / counts[1] / np.sqrt(3)
    groups = {True: ([], []), False: ([], [])}
    for j, z in enumerate(zs):
        for k, (r, n) in enumerate(zip(rings, counts, strict=True)):
            phi = 2 * np.pi * (np.arange(n) + 0.5 * (j % 2)) / n
            pts = np.stack([r * np.cos(phi), r * np.sin(phi), np.full(n, z)], -1)
            pts_, vol = groups[r < radius]
            pts_.append(pts)
            vol.append(np.full(n, 2 * np.pi * (k + 0.5) * s * s * s_z / n))
    (fx, fv), (wx, wv) = groups[True], groups[False]

    def cat(parts, shape):  # (a group may be empty: no wall rings at depth 0)
        return np.concatenate(parts) if parts else np.zeros(shape)

    return cat(fx, (0, 3)), cat(wx, (0, 3)), cat(fv, (0,)), cat(wv, (0,))


def matched_masses(x: np.ndarray, m: np.ndarray, h: np.ndarray, rho: np.ndarray,
                   free: np.ndarray, kern, dim: int, tol: float = 1e-3, max_iter: int = 1000,
                   accept: float = 1e-2) -> tuple[np.ndarray, float]:  # fmt: skip
    """Masses of the ``free`` particles such that eq. (6)'s summation density at the start is
    the prescribed ``rho`` (host, numpy), the h held.

    A lattice that is not uniform where the kernel sees it (rings about an axis) gives a
    summation density off the prescribed one; this takes the masses from
    rho_a = m_a W(0, h_a) + sum_b m_b W(r_ab, h_ab) (h_ab the pair mean, as
    ``physics.summation_density``) by the fixed-point iteration
    m_a <- m_a (rho_a^0 / rho_a)^(1/2), the other particles' masses held.  (Updating h with
    the mass, as adaptive h would, makes the sweeps diverge: a heavier particle's wider kernel
    lowers its own density.)  Sweeps until the largest relative density error is under
    ``tol``, or for ``max_iter`` sweeps, and returns the masses and that error; raises if it
    is still above ``accept`` (with the Gaussian kernel the sweeps stall at 1.8e-3 in the
    pipe's cored layout: no positive masses match its wide kernel exactly there).
    """
    from scipy.spatial import cKDTree

    m, h = np.array(m, float), np.asarray(h, float)
    rows = np.nonzero(np.asarray(free, bool))[0]
    if len(rows) == 0:
        return m, 0.0
    reach = kern.support * float(np.max(h))
    # every (free row, particle) pair within reach, the self pair included (r = 0, h_aa = h_a:
    # sparse_distance_matrix keeps zero distances)
    near = cKDTree(x[rows]).sparse_distance_matrix(cKDTree(x), reach, output_type="ndarray")
    a, b, r = rows[near["i"]], near["j"], near["v"]
    w = np.asarray(kern.w(r, 0.5 * (h[a] + h[b]), dim))
    err = np.inf
    for _ in range(max_iter):
        got = np.bincount(a, m[b] * w, len(x))[rows]
        err = float(np.max(np.abs(got / rho[rows] - 1)))
        if err <= tol:
            break
        m[rows] *= np.sqrt(rho[rows] / got)  # (the square root damps the sweeps)
    if err > accept:
        raise RuntimeError(f"matched_masses: density error {err:.2e} after {max_iter} sweeps")
    return m, err


def water_under_steam(y: np.ndarray, level: float, top: float, rho_water: float,
                      rho_steam: float, c_water: float, c_steam: float, g: float,
                      p_b: float) -> tuple[Phases, np.ndarray, np.ndarray]:  # fmt: skip
    """Water below y = ``level`` under steam up to y = ``top``, at rest (the stratified
    scenes): the two phases' EOS (water Cole with gamma 7, steam Cole with gamma 1.4, both at
    the background pressure p_b), and per point at heights ``y`` its phase (0 water, 1 steam)
    and hydrostatic density (p = p_b at the top, dp/dy = -rho g in each phase)."""
    phases = Phases((
        Cole(rho0=rho_water, c0=c_water, gamma=7.0, p_b=p_b),
        Cole(rho0=rho_steam, c0=c_steam, gamma=1.4, p_b=p_b),
    ))  # fmt: skip
    phase = np.where(y < level, 0, 1)
    p0 = p_b + rho_steam * g * (top - np.maximum(y, level))
    p0 = p0 + rho_water * g * np.maximum(level - y, 0.0)
    rho = np.where(phase == 0, phases.eoses[0].density(p0), phases.eoses[1].density(p0))
    return phases, phase, rho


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
