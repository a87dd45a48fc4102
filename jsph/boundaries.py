"""Walls: Lennard-Jones wall particles, ghost (mirror) particles, dynamic boundary particles.

A scene with walls carries a static ``Walls``: the wall surfaces (axis-aligned planes and
circular pipes) and which of the paper's three treatments are on; they combine freely.

* ``lj``: wall particles (``kind == WALL``) exert the repulsive force of eq. (12) on fluid
  particles within r0, and take no part in the SPH sums.
* ``dynamic``: wall particles stay fixed but take part in the density, pressure, viscosity
  and energy sums like fluid particles (their density and internal energy evolve).
* ``dynamic`` with ``extrapolate`` (the generalised wall of Adami, Hu & Adams 2012): the wall
  particles take part in the sums as dynamic ones do, but their pressure and internal
  energy are not evolved: each step they are the fluid's nearby values, Shepard-weighted,
  the pressure lifted hydrostatically under gravity (``physics.wall_extrapolation``); the
  density follows from the EOS, and the mass with it at the particle's fixed volume m / rho,
  so that a wall beside compressed gas weighs in the density sums as that gas does; and the
  smoothing length is the fluid's nearby one, Shepard-weighted like the rest, so that each
  fluid particle meets the wall at its own resolution (with the wall's own h, a gas
  compressed or expanded beside it saw the wall through a kernel too wide or too narrow:
  the 3D pipe's core L1 rho 0.0082 against 0.0063, measured at a tenth of its size).  In the
  viscous terms a wall particle moves with the fluid's extrapolated velocity mirrored
  across the wall (``wall_velocity``): the wall stops the normal flow and lets the
  tangential slip (no-slip planes: reversed whole).
* ``ghost``: fluid particles within reach of a surface are mirrored across it with the same
  field values and the normal velocity reversed; the images enter the sums as neighbours.
  Sources are chosen when the neighbour list is rebuilt (with the skin, so an image stays
  valid until the next rebuild) and the images follow their sources every step.  Planes
  also make the corner and edge images (one reflection per axis, every combination).  Beside
  a pipe, planes make no images: they close the pipe's ends, which fixed fluid layers fill,
  and only reflect particles and count crossings.

Particles are ordered fluid first, then wall particles; ghost images are appended after
both as extra neighbour columns and never get rows of their own.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

__all__ = [
    "FLUID",
    "WALL",
    "BUFFER",
    "SPARE",
    "Plane",
    "Pipe",
    "Walls",
    "GhostList",
    "sized_for",
    "lj_acceleration",
    "lj_frequency",
    "wall_velocity",
    "beyond",
    "outside",
]

# particle kinds: fluid, wall particles, and an open end's buffer particles and spare slots
# (``jsph.openings``)
FLUID, WALL, BUFFER, SPARE = 0, 1, 2, 3


@dataclass(frozen=True)
class Plane:
    """The plane x[axis] = position; the fluid lies on the side ``side`` (+1 above, -1 below).

    ``no_slip``: its ghost images carry -v (the wall holds the fluid), not the free-slip
    mirror that reverses only the normal velocity.  ``period``: the plane is not a wall but
    one end of a periodic axis of that length: its images are the particles near it shifted
    by ``side * period`` (unchanged velocities), and a particle that crosses it re-enters at
    the other end (not a leak).  Give both ends, e.g. ``Plane(0, 0, 1, period=L)`` and
    ``Plane(0, L, -1, period=L)``.
    """

    axis: int
    position: float
    side: int = 1
    no_slip: bool = False
    period: float | None = None

    def distance(self, x):
        """Signed distance into the fluid (negative beyond the wall)."""
        return self.side * (x[..., self.axis] - self.position)


@dataclass(frozen=True)
class Pipe:
    """A circular pipe of ``radius`` along ``axis`` through ``center`` (the other two axes).

    ``no_slip``: the wall holds the fluid: generalised wall particles beyond it show the
    fluid's velocity continued through the wall (``wall_velocity``), its ghost images -v,
    not the free-slip mirror."""

    radius: float
    axis: int = 2
    center: tuple[float, float] = (0.0, 0.0)
    no_slip: bool = False

    def _radial(self, x):
        ax = [d for d in range(x.shape[-1]) if d != self.axis]
        return x[..., ax] - jnp.asarray(self.center, x.dtype), ax

    def distance(self, x):
        rel, _ = self._radial(x)
        return self.radius - jnp.sqrt(jnp.sum(rel * rel, axis=-1))


@dataclass(frozen=True)
class Walls:
    """Wall surfaces and the treatments that enforce them (static).

    Parameters
    ----------
    surfaces : planes and pipes bounding the fluid.
    lj, dynamic, ghost : the treatments (any combination; see the module docstring).
    extrapolate : dynamic wall particles take the fluid's extrapolated state (Adami et al.
        2012) instead of evolving their own; needs ``dynamic`` and excludes ``ghost``.
    n1, n2 : exponents of eq. (12), n1 > n2 (12 and 4 as in Liu & Liu 2003).
    ghost_capacity : image slots per image type (set by the scene from its layout): one
        number for every type, or a tuple with one per type of ``image_types`` (a box's
        corners need far fewer slots than its faces).
    ghost_reach : distance from a surface within which particles get images.
    reflect : indices of the surfaces where moving fluid particles that cross in a step are
        put back by specular reflection (position mirrored, normal velocity reversed) and
        counted; by default all surfaces with ghost walls (whose mirror force vanishes as a
        particle reaches its own image), none otherwise.
    """

    surfaces: tuple = ()
    lj: bool = False
    dynamic: bool = False
    ghost: bool = False
    extrapolate: bool = False
    n1: int = 12
    n2: int = 4
    ghost_capacity: int | tuple[int, ...] = 0
    ghost_reach: float = 0.0
    reflect: tuple[int, ...] | None = None

    def __post_init__(self):
        if self.reflect is None:
            every = tuple(range(len(self.surfaces))) if self.ghost else ()
            object.__setattr__(self, "reflect", every)
        if not self.n1 > self.n2:
            raise ValueError(f"eq. (12) needs n1 > n2, got n1={self.n1}, n2={self.n2}")
        if self.extrapolate and not (self.dynamic and not self.ghost):
            raise ValueError("extrapolate (the generalised wall) needs dynamic=True, ghost=False")
        if self.ghost and not self.ghost_reach > 0:
            raise ValueError("ghost walls need ghost_reach > 0")
        for i, surf in enumerate(self.surfaces):
            if isinstance(surf, Plane) and surf.period is not None:
                if not (self.ghost and surf.period > 0 and i in self.reflect):
                    raise ValueError(
                        "a periodic end needs ghost=True (its images), a positive period and "
                        "to be in reflect (to wrap crossing particles)"
                    )
        if isinstance(self.ghost_capacity, tuple) and self.ghost:
            if len(self.ghost_capacity) != len(self.image_types):
                raise ValueError(
                    f"ghost_capacity has {len(self.ghost_capacity)} entries for "
                    f"{len(self.image_types)} image types"
                )

    @property
    def image_types(self) -> tuple[tuple[int, ...], ...]:
        """Each image type: the indices of the surfaces it reflects across."""
        planes = [i for i, s in enumerate(self.surfaces) if isinstance(s, Plane)]
        pipes = [(i,) for i, s in enumerate(self.surfaces) if isinstance(s, Pipe)]
        if pipes:  # a pipe's images, a periodic end's (the pipe's images shifted too);
            # other planes beside a pipe (its end caps) only reflect and count crossings
            ends = [(i,) for i in planes if periodic(self.surfaces[i])]
            return tuple(pipes) + tuple(ends) + tuple(p + e for p in pipes for e in ends)
        out = []
        for k in range(1, 4):
            for combo in itertools.combinations(planes, k):
                ax = [self.surfaces[i].axis for i in combo]
                if len(set(ax)) == k:
                    out.append(combo)
        return tuple(out)

    @property
    def capacities(self) -> tuple[int, ...]:
        """Image slots of each image type."""
        if isinstance(self.ghost_capacity, tuple):
            return self.ghost_capacity
        return (self.ghost_capacity,) * len(self.image_types)

    def slots(self) -> list[tuple[tuple[int, ...], int, int]]:
        """(image type, first slot, end slot) of each image type's block of slots."""
        out, start = [], 0
        for combo, cap in zip(self.image_types, self.capacities, strict=True):
            out.append((combo, start, start + cap))
            start += cap
        return out

    @property
    def far(self) -> float:
        """Where empty image slots are parked: a fixed point beyond every surface (fixed, so
        that a parked slot never counts as moved and triggers a list rebuild)."""
        size = 1.0
        for surf in self.surfaces:
            if isinstance(surf, Plane):
                size = max(size, abs(surf.position))
            else:
                size = max(size, max(abs(c) for c in surf.center) + surf.radius)
        return 1e3 + 10.0 * size

    @property
    def n_ghost(self) -> int:
        return sum(self.capacities) if self.ghost else 0

    def sums_include_walls(self) -> bool:
        """Wall particles are neighbours in the SPH sums (dynamic and generalised walls)."""
        return self.dynamic

    def walls_have_rows(self) -> bool:
        """Wall particles need sums of their own: dynamic walls, whose density evolves (a
        generalised wall's state is extrapolated from the fluid's rows)."""
        return self.dynamic and not self.extrapolate


