"""Rates, the leap-frog step, and the chunked rollout.

``make_step(scene, search)`` returns a pure ``step(carry, params) -> carry`` (drift-kick-drift
leap-frog, second order); ``scan_steps`` runs it under ``lax.scan``.  ``run`` is the host
driver: it scans in chunks, and between chunks checks for neighbour-buffer overflow (then
reallocates and reruns that chunk) and for non-finite fields, writes a frame and reports
progress, so the host syncs once per chunk, never once per step.
"""

from __future__ import annotations

import functools
import time
from collections import OrderedDict
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from . import boundaries as bd
from . import native, physics
from . import neighbours as nb
from . import openings as op
from .eos import IdealGas, Phases
from .scene import Scene
from .state import Params, Particles

__all__ = [
    "Carry",
    "RunResult",
    "SimulationError",
    "evaluate",
    "make_step",
    "scan_steps",
    "initial_carry",
    "start_carry",
    "density_at",
    "compile_chunk",
    "run",
    "state_of",
    "restore",
    "total_energy",
    "total_momentum",
]


class SimulationError(RuntimeError):
    """A run that cannot give an honest answer (non-finite fields, runaway buffers).

    ``frames`` holds the frames completed before the failure (also written, when the run
    writes a file), ``particles`` the state where it stopped (host arrays) and ``leaked``
    the leak count by then, when known.
    """

    def __init__(self, message: str, *, frames=None, particles=None, leaked: int | None = None):
        super().__init__(message)
        self.frames = frames if frames is not None else []
        self.particles = particles
        self.leaked = leaked


class Carry(NamedTuple):
    """Everything the scan carries from step to step."""

    particles: Particles
    nbrs: Any
    dt_next: Array  # the time-step rule evaluated at the current state
    t_end: Array
    steps: Array  # steps taken with dt > 0
    overflow: Array  # sticky: a neighbour buffer overflowed during this chunk
    bad_step: Array  # first step with a non-finite field, -1 if none
    bad_field: Array  # index into CHECKED of the first non-finite field
    bad_particle: Array  # a particle where it is non-finite
    bad_t: Array  # the time at the start of that step
    courant_max: Array  # largest dt / (Courant-1 limit), at t = 0 and after each step
    dt_min: Array  # smallest dt taken
    crossed: Array  # [N] bool, sticky: the particle has been beyond a wall surface at a
    # step's end, after the backstop (reflecting walls) acted: a leak
    through: Array  # [N] bool, sticky: the particle went beyond a wall surface in a step,
    # before any backstop acted: the wall model itself let it through
    reflections: Array  # crossings turned back by reflecting walls
    spawned: Array  # particles that entered the fluid through an open end (each copied
    # into a spare slot at the back of its buffer; jsph.openings)
    removed: Array  # particles that left through an open end's outer face
    short: Array  # sticky: an open end needed more spare slots than were left


CHECKED = ("rho", "e", "v", "x", "h")  # checked for NaN/Inf every step (the first one named)
COURANT_REFUSE = 2.0  # a fixed dt beyond this multiple of the Courant-1 limit stops a run


GRADH_MARGIN = 1.2  # grad-h solves h within this factor of its estimate; the search covers it


def cutoff_radius(scene: Scene, h: Array) -> Array:
    """The 1D search's cut-offs (``SortedNeighbours``): support x h_a per particle, so that
    the list holds the pairs within the pair-mean kernel's support; grad-h gives each h_a its
    own kernel and solves it within ``GRADH_MARGIN`` of h_a, so there the cut-off is
    ``GRADH_MARGIN`` x support x h_a, for the search's pairs="max" (``sorted_search``)."""
    if scene.h_mode == "gradh":
        return GRADH_MARGIN * scene.kernel.support * h
    return scene.kernel.support * h


def sorted_search(scene: Scene, **options) -> nb.SortedNeighbours:
    """The 1D search for ``scene``: pairs within the pair-mean cut-off, or for grad-h within
    either particle's own (``SortedNeighbours(pairs="max")``)."""
    return nb.SortedNeighbours(pairs="max" if scene.h_mode == "gradh" else "mean", **options)


def smoothing_length(scene: Scene, p: Particles) -> Array:
    if scene.h_mode in ("adaptive", "gradh"):  # grad-h: the estimate its solve starts from
        h = physics.adaptive_h(p.m, p.rho, scene.eta, scene.dim)
        if scene.h_max is not None:
            h = jnp.minimum(h, scene.h_max)
        return jnp.where(p.mobile, h, p.h)
    return p.h


class Extrapolated(NamedTuple):
    """The state of the particles extrapolated from the fluid (generalised walls, buffers)
    that an evaluation used (``extrapolated_boundaries``), [N] or [N, d] each."""

    rho: Array
    e: Array
    m: Array
    va: Array  # the velocities the viscous terms saw (a wall's: the fluid's, mirrored)
    h: Array  # the h to store for the next list
    v: Array  # the velocities to store (a buffer's: the fluid's, or the end's imposed one)
    target: Array  # [N] bool: the particles extrapolated onto


class Forces(NamedTuple):
    """What one evaluation of the equations gives at a state (rows: see ``physics``)."""

    pairs: physics.Pairs
    t_ab: Array  # P_a/rho_a^2 + P_b/rho_b^2 + Pi_ab per pair
    pressure: Array  # [N]
    rho: Array  # [N]
    h: Array  # [N]
    dv: Array  # [N, d]
    dt_rule: Array  # the next step: fixed, or cfl x dt_limit
    dt_limit: Array  # the stability limit (Courant number 1)
    dav: Any  # the switch's terms (``_switch_terms``; None without a switch)
    pi: Array  # [R, K] Pi_ab (zeros without viscosity)
    gradh: physics.GradH | None  # own-h kernel gradients (h_mode "gradh" only)
    omega: Array | None  # [N] the grad-h factors Omega_a
    g_e: BlockedTerms | NativeTerms | tuple | None  # the pair terms heating needs: blocked
    # forces, a BlockedTerms; compiled ones, NativeTerms; pairs evaluated once, a
    # PairOnceTerms per pair set; else None
    cols: Callable  # per-particle field -> neighbour columns (ghost images appended)
    cols_v: Callable  # vectors -> neighbour columns (images reflected; velocity=False: a
    # geometric vector, mirrored also at no-slip walls)
    m_cols: Array  # masses of the neighbour columns (images scaled, see boundaries)
    p_cols: Array  # pressures of the neighbour columns (images: hydrostatic, see below)
    rho_cols: Array  # densities of the neighbour columns
    wall: Extrapolated | None = None  # generalised walls and open ends' buffers: their
    # state the forces were taken at (``extrapolated_boundaries``)


def n_rows(scene: Scene, p: Particles) -> int:
    """Particles that need a neighbour row: all, or all but the wall particles when they
    need no sums of their own (``Walls.walls_have_rows``); an open end's buffer and spare
    slots keep theirs, as they turn into fluid."""
    w = scene.walls
    if w is not None and not w.walls_have_rows():  # walls come last (Particles.validate)
        return int(np.sum(np.asarray(p.kind) != bd.WALL))
    return p.n


def interaction_radius(scene: Scene, h: Array) -> Array:
    """Per-particle kernel support radius."""
    return scene.kernel.support * h


def allocate(scene: Scene, search, p: Particles, extra: int = 0):
    """Allocate the neighbour list for the state ``p`` (host call).

    Also where a scene that asks for the compiled pair sums learns, before anything is
    traced, that they cannot be built here.
    """
    if scene.native and not native.available():
        raise RuntimeError(
            f"Scene(native=True): jsph's compiled pair sums are unavailable here "
            f"({native.why_unavailable()}); use native=False"
        )
    h = smoothing_length(scene, p)
    if isinstance(search, nb.SortedNeighbours):
        return search.allocate(p.x, np.asarray(cutoff_radius(scene, h)), extra_capacity=extra)
    radius = interaction_radius(scene, h)
    rows = n_rows(scene, p)
    if scene.walls is not None and scene.walls.ghost:
        return bd.ghost_allocate(scene.walls, search, p.x, p.v, p.kind, radius, rows, extra)
    return search.allocate(p.x, radius, extra_capacity=extra, rows=rows, live=_live(scene, p))


def _live(scene: Scene, p: Particles) -> Array | None:
    """The points the 2D/3D search must place in its box: all but an open end's spare
    slots, which wait outside it (None: all)."""
    return None if scene.openings is None else p.kind != bd.SPARE


def _columns(scene: Scene, search, p: Particles, nbrs, h: Array):
    """Update the list; the neighbour columns' positions and velocities, and the maps."""
    walls = scene.walls
    if isinstance(search, nb.SortedNeighbours):
        nbrs = search.update(p.x, nbrs, cutoff_radius(scene, h))
    elif walls is not None and walls.ghost:
        radius = interaction_radius(scene, h)
        nbrs, xa, va = bd.ghost_update(walls, search, p.x, p.v, p.kind, nbrs, radius)
        src = nbrs.src

        def cols_v(v, velocity=True):
            return jnp.concatenate([v, bd.images(walls, p.x, v, src, velocity)[1]])

        m_cols = jnp.concatenate([p.m, bd.image_mass(walls, p.x, p.m, src)])
        return nbrs, xa, va, (lambda a: bd.extend(a, src)), cols_v, m_cols
    else:
        nbrs = search.update(p.x, nbrs, interaction_radius(scene, h), live=_live(scene, p))
    return nbrs, p.x, p.v, (lambda a: a), (lambda v, velocity=True: v), p.m


def _evolves(scene: Scene, p: Particles) -> Array:
    """Particles whose density and energy evolve: the mobile ones, and dynamic walls (but
    not generalised ones, whose state is extrapolated)."""
    if scene.walls is not None and scene.walls.dynamic and not scene.walls.extrapolate:
        return p.mobile | (p.kind == bd.WALL)
    return p.mobile


def _pad(a: Array, n: int) -> Array:
    """Row results padded with zeros to all n particles."""
    if a.shape[0] == n:
        return a
    return jnp.concatenate([a, jnp.zeros((n - a.shape[0],) + a.shape[1:], a.dtype)])


def eos_of(scene: Scene, phase: Array | None):
    """The scene's EOS, with the particles' phases bound when it has several."""
    if isinstance(scene.eos, Phases):
        if phase is None:
            raise ValueError("a scene of several phases needs particles with a phase field")
        return scene.eos.bind(phase)
    return scene.eos


