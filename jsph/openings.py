"""Open boundaries: fluid entering and leaving through buffer zones, on a pool of fixed size.

An ``OpenEnd`` is the plane x[axis] = position with the fluid on its ``side`` and a buffer
``depth`` deep beyond it (at least the kernel support, so that a fluid particle at the plane
has a full support).  Buffer particles (``kind == BUFFER``) are not integrated: each
evaluation gives them the fluid's velocity, pressure, internal energy and h beside the
plane, Shepard-averaged over the fluid in reach (``physics.wall_extrapolation`` with the
buffer as its target: a zero-gradient, transmissive condition), or the characteristic
state against a far state (``characteristic``), or a prescribed velocity or pressure; the
density follows from the EOS, the mass from the density at the particle's volume, and they
drift with their velocity (``integrate.extrapolated_boundaries``).  After each step
(``transfer``):

* a fluid particle that crossed the plane becomes a buffer particle;
* a buffer particle that crossed the plane into the fluid becomes fluid, and a copy of it
  takes a spare slot ``depth`` behind it, so the buffer stays full (an inlet);
* a buffer particle beyond the buffer's outer face leaves: its slot becomes spare (an
  outlet).

Spare slots (``kind == SPARE``) wait at fixed points far from everything and apart from each
other (``Openings.parked``), so that they meet no particle in the sums, and the arrays keep
their shapes through the jitted scan.  A step that needs more spare slots than are left
sets ``short``: the run stops and names the pool size; no particle is dropped silently.  A
particle that goes back and forth across a plane spawns a copy each time it enters: in a
flow that reverses at a plane the buffer fills up (the shapes hold, the pool is spent).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from .boundaries import BUFFER, FLUID, SPARE
from .state import Particles

__all__ = [
    "OpenEnd",
    "Openings",
    "transfer",
    "buffer_state",
    "buffer_ends",
    "characteristic",
    "end_means",
    "region",
]


@dataclass(frozen=True)
class OpenEnd:
    """An inflow or outflow plane x[axis] = position, the fluid on ``side`` (+1: above).

    The buffer's state is the fluid's beside the plane (zero gradient), or with ``far``, an
    ideal gas's state (rho, u, p) beyond the end (u along ``axis``), the state of the
    characteristic condition (``characteristic``): the invariants that enter the fluid from
    that state, those that leave it from the fluid's.  ``velocity`` (one component per axis)
    or ``pressure``, when given, is imposed on the buffer in place of either (a velocity
    inlet, a pressure outlet).  With ``radius`` the imposed velocity is the mean of a
    developed pipe flow along the end's axis through the origin: the buffer takes
    2 velocity (1 - r^2 / R^2) at distance r from that line (0 beyond R).
    """

    axis: int
    position: float
    side: int
    depth: float
    velocity: tuple[float, ...] | None = None
    pressure: float | None = None
    far: tuple[float, float, float] | None = None
    radius: float | None = None

    def __post_init__(self):
        if self.side not in (1, -1):
            raise ValueError(f"an open end's side must be +1 or -1, got {self.side}")
        if not self.depth > 0:
            raise ValueError(f"an open end's buffer depth must be positive, got {self.depth}")
        if self.pressure is not None and not self.pressure >= 0:
            raise ValueError(f"an open end's pressure must be >= 0, got {self.pressure}")
        if self.radius is not None and not (self.radius > 0 and self.velocity is not None):
            raise ValueError(f"an open end's radius must be > 0 with a velocity, got {self.radius}")
        if self.far is not None and not (len(self.far) == 3 and self.far[0] > 0 < self.far[2]):
            raise ValueError(f"an open end's far state needs rho > 0, u, p > 0, got {self.far}")

    def distance(self, x: Array) -> Array:
        """Signed distance into the fluid (negative in the buffer and beyond)."""
        return self.side * (x[..., self.axis] - self.position)


@dataclass(frozen=True)
class Openings:
    """The open ends of a scene (static) and where its spare slots wait.

    Spare slot i waits at x[0] = ``park`` + i ``gap`` (the other coordinates 0): pick
    ``park`` beyond the whole flow and ``gap`` beyond the neighbour search's reach.
    """

    ends: tuple[OpenEnd, ...]
    park: float
    gap: float

    def __post_init__(self):
        if not self.ends:
            raise ValueError("Openings needs at least one open end")
        if not self.gap > 0:
            raise ValueError(f"the spare slots' gap must be positive, got {self.gap}")

    def parked(self, n: int, dim: int, dtype=jnp.float64) -> Array:
        """The waiting points of slots 0 .. n-1, [n, dim]."""
        x = jnp.zeros((n, dim), dtype)
        return x.at[:, 0].set(self.park + self.gap * jnp.arange(n, dtype=dtype))

    def parked_np(self, n: int, dim: int) -> np.ndarray:
        """``parked`` on the host (a scene's layout)."""
        x = np.zeros((n, dim))
        x[:, 0] = self.park + self.gap * np.arange(n)
        return x


def region(openings: Openings, x: Array) -> tuple[Array, Array, Array]:
    """Per point: inside the fluid (on the fluid side of every plane), beyond some buffer's
    outer face, and the end whose plane is nearest (the smallest signed distance)."""
    d = jnp.stack([e.distance(x) for e in openings.ends])  # [E, N]
    depth = jnp.asarray([e.depth for e in openings.ends], x.dtype)[:, None]
    inside = jnp.all(d >= 0, axis=0)
    gone = jnp.any(d < -depth, axis=0)
    return inside, gone, jnp.argmin(d, axis=0)


def buffer_ends(openings: Openings, p: Particles) -> Array:
    """Per particle, the index of the end whose buffer holds it (the plane nearest it), or
    the number of ends for a particle in no buffer."""
    _, _, near = region(openings, p.x)
    return jnp.where(p.kind == BUFFER, near, len(openings.ends))


def end_means(openings: Openings, end: Array, have: Array, values: tuple) -> tuple:
    """Each field's mean over the buffer particles of each end that ``have`` a value, given
    to its buffer particles that do not (those out of reach of the fluid and of the buffer
    that has values: the deep part of a buffer beside compressed gas, whose h is short).
    An end with no particle that has a value leaves its values as they are; ``end`` is
    ``buffer_ends``.

    Returns the fields and the particles given a value (as ``have``, and those filled)."""
    n_ends = len(openings.ends)
    src = jnp.where(have, end, n_ends)  # n_ends: not counted
    count = jax.ops.segment_sum(jnp.ones(src.shape, values[0].dtype), src, n_ends + 1)
    fill = (end < n_ends) & ~have & (count[end] > 0)
    out = []
    for f in values:
        total = jax.ops.segment_sum(f, src, n_ends + 1)
        shape = (-1,) + (1,) * (f.ndim - 1)
        mean = total / jnp.maximum(count, 1.0).reshape(shape)
        out.append(jnp.where(fill.reshape(shape), mean[end], f))
    return tuple(out), have | fill


def characteristic(end: OpenEnd, gamma: float, rho: Array, v: Array, p: Array):
    """The characteristic (Riemann-invariant) state of an ideal gas at an open end, from the
    fluid's state (rho, v, p) beside it and the end's far state.

    Along the normal n into the fluid (u_n = n . v) the invariants
    J+ = u_n + 2 c / (gamma - 1) and J- = u_n - 2 c / (gamma - 1) travel at u_n + c and
    u_n - c, the entropy s = p / rho^gamma and the tangential velocity at u_n.  Each is
    taken from the far state where it travels into the fluid (speed > 0) and from the fluid
    where it leaves; then u_n = (J+ + J-) / 2, c = (gamma - 1) (J+ - J-) / 4,
    rho = (c^2 / (gamma s))^(1 / (gamma - 1)), p = s rho^gamma.  Across a simple wave that
    leaves through the end (a rarefaction) the incoming invariant is the far state's, so the
    wave leaves without reflection; a shock that leaves changes the state beyond, which the
    far state does not know (zero gradient suits that end better).  Thompson (1987), J.
    Comput. Phys. 68, 1; for SPH buffers, Lastiwka, Basa & Quinlan (2009), Int. J. Numer.
    Meth. Fluids 61, 709.

    Args:
        end: the open end (its ``far`` state, axis and side).
        gamma: the ideal gas's ratio of specific heats.
        rho, v, p: the fluid's state extrapolated onto the buffer, [N], [N, d], [N].

    Returns:
        (rho, v, p) of the condition, [N], [N, d], [N].
    """
    g1 = gamma - 1.0
    rho_f, u_f, p_f = end.far
    n = end.side
    c = jnp.sqrt(gamma * jnp.maximum(p, 0.0) / rho)
    un = n * v[:, end.axis]
    c_far = (gamma * p_f / rho_f) ** 0.5
    un_far = n * u_f
    j_in = jnp.where(un + c > 0, un_far + 2 * c_far / g1, un + 2 * c / g1)
    j_out = jnp.where(un - c > 0, un_far - 2 * c_far / g1, un - 2 * c / g1)
    inflow = un > 0
    s = jnp.where(inflow, p_f / rho_f**gamma, p / rho**gamma)
    u_new = 0.5 * (j_in + j_out)
    c_new = jnp.maximum(0.25 * g1 * (j_in - j_out), 0.0)
    rho_new = (c_new**2 / (gamma * s)) ** (1.0 / g1)
    v_new = jnp.where(inflow[:, None], 0.0, v)  # the far state's tangential velocity: 0
    v_new = v_new.at[:, end.axis].set(n * u_new)
    return rho_new, v_new, s * rho_new**gamma


def buffer_state(openings: Openings, end: Array, x: Array, rho: Array, v: Array, pres: Array,
                 gamma: float | None) -> tuple[Array, Array, Array]:  # fmt: skip
    """The buffer's density, velocity and pressure from the fluid's extrapolated ones: each
    end's ``characteristic`` state where it has a far state, then its imposed velocity (at
    the positions ``x``, for a developed profile) and pressure (the fluid's values
    elsewhere; ``end``: ``buffer_ends``; ``gamma``: the ideal gas's, None for another EOS,
    which takes no far state)."""
    for k, e in enumerate(openings.ends):
        mine = end == k
        if e.far is not None:
            r_c, v_c, p_c = characteristic(e, gamma, rho, v, pres)
            rho = jnp.where(mine, r_c, rho)
            v = jnp.where(mine[:, None], v_c, v)
            pres = jnp.where(mine, p_c, pres)
        if e.velocity is not None:
            given = jnp.broadcast_to(jnp.asarray(e.velocity, v.dtype), v.shape)
            if e.radius is not None:  # the developed profile 2 U (1 - r^2 / R^2)
                across = jnp.arange(x.shape[-1]) != e.axis
                r2 = jnp.sum(jnp.where(across, x * x, 0.0), axis=-1) / e.radius**2
                given = given * (2.0 * jnp.maximum(1.0 - r2, 0.0))[:, None]
            v = jnp.where(mine[:, None], given, v)
        if e.pressure is not None:
            pres = jnp.where(mine, jnp.asarray(e.pressure, pres.dtype), pres)
    return rho, v, pres


def transfer(openings: Openings, p: Particles) -> tuple[Particles, Array, Array, Array]:
    """Particles across the open ends after a step (see the module docstring; pure ``jnp``).

    Returns the particles, how many entered the fluid (each spawning a copy at the back of
    its buffer), how many left through an outer face, and whether the spare slots ran short
    (then some entering particles have no copy, and the run must stop).
    """
    n, dim = p.x.shape
    inside, gone, near = region(openings, p.x)
    kind = p.kind
    fluid, buffer = kind == FLUID, kind == BUFFER
    out = fluid & ~inside  # fluid into a buffer
    enter = buffer & inside  # buffer into the fluid
    leave = (buffer | out) & gone  # beyond an outer face (within one step of the plane's
    # depth, a fast particle may cross a whole buffer)
    kind = jnp.where(out, BUFFER, kind)
    kind = jnp.where(enter, FLUID, kind)
    kind = jnp.where(leave, SPARE, kind)
    park = openings.parked(n, dim, p.x.dtype)
    x = jnp.where(leave[:, None], park, p.x)
    v = jnp.where(leave[:, None], 0.0, p.v)
    # the copies: entering particle number r takes the r-th spare slot, shifted back by its
    # end's depth along its axis
    spare = kind == SPARE
    slots = jnp.nonzero(spare, size=n, fill_value=n)[0]
    rank = jnp.cumsum(enter) - 1
    slot = jnp.where(enter, slots[jnp.clip(rank, 0, n - 1)], n)  # n: no copy
    short = jnp.sum(enter) > jnp.sum(spare)
    axis = jnp.asarray([e.axis for e in openings.ends])[near]
    back = jnp.asarray([e.side * e.depth for e in openings.ends], p.x.dtype)[near]
    shift = jnp.where(jnp.arange(dim)[None, :] == axis[:, None], back[:, None], 0.0)

    def put(a, b):  # a with the entering particles' b copied into their slots
        return a.at[slot].set(b, mode="drop")

    x = put(x, p.x - shift)
    v = put(v, p.v)
    kind = put(kind, jnp.full(n, BUFFER, kind.dtype))
    mobile = jnp.where(out | leave, False, jnp.where(enter, True, p.mobile))
    mobile = put(mobile, jnp.zeros(n, bool))
    fields = {k: put(getattr(p, k), getattr(p, k)) for k in ("rho", "e", "m", "h")}
    zero = {k: put(getattr(p, k), jnp.zeros_like(getattr(p, k))) for k in ("dv", "de", "drho")}
    extra = {}
    if p.av is not None:
        extra["av"] = put(p.av, p.av)
    if p.phase is not None:
        extra["phase"] = put(p.phase, p.phase)
    q = p._replace(x=x, v=v, kind=kind, mobile=mobile, **fields, **zero, **extra)
    return q, jnp.sum(enter).astype(jnp.int32), jnp.sum(leave).astype(jnp.int32), short