def _reflect(surface, x, v):
    """Mirror positions and velocities across one surface."""
    if isinstance(surface, Plane) and surface.period is not None:  # a periodic end
        k = surface.axis
        return x.at[..., k].add(surface.side * surface.period), v
    if isinstance(surface, Plane):
        k = surface.axis
        x = x.at[..., k].set(2 * surface.position - x[..., k])
        v = v.at[..., k].set(-v[..., k])
        return x, v
    rel, ax = surface._radial(x)
    r = jnp.sqrt(jnp.maximum(jnp.sum(rel * rel, axis=-1, keepdims=True), 1e-300))
    n = rel / r
    new = jnp.asarray(surface.center, x.dtype) + n * (2 * surface.radius - r)
    vr = v[..., ax]
    vr = vr - 2 * jnp.sum(vr * n, axis=-1, keepdims=True) * n
    return x.at[..., ax].set(new), v.at[..., ax].set(vr)


class GhostList(NamedTuple):
    """A neighbour list over particles + images, with the images' sources."""

    nbrs: object  # the search's list over the augmented points
    src: Array  # [G] source particle of each image slot (N_particles = empty slot)
    overflow: Array  # more sources than slots at some rebuild

    @property
    def did_buffer_overflow(self):
        return self.nbrs.did_buffer_overflow | self.overflow

    @property
    def idx(self):
        return self.nbrs.idx