def state_columns(scene: Scene, p: Particles, cols, xa: Array, pres: Array, rho: Array):
    """Pressure and density of the neighbour columns.

    A ghost image copies its source's fields; under gravity its pressure is made
    hydrostatic instead, p_img = p_src + rho_src g . (x_img - x_src).  A plain copy would
    set dp/dn = 0 at the wall, so the fluid beside a floor would lack the pressure gradient
    that holds it up.  The image keeps its source's density, hence its volume m / rho: in a
    gas under a background pressure p_b, a mirror image whose volume differed by 5e-4 from
    its source's pushed the top layer down at half of g (measured; p_b / rho times the
    volume difference, over h).
    """
    pc, rc = cols(pres), cols(rho)
    walls = scene.walls
    if scene.gravity is None or walls is None or not walls.ghost or xa.shape[0] == p.n:
        return pc, rc
    n = p.n
    g = _gravity(scene, xa.dtype)
    for s in walls.surfaces:  # a periodic image is the same fluid, at the same pressure
        if bd.periodic(s):
            g = g.at[s.axis].set(0.0)
    lift = jnp.sum((xa[n:] - cols(p.x)[n:]) * g, axis=-1)
    return jnp.concatenate([pc[:n], pc[n:] + rc[n:] * lift]), rc


def forces(scene: Scene, search, p: Particles, nbrs, params: Params) -> tuple[Forces, Any]:
    """Density (summation form), pressure and acceleration at the state ``p``.

    Returns the forces and the updated neighbour list.  With generalised walls
    (``Walls.extrapolate``) or open ends (``Scene.openings``) the wall and buffer particles'
    state is extrapolated from the fluid first, and ``Forces.wall`` carries it.
    """
    h = smoothing_length(scene, p)
    nbrs, xa, va, cols, cols_v, m_cols = _columns(scene, search, p, nbrs, h)
    walls = scene.walls
    include = None
    if walls is not None and not walls.sums_include_walls():
        include = cols(p.kind == bd.FLUID)
    if extrapolates(scene):  # no ghost images: the columns are the points
        p, va, h, h_next, target = extrapolated_boundaries(scene, p, h, nbrs.idx)
        f = _forces_at(scene, p, params, h, nbrs, xa, va, cols, cols_v, p.m, include)
        return f._replace(wall=Extrapolated(p.rho, p.e, p.m, va, h_next, p.v, target)), nbrs
    return _forces_at(scene, p, params, h, nbrs, xa, va, cols, cols_v, m_cols, include), nbrs


def extrapolates(scene: Scene) -> bool:
    """The scene has particles whose state is the fluid's extrapolated: generalised walls
    (``Walls.extrapolate``) or open ends' buffers (``Scene.openings``)."""
    return (scene.walls is not None and scene.walls.extrapolate) or scene.openings is not None


def extrapolated_boundaries(scene: Scene, p: Particles, h: Array, idx: Array):
    """The state with the generalised wall and buffer particles' fields extrapolated from the
    fluid in reach, Shepard-averaged (``physics.wall_extrapolation``): pressure, internal
    energy and smoothing length, the density then from the EOS.

    * Each keeps its volume m / rho, its mass following the density, so that it weighs in
      the fluid's density sums as the fluid beside it does (a buffer that kept its mass
      when a shock reached it weighed in at its old number density: the fluid beside it
      expanded, and the outflow sent a rarefaction back, measured on the open tube).
    * A wall particle shows the viscous terms the fluid's velocity mirrored
      (``boundaries.wall_velocity``).  Its h is
      the fluid's in reach, so that each fluid particle meets the wall at its own
      resolution (h_ab ~ h_a; with the wall's own, finer or coarser, h the kernel sums near
      the wall lose or gain weight).
    * A buffer particle of an open end takes the fluid's velocity as its own, or the end's
      prescribed velocity or pressure (``openings.buffer_state``), and enters the fluid with
      the mass it has then.

    A particle with no fluid in reach keeps its state.

    Returns ``(q, va, h, h_next, target)``: ``va`` the velocities the viscous terms see,
    ``target`` the particles extrapolated onto.  The list
    was updated with the stored h (the one extrapolated at the previous evaluation), so it
    covers no more than that: the sums take an extrapolated particle's h as min(extrapolated,
    stored), and ``h_next``, the extrapolated one, is stored for the next list.  With the
    extrapolated h alone, a wall h that grew within a step met a list without the pairs at
    its new reach (a run and its restart, whose fresh list had them, differed by 0.2 % in a
    wall particle's e)."""
    eos = eos_of(scene, p.phase)
    g = None if scene.gravity is None else _gravity(scene, p.x.dtype)
    pres = eos.pressure(p.rho, p.e)
    walls = scene.walls
    wall = (p.kind == bd.WALL) if walls is not None and walls.extrapolate else None
    buffer = (p.kind == bd.BUFFER) if scene.openings is not None else None
    fluid = p.kind == bd.FLUID
    target = functools.reduce(jnp.logical_or, [t for t in (wall, buffer) if t is not None])
    pairs = None if scene.native else physics.geometry(p.x, h, idx, scene.kernel, scene.dim)

    def shepard(source, onto, values, grav):
        if scene.native:
            return native.wall_extrapolation(p.x, h, idx, source, onto, values, p.rho, grav,
                                             kernel=scene.kernel, dim=scene.dim)  # fmt: skip
        return physics.wall_extrapolation(pairs, source, onto, values, p.rho, grav)

    slip_d = None if wall is None else bd.no_slip_distance(walls, p.x)
    extra = () if slip_d is None else bd.no_slip_moments(slip_d, p.v)
    den, (p_w, e_w, v_w, h_w, *fit), lift = shepard(fluid, target, (pres, p.e, p.v, h, *extra), g)
    got = target & (den > 0)
    p_w = p_w + lift
    if buffer is not None:
        end = op.buffer_ends(scene.openings, p)
        # a buffer deeper than the fluid's reach: the values of the buffer in reach that has
        # them (zero gradient all through), and beyond that the mean of its end's (else it
        # would keep a stale state and stand still while the rest of an inlet's buffer
        # moved on)
        miss = buffer & ~got

        def pick(mask, a, b):
            return jnp.where(mask if a.ndim == 1 else mask[:, None], a, b)

        pairs_w = (p_w, e_w, v_w, h_w)
        full = tuple(pick(got, a, b) for a, b in zip(pairs_w, (pres, p.e, p.v, h), strict=True))
        den2, more, _ = shepard(buffer & got, miss, full, None)
        fill = miss & (den2 > 0)
        p_w, e_w, v_w, h_w = (pick(fill, b, a) for a, b in zip(pairs_w, more, strict=True))
        have = got | fill  # and deeper still: the mean of the end's buffer that has them
        (p_w, e_w, v_w, h_w), got = op.end_means(scene.openings, end, have, (p_w, e_w, v_w, h_w))
    v, va = p.v, p.v
    e = jnp.where(got, e_w, p.e)
    rho = jnp.where(got, eos.density(p_w, e), p.rho)
    if buffer is not None:  # the ends' conditions on the fluid's extrapolated state
        gas = isinstance(scene.eos, IdealGas)  # (Cole's EOS has a gamma too)
        gamma = scene.eos.gamma if gas else None
        r_b, v_b, p_b = op.buffer_state(scene.openings, end, p.x, rho, v_w, p_w, gamma)
        b = buffer & got
        if gas:  # e from rho and p; else barotropic, rho from p
            e = jnp.where(b, eos.energy(r_b, p_b), e)
            rho = jnp.where(b, r_b, rho)
        else:
            rho = jnp.where(b, eos.density(p_b, e), rho)
        v = jnp.where(b[:, None], v_b, v)
        va = v
    m = jnp.where(got, rho * (p.m / p.rho), p.m)  # at a fixed volume m / rho
    if wall is not None:
        w = wall & got
        va = jnp.where(w[:, None], bd.wall_velocity(walls, p.x, v_w, tuple(fit) or None), va)
    q = p._replace(rho=rho, e=e, m=m, v=v)
    return q, va, jnp.where(got, jnp.minimum(h_w, h), h), jnp.where(got, h_w, h), target


def _forces_at(scene: Scene, p: Particles, params: Params, h, nbrs, xa, va, cols, cols_v,
               m_cols, include) -> Forces:  # fmt: skip
    """``forces`` once the list is up to date: the walker that covers the scene."""
    n = p.n
    walls = scene.walls
    if scene.native:
        mirror = getattr(grid_list(nbrs), "mirror", None)  # each pair once, where kept
        return _native_forces(scene, p, params, h, nbrs.idx, xa, va, cols, cols_v, m_cols,
                              include, mirror)  # fmt: skip
    if pair_once(scene, nbrs):
        return _pair_once_forces(scene, p, params, h, grid_list(nbrs), xa, va, cols, cols_v,
                                 m_cols)  # fmt: skip
    if blocked(scene):
        out = _blocked_forces(scene, p, params, h, nbrs.idx, xa, va, cols, cols_v, m_cols,
                              include)  # fmt: skip
        return Forces(*out[:-2], cols, cols_v, m_cols, *out[-2:])
    pairs = physics.geometry(xa, cols(h), nbrs.idx, scene.kernel, scene.dim, include)
    nr = nbrs.idx.shape[0]
    rho = p.rho
    gh = omega = None
    if scene.h_mode == "gradh":
        evolves = _evolves(scene, p)
        gh = physics.grad_h_terms(
            pairs,
            m_cols,
            cols(h),
            scene.kernel,
            scene.dim,
            scene.eta,
            solve=p.mobile[:nr],
            h_max=scene.h_max,
            clip=GRADH_MARGIN,
        )
        rho = jnp.where(evolves, _pad(gh.rho, n), p.rho)
        omega = jnp.where(evolves, _pad(gh.omega, n), 1.0)
        h = jnp.where(p.mobile, _pad(gh.h[:nr], n), h)
    elif scene.density == "summation":
        rho_sum = _pad(
            physics.summation_density(pairs, m_cols, cols(h), scene.kernel, scene.dim), n
        )
        rho = jnp.where(_evolves(scene, p), rho_sum, p.rho)
    eos = eos_of(scene, p.phase)
    pres = eos.pressure(rho, p.e)
    pc, rc = state_columns(scene, p, cols, xa, pres, rho)
    c = eos.sound_speed(rho, p.e)
    phases = isinstance(scene.eos, Phases)
    t_ab = jnp.zeros_like(pairs.r) if phases else physics.pressure_term(pairs, pc, rc)
    mu_max = jnp.zeros(nr, rho.dtype)
    alpha, dav = params.alpha, None
    pi = jnp.zeros_like(t_ab)
    if scene.viscosity:
        av = cols(p.av) if scene.switch else None
        pi, mu = physics.viscosity(pairs, va, rc, cols(c), params, av=av)
        t_ab = t_ab + pi
        mu_max = jnp.max(mu, axis=1)
        if scene.switch:
            alpha = p.av[:nr]
            drho = sums = None  # Morris-Monaghan reads div v (eq. 7), the others their sums
            if scene.switch == "mm":
                drho = physics.continuity_rate(pairs, m_cols, va)
            else:
                sums = physics.sensor_sums(pairs, m_cols, rc, va, cols_v(p.dv), cols(c), pc)
            dav = _switch_terms(scene, p, drho, sums, rho, h, c, pres, params)
    if gh is not None:
        acc = physics.grad_h_momentum_rate(pairs, gh, m_cols, pc / (cols(omega) * rc**2), pi)
    elif phases:  # pressure in the interface form; eq. (5) carries the viscosity only
        acc = physics.interface_pressure_rate(pairs, m_cols, rc, pc)
        if scene.viscosity:
            acc = acc + physics.momentum_rate(pairs, m_cols, t_ab)
    else:
        acc = physics.momentum_rate(pairs, m_cols, t_ab)
    if scene.penalty:
        n1, n2 = scene.penalty_n
        acc = acc + physics.penalty_acceleration(
            pairs, m_cols, cols(p.phase), params.phase_d, params.phase_r0, n1, n2
        )
    nu = jnp.asarray(params.nu)
    if scene.laminar and phases:  # nu per phase: mu_a = rho_a nu[phase_a]
        mu_cols = rc * cols(nu[p.phase] if nu.ndim else jnp.broadcast_to(nu, p.rho.shape))
        acc = acc + physics.interface_viscosity(pairs, m_cols, rc, va, mu_cols)
    elif scene.laminar:
        acc = acc + physics.laminar_viscosity(pairs, m_cols, rc, va, nu)
    if scene.surface_tension:  # two phases: colour 1 on phase 1
        colour = cols((p.phase == 1).astype(rho.dtype))
        smooth = physics.smoothed_colour(
            pairs, m_cols, rc, colour, cols(h), scene.kernel, scene.dim
        )
        n_rows = physics.colour_gradient(pairs, m_cols, rc, cols(_pad(smooth, n)))
        n_cols = cols_v(_pad(n_rows, n), velocity=False)
        kappa = physics.curvature(pairs, m_cols, rc, n_cols, cols(h), scene.dim)
        acc = acc + physics.surface_tension_acceleration(kappa, n_rows, rho[:nr], params.sigma)
    lj_rate = None  # (not omega: that name holds the grad-h factors)
    if walls is not None and walls.lj:
        wall_pair = pairs.listed & physics.gather(cols(p.kind == bd.WALL), pairs.j)
        lj = (params.wall_d, params.wall_r0, walls.n1, walls.n2)
        acc = acc + bd.lj_acceleration(pairs.dx, pairs.r, wall_pair, *lj)
        lj_rate = bd.lj_frequency(
            pairs.dx, pairs.r, physics.relative_velocity(pairs, va), wall_pair, *lj
        )
    acc = _body_terms(scene, p, rho, acc)
    dv = _accelerations(scene, p, acc)
    c_dt = c
    if phases:  # the volume form's p_a term stiffens like a sound speed sqrt(p / rho)
        c_dt = jnp.maximum(c, jnp.sqrt(jnp.maximum(pres, 0.0) / rho))
    limit = _dt_limit(
        scene, h[:nr], c_dt[:nr], mu_max, dv[:nr], p.mobile[:nr], alpha, params.beta, lj_rate
    )
    if scene.laminar or scene.surface_tension:
        hmin = jnp.min(jnp.where(p.mobile[:nr], h[:nr], jnp.inf))
    if scene.laminar:  # explicit viscous diffusion: dt <= h^2 / (8 nu)
        limit = jnp.minimum(limit, hmin**2 / (8 * jnp.maximum(jnp.max(nu), 1e-300)))
    if scene.surface_tension:  # capillary waves: dt <= 0.25 sqrt(rho h^3 / (2 pi sigma))
        rmin = jnp.min(jnp.where(p.mobile[:nr], rho[:nr], jnp.inf))
        cap = 0.25 * jnp.sqrt(rmin * hmin**3 / (2 * jnp.pi * jnp.maximum(params.sigma, 1e-300)))
        limit = jnp.minimum(limit, cap)
    dt_rule = _dt_rule(scene, limit)
    return Forces(
        pairs, t_ab, pres, rho, h, dv, dt_rule, limit, dav, pi, gh, omega, None,
        cols, cols_v, m_cols, pc, rc,
    )  # fmt: skip


def _switch_terms(scene: Scene, p: Particles, drho_dt: Array, sums, rho, h, c, pres,
                  params: Params):  # fmt: skip
    """What the step needs to advance each particle's alpha (``advance_alpha``).
    Morris-Monaghan, from the rows' drho_a/dt of eq. (7) (div v_a = -drho_a/dt / rho_a):
    d alpha_a/dt (0 on fixed particles); the others, from the rows' ``physics.SensorSums``
    (``drho_dt`` None): (alpha_loc,a, 1 / tau_a) (fixed ones: alpha_a, 0)."""
    n = p.n
    if scene.switch == "mm":
        nr = drho_dt.shape[0]
        rate = physics.switch_rate(p.av[:nr], -drho_dt / rho[:nr], h[:nr], c[:nr], params)
        return jnp.where(p.mobile, _pad(rate, n), 0.0)
    nr = sums.vsig.shape[0]
    support = scene.kernel.support * h[:nr]
    if scene.switch == "cd":
        target = physics.cullen_dehnen_alpha(sums, support, params)
    else:
        if params.sensor is None:
            raise ValueError("switch='learned' needs Params.sensor (state.learned_sensor())")
        q = physics.sensor_features(sums, h[:nr], c[:nr], rho[:nr], pres[:nr])
        target = physics.learned_alpha(params.sensor, q, params)
    rate = params.av_decay * sums.vsig / support
    return (
        jnp.where(p.mobile, _pad(target, n), p.av),
        jnp.where(p.mobile, _pad(rate, n), 0.0),
    )


def advance_alpha(scene: Scene, av: Array, dav, dt: Array, params: Params) -> Array:
    """Each particle's alpha after a step dt of the scene's switch (``_switch_terms``):
    Morris-Monaghan's equation by Euler, clipped to [alpha_min, alpha]; Cullen-Dehnen's
    and the learned switch's jump-or-decay (``physics.relax_alpha``)."""
    if scene.switch == "mm":
        return jnp.clip(av + dt * dav, params.alpha_min, params.alpha)
    return physics.relax_alpha(av, *dav, dt)


def _body_terms(scene: Scene, p: Particles, rho: Array, acc: Array) -> Array:
    """The rows' ``acc`` plus the terms that need no pairs: an imposed -grad p (``drive``,
    G / rho_a) and the settling runs' damping (-v / tau)."""
    nr = acc.shape[0]
    if scene.drive is not None:
        acc = acc + jnp.asarray(scene.drive, acc.dtype) / rho[:nr, None]
    if scene.damping is not None:
        acc = acc - p.v[:nr] / scene.damping
    return acc


def _accelerations(scene: Scene, p: Particles, acc: Array) -> Array:
    """dv/dt of all particles: the rows' pair accelerations plus gravity, 0 on fixed ones."""
    return jnp.where(p.mobile[:, None], _pad(acc, p.n) + _gravity(scene, acc.dtype), 0.0)


def _dt_rule(scene: Scene, limit: Array) -> Array:
    """The next step: the scene's fixed dt, or CFL x the stability limit."""
    return jnp.asarray(scene.dt, limit.dtype) if scene.dt is not None else scene.cfl * limit


def _gravity(scene: Scene, dtype):
    """The body force per unit mass (zeros without gravity)."""
    if scene.gravity is None:
        return jnp.zeros(scene.dim, dtype)
    return jnp.asarray(scene.gravity, dtype)


def blocked(scene: Scene) -> bool:
    """Whether ``forces`` runs in row blocks (``Scene.block_rows``) for this scene: the
    pair-mean h, one phase, without density diffusion, laminar viscosity, interface terms,
    drive or damping; other scenes take the unblocked path."""
    return (
        scene.block_rows is not None
        and scene.h_mode != "gradh"
        and not isinstance(scene.eos, Phases)
        and not (scene.delta_sph or scene.laminar)
        and not (scene.penalty or scene.surface_tension)
        and scene.drive is None
        and scene.damping is None
    )


def _pressures(scene: Scene, p: Particles, rho: Array, cols, xa: Array):
    """Pressure and sound speed at ``rho`` (the scene's EOS), and the neighbour columns'
    pressure and density (``state_columns``)."""
    eos = eos_of(scene, p.phase)
    pres = eos.pressure(rho, p.e)
    pc, rc = state_columns(scene, p, cols, xa, pres, rho)
    return pres, eos.sound_speed(rho, p.e), pc, rc


def grid_list(nbrs):
    """The search's own list inside a ghost wrapper (or the list itself)."""
    return nbrs.nbrs if isinstance(nbrs, bd.GhostList) else nbrs


def pair_once(scene: Scene, nbrs) -> bool:
    """Whether ``forces`` sums each pair once (``_pair_once_forces``): a ``blocked`` scene
    with summation density, without the switch or conductivity and without wall particles
    (no walls, or ghost walls only), whose list was built split
    (``GridNeighbours(split=True)``).  Decided by the list's structure, at trace time."""
    w = scene.walls
    return (
        blocked(scene)
        and scene.density == "summation"
        and not (scene.switch or scene.conductivity)
        and getattr(grid_list(nbrs), "half", None) is not None
        and (w is None or (w.ghost and not w.lj and not w.dynamic))
    )


class PairOnceTerms(NamedTuple):
    """What the energy equation needs of one set of pairs evaluated once (a -> b, b > a)."""

    pairs: physics.Pairs  # geometry of the set (rows: ``row_ids`` for the spill)
    c_a: Array  # m_b (bracket seen by a) per pair: de_a += 1/2 c_a v_ab . grad_a W_ab
    c_b: Array  # m_a (bracket seen by b) per pair: de_b += 1/2 c_b v_ab . grad_a W_ab