def near_surfaces(walls: Walls, combo, x, kind, reach: float):
    """Fluid particles within ``reach`` of every surface of the image type ``combo``."""
    near = kind == FLUID
    for i in combo:
        d = walls.surfaces[i].distance(x)
        near = near & (d < reach) & (d > -reach)
    return near


def sized_for(walls: Walls, x, kind=None, factor: float = 1.5, extra: int = 16) -> Walls:
    """``walls`` with image slots per type sized for the layout ``x`` (host): ``factor``
    times the sources each type has there, plus ``extra``, at most one per particle.  For
    flows that stay near their initial layout; a flow that carries many more particles to
    a wall needs larger capacities (a run then stops with a message naming them)."""
    x = jnp.asarray(x)
    kind = jnp.zeros(x.shape[0], jnp.int32) if kind is None else jnp.asarray(kind)
    caps = []
    for combo in walls.image_types:
        count = int(jnp.sum(near_surfaces(walls, combo, x, kind, walls.ghost_reach)))
        caps.append(min(int(factor * count) + extra, x.shape[0]))
    return dataclasses.replace(walls, ghost_capacity=tuple(caps))


def select_sources(walls: Walls, x: Array, kind: Array, reach: float) -> tuple[Array, Array]:
    """Image sources: fluid particles within ``reach`` of every surface of an image type.

    One distance per surface and particle, then each type's sources picked from the same
    table (one program for every type: a 3D box has 26, a loop over them made the compiled
    step several times larger).
    """
    n = x.shape[0]
    d = jnp.stack([surf.distance(x) for surf in walls.surfaces])  # [S, N]
    within = (d < reach) & (d > -reach)
    member = np.zeros((len(walls.image_types), len(walls.surfaces)), bool)
    for t, combo in enumerate(walls.image_types):
        member[t, list(combo)] = True
    missing = jnp.any(jnp.asarray(member)[:, :, None] & ~within[None], axis=1)  # [T, N]
    near = (kind == FLUID)[None] & ~missing
    caps = walls.capacities
    picked = jax.vmap(lambda row: jnp.nonzero(row, size=max(caps), fill_value=n)[0])(near)
    src = jnp.concatenate([picked[t, :cap] for t, cap in enumerate(caps)])
    over = jnp.any(jnp.sum(near, axis=1) > jnp.asarray(caps))
    return src, over