def _onto_rows(vals: Array, row_ids: Array | None, nr: int) -> Array:
    """Sum a pair set's terms over each row: its dense rows, or a spill by ``row_ids``."""
    s = jnp.sum(vals, axis=1)
    if row_ids is None:
        return s
    return jax.ops.segment_sum(s, row_ids, num_segments=nr + 1)[:nr]


def _onto_cols(vals: Array, j: Array, nr: int) -> Array:
    """Add each pair's mirrored term onto its other end b (images, b >= nr, dropped)."""
    jj = jnp.where(j < nr, j, nr).reshape(-1)
    flat = vals.reshape((jj.shape[0],) + vals.shape[2:])
    return jax.ops.segment_sum(flat, jj, num_segments=nr + 1)[:nr]


def _pair_once_forces(scene: Scene, p: Particles, params: Params, h, lst, xa, va, cols,
                      cols_v, m_cols) -> Forces:  # fmt: skip
    """``forces`` with each pair evaluated once, b > a (``neighbours.split_pairs``).

    The sums are symmetric: W_ab = W_ba, grad_b W_ba = -grad_a W_ab and the bracket t_ab
    is the same seen from a or b, so a pair's term goes to a and, mirrored, to b:
        rho_a += m_b W_ab,  rho_b += m_a W_ab                                  # eq. (6)
        dv_a -= m_b t_ab grad_a W_ab,  dv_b += m_a t_ab grad_a W_ab            # eq. (5)
    Ghost images have no rows: their pairs are listed once already.  The pairs are two
    sets, the dense rows ``half`` [R, W] and the flat ``spill``; rows, then ``segment_sum``.
    Same equations as ``_blocked_forces``, summed in another order.
    """
    n = p.n
    nr = lst.half.shape[0]
    kern, dim = scene.kernel, scene.dim
    hc = cols(h)
    sets = ((None, lst.half), (lst.spill[:, 0], lst.spill[:, 1:]))
    geo = [physics.geometry(xa, hc, j, kern, dim, row_ids=r) for r, j in sets]
    m_a = [physics.rows(m_cols, g)[:, None] for g in geo]
    m_b = [physics.gather(m_cols, g.j) for g in geo]
    rho_rows = m_cols[:nr] * kern.w(jnp.zeros(nr, xa.dtype), hc[:nr], dim)  # self terms
    for (r, j), g, ma, mb in zip(sets, geo, m_a, m_b, strict=True):
        rho_rows = rho_rows + _onto_rows(mb * g.w, r, nr) + _onto_cols(ma * g.w, j, nr)
    rho = jnp.where(_evolves(scene, p), _pad(rho_rows, n), p.rho)
    pres, c, pc, rc = _pressures(scene, p, rho, cols, xa)
    cc = cols(c)
    q = pc / rc**2
    acc = jnp.zeros((nr, dim), xa.dtype)
    mu_max = jnp.zeros(nr, rho.dtype)
    terms = []
    for (r, j), g, ma, mb in zip(sets, geo, m_a, m_b, strict=True):
        t_ab = physics.pressure_term(g, pc, rc)
        pi = jnp.zeros_like(t_ab)
        if scene.viscosity:
            pi, mu = physics.viscosity(g, va, rc, cc, params)
            t_ab = t_ab + pi
            row_mu = jnp.max(mu, axis=1)
            if r is not None:
                row_mu = jax.ops.segment_max(row_mu, r, num_segments=nr + 1)[:nr]
            jj = jnp.where(j < nr, j, nr).reshape(-1)
            col_mu = jax.ops.segment_max(mu.reshape(-1), jj, num_segments=nr + 1)[:nr]
            mu_max = jnp.maximum(mu_max, jnp.maximum(row_mu, col_mu))
        t_ab = jnp.where(g.mask, t_ab, 0.0)
        f = t_ab[..., None] * g.dw  # t_ab grad_a W_ab
        acc = acc - _onto_rows(mb[..., None] * f, r, nr) + _onto_cols(ma[..., None] * f, j, nr)
        t_a = t_b = t_ab
        if scene.energy_form == "own":  # 2 P_a / rho_a^2 + Pi_ab, seen from a; from b with P_b
            qa, qb = physics.rows(q, g)[:, None], physics.gather(q, g.j)
            t_a = jnp.where(g.mask, 2 * qa + pi, 0.0)
            t_b = jnp.where(g.mask, 2 * qb + pi, 0.0)
        terms.append(PairOnceTerms(g, mb * t_a, ma * t_b))
    mu_max = jnp.maximum(mu_max, 0.0)  # rows with no pair: -inf from segment_max
    dv = _accelerations(scene, p, acc)
    limit = _dt_limit(scene, h[:nr], c[:nr], mu_max, dv[:nr], p.mobile[:nr], params.alpha,
                      params.beta)  # fmt: skip
    dt_rule = _dt_rule(scene, limit)
    return Forces(
        geo[0], None, pres, rho, h, dv, dt_rule, limit, None, None, None, None, tuple(terms),
        cols, cols_v, m_cols, pc, rc,
    )  # fmt: skip


def _pair_once_heating(f: Forces, v: Array, nr: int) -> Array:
    """de/dt (eq. 8) of ``_pair_once_forces``: each pair's 1/2 t v_ab . grad_a W_ab, times
    m_b onto a and m_a onto b (v_ba . grad_b W_ba = v_ab . grad_a W_ab)."""
    vc = f.cols_v(v)
    de = jnp.zeros(nr, v.dtype)
    for t in f.g_e:
        g = t.pairs
        vab = physics.rows(vc, g)[:, None, :] - physics.gather(vc, g.j)
        u = 0.5 * jnp.where(g.mask, jnp.sum(vab * g.dw, axis=-1), 0.0)
        de = de + _onto_rows(t.c_a * u, g.row_ids, nr) + _onto_cols(t.c_b * u, g.j, nr)
    return de


class BlockedTerms(NamedTuple):
    """What ``heating`` needs of blocked forces, whose pair geometry is not kept."""

    g_e: Array  # [R, K, d] m_b t_ab grad_a W_ab: de_a = 1/2 sum_b g_ab . v_ab   (eq. 8)
    g_c: Array | None  # [R, K, d] m_b grad_a W_ab: drho_a = sum_b g_ab . v_ab  (eq. 7)
    de_cond: Array | None  # [R] the conductivity's de_a/dt (at the forces' state)


class NativeTerms(NamedTuple):
    """What ``heating`` needs of the compiled forces (``jsph.native``)."""

    s_e: Array  # [R, K] m_b t_ab (dW/dr)_ab / r_ab: de_a = 1/2 sum_b s_ab v_ab . x_ab (eq. 8)
    x: Array  # [M, d] the columns' positions the forces were evaluated at
    include: Array | None  # [M] the columns in the sums (None: all), for eq. (7)


def _native_forces(scene: Scene, p: Particles, params: Params, h, idx, xa, va, cols, cols_v,
                   m_cols, include, mirror=None) -> Forces:  # fmt: skip
    """``forces`` with the density and momentum pair sums compiled (``jsph.native``): the
    same equations as ``_blocked_forces`` for the scenes ``Scene.native`` admits."""
    n = p.n
    hc = cols(h)
    kern, dim = scene.kernel, scene.dim
    if scene.h_mode == "gradh":  # h and rho solved together (the list: pairs="max", no mirror)
        return _native_gradh_forces(scene, p, params, h, idx, xa, va, cols, cols_v, m_cols,
                                    include)  # fmt: skip
    rho = p.rho  # continuity density: the state's (eq. 7, integrated by the step)
    if scene.density == "summation":
        rho_rows = native.density(xa, hc, m_cols, idx, kernel=kern, dim=dim, include=include,
                                  once=mirror is not None)  # fmt: skip
        rho = jnp.where(_evolves(scene, p), _pad(rho_rows, n), p.rho)  # eq. (6)
    pres, c, pc, rc = _pressures(scene, p, rho, cols, xa)
    acc, mu_max, s_e = native.momentum(
        xa, va, hc, m_cols, pc / rc**2, rc, cols(c), idx, alpha=params.alpha,
        beta=params.beta, eps=params.eps, kernel=kern, dim=dim, viscous=scene.viscosity,
        own=scene.energy_form == "own", include=include, mirror=mirror,
    )  # fmt: skip
    acc, lj_rate = _native_lj(scene, p, params, xa, va, cols, idx, acc)
    acc = _body_terms(scene, p, rho, acc)
    lite, dv, limit, dt_rule = _row_rates(scene, p, params, idx, xa.shape[0], include, h, c,
                                          acc, mu_max, params.alpha, lj_rate)  # fmt: skip
    return Forces(lite, None, pres, rho, h, dv, dt_rule, limit, None, None, None, None,
                  NativeTerms(s_e, xa, include), cols, cols_v, m_cols, pc, rc)  # fmt: skip


def _native_gradh_forces(scene: Scene, p: Particles, params: Params, h, idx, xa, va, cols,
                         cols_v, m_cols, include) -> Forces:  # fmt: skip
    """``_native_forces`` for grad-h: ``physics.solve_h`` over the compiled own-h density,
    then the compiled grad-h momentum; the same equations as the unblocked path's."""
    n, nr = p.n, idx.shape[0]
    hc = cols(h)  # the estimate the list was searched with
    kern, dim = scene.kernel, scene.dim
    evolves = _evolves(scene, p)

    def with_rows(h_rows):  # the rows' h in front of the columns' (ghosts, walls) kept
        return jnp.concatenate([h_rows, hc[nr:]])

    def sums(h_rows):
        return native.density_own(xa, with_rows(h_rows), m_cols, idx, kernel=kern, dim=dim,
                                  include=include)  # fmt: skip

    hr, rho_r, omega_r = physics.solve_h(sums, hc[:nr], m_cols[:nr], dim, scene.eta,
                                         solve=p.mobile[:nr], h_max=scene.h_max,
                                         clip=GRADH_MARGIN)  # fmt: skip
    rho = jnp.where(evolves, _pad(rho_r, n), p.rho)
    omega = jnp.where(evolves, _pad(omega_r, n), 1.0)
    h = jnp.where(p.mobile, _pad(hr, n), h)
    pres, c, pc, rc = _pressures(scene, p, rho, cols, xa)
    acc, mu_max, s_e = native.momentum_gradh(
        xa, va, with_rows(hr), m_cols, pc / (cols(omega) * rc**2), rc,
        cols(c), hc, idx, alpha=params.alpha, beta=params.beta, eps=params.eps, kernel=kern,
        dim=dim, viscous=scene.viscosity, include=include,
    )  # fmt: skip
    acc, lj_rate = _native_lj(scene, p, params, xa, va, cols, idx, acc)
    acc = _body_terms(scene, p, rho, acc)
    lite, dv, limit, dt_rule = _row_rates(scene, p, params, idx, xa.shape[0], include, h, c,
                                          acc, mu_max, params.alpha, lj_rate)  # fmt: skip
    return Forces(lite, None, pres, rho, h, dv, dt_rule, limit, None, None, None, omega,
                  NativeTerms(s_e, xa, include), cols, cols_v, m_cols, pc, rc)  # fmt: skip


def _native_lj(scene: Scene, p: Particles, params: Params, xa, va, cols, idx, acc):
    """``acc`` plus the compiled LJ wall force (eq. 12) and its rate, where the scene has LJ
    walls (else ``acc`` and None)."""
    walls = scene.walls
    if walls is None or not walls.lj:
        return acc, None
    acc_lj, rate = native.lj(
        xa, va, cols(p.kind == bd.WALL), idx, d_strength=params.wall_d, r0=params.wall_r0,
        n1=walls.n1, n2=walls.n2, dim=scene.dim,
    )  # fmt: skip
    return acc + acc_lj, rate


def _row_rates(scene: Scene, p: Particles, params: Params, idx, m_pts: int, include, h, c,
               acc, mu_max, alpha, lj_rate=None):  # fmt: skip
    """What the blocked and the compiled forces finish with alike: the list's mask (their
    pair geometry is not kept), dv/dt with gravity, the stability limit and the next dt."""
    nr = idx.shape[0]
    listed = idx < m_pts
    mask = listed if include is None else listed & physics.gather(include, idx)
    lite = physics.Pairs(idx, mask, listed, None, None, None, None, None)
    dv = _accelerations(scene, p, acc)
    limit = _dt_limit(scene, h[:nr], c[:nr], mu_max, dv[:nr], p.mobile[:nr], alpha,
                      params.beta, lj_rate)  # fmt: skip
    return lite, dv, limit, _dt_rule(scene, limit)


def _native_heating(f: Forces, v: Array, dim: int) -> Array:
    """de_a/dt = 1/2 sum_b s_ab v_ab . x_ab of ``_native_forces``.  # eq. (8)"""
    return native.heating(f.g_e.x, f.cols_v(v), f.g_e.s_e, f.pairs.j, dim=dim)