def _plane_maps(walls: Walls, dim: int, velocity: bool):
    """Every image slot's map when all image types are plane reflections (else None):
    x' = sx * x + ox and v' = sv * v, one sign and offset per slot and axis (host arrays).

    Each reflection across a plane at p on axis k is x_k -> 2p - x_k (a periodic end
    shifts by the period instead); the velocity's normal component flips, or the whole
    velocity at a no-slip plane.  Per axis these compose exactly as the reflections one
    after another do (a type reflects once per axis), in the same floating-point operations.
    """
    if not all(isinstance(walls.surfaces[i], Plane) for c in walls.image_types for i in c):
        return None
    sx, ox, sv = [], [], []
    for combo, a, b in walls.slots():
        s, o, u = np.ones(dim), np.zeros(dim), np.ones(dim)
        for i in combo:
            surf = walls.surfaces[i]
            k = surf.axis
            if surf.period is not None:
                o[k] += surf.side * surf.period
            else:
                s[k], o[k] = -s[k], 2 * surf.position - o[k]
            if velocity and surf.no_slip:
                u = -u
            elif surf.period is None:
                u[k] = -u[k]
        for out, val in ((sx, s), (ox, o), (sv, u)):
            out.append(np.broadcast_to(val, (b - a, dim)))
    return tuple(np.concatenate(a) for a in (sx, ox, sv))


def images(
    walls: Walls, x: Array, v: Array, src: Array, velocity: bool = True
) -> tuple[Array, Array]:
    """Positions and velocities of the image slots (empty slots are placed far away).

    ``v`` may be any vector field: with ``velocity=False`` it is mirrored (its normal
    component reversed) also across no-slip planes, as a geometric vector is.
    """
    n = x.shape[0]
    xs = jnp.take(x, src, axis=0, mode="clip")
    vs = jnp.take(v, src, axis=0, mode="clip")
    maps = _plane_maps(walls, x.shape[-1], velocity)
    if maps is not None:  # planes only: one multiply-add for every slot
        sx, ox, sv = (jnp.asarray(a, x.dtype) for a in maps)
        gx, gv = xs * sx + ox, vs * sv
    else:
        out_x, out_v = [], []
        for combo, a, b in walls.slots():
            gx, gv = xs[a:b], vs[a:b]
            for i in combo:
                surf = walls.surfaces[i]
                gx, mirrored = _reflect(surf, gx, gv)
                gv = -gv if velocity and getattr(surf, "no_slip", False) else mirrored
            out_x.append(gx)
            out_v.append(gv)
        gx, gv = jnp.concatenate(out_x), jnp.concatenate(out_v)
    empty = (src >= n)[:, None]
    return jnp.where(empty, jnp.asarray(walls.far, x.dtype), gx), jnp.where(empty, 0.0, gv)


def image_mass(walls: Walls, x: Array, m: Array, src: Array) -> Array:
    """Masses of the image slots: the source's, times r'/r for a pipe's images.

    Mirroring across a cylinder maps the annulus at radius r to one at r' = 2R - r, which
    has r'/r times the area: scaling the image mass by that keeps the mirrored density equal
    to the source's (a plane mirror needs no factor).
    """
    n = x.shape[0]
    ms = jnp.take(m, src, axis=0, mode="clip")
    if _plane_maps(walls, x.shape[-1], True) is not None:  # planes only: the source's mass
        return jnp.where(src < n, ms, 0.0)
    xs = jnp.take(x, src, axis=0, mode="clip")
    out = []
    for combo, a, b in walls.slots():
        f = jnp.ones(b - a, m.dtype)
        for i in combo:
            surf = walls.surfaces[i]
            if isinstance(surf, Pipe):
                rel, _ = surf._radial(xs[a:b])
                r = jnp.sqrt(jnp.maximum(jnp.sum(rel * rel, axis=-1), 1e-300))
                r = jnp.maximum(r, 0.5 * surf.radius)  # bounded factor for sources far inside
                f = f * (2 * surf.radius - r) / r
        out.append(ms[a:b] * f)
    return jnp.where(src < n, jnp.concatenate(out), 0.0)


def extend(a: Array, src: Array) -> Array:
    """A per-particle field followed by its values at the image sources."""
    return jnp.concatenate([a, jnp.take(a, src, axis=0, mode="clip")])


def live_points(x: Array, src: Array) -> Array:
    """Which points of particles + images are not empty image slots (for the search)."""
    return jnp.concatenate([jnp.ones(x.shape[0], bool), src < x.shape[0]])


def augment(walls: Walls, x: Array, v: Array, src: Array) -> tuple[Array, Array]:
    """Positions and velocities of the particles followed by their images at ``src``."""
    gx, gv = images(walls, x, v, src)
    return jnp.concatenate([x, gx]), jnp.concatenate([v, gv])


def ghost_update(walls: Walls, search, x, v, kind, gl: GhostList, radius) -> tuple:
    """Keep or rebuild the list over particles + images; returns it and the augmented x, v.

    Rebuilding (when any point, image included, moved half a skin) reselects the sources.
    """
    xa, va = augment(walls, x, v, gl.src)
    ra = extend(radius, gl.src)

    def rebuild():
        src, over = select_sources(walls, x, kind, walls.ghost_reach)
        xb, vb = augment(walls, x, v, src)
        rb = extend(radius, src)
        new = search.rebuild(xb, gl.nbrs, rb, live=live_points(x, src))
        return GhostList(new, src, gl.overflow | over), xb, vb, rb

    stale = search.stale(xa, gl.nbrs, ra, live=live_points(x, gl.src))
    gl, xa, va, ra = jax.lax.cond(stale, rebuild, lambda: (gl, xa, va, ra))
    flag = gl.nbrs.did_buffer_overflow | search._too_far(ra)
    return gl._replace(nbrs=dataclasses.replace(gl.nbrs, did_buffer_overflow=flag)), xa, va


def ghost_allocate(walls: Walls, search, x, v, kind, radius, rows: int, extra: int = 0):
    """Choose the image sources and allocate the list over particles + images (host)."""
    src, over = select_sources(walls, x, kind, walls.ghost_reach)
    if bool(over):
        raise ValueError(
            f"more particles near the walls than ghost_capacity={walls.ghost_capacity} "
            "image slots per image type"
        )
    xa, _ = augment(walls, x, v, src)
    nbrs = search.allocate(
        xa, extend(radius, src), extra_capacity=extra, rows=rows, live=live_points(x, src)
    )
    return GhostList(nbrs, src, jnp.asarray(False))