def _blocked_forces(scene: Scene, p: Particles, params: Params, h, idx, xa, va, cols, cols_v,
                    m_cols, include):  # fmt: skip
    """``forces`` over blocks of ``scene.block_rows`` rows (``lax.map``), so that the pair
    arrays of a block stay in cache instead of [R, K] arrays passing through memory.

    Two passes: the summation density (continuity density: none), then pressure,
    viscosity and momentum, which also keep the pair terms of the energy and continuity
    equations (``BlockedTerms``, for ``heating``), the switch's div v and the conductivity.
    Same equations as the unblocked path, summed in the same order.
    """
    n = p.n
    nr, k = idx.shape
    nblk = -(-nr // scene.block_rows)
    b = -(-nr // nblk)  # blocks of equal size, at most block_rows: fewer than nblk padded rows
    m_pts = xa.shape[0]
    idx_b = jnp.concatenate([idx, jnp.full((nblk * b - nr, k), m_pts, idx.dtype)])
    idx_b = idx_b.reshape(nblk, b, k)
    ids = jnp.minimum(jnp.arange(nblk * b), nr - 1).reshape(nblk, b)
    hc = cols(h)
    kern, dim = scene.kernel, scene.dim

    def geo(blk):
        return physics.geometry(xa, hc, blk[0], kern, dim, include, row_ids=blk[1])

    def density(blk):
        return physics.summation_density(geo(blk), m_cols, hc, kern, dim)

    rho = p.rho
    if scene.density == "summation":
        rho_rows = jax.lax.map(density, (idx_b, ids)).reshape(-1)[:nr]
        rho = jnp.where(_evolves(scene, p), _pad(rho_rows, n), p.rho)
    pres, c, pc, rc = _pressures(scene, p, rho, cols, xa)
    cc = cols(c)
    walls = scene.walls
    kind_wall = cols(p.kind == bd.WALL) if walls is not None and walls.lj else None
    av = cols(p.av) if scene.switch else None
    a_cols = cols_v(p.dv) if scene.switch and scene.switch != "mm" else None
    e_cols = cols(p.e) if scene.conductivity else None

    def momentum(blk):
        pairs = geo(blk)
        t_ab = physics.pressure_term(pairs, pc, rc)
        mu_max = jnp.zeros(b, rho.dtype)
        extra = {}
        if scene.viscosity:
            pi, mu = physics.viscosity(pairs, va, rc, cc, params, av=av)
            t_ab = t_ab + pi
            mu_max = jnp.max(mu, axis=1)
        if scene.switch == "mm":  # div v_a = -drho_a/dt / rho_a, eq. (7) with this state's v
            extra["div"] = physics.continuity_rate(pairs, m_cols, va)
        elif scene.switch:
            extra["sensor"] = physics.sensor_sums(pairs, m_cols, rc, va, a_cols, cc, pc)
        if scene.conductivity:
            extra["cond"] = physics.conductivity_rate(pairs, m_cols, e_cols, pc, rc, params)
        mb = physics.gather(m_cols, pairs.j)
        if scene.density == "continuity":
            extra["g_c"] = jnp.where(pairs.mask, mb, 0.0)[..., None] * pairs.dw
        acc = physics.momentum_rate(pairs, m_cols, t_ab)
        if kind_wall is not None:
            wall_pair = pairs.listed & physics.gather(kind_wall, pairs.j)
            lj = (params.wall_d, params.wall_r0, walls.n1, walls.n2)
            acc = acc + bd.lj_acceleration(pairs.dx, pairs.r, wall_pair, *lj)
            dv_ab = physics.relative_velocity(pairs, va)
            extra["lj_rate"] = bd.lj_frequency(pairs.dx, pairs.r, dv_ab, wall_pair, *lj)
        t_e = t_ab
        if scene.energy_form == "own":
            t_e = physics.own_pressure_term(pairs, t_ab, pc, rc)
        g = (mb * jnp.where(pairs.mask, t_e, 0.0))[..., None]
        return acc, mu_max, g * pairs.dw, extra

    acc, mu_max, g_e, extra = jax.lax.map(momentum, (idx_b, ids))
    acc = acc.reshape(-1, acc.shape[-1])[:nr]
    mu_max = mu_max.reshape(-1)[:nr]
    extra = jax.tree.map(lambda a: a.reshape((-1,) + a.shape[2:])[:nr], extra)
    terms = BlockedTerms(g_e.reshape(-1, k, g_e.shape[-1])[:nr], extra.get("g_c"),
                         extra.get("cond"))  # fmt: skip
    alpha, dav = params.alpha, None
    if scene.switch:
        alpha = p.av[:nr]
        dav = _switch_terms(scene, p, extra.get("div"), extra.get("sensor"), rho, h, c, pres,
                            params)  # fmt: skip
    lite, dv, limit, dt_rule = _row_rates(scene, p, params, idx, m_pts, include, h, c, acc,
                                          mu_max, alpha, extra.get("lj_rate"))  # fmt: skip
    return (lite, None, pres, rho, h, dv, dt_rule, limit, dav, None, None, None, terms, pc, rc)


def heating(scene: Scene, f: Forces, p: Particles, v: Array, params: Params) -> tuple[Array, Array]:
    """de/dt (eq. 8, plus conductivity if on) and drho/dt (eq. 7) with velocities ``v``.

    Generalised walls enter eq. (8) with the velocity their viscous terms show the fluid
    (``Forces.wall``), as a ghost image would, so that a wall at rest does no work on the gas
    (at v_w = 0 half of each wall pair's work would go to the wall, whose state is
    overwritten; measured on the 1D wall problem: energy drift 7.9e-4).
    """
    n = p.n
    evolves = _evolves(scene, p)
    de = jnp.zeros_like(f.rho)
    if scene.energy:
        ve = v
        if f.wall is not None:
            ve = jnp.where(f.wall.target[:, None], f.wall.va, v)
        if isinstance(f.g_e, BlockedTerms):  # de_a = 1/2 sum_b g_ab . v_ab
            de = 0.5 * _blocked_sum(f, f.g_e.g_e, ve)
        elif isinstance(f.g_e, NativeTerms):
            de = _native_heating(f, ve, scene.dim)
        elif isinstance(f.g_e, tuple):  # pairs evaluated once
            de = _pair_once_heating(f, ve, f.pairs.j.shape[0])
        elif f.gradh is not None:  # its energy equation is the own-pressure form
            q = f.p_cols / (f.cols(f.omega) * f.rho_cols**2)
            de = physics.grad_h_energy_rate(f.pairs, f.gradh, f.m_cols, q, f.pi, f.cols_v(ve))
        else:
            t_e = f.t_ab
            if scene.energy_form == "own":
                t_e = physics.own_pressure_term(f.pairs, f.t_ab, f.p_cols, f.rho_cols)
            de = physics.energy_rate(f.pairs, f.m_cols, t_e, f.cols_v(ve))
        if scene.conductivity and isinstance(f.g_e, BlockedTerms):
            de = de + f.g_e.de_cond
        elif scene.conductivity:
            de = de + physics.conductivity_rate(
                f.pairs, f.m_cols, f.cols(p.e), f.p_cols, f.rho_cols, params
            )
        de = jnp.where(evolves, _pad(de, n), 0.0)
    drho = jnp.zeros_like(f.rho)
    if scene.density == "continuity":
        if scene.openings is not None:  # a buffer moves with its extrapolated velocity
            v = jnp.where((p.kind == bd.BUFFER)[:, None], f.wall.va, v)
        phases = isinstance(scene.eos, Phases)
        if isinstance(f.g_e, NativeTerms):  # eq. (7) and the diffusion in one compiled pass
            drho = _native_continuity(scene, f, p, v, params)
            return de, jnp.where(evolves, _pad(drho, n), 0.0)
        if phases:
            rate = physics.interface_continuity_rate(f.pairs, f.m_cols, f.rho_cols, f.cols_v(v))
        elif isinstance(f.g_e, BlockedTerms):  # eq. (7): sum_b m_b v_ab . grad_a W_ab
            rate = _blocked_sum(f, f.g_e.g_c, v)
        else:
            rate = physics.continuity_rate(f.pairs, f.m_cols, f.cols_v(v))
        if scene.delta_sph:
            c = eos_of(scene, p.phase).sound_speed(f.rho, p.e)
            same = None
            if phases:
                ph = f.cols(p.phase)
                same = physics.rows(ph, f.pairs)[:, None] == physics.gather(ph, f.pairs.j)
            rate = rate + physics.density_diffusion(
                f.pairs, f.m_cols, f.rho_cols, f.cols(c), params.delta, same
            )
        drho = jnp.where(evolves, _pad(rate, n), 0.0)
    return de, drho


def _native_continuity(scene: Scene, f: Forces, p: Particles, v: Array, params: Params):
    """drho_a/dt of eq. (7), with delta-SPH's diffusion if on, for ``_native_forces``' rows."""
    c = eos_of(scene, p.phase).sound_speed(f.rho, p.e)
    return native.continuity(
        f.g_e.x, f.cols_v(v), f.cols(f.h), f.m_cols, f.rho_cols, f.cols(c), f.pairs.j,
        kernel=scene.kernel, dim=scene.dim, delta=params.delta if scene.delta_sph else None,
        include=f.g_e.include,
    )  # fmt: skip


def _blocked_sum(f: Forces, g: Array, v: Array) -> Array:
    """sum_b g_ab . v_ab over each row's listed pairs (blocked forces' pair terms)."""
    vc = f.cols_v(v)
    vab = physics.rows(vc, f.pairs)[:, None, :] - physics.gather(vc, f.pairs.j)
    return jnp.sum(jnp.where(f.pairs.mask, jnp.sum(g * vab, axis=-1), 0), 1)


def evaluate(scene: Scene, search, p: Particles, nbrs, params: Params):
    """All rates at the state ``p``: particles with rho, h, dv, de, drho set, the list, the
    next dt and the stability limit (Courant number 1) at ``p``."""
    f, nbrs = forces(scene, search, p, nbrs, params)
    de, drho = heating(scene, f, _with_walls(p, f), p.v, params)
    q = _with_walls(p._replace(rho=f.rho, h=f.h, dv=f.dv, de=de, drho=drho), f)
    return q, nbrs, f.dt_rule, f.dt_limit


def _with_walls(p: Particles, f: Forces) -> Particles:
    """``p`` with the extrapolated (generalised wall, buffer) particles' state that ``f``
    was evaluated at (else ``p``)."""
    if f.wall is None:
        return p
    w = f.wall
    t, t_v = w.target, w.target[:, None]
    return p._replace(
        rho=jnp.where(t, w.rho, p.rho),
        e=jnp.where(t, w.e, p.e),
        m=jnp.where(t, w.m, p.m),
        h=jnp.where(t, w.h, p.h),
        v=jnp.where(t_v, w.v, p.v),
    )


def _dt_limit(scene, h, c, mu_max, dv, mob, alpha, beta, lj_rate=None) -> Array:
    """Monaghan's limit min(h/(c + 1.2(alpha c + beta mu_max)), sqrt(h/|a|)), and with
    Lennard-Jones walls 1/omega_a (``boundaries.lj_frequency``, ``lj_rate``); CFL x it is dt."""
    sig = c + 1.2 * (alpha * c + beta * mu_max) if scene.viscosity else c
    dt_c = jnp.where(mob, h / jnp.maximum(sig, 1e-30), jnp.inf)
    acc2 = jnp.maximum(jnp.sum(dv * dv, axis=-1), 1e-60)  # no sqrt at 0: finite gradients
    dt_f = jnp.where(mob, (h * h / acc2) ** 0.25, jnp.inf)
    limit = jnp.minimum(jnp.min(dt_c), jnp.min(dt_f))
    if lj_rate is not None:
        limit = jnp.minimum(limit, jnp.min(jnp.where(mob, 1.0 / lj_rate, jnp.inf)))
    return limit


def _first_bad(p: Particles) -> tuple[Array, Array, Array]:
    """(any bad?, index into CHECKED of the first bad field, a particle where it is): bad is
    non-finite, or a negative internal energy (a negative pressure would follow)."""
    rows = [~jnp.isfinite(getattr(p, k).reshape(p.n, -1)).all(axis=1) for k in CHECKED]
    rows[CHECKED.index("e")] = rows[CHECKED.index("e")] | (p.e < 0)
    bad = jnp.stack(rows)
    per_field = bad.any(axis=1)
    field = jnp.argmax(per_field)
    return per_field.any(), field.astype(jnp.int32), jnp.argmax(bad[field]).astype(jnp.int32)


def time_tolerance(dtype) -> float:
    """The relative distance to t_end at which a run counts as arrived: 1e-12, or 8 float32
    epsilons in float32, where t + (t_end - t) can round back to t and a run would never
    arrive (a float32 shock tube once stepped forever 1e-9 short of t_end)."""
    return max(1e-12, 8 * float(jnp.finfo(dtype).eps))


def make_step(scene: Scene, search) -> Callable[[Carry, Params], Carry]:
    """A pure leap-frog step (drift-kick-drift) that conserves total energy exactly.

    x_{n+1/2} = x_n + dt/2 v_n;  forces at x_{n+1/2} (with e, v, rho predicted to the half
    step from the last rates);  v_{n+1} = v_n + dt a_{n+1/2};  e_{n+1} = e_n + dt de/dt,
    with de/dt from eq. (8) evaluated with the same pair forces and the step-mean velocity
    (v_n + v_{n+1})/2, so that the kinetic energy gained equals the internal energy lost pair
    by pair; x_{n+1} = x_{n+1/2} + dt/2 v_{n+1}.  Second order; once t reaches t_end the step
    leaves the state as it is.  Fixed particles keep their velocity (zero for walls) and
    drift with it: an end layer of a tube whose gas moves is an inflow or outflow.  With
    summation density, ``rho`` in the state is the one evaluated at the last half step;
    ``density_at`` gives it at the current positions.
    """

    def step(carry: Carry, params: Params) -> Carry:
        p = carry.particles
        rem = carry.t_end - p.t
        active = rem > time_tolerance(p.t.dtype) * carry.t_end
        dt = jnp.minimum(carry.dt_next, rem)
        dt = jnp.where(rem - dt < 1e-6 * dt, rem, dt)  # no sliver of a last step
        dt = jnp.where(active, dt, 0.0)
        half = p._replace(
            x=p.x + 0.5 * dt * p.v,
            v=p.v + 0.5 * dt * p.dv,
            e=p.e + 0.5 * dt * p.de,
            rho=p.rho + 0.5 * dt * p.drho,
        )
        f, nbrs = forces(scene, search, half, carry.nbrs, params)
        v_new = p.v + dt * f.dv
        de, drho = heating(scene, f, _with_walls(half, f), 0.5 * (p.v + v_new), params)
        rho_new = f.rho if scene.density == "summation" else p.rho + dt * drho
        q = p._replace(
            x=half.x + 0.5 * dt * v_new,
            v=v_new,
            e=p.e + dt * de,
            rho=rho_new,
            h=f.h,
            dv=f.dv,
            de=de,
            drho=drho,
            t=p.t + dt,
        )
        if scene.switch:
            q = q._replace(av=advance_alpha(scene, p.av, f.dav, dt, params))
        q = _with_walls(q, f)
        spawned, removed, short = carry.spawned, carry.removed, carry.short
        if scene.openings is not None:  # across the open ends (before the walls' backstop)
            q, k_in, k_out, k_short = op.transfer(scene.openings, q)
            spawned = spawned + jnp.where(active, k_in, 0)
            removed = removed + jnp.where(active, k_out, 0)
            short = short | (active & k_short)
        reflections = carry.reflections
        through = carry.through | (active & _beyond(scene, q))
        if scene.walls is not None and scene.walls.reflect:  # a non-empty tuple
            fluid = q.mobile & (q.kind == bd.FLUID)
            rx, rv, k = bd.reflect_back(scene.walls, q.x, q.v, fluid)
            q = q._replace(x=rx, v=rv)
            reflections = reflections + jnp.where(active, k, 0)
        q = jax.tree.map(lambda a, b: jnp.where(active, a, b), q, p)
        steps = carry.steps + active.astype(carry.steps.dtype)
        is_bad, field, who = _first_bad(q)
        first = (carry.bad_step < 0) & is_bad
        courant = jnp.where(active, dt / f.dt_limit, 0.0)
        return Carry(
            particles=q,
            nbrs=nbrs,
            dt_next=jnp.where(active, f.dt_rule, carry.dt_next),
            t_end=carry.t_end,
            steps=steps,
            overflow=carry.overflow | nbrs.did_buffer_overflow,
            bad_step=jnp.where(first, steps, carry.bad_step),
            bad_field=jnp.where(first, field, carry.bad_field),
            bad_particle=jnp.where(first, who, carry.bad_particle),
            bad_t=jnp.where(first, p.t, carry.bad_t),
            courant_max=jnp.maximum(carry.courant_max, courant),
            dt_min=jnp.where(active, jnp.minimum(carry.dt_min, dt), carry.dt_min),
            crossed=carry.crossed | _beyond(scene, q),
            through=through,
            reflections=reflections,
            spawned=spawned,
            removed=removed,
            short=short,
        )

    return step


def _beyond(scene: Scene, p: Particles) -> Array:
    """Moving fluid particles beyond a wall surface (all False without walls)."""
    if scene.walls is None:
        return jnp.zeros(p.n, bool)
    return bd.beyond(scene.walls, p.x) & p.mobile & (p.kind == bd.FLUID)


def density_at(scene: Scene, search, p: Particles, nbrs, params: Params) -> Particles:
    """The particles with rho (summation form) and h evaluated at their current positions."""
    if scene.density != "summation":
        return p
    f, _ = forces(scene, search, p, nbrs, params)
    return _with_walls(p._replace(rho=f.rho, h=f.h), f)


def scan_steps(step, carry: Carry, params: Params, n_steps: int) -> Carry:
    """``n_steps`` steps under ``lax.scan`` (pure and differentiable in ``params``)."""

    def body(c, _):
        return step(c, params), None

    carry, _ = jax.lax.scan(body, carry, None, length=n_steps)
    return carry


def _no_failure(dtype) -> dict:
    """The Carry's per-run checks before any step: no bad field, no Courant number yet."""
    return dict(
        bad_step=jnp.asarray(-1, jnp.int32),
        bad_field=jnp.asarray(-1, jnp.int32),
        bad_particle=jnp.asarray(-1, jnp.int32),
        bad_t=jnp.asarray(jnp.nan, dtype),
        courant_max=jnp.asarray(0.0, dtype),
    )


def start_carry(scene: Scene, search, particles: Particles, nbrs, params: Params, t_end) -> Carry:
    """The carry at the start of a run: rates evaluated at t = 0 (pure, differentiable).

    Its ``courant_max`` starts at the first step's dt over the stability limit at t = 0
    (``run`` refuses a fixed dt above 1 there)."""
    p = particles._replace(h=smoothing_length(scene, particles))
    q, nbrs, dt_rule, limit = evaluate(scene, search, p, nbrs, params)
    dtype = p.x.dtype
    return Carry(
        particles=q,
        nbrs=nbrs,
        dt_next=dt_rule,
        t_end=jnp.asarray(t_end, dtype),
        steps=jnp.asarray(0, jnp.int32),
        overflow=jnp.asarray(nbrs.did_buffer_overflow),
        **(_no_failure(dtype) | {"courant_max": dt_rule / limit}),
        dt_min=jnp.asarray(jnp.inf, dtype),
        crossed=_beyond(scene, q),
        through=_beyond(scene, q),
        reflections=jnp.asarray(0, jnp.int32),
        **_no_openings_yet(),
    )


def _no_openings_yet(spawned: int = 0, removed: int = 0) -> dict:
    """The Carry's open-end counters at the start of a run (or a restart's stored ones)."""
    return dict(
        spawned=jnp.asarray(spawned, jnp.int32),
        removed=jnp.asarray(removed, jnp.int32),
        short=jnp.asarray(False),
    )


def initial_carry(
    scene: Scene, search, particles: Particles, params: Params, t_end: float, nbrs=None
) -> Carry:
    """Allocate the neighbour list (unless given) and evaluate the rates at t = 0."""
    if nbrs is None:
        nbrs = allocate(scene, search, particles)
    return _start_fn(scene, search)(particles, nbrs, params, t_end)


def _start_fn(scene: Scene, search):
    """``start_carry`` jitted, cached per scene and search."""
    key = ("start", scene, search)
    fn = _cached(key)
    if fn is None:
        fn = _remember(
            key, jax.jit(lambda p, nb_, prm, te: start_carry(scene, search, p, nb_, prm, te))
        )
    return fn


# Compiled functions per scene, newest last.  Bounded: every executable keeps its machine
# code mapped, and a process that ran ~50 configurations hit the kernel's map limit
# ("LLVM compilation error: Cannot allocate memory"); the oldest are dropped (and freed).
_CACHE: OrderedDict = OrderedDict()
CACHE_SIZE = 24


def _cached(key):
    fn = _CACHE.get(key)
    if fn is not None:
        _CACHE.move_to_end(key)
    return fn


def _remember(key, fn):
    _CACHE[key] = fn
    while len(_CACHE) > CACHE_SIZE:
        _CACHE.popitem(last=False)
    return fn


def _jitted(fn, scene, search):
    key = (fn.__name__, scene, search)
    return _cached(key) or _remember(
        key, jax.jit(lambda p, nbrs, params: fn(scene, search, p, nbrs, params))
    )


def compile_chunk(scene, search, chunk: int, carry: Carry, params: Params):
    """AOT-compiled chunk of ``chunk`` steps, cached per scene and argument shapes."""
    leaves, tree = jax.tree.flatten((carry, params))
    sig = (str(tree), tuple((np.shape(a), str(getattr(a, "dtype", type(a)))) for a in leaves))
    key = ("chunk", scene, search, chunk, sig)
    if (fn := _cached(key)) is not None:
        return fn, 0.0
    step = make_step(scene, search)
    t0 = time.perf_counter()
    fn = jax.jit(lambda c, prm: scan_steps(step, c, prm, chunk)).lower(carry, params).compile()
    _remember(key, fn)
    return fn, time.perf_counter() - t0


class RunResult(NamedTuple):
    """What ``run`` returns."""

    particles: Particles  # final state
    frames: list  # dicts of numpy arrays (x, v, rho, p, e, h) with the frame time t
    steps: int
    compile_s: float  # compile time of the chunked step (0 if it was cached)
    warmup_s: float  # ``run(warmup=True)``: the discarded first calls of new chunks (else 0)
    wall_s: float  # wall time of the run, compilation excluded
    dt_min: float
    reallocations: int
    leaked: int = 0  # fluid particles that were beyond a wall surface at some step's end
    reflections: int = 0  # wall crossings turned back by reflecting (ghost) walls
    crossed: int = 0  # fluid particles the wall model let through in some step, counted
    # before the backstop (reflecting walls) put them back: 0 means the walls held
    rebuilds: int = 0  # neighbour-list rebuilds (2D/3D lists; the 1D list rebuilds every step)
    courant_max: float = 0.0  # largest dt / stability limit of a step taken (CFL runs: ~cfl)
    search: str = ""  # the neighbour search that ran (``neighbours.describe``)
    backend: str = ""  # where the pair sums ran: "native" (jsph.native) or "xla"
    spawned: int = 0  # particles that entered through an open end (jsph.openings)
    removed: int = 0  # particles that left through an open end

    def speed(self, n: int) -> dict:
        """steps, compile_s, wall_s, s_per_step, particle_steps_per_s (n particles), leaked,
        crossed, reflections, search, backend."""
        return {
            "steps": self.steps,
            "compile_s": self.compile_s,
            "wall_s": self.wall_s,
            "s_per_step": self.wall_s / max(self.steps, 1),
            "particle_steps_per_s": n * self.steps / max(self.wall_s, 1e-12),
            "leaked": self.leaked,
            "crossed": self.crossed,
            "reflections": self.reflections,
            "search": self.search,
            "backend": self.backend,
        }


def regrow(scene: Scene, search, p: Particles, nbrs):
    """A larger neighbour list for the state ``p`` after ``nbrs`` overflowed (host call)."""
    h = smoothing_length(scene, p)
    if isinstance(search, nb.SortedNeighbours):
        return search.grow(p.x, nbrs, cutoff_radius(scene, h))
    radius = interaction_radius(scene, h)
    try:
        if isinstance(nbrs, bd.GhostList):
            return bd.ghost_grow(scene.walls, search, p.x, p.v, nbrs, radius)
        return search.grow(p.x, nbrs, radius, live=_live(scene, p))
    except ValueError as err:
        raise SimulationError(str(err)) from None


def _check_reach(scene: Scene, search, p: Particles) -> None:
    """Stop with a clear message when h grew beyond what the neighbour search covers."""
    limit = getattr(search, "r_cutoff", None)
    if limit is None:
        return
    h = smoothing_length(scene, p)
    radius = np.asarray(interaction_radius(scene, h))
    if radius.max() > limit:
        i = int(np.argmax(radius))
        raise SimulationError(
            f"the kernel support of particle {i} grew to {radius[i]:.4g} (h={float(h[i]):.4g}, "
            f"rho={float(p.rho[i]):.4g}) beyond the neighbour search's r_cutoff={limit:.4g} "
            f"at t={float(p.t):.4g}: the density fell there; build the search with a larger "
            "r_cutoff"
        )


def _rebuilds(nbrs) -> int:
    return int(getattr(grid_list(nbrs), "rebuilds", 0))


def frame(scene: Scene, p: Particles) -> dict:
    """A host copy of the output fields of a state."""
    rho, e = np.asarray(p.rho), np.asarray(p.e)
    return {
        "t": float(p.t),
        "x": np.asarray(p.x),
        "v": np.asarray(p.v),
        "rho": rho,
        "p": np.asarray(eos_of(scene, p.phase).pressure(rho, e)),
        "e": e,
        "h": np.asarray(p.h),
        "m": np.asarray(p.m),
        "mobile": np.asarray(p.mobile),
        "kind": np.asarray(p.kind),
    } | ({} if p.phase is None else {"phase": np.asarray(p.phase)})


def state_of(carry: Carry) -> dict:
    """The raw leap-frog state of a carry as host arrays (what a restart needs; see io)."""
    p = carry.particles
    out = {k: np.asarray(getattr(p, k)) for k in ("rho", "h", "dv", "de", "drho")}
    out["m"] = np.asarray(p.m)  # a generalised wall's mass follows its density
    out["kind"] = np.asarray(p.kind)  # through open ends particles change kind
    out["mobile"] = np.asarray(p.mobile)
    out["crossed"] = np.asarray(carry.crossed)
    out["through"] = np.asarray(carry.through)
    if p.av is not None:
        out["av"] = np.asarray(p.av)
    if p.phase is not None:
        out["phase"] = np.asarray(p.phase)
    out.update(
        dt_next=float(carry.dt_next),
        steps=int(carry.steps),
        dt_min=float(carry.dt_min),
        reflections=int(carry.reflections),
        spawned=int(carry.spawned),
        removed=int(carry.removed),
    )
    return out


def restore(scene: Scene, search, state: dict, params: Params, t_end: float) -> Carry:
    """The carry of a saved state (``io.read_state``), so that a run continues exactly.

    Everything the leap-frog carries comes from the file (the rates, the raw density, the
    next dt); only the neighbour list is allocated afresh, at the saved positions.
    """
    dtype = jnp.asarray(state["x"]).dtype
    a = lambda k: jnp.asarray(state[k], dtype)  # noqa: E731
    p = Particles(
        x=a("x"),
        v=a("v"),
        rho=a("rho"),
        e=a("e"),
        m=a("m"),
        h=a("h"),
        mobile=jnp.asarray(state["mobile"], bool),
        dv=a("dv"),
        de=a("de"),
        drho=a("drho"),
        t=jnp.asarray(state["t"], dtype),
        kind=jnp.asarray(state["kind"], jnp.int32),
        av=a("av") if "av" in state else None,
        phase=jnp.asarray(state["phase"], jnp.int32) if "phase" in state else None,
    )
    p.validate()
    nbrs = allocate(scene, search, p)
    return Carry(
        particles=p,
        nbrs=nbrs,
        dt_next=jnp.asarray(state["dt_next"], dtype),
        t_end=jnp.asarray(t_end, dtype),
        steps=jnp.asarray(state["steps"], jnp.int32),
        overflow=jnp.asarray(False),
        **_no_failure(dtype),
        dt_min=jnp.asarray(state["dt_min"], dtype),
        crossed=jnp.asarray(state["crossed"], bool),
        through=jnp.asarray(state.get("through", state["crossed"]), bool),  # older files
        reflections=jnp.asarray(state["reflections"], jnp.int32),
        **_no_openings_yet(state.get("spawned", 0), state.get("removed", 0)),
    )


def _host(p: Particles) -> Particles:
    return jax.tree.map(np.asarray, p)


def _non_finite_message(scene: Scene, c: Carry) -> str:
    field, i = CHECKED[int(c.bad_field)], int(c.bad_particle)
    p = c.particles
    kind = "wall" if int(p.kind[i]) == bd.WALL else "fluid" if bool(p.mobile[i]) else "fixed"
    value = np.asarray(getattr(p, field)[i])
    what = "negative" if np.isfinite(value).all() else "non-finite"
    return (
        f"{what} {field} at particle {i} ({kind}) in step {int(c.bad_step)}, "
        f"the step from t={float(c.bad_t):.6g}; the frames before it were kept. A time step "
        "too long for the state, or an energy driven negative, usually causes this"
        + (
            "; at a strong pressure jump try energy_form='own' (--energy-form own)"
            if what == "negative" and field == "e" and scene.energy_form != "own"
            else ""
        )
    )


def run(
    scene: Scene,
    particles: Particles,
    params: Params,
    *,
    t_end: float,
    search=None,
    chunk: int = 20,
    max_steps: int = 1_000_000,
    progress: Callable[[float, float, int], None] | None = None,
    keep_frames: bool = True,
    frame_dt: float | None = None,
    on_frame: Callable[[dict, dict], None] | None = None,
    resume: dict | None = None,
    warmup: bool = False,
) -> RunResult:
    """Integrate from ``particles.t`` to ``t_end`` in chunks of ``chunk`` steps.

    Frames are taken after every chunk, or with ``frame_dt`` at the first chunk end past each
    multiple of it (and always the first and the last).  ``on_frame(frame, state)`` is called
    with each (``state`` from ``state_of``: pass both to ``io.FrameWriter.append``), so a
    file holds every frame completed before a failure.  ``resume`` (``io.read_state``)
    continues a saved run exactly instead of starting from ``particles``.

    ``warmup`` calls each newly compiled chunk once on the current state and discards the
    result (``RunResult.warmup_s``), so that ``wall_s`` is the steady time: the first call
    of an executable costs more than the next ones (3 ms more for a chunk of 20 steps that
    takes 6 ms at 420 particles), whatever state it is given.  For benchmarks; it adds
    one chunk of work per compile.

    Raises
    ------
    SimulationError
        If a field becomes non-finite (naming the field, a particle, the step and its time),
        a fixed ``dt`` exceeds the stability limit during the run, or ``max_steps`` is
        exceeded.  It carries the frames completed before it.
    """
    start = float(resume["t"]) if resume is not None else float(particles.t)
    if not t_end > start:
        raise ValueError(f"t_end must be after the start time {start}, got {t_end}")
    particles.validate()
    if scene.walls is not None:
        out = bd.outside(scene.walls, particles.x)
        out = out & np.asarray(particles.mobile) & (np.asarray(particles.kind) == bd.FLUID)
        if out.any():
            i = int(np.argmax(out))
            raise ValueError(
                f"fluid particle {i} at x={np.asarray(particles.x[i])} is outside the walls"
            )
    search = sorted_search(scene) if search is None else search
    if scene.h_mode == "gradh" and getattr(search, "pairs", None) != "max":
        raise ValueError(
            "h_mode='gradh' needs the pairs inside either particle's own kernel, "
            "SortedNeighbours(pairs='max') (integrate.sorted_search); got "
            f"{search!r}, which lists pairs by their mean h"
        )
    if resume is not None:
        if len(resume["x"]) != particles.n:
            raise ValueError(
                f"the restart state has {len(resume['x'])} particles, the problem {particles.n}"
            )
        carry = restore(scene, search, resume, params, t_end)
    else:
        carry = initial_carry(scene, search, particles, params, t_end)
    reallocations = 0
    while bool(carry.overflow):  # the t = 0 rates were computed from a truncated list
        reallocations += 1
        if reallocations > 20:
            raise SimulationError("neighbour buffer kept overflowing after 20 reallocations")
        nbrs = regrow(scene, search, carry.particles, carry.nbrs)
        carry = initial_carry(scene, search, particles, params, t_end, nbrs)
    if scene.dt is not None:  # refuse a fixed step beyond the stability limit at t = 0
        if resume is None:  # start_carry measured it (0: no moving particle, no limit)
            courant = float(carry.courant_max)
            limit = scene.dt / courant if courant > 0 else float("inf")
        else:
            limit = float(_jitted(evaluate, scene, search)(carry.particles, carry.nbrs, params)[3])
        if scene.dt > limit:
            raise ValueError(
                f"dt={scene.dt:g} is above the stability limit dt <= {limit:.4g} "
                "(Courant number 1 with Monaghan's signal speed c + 1.2 (alpha c + beta mu) and "
                "the force criterion sqrt(h/|a|)); use a smaller dt or the CFL rule"
            )
    start_fn = _start_fn(scene, search)

    def synced(p: Particles, nbrs) -> Particles:
        """``density_at`` for the frames and the result, by the program that evaluated the
        rates at t = 0 (its rho and h are density_at's): one compile less per run."""
        if scene.density != "summation":
            return p
        q = start_fn(p, nbrs, params, t_end).particles
        if extrapolates(scene):  # the walls' and buffers' state with it
            return p._replace(rho=q.rho, h=q.h, e=q.e, m=q.m, v=q.v)
        return p._replace(rho=q.rho, h=q.h)

    frames: list[dict] = []

    def take(c: Carry) -> None:
        fr = frame(scene, synced(c.particles, c.nbrs))
        if keep_frames:
            frames.append(fr)
        if on_frame is not None:
            on_frame(fr, state_of(c))
        last_t[0] = fr["t"]

    last_t = [start]

    def fail(message: str, c: Carry) -> SimulationError:
        leaked = int(np.sum(np.asarray(c.crossed)))
        return SimulationError(message, frames=frames, particles=_host(c.particles), leaked=leaked)

    taking = keep_frames or on_frame is not None
    if taking:
        take(carry)
    compile_s = wall = warmup_s = 0.0
    rebuilds = 0
    courant = 0.0
    tol = time_tolerance(carry.particles.t.dtype)
    while float(carry.particles.t) < t_end * (1 - tol):
        fn, cs = compile_chunk(scene, search, chunk, carry, params)
        compile_s += cs
        if warmup and cs > 0:  # a new executable: its first call, discarded
            t0 = time.perf_counter()
            jax.block_until_ready(fn(carry, params))
            warmup_s += time.perf_counter() - t0
        t0 = time.perf_counter()
        new = fn(carry, params)
        jax.block_until_ready(new)
        wall += time.perf_counter() - t0
        if bool(new.overflow):  # the list was truncated: grow it and redo this chunk
            try:
                _check_reach(scene, search, new.particles)
            except SimulationError as err:
                raise fail(str(err), new) from None
            reallocations += 1
            if reallocations > 20:
                raise SimulationError("neighbour buffer kept overflowing after 20 reallocations")
            nbrs = regrow(scene, search, carry.particles, new.nbrs)
            carry = carry._replace(nbrs=nbrs, overflow=jnp.asarray(False))
            continue
        if int(new.bad_step) >= 0:
            raise fail(_non_finite_message(scene, new), new)
        if bool(new.short):
            spare = int(np.sum(np.asarray(carry.particles.kind) == bd.SPARE))
            raise fail(
                f"the open ends ran out of spare slots between t={float(carry.particles.t):.6g} "
                f"and t={float(new.particles.t):.6g} ({spare} left at the chunk's start, "
                f"{particles.n} slots in all): build the scene with more spare slots",
                new,
            )
        courant = float(new.courant_max)  # the carry keeps the running maximum
        if scene.dt is not None and courant > COURANT_REFUSE:
            raise fail(
                f"the fixed dt={scene.dt:g} went above {COURANT_REFUSE:g} x the stability "
                f"limit during the run (dt / limit = {courant:.3g} by "
                f"t={float(new.particles.t):.6g}; Courant number 1 with Monaghan's signal "
                "speed and the force criterion); use a smaller dt or the CFL rule (--dt cfl)",
                new,
            )
        rebuilds += _rebuilds(new.nbrs) - _rebuilds(carry.nbrs)
        carry = new
        t_now = float(carry.particles.t)
        last = t_now >= t_end * (1 - tol)
        if taking and (last or frame_dt is None or t_now >= last_t[0] + frame_dt):
            take(carry)
        if progress is not None:
            progress(float(carry.particles.t), t_end, int(carry.steps))
        if int(carry.steps) > max_steps:
            raise fail(f"more than max_steps={max_steps} steps before t_end={t_end}", carry)
    return RunResult(
        particles=synced(carry.particles, carry.nbrs),
        frames=frames,
        steps=int(carry.steps),
        compile_s=compile_s,
        warmup_s=warmup_s,
        wall_s=wall,
        dt_min=float(carry.dt_min),
        reallocations=reallocations,
        leaked=int(np.sum(np.asarray(carry.crossed))),
        crossed=int(np.sum(np.asarray(carry.through))),
        reflections=int(carry.reflections),
        rebuilds=rebuilds,
        courant_max=courant,
        search=nb.describe(search),
        backend="native" if scene.native else "xla",
        spawned=int(carry.spawned),
        removed=int(carry.removed),
    )


def total_energy(m, v, e, mobile) -> float:
    """sum_a m_a (|v_a|^2 / 2 + e_a) over the mobile particles (arrays of a state or frame)."""
    m, v, e, mob = (np.asarray(a) for a in (m, v, e, mobile))
    return float(np.sum(np.where(mob, m * (0.5 * np.sum(v * v, axis=-1) + e), 0.0)))


def total_momentum(m, v, mobile) -> np.ndarray:
    """sum_a m_a v_a over the mobile particles (arrays of a state or frame)."""
    m, v, mob = (np.asarray(a) for a in (m, v, mobile))
    return np.sum(np.where(mob[:, None], m[:, None] * v, 0.0), axis=0)