def ghost_grow(walls: Walls, search, x, v, gl: GhostList, radius) -> GhostList:
    """A larger list over particles + images after an overflow (host), same sources."""
    if bool(gl.overflow):
        raise ValueError(
            "more particles came within reach of the walls than the "
            f"ghost_capacity={walls.ghost_capacity} image slots per image type"
        )
    xa, _ = augment(walls, x, v, gl.src)
    live = live_points(x, gl.src)
    return gl._replace(nbrs=search.grow(xa, gl.nbrs, extend(radius, gl.src), live=live))


def lj_acceleration(pairs_dx, pairs_r, wall_pair, d_strength, r0, n1: int, n2: int) -> Array:
    """Repulsion of wall particles on the row particles, summed over their wall neighbours.

    f_ab = D [(r0/r)^n1 - (r0/r)^n2] x_ab / r^2  for r < r0, else 0.  # eq. (12)
    """
    q = r0 / pairs_r
    mag = jnp.where(wall_pair & (pairs_r < r0), d_strength * (q**n1 - q**n2) / pairs_r**2, 0.0)
    return jnp.sum(mag[..., None] * pairs_dx, axis=1)


def lj_frequency(pairs_dx, pairs_r, pairs_dv, wall_pair, d_strength, r0, n1: int, n2: int):
    """Each row's highest rate in the wall force of eq. (12), whose inverse bounds the step.

    omega_a = max_b max(sqrt(k_ab), n1 w_ab / r0) over its wall neighbours, with
    k_ab = -d|f_ab|/dr = D [(n1 + 1) q^n1 - (n2 + 1) q^n2] / r^2 (q = r0 / r, r < r0) the
    force's stiffness and w_ab = max(0, -v_ab . x_ab / r) the speed at which the pair closes
    (r < 2 r0).  Leap-frog is stable for sqrt(k) dt < 2; the closing speed keeps a particle
    from entering the steep r^-n1 rise (length r0 / n1) within one step, before its force
    is felt (the CFL and force limits look at h, an order above that length).  1e-150 for a
    row without a wall neighbour in range.
    """
    q = r0 / pairs_r
    k = jnp.where(
        wall_pair & (pairs_r < r0),
        d_strength * ((n1 + 1) * q**n1 - (n2 + 1) * q**n2) / pairs_r**2,
        0.0,
    )
    closing = -jnp.sum(pairs_dv * pairs_dx, axis=-1) / pairs_r
    w = jnp.where(wall_pair & (pairs_r < 2 * r0), jax.nn.relu(closing) * n1 / r0, 0.0)
    k = jnp.maximum(k, w * w)  # no sqrt at 0 below: finite gradients
    return jnp.sqrt(jnp.maximum(jnp.max(k, axis=1), 1e-300))


def no_slip_distance(walls: Walls, x: Array) -> Array | None:
    """Per point, the signed distance to the nearest no-slip surface (positive on the fluid
    side; the smallest over the no-slip surfaces), or None when no surface is no-slip."""
    d = [s.distance(x) for s in walls.surfaces if not periodic(s) and s.no_slip]
    return functools.reduce(jnp.minimum, d) if d else None


def no_slip_moments(d: Array, v: Array) -> tuple[Array, ...]:
    """The fluid's fields whose Shepard means ``no_slip_fit`` takes (d: each fluid particle's
    distance from the nearest no-slip surface, clipped at 0; v its velocity):
    d^2, d^3, d^4, v d, v d^2."""
    d = jnp.maximum(d, 0.0)
    d2 = d * d
    return d2, d2 * d, d2 * d2, v * d[:, None], v * d2[:, None]


def no_slip_fit(moments: tuple[Array, ...], depth: Array) -> Array:
    """The fluid's velocity beside a no-slip wall at rest, continued through it: the
    kernel-weighted least-squares fit v(d) = a d + b d^2 (vanishing on the surface, d = 0)
    to the fluid in reach, evaluated at d = -``depth``:

        [<d^2> <d^3>] [a]   [<v d>  ]
        [<d^3> <d^4>] [b] = [<v d^2>],     v_w = -a depth + b depth^2,

    the means <.> Shepard's (``no_slip_moments`` extrapolated).  Exact for the profile of a
    developed laminar flow beside a wall (a parabola, Poiseuille's and Couette's), where
    Adami's v_w = -<v> is not: that shows the fluid too little drag when the wall is a few
    spacings deep, as the deepest wall particles see fluid nearer the wall than they are
    deep (in the exact developed flow of a pipe 8 spacings across, the viscous force on
    the ring beside the wall fell 23 % short of the pressure gradient with -<v>, 4.5 %
    with this fit).  Where the fluid in reach spans too narrow a band of d for the quadratic
    (determinant under 1 % of <d^2> <d^4>), the linear fit a = <v d> / <d^2>.

    Args:
        moments: the extrapolated (d^2, d^3, d^4, v d, v d^2), [M] and [M, dim].
        depth: [M] each point's depth beyond the surface (>= 0).

    Returns:
        [M, dim] the velocities v_w.
    """
    m2, m3, m4, vd, vd2 = moments
    det = m2 * m4 - m3 * m3
    quad = det > 0.01 * m2 * m4
    safe = jnp.where(quad, det, 1.0)[:, None]
    a = jnp.where(quad[:, None], (vd * m4[:, None] - vd2 * m3[:, None]) / safe,
                  vd / jnp.maximum(m2, 1e-300)[:, None])  # fmt: skip
    b = jnp.where(quad[:, None], (vd2 * m2[:, None] - vd * m3[:, None]) / safe, 0.0)
    dw = depth[:, None]
    return -a * dw + b * dw * dw


def wall_velocity(walls: Walls, x: Array, v: Array, moments: tuple | None = None) -> Array:
    """The velocity a generalised wall particle at ``x`` shows the fluid in the viscous
    terms, from the fluid's extrapolated velocity ``v`` (the wall at rest; Adami et al.
    2012, eq. 23): its mirror across each surface the particle lies beyond (free slip: the
    normal part reversed, the tangential kept, as a ghost image's), or beyond a no-slip
    surface the fluid's velocity continued through the wall (``no_slip_fit`` of the
    extrapolated ``moments``; None: Adami's -v)."""
    out = v
    for s in walls.surfaces:
        if periodic(s) or s.no_slip:
            continue
        past = s.distance(x) < 0
        out = jnp.where(past[:, None], _reflect(s, x, out)[1], out)
    d = no_slip_distance(walls, x)
    if d is None:
        return out
    inner = -v if moments is None else no_slip_fit(moments, jnp.maximum(-d, 0.0))
    return jnp.where((d < 0)[:, None], inner, out)


def reflect_back(walls: Walls, x: Array, v: Array, fluid: Array) -> tuple[Array, Array, Array]:
    """Specular reflection of the fluid particles beyond a surface (wrapping at a periodic
    end); also returns how many were reflected (wraps not counted)."""
    count = jnp.asarray(0, jnp.int32)
    for i in walls.reflect:
        s = walls.surfaces[i]
        beyond = fluid & (s.distance(x) < 0)
        rx, rv = _reflect(s, x, v)
        x = jnp.where(beyond[:, None], rx, x)
        v = jnp.where(beyond[:, None], rv, v)
        if not periodic(s):
            count = count + jnp.sum(beyond).astype(jnp.int32)
    return x, v, count


def periodic(surface) -> bool:
    """True for a plane whose far side is the other end of a periodic box."""
    return isinstance(surface, Plane) and surface.period is not None


def beyond(walls: Walls, x: Array) -> Array:
    """Boolean per point: beyond some wall surface (pure ``jnp``)."""
    out = jnp.zeros(x.shape[0], bool)
    for s in walls.surfaces:
        if not periodic(s):  # beyond a periodic end is the other end, not outside
            out = out | (s.distance(x) < 0)
    return out


def outside(walls: Walls, x) -> np.ndarray:
    """``beyond`` on the host, for arrays of a frame."""
    return np.asarray(beyond(walls, jnp.asarray(x)))
