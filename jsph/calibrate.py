"""Calibrating the scheme's parameters by differentiating whole rollouts.

``Rollout`` fixes everything about a shock-tube run except the parameters: the initial
particles, the neighbour-list capacity and the number of scan steps.  ``Rollout.final(params)``
is then a pure function (a ``lax.scan`` of the leap-frog, neighbour search included, with
``jax.checkpoint`` per step and per chunk so reverse-mode memory stays bounded), and
``Rollout.loss(params)`` a smooth, differentiable error against the exact Riemann solution.
``fit`` minimises it with optax over (alpha, beta) kept positive by a softplus.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

from . import integrate
from .scenes import shock_tube as st
from .state import Params

__all__ = [
    "Rollout",
    "prepare",
    "to_params",
    "encode",
    "FITTABLE",
    "calibrate_wall",
    "from_params",
    "fit",
    "grad_check",
    "sweep",
    "heldout_problems",
    "WallRollout",
    "prepare_walls",
    "wall_grad_check",
    "fit_wall_strength",
    "PipeRollout",
    "prepare_pipe",
    "pipe_wall_problem",
    "calibrate_pipe_wall",
]

FIELDS = st.FIELDS
DT_GRADS = ("frozen", "through")


def _frozen_dt(step):
    """The step with its time step a constant to the derivative (the value unchanged)."""

    def frozen(c: integrate.Carry, params: Params) -> integrate.Carry:
        return step(c._replace(dt_next=jax.lax.stop_gradient(c.dt_next)), params)

    return frozen


@dataclass(frozen=True, eq=False)
class Rollout:
    """A shock-tube problem with everything but the parameters fixed.

    Use ``prepare(cfg)`` to make one.  ``n_steps`` is the length of the scan; steps after
    t_end are no-ops, so a CFL run may take fewer.  ``chunk`` is the rematerialisation
    chunk.  ``remat``: ``"chunk"`` checkpoints each chunk of steps (memory ~ the carry per
    chunk plus one chunk's residuals), ``"step"`` also each step inside a chunk (least memory,
    one more forward pass), ``"none"`` stores every step's residuals.

    ``dt_grad`` (CFL rollouts only; a fixed dt is a constant anyway): ``"frozen"`` (the
    default) differentiates with the time steps the forward run chose held fixed, i.e. the
    derivative of ``loss_on(params, time_steps(params))`` in its first argument; the value
    is unchanged.  ``"through"`` also differentiates the CFL rule dt = cfl min_a(...),
    whose min over particles switches from one particle to another many times in a
    rollout: a loss with a kink at each switch, where central differences and autodiff
    part (docs/calibration.md).
    """

    cfg: st.ShockTube
    scene: Any
    search: Any
    particles: Any
    nbrs: Any
    base: Params
    n_steps: int
    chunk: int
    scales: dict = field(default_factory=dict)
    remat: str = "chunk"
    smooth_width: float = 0.01
    loss_kind: str = "l1"
    huber: float = 1e-3
    dt_grad: str = "frozen"

    def __post_init__(self):
        if self.dt_grad not in DT_GRADS:
            raise ValueError(f"dt_grad must be one of {DT_GRADS}, got {self.dt_grad!r}")

    @property
    def dtype(self):
        """The floating-point type of the rollout's particles."""
        return self.particles.x.dtype

    def replace(self, **changes) -> Rollout:
        return dataclasses.replace(self, **changes)

    def final_carry(self, params: Params, schedule=None) -> integrate.Carry:
        """The carry after ``n_steps`` scan steps (pure, differentiable in ``params``).

        ``schedule``: the time step rule's value fed to each step (an array of ``n_steps``,
        as ``time_steps`` records it) in place of the CFL rule's; None: the scene's rule."""
        scene, search = self.scene, self.search
        step = self.guarded(integrate.make_step(scene, search))
        if self.dt_grad == "frozen":  # the steps are constants to the derivative
            step = _frozen_dt(step)
        if self.remat == "step":
            step = jax.checkpoint(step)
        carry = integrate.start_carry(
            scene, search, self.particles, self.nbrs, params, self.cfg.t_end
        )
        n_chunks, rest = divmod(self.n_steps, self.chunk)
        fed = None if schedule is None else jnp.asarray(schedule, self.particles.x.dtype)
        if fed is not None and fed.shape != (self.n_steps,):
            raise ValueError(f"a schedule of {self.n_steps} steps, got shape {fed.shape}")

        def steps(c, dts, n):
            def one(c, dt):
                return step(c if dt is None else c._replace(dt_next=dt), params), None

            return jax.lax.scan(one, c, dts, length=n)[0]

        def body(c, dts):
            return steps(c, dts, self.chunk), None

        if self.remat in ("chunk", "step"):
            body = jax.checkpoint(body)
        split = n_chunks * self.chunk
        head = None if fed is None else fed[:split].reshape(n_chunks, self.chunk)
        carry, _ = jax.lax.scan(body, carry, head, length=n_chunks)
        if rest:
            carry = steps(carry, None if fed is None else fed[split:], rest)
        return carry

    def guarded(self, step):
        """The step with what the host driver checks between chunks, that a scan cannot
        stop for, folded into ``Carry.overflow`` (so the loss is NaN): nothing here (the 1D
        sorted search has no cut-off)."""
        return step

    def time_steps(self, params: Params) -> jax.Array:
        """The time-step rule's value each of the ``n_steps`` steps was given (the CFL
        step, clipped to t_end by the step itself) in the rollout at ``params``: the
        schedule that ``final_carry(..., schedule)`` replays."""
        step = integrate.make_step(self.scene, self.search)
        carry = integrate.start_carry(
            self.scene, self.search, self.particles, self.nbrs, params, self.cfg.t_end
        )

        def one(c, _):
            return step(c, params), c.dt_next

        return jax.lax.scan(one, carry, None, length=self.n_steps)[1]

    def final(self, params: Params, schedule=None):
        """Final particles (density re-summed at the final positions) and the carry."""
        c = self.final_carry(params, schedule)
        p = integrate.density_at(self.scene, self.search, c.particles, c.nbrs, params)
        return p, c

    def loss_on(self, params: Params, schedule) -> jax.Array:
        """``loss`` with the time steps of ``schedule`` (``time_steps``) in place of the
        CFL rule's: a smooth function of ``params``, whose derivative at the parameters
        the schedule was recorded at is ``loss``'s with ``dt_grad="frozen"``."""
        p, c = self.final(params, schedule)
        return jnp.where(self.valid(c), self._loss_of(p), jnp.nan)

    def scale(self) -> dict:
        """The length of each fitted parameter (``to_params``): the spacing for wall_r0."""
        return {"wall_r0": self.cfg.spacing()}

    def fields(self, p) -> dict:
        pres = self.scene.eos.pressure(p.rho, p.e)
        return {"rho": p.rho, "v": p.v[:, 0], "p": pres, "e": p.e}

    def exact_at(self, x):
        return st.exact_fields(self.cfg, x, self.cfg.t_end)

    def valid(self, c: integrate.Carry) -> jax.Array:
        """True when a rollout gave an honest answer: no overflow, finite, reached t_end."""
        return ~c.overflow & (c.bad_step < 0) & (c.particles.t >= self.cfg.t_end * (1 - 1e-9))

    def loss(self, params: Params) -> jax.Array:
        """Smooth error: the mean over fields of a window-weighted error of r = (f_a -
        f_exact(x_a)) / s_f, each field scaled by its exact range s_f on the window,

            L = 1/4 sum_f  sum_a w_a g(r_a) / sum_a w_a,

        with g(r) = sqrt(r^2 + delta^2) - delta (smoothed L1, ``loss_kind="l1"``, the
        default, delta = ``huber``) or g(r) = r^2 (``loss_kind="mse"``), and
        w_a = sigmoid((x_a - A)/d) sigmoid((B - x_a)/d), d = ``smooth_width``, so that
        particles entering or leaving the window change L smoothly.
        """
        return self.loss_and_carry(params)[0]

    def loss_and_carry(self, params: Params) -> tuple[jax.Array, integrate.Carry]:
        """``loss`` and the final carry it was measured on (one compile serves both)."""
        p, c = self.final(params)
        # never a silently wrong number: NaN when the list overflowed, a field went
        # non-finite or the scan ran out of steps before t_end
        return jnp.where(self.valid(c), self._loss_of(p), jnp.nan), c

    def axial(self, p) -> jax.Array:
        """The coordinate along which the exact solution runs (x)."""
        return p.x[:, 0]

    def selected(self, p) -> jax.Array:
        """The particles measured (the mobile ones), as a weight in [0, 1] for the loss."""
        return p.mobile.astype(p.x.dtype)

    def _loss_of(self, p) -> jax.Array:
        x = self.axial(p)
        a, b = self.cfg.window
        d = self.smooth_width
        w = self.selected(p) * jax.nn.sigmoid((x - a) / d) * jax.nn.sigmoid((b - x) / d)
        got, ref = self.fields(p), self.exact_at(x)
        total = 0.0
        for k in FIELDS:
            r = (got[k] - ref[k]) / self.scales[k]
            if self.loss_kind == "mse":
                err = r**2
            else:  # pseudo-Huber: |r| away from 0, smooth at 0
                err = jnp.sqrt(r**2 + self.huber**2) - self.huber
            total = total + jnp.sum(w * err)
        return total / (len(FIELDS) * jnp.sum(w))

    def l1(self, params: Params) -> dict[str, jax.Array]:
        """Mean |SPH - exact| over the mobile particles inside the window (jit-able)."""
        p, c = self.final(params)
        return {k: jnp.where(self.valid(c), v, jnp.nan) for k, v in self._l1_of(p).items()}

    def _l1_of(self, p) -> dict[str, jax.Array]:
        sel = self.selected(p) > 0.5
        return st.window_l1(self.cfg, self.axial(p), sel, self.fields(p), self.cfg.t_end)


def prepare(
    cfg: st.ShockTube, *, headroom: float = 1.25, capacity: float = 1.2, chunk: int | None = None
) -> Rollout:
    """Fix a problem for differentiation: a forward run sizes the scan and the neighbour list.

    With a fixed dt the scan has exactly t_end/dt steps; with the CFL rule it gets
    ``headroom`` times the steps the forward run took at ``cfg``'s parameters (the steps
    beyond t_end are no-ops).  ``Rollout.check`` tells whether a given parameter set reached
    t_end within them.
    """
    scene, particles, params = st.build(cfg)
    search = integrate.sorted_search(scene, capacity_multiplier=1.0)
    res = integrate.run(scene, particles, params, t_end=cfg.t_end, search=search, keep_frames=False)
    if cfg.dt is not None:
        n_steps = res.steps
    else:
        n_steps = int(math.ceil(headroom * res.steps))
    h0 = integrate.smoothing_length(scene, particles)
    # the scan cannot reallocate: the list gets `capacity` times the room the start needs
    # (and more below if a rollout at cfg's parameters overflows); a rollout that overflows
    # at other parameters returns a NaN loss, never a wrong number
    rc = np.asarray(integrate.cutoff_radius(scene, h0))
    nbrs = search.allocate(particles.x, rc)
    nbrs = search.with_capacity(particles.x, rc, math.ceil(capacity * nbrs.idx.shape[1]))
    scales = _exact_scales(cfg)
    if chunk is None:
        chunk = max(1, int(round(math.sqrt(n_steps))))
    rollout = Rollout(
        cfg=cfg,
        scene=scene,
        search=search,
        particles=particles,
        nbrs=nbrs,
        base=params,
        n_steps=n_steps,
        chunk=chunk,
        scales=scales,
    )
    # the scan cannot reallocate: grow the list until a rollout at cfg's parameters fits
    for _ in range(10):
        carry = jax.jit(rollout.final_carry)(params)
        if not bool(carry.overflow):
            break
        bigger = search.with_capacity(particles.x, rc, math.ceil(1.5 * rollout.nbrs.idx.shape[1]))
        rollout = dataclasses.replace(rollout, nbrs=bigger)
    check(rollout, carry)
    return rollout


def _exact_scales(cfg: st.ShockTube) -> dict:
    """Each field's scale in the loss: the range of its exact values over the window."""
    xs = np.linspace(*cfg.window, 4001)
    ex = st.exact_fields(cfg, xs, cfg.t_end)
    scales = {}
    for k in FIELDS:  # a uniform window (a state at rest behind a reflected shock): its size
        rng = float(np.ptp(np.asarray(ex[k])))
        size = float(np.max(np.abs(np.asarray(ex[k]))))
        scales[k] = rng if rng > 0 else (size if size > 0 else 1.0)
    return scales


def check(rollout: Rollout, carry: integrate.Carry) -> None:
    """Raise if a differentiable rollout did not give an honest answer."""
    if bool(carry.overflow):
        raise integrate.SimulationError(
            "neighbour buffer overflowed inside the differentiable rollout; "
            "prepare() with a larger capacity"
        )
    if int(carry.bad_step) >= 0:
        raise integrate.SimulationError(f"non-finite field at step {int(carry.bad_step)}")
    p = carry.particles
    if bool(jnp.any(p.e[p.mobile] < 0)):
        i = int(jnp.argmin(jnp.where(p.mobile, p.e, jnp.inf)))
        raise integrate.SimulationError(
            f"negative internal energy e={float(p.e[i]):.4g} at particle {i}: the run went "
            "unstable (time step too large for these parameters?)"
        )
    t = float(p.t)
    if t < rollout.cfg.t_end * (1 - 1e-9):
        raise integrate.SimulationError(
            f"the rollout reached only t={t:.6g} < t_end={rollout.cfg.t_end} in "
            f"{rollout.n_steps} steps; prepare() with more headroom"
        )


# ---- parametrisation: every fitted parameter >= 0 through a softplus -------------------

NAMES = ("alpha", "beta")
OPTIMIZERS = ("lbfgs", "lbfgs-backtracking", "adam")
FITTABLE = ("alpha", "beta", "alpha_min", "alpha_u", "wall_d", "wall_r0")


def _softplus_inv(y: float) -> float:
    return float(y + math.log(-math.expm1(-y))) if y < 30 else float(y)


def to_params(theta: jax.Array, base: Params, names=NAMES, scale: dict | None = None) -> Params:
    """Unconstrained theta -> Params with names[k] = scale_k softplus(theta_k) >= 0
    (``scale``: a length per name, e.g. the spacing for ``wall_r0``; 1 by default)."""
    sp = jax.nn.softplus(theta)
    scale = scale or {}
    return base._replace(**{n: sp[k] * scale.get(n, 1.0) for k, n in enumerate(names)})


def encode(values: dict, scale: dict | None = None) -> jax.Array:
    """The theta of ``to_params`` for the values {name: value > 0} (names in that order)."""
    scale = scale or {}
    return jnp.array([_softplus_inv(v / scale.get(n, 1.0)) for n, v in values.items()])


def from_params(alpha: float, beta: float) -> jax.Array:
    """The theta for given alpha, beta > 0."""
    return encode({"alpha": alpha, "beta": beta})


def fit(
    rollout: Rollout,
    *,
    alpha: float = 1.0,
    beta: float = 1.0,
    start: dict | None = None,
    iterations: int = 20,
    optimizer: str = "lbfgs",
    learning_rate: float = 0.08,
    tol: float = 0.0,
    progress=None,
) -> dict:
    """Minimise ``rollout.loss`` over theta, each fitted parameter = scale softplus(theta).

    ``start``: the fitted parameters and their starting values, e.g. ``{"wall_d": 1.0}``
    (names from ``FITTABLE``; default ``{"alpha": alpha, "beta": beta}``); the others stay
    at ``rollout.base``.  ``optimizer="lbfgs"``: optax L-BFGS with its zoom line search
    (few iterations, each may evaluate the loss and its gradient several times);
    ``"lbfgs-backtracking"``: L-BFGS with a backtracking (Armijo) line search, whose trial
    points take the loss alone (one gradient an iteration: for rollouts whose gradient
    costs many forward runs); ``"adam"``: Adam at ``learning_rate``.  ``tol`` > 0 stops
    early once an iteration lowers the loss by less than ``tol`` times the loss.  Returns
    ``params`` (the final values), ``loss``, ``history`` (loss and parameters per
    iteration), ``grad_norm`` (|d loss / d theta| at the end), ``grad_start`` (d loss / d
    parameter at the start, in the order of ``start``;
    None without iterations) and ``iterations`` (those taken).
    """
    start = dict(start) if start is not None else {"alpha": alpha, "beta": beta}
    for name, val in start.items():
        if name not in FITTABLE:
            raise ValueError(f"cannot fit {name!r}: choose from {', '.join(FITTABLE)}")
        if not val > 0:
            raise ValueError(f"the fit starts from {name} > 0, got {name}={val}")
    if optimizer not in OPTIMIZERS:
        raise ValueError(f"optimizer must be one of {OPTIMIZERS}, got {optimizer!r}")
    base, names, scale = rollout.base, tuple(start), rollout.scale()
    opt, step = _stepper(rollout, names, optimizer, learning_rate)

    def values(th) -> dict:
        p = to_params(th, base, names, scale)
        return {n: float(getattr(p, n)) for n in names}

    theta = encode(start, scale).astype(rollout.dtype)
    # optax's L-BFGS starts with weakly typed scalars that its first update makes strong:
    # without this, the jitted step would compile twice (38 s each for the book's tube)
    state = jax.tree.map(lambda x: jnp.asarray(x, dtype=jnp.result_type(x)), opt.init(theta))
    history, grad_start = [], None
    for it in range(iterations):
        now = values(theta)
        new_theta, state, loss, g = step(theta, state)
        if it == 0:  # d loss / d p = (d loss / d theta) / (d p / d theta), p = scale softplus
            dp = np.array([scale.get(n, 1.0) for n in names]) * np.asarray(jax.nn.sigmoid(theta))
            grad_start = (np.asarray(g) / dp).tolist()
        history.append(
            {"iteration": it, "loss": float(loss), **now, "grad_norm": float(jnp.linalg.norm(g))}
        )
        if not np.isfinite(float(loss)):
            at = ", ".join(f"{n}={v:.4g}" for n, v in now.items())
            raise integrate.SimulationError(
                f"the loss is not finite at iteration {it} ({at}): the rollout overflowed, "
                "blew up or ran out of steps"
            )
        theta = new_theta
        if progress is not None:
            progress(it + 1, iterations, float(loss))
        if tol > 0 and it > 0 and history[-2]["loss"] - float(loss) < tol * abs(float(loss)):
            break
    final = values(theta)
    if optimizer == "lbfgs":  # its line search kept the loss and gradient at theta
        final_loss, g = (optax.tree_utils.tree_get(state, k) for k in ("value", "grad"))
    else:  # one more step, its update dropped: the loss and gradient at theta, no compile
        _, _, final_loss, g = step(theta, state)
    history.append(
        {
            "iteration": len(history),
            "loss": float(final_loss),
            **final,
            "grad_norm": float(jnp.linalg.norm(g)),
        }
    )
    return {
        "params": final,
        "loss": float(final_loss),
        "history": history,
        "grad_norm": float(jnp.linalg.norm(g)),
        "grad_start": grad_start,
        "iterations": len(history) - 1,
    }


@functools.lru_cache(maxsize=8)
def _stepper(rollout: Rollout, names: tuple, optimizer: str, learning_rate: float):
    """The optimiser and its jitted step over theta, one per rollout and fitted names (so
    that fits from several starts compile once)."""
    base, scale = rollout.base, rollout.scale()

    def f(th):
        return rollout.loss(to_params(th, base, names, scale))

    if optimizer == "lbfgs":
        opt = optax.lbfgs()
        value_and_grad = optax.value_and_grad_from_state(f)

        @jax.jit
        def step(th, state):
            v, g = value_and_grad(th, state=state)
            upd, state = opt.update(g, state, th, value=v, grad=g, value_fn=f)
            return optax.apply_updates(th, upd), state, v, g
    elif optimizer == "lbfgs-backtracking":
        opt = optax.lbfgs(
            linesearch=optax.scale_by_backtracking_linesearch(max_backtracking_steps=15)
        )
        vg = jax.value_and_grad(f)

        @jax.jit
        def step(th, state):
            v, g = vg(th)
            upd, state = opt.update(g, state, th, value=v, grad=g, value_fn=f)
            return optax.apply_updates(th, upd), state, v, g
    else:
        opt = optax.adam(learning_rate)
        vg = jax.value_and_grad(f)

        @jax.jit
        def step(th, state):
            v, g = vg(th)
            upd, state = opt.update(g, state, th)
            return optax.apply_updates(th, upd), state, v, g

    return opt, step


def _loss_of_ab(rollout: Rollout, names=NAMES):
    """The loss as a function of the array of ``names``' values ([alpha, beta] by default)."""
    base = rollout.base
    return lambda ab: rollout.loss(base._replace(**{n: ab[k] for k, n in enumerate(names)}))


def _central_difference(fj, ab: jax.Array, eps: float) -> np.ndarray:
    """Central differences of fj at ab, with relative steps d_k = eps * max(|ab_k|, 1)."""
    fd = []
    for k in range(ab.shape[0]):
        d = eps * max(abs(float(ab[k])), 1.0)
        e = jnp.zeros_like(ab).at[k].set(d)
        fd.append((float(fj(ab + e)) - float(fj(ab - e))) / (2 * d))
    return np.asarray(fd)


@functools.lru_cache(maxsize=8)
def _loss_fns(rollout: Rollout, names: tuple):
    """Over the values of ``names``: the loss with its final carry, and the loss's value
    and gradient, each jitted; one pair per rollout and names, so that the gradient checks
    and the FD error curve of one rollout compile each once."""
    base = rollout.base

    def at(ab):
        return base._replace(**{n: ab[k] for k, n in enumerate(names)})

    def loss_and_carry(ab):
        return rollout.loss_and_carry(at(ab))

    return (
        jax.jit(loss_and_carry),
        jax.jit(jax.value_and_grad(_loss_of_ab(rollout, names))),
        jax.jit(lambda ab: rollout.time_steps(at(ab))),
        jax.jit(lambda ab, schedule: rollout.loss_on(at(ab), schedule)),
    )


def _replays(rollout: Rollout) -> bool:
    """Whether the derivative holds the forward run's time steps fixed (a CFL rollout with
    ``dt_grad="frozen"``): central differences must then replay that schedule."""
    return rollout.cfg.dt is None and rollout.dt_grad == "frozen"


def _differenced(rollout: Rollout, fns: tuple, ab: jax.Array):
    """The loss that central differences at ``ab`` take, from ``_loss_fns``'s ``fns``: with
    the schedule of the forward run at ``ab`` replayed where the derivative holds it fixed
    (``_replays``), else the loss itself."""
    loss_and_carry, _, schedule_at, loss_on = fns
    if not _replays(rollout):
        return lambda x: loss_and_carry(x)[0]
    schedule = schedule_at(ab)
    return lambda x: loss_on(x, schedule)


def grad_check(
    rollout: Rollout,
    points: list[tuple[float, ...]],
    eps: float = 1e-6,
    names=NAMES,
    grads: list | None = None,
) -> dict:
    """Autodiff gradient of the loss w.r.t. ``names`` (alpha, beta) against central
    differences, at each point (a tuple of values in the order of ``names``).

    The FD step is relative: d_k = eps * max(|p_k|, 1).  Returns ``max_rel_err`` over all
    points (max |AD - FD| over components, relative to |FD| at that point), ``eps`` and the
    per-point values.  Each point's rollout is checked first (finite, reached t_end, no
    overflow, e >= 0): the gradient of a blown-up run means nothing.  ``grads``: the AD
    gradients at the points where they were already taken (``fit``'s ``grad_start``, the
    gradient its optimiser stepped with), checked as they are instead of compiling the
    gradient again.  A CFL rollout whose derivative holds the time steps fixed
    (``dt_grad="frozen"``) is differenced with the schedule its forward run chose at each
    point held fixed too (``Rollout.loss_on``): the derivative that autodiff takes.
    """
    names = tuple(names)
    fns = _loss_fns(rollout, names)
    loss_and_carry, vg = fns[:2]

    if grads is not None and len(grads) != len(points):
        raise ValueError(f"{len(grads)} gradients for {len(points)} points")
    rows, worst = [], 0.0
    for k, point in enumerate(points):
        ab = jnp.array(point, dtype=rollout.particles.x.dtype)
        check(rollout, loss_and_carry(ab)[1])
        g = np.asarray(vg(ab)[1] if grads is None else grads[k], dtype=float)
        fd = _central_difference(_differenced(rollout, fns, ab), ab, eps)
        rel = float(np.max(np.abs(g - fd)) / max(np.linalg.norm(fd), 1e-300))
        worst = max(worst, rel)
        rows.append(
            {**dict(zip(names, point, strict=True)), "grad": g.tolist(), "fd": fd.tolist(),
             "rel_err": rel}
        )  # fmt: skip
    mode = "schedule held fixed" if _replays(rollout) else "through the time step"
    return {"max_rel_err": worst, "eps": eps, "dt_grad": mode, "points": rows}


def fd_error_curve(rollout: Rollout, point: tuple[float, float], eps_list) -> list[dict]:
    """max |FD - AD| / |AD| against the FD step, to show where central differences settle."""
    fns = _loss_fns(rollout, NAMES)
    ab = jnp.array(point, dtype=rollout.particles.x.dtype)
    g = np.asarray(fns[1](ab)[1])
    loss = _differenced(rollout, fns, ab)
    out = []
    for eps in eps_list:
        fd = _central_difference(loss, ab, eps)
        out.append({"eps": eps, "rel_err": float(np.max(np.abs(g - fd)) / np.linalg.norm(g))})
    return out


def sweep(rollout: Rollout, alphas, betas) -> dict:
    """L1 and loss over a whole (alpha, beta) grid in one batched (vmap) call.

    Returns the grids (arrays of shape [len(betas), len(alphas)]), the time of the batched
    call and of a sequential loop over the same grid (both compiled before timing).
    """
    base = rollout.base
    A, B = np.meshgrid(np.asarray(alphas, float), np.asarray(betas, float))
    dtype = rollout.particles.x.dtype
    a = jnp.asarray(A.ravel(), dtype)
    b = jnp.asarray(B.ravel(), dtype)

    def one(ai, bi):
        prm = base._replace(alpha=ai, beta=bi)
        p, c = rollout.final(prm)
        l1 = rollout._l1_of(p)
        out = {**l1, "loss": rollout._loss_of(p), "t": c.particles.t, "overflow": c.overflow}
        finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(v)) for v in l1.values()]))
        out["diverged"] = (c.bad_step >= 0) | ~finite | jnp.any(p.e < 0)
        return out

    batched = jax.jit(jax.vmap(one))
    single = jax.jit(one)
    jax.block_until_ready(batched(a, b))
    jax.block_until_ready(single(a[0], b[0]))
    t0 = time.perf_counter()
    res = jax.block_until_ready(batched(a, b))
    t_batched = time.perf_counter() - t0
    t0 = time.perf_counter()
    for ai, bi in zip(a, b, strict=True):
        jax.block_until_ready(single(ai, bi))
    t_loop = time.perf_counter() - t0
    if bool(jnp.any(res["overflow"])):
        raise integrate.SimulationError("neighbour buffer overflowed in the sweep")
    ok = ~np.asarray(res["diverged"])
    if bool(jnp.any((res["t"] < rollout.cfg.t_end * (1 - 1e-9)) & ok)):
        raise integrate.SimulationError("some grid points did not reach t_end: more headroom")
    grids = {}
    for k, v in res.items():
        if k in ("t", "overflow", "diverged"):
            continue
        grids[k] = np.where(ok, np.asarray(v), np.nan).reshape(A.shape)  # diverged: NaN
    grids["diverged"] = (~ok).reshape(A.shape)
    return {
        "alpha": A,
        "beta": B,
        **grids,
        "t_batched": t_batched,
        "t_loop": t_loop,
        "speedup": t_loop / t_batched,
    }


def _states(name: str) -> dict:
    return {k: st.PROBLEMS[name][k] for k in ("left", "right", "t_end")}


def heldout_problems(cfg: st.ShockTube) -> dict[str, st.ShockTube]:
    """Problems not used in a fit on ``cfg``: Toro's tests 1-3 at the same particle count,
    and the training problem at twice the resolution (all with the CFL time step)."""
    nl, nr = cfg.counts()
    total = nl + nr
    # a fixed dt tuned for the training problem is no time step for a blast wave: the
    # held-out problems use the CFL rule
    cfg = cfg.replace(dt=None)

    def same_count(left, right, **kw):
        n_left = int(round(total * left[0] / (left[0] + right[0])))
        return cfg.replace(left=left, right=right, n_left=n_left, n_right=total - n_left, **kw)

    return {
        "toro1 (Sod), t=0.25": same_count(**_states("toro1"), window=(-0.5, 0.5)),
        "toro2 (123), t=0.15": same_count(**_states("toro2"), window=(-0.4, 0.4)),
        "toro3 (blast), t=0.012": same_count(**_states("toro3"), window=(-0.5, 0.5)),
        "liu-liu x2 resolution": cfg.replace(
            resolution=2 * cfg.resolution, n_left=None, n_right=None
        ),
    }


def calibrate(
    cfg: st.ShockTube = st.DEFAULT,
    *,
    alpha: float | None = None,
    beta: float | None = None,
    iterations: int = 20,
    optimizer: str = "lbfgs",
    learning_rate: float = 0.08,
    check_points: tuple = ((1.0, 1.0), (0.6, 1.4), (0.8, 0.6)),
    eps: float = 1e-6,
    heldout: bool = True,
    heldout_max_steps: int = 100_000,
    out=None,
    progress=None,
) -> dict:
    """Fit (alpha, beta) of ``cfg``'s scheme on ``cfg``'s problem and measure the result.

    Starts from ``alpha``, ``beta`` (default: ``cfg``'s).  Returns the summary that
    ``jsph calibrate --json`` prints; with ``out`` also writes the loss curve and the
    before/after profiles (PNG) and the history (JSON).
    """
    t0 = time.perf_counter()
    alpha = cfg.alpha if alpha is None else alpha
    beta = cfg.beta if beta is None else beta
    start = cfg.replace(alpha=alpha, beta=beta)
    start.validate()
    rollout = prepare(start, headroom=1.6)  # room for the fit to move to smaller CFL steps
    result = fit(
        rollout,
        alpha=alpha,
        beta=beta,
        iterations=iterations,
        optimizer=optimizer,
        learning_rate=learning_rate,
        progress=progress,
    )
    final = result["params"]
    tuned = start.replace(alpha=final["alpha"], beta=final["beta"])
    before, after = st.run(start), st.run(tuned)
    summary = {
        "problem": {
            "left": cfg.left,
            "right": cfg.right,
            "t_end": cfg.t_end,
            "n_particles": before["n_particles"],
            "scan_steps": rollout.n_steps,
        },
        "params_initial": {"alpha": alpha, "beta": beta},
        "params_final": final,
        "loss_initial": result["history"][0]["loss"],
        "loss_final": result["loss"],
        "l1_initial": before["l1"],
        "l1_final": after["l1"],
        "iterations": iterations,
        "optimizer": optimizer,
        "grad_norm_final": result["grad_norm"],
    }
    if check_points:
        summary["grad_check"] = grad_check(rollout, list(check_points), eps=eps)
    if heldout:
        rows = []
        for name, prob in heldout_problems(cfg).items():
            row = {"problem": name}
            for key, (a, b) in (
                ("default", (cfg.alpha, cfg.beta)),
                ("calibrated", (final["alpha"], final["beta"])),
            ):
                try:
                    r = st.run(prob.replace(alpha=a, beta=b), max_steps=heldout_max_steps)
                    row[f"l1_{key}"], row[f"steps_{key}"] = r["l1"], r["steps"]
                except integrate.SimulationError as err:  # a failure is a result: report it
                    row[f"l1_{key}"], row[f"error_{key}"] = None, str(err)
            rows.append(row)
        summary["heldout"] = rows
    summary["wall_s"] = time.perf_counter() - t0
    if out is not None:
        import json
        from pathlib import Path

        from . import plot

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "calibration_history.json").write_text(json.dumps(result["history"], indent=1))
        summary["files"] = {
            "loss_curve": str(plot.loss_curve(out, result["history"])),
            "profiles": str(plot.before_after(out, start, before, after)),
        }
    return summary


# --- the wall-force strength D of eq. (12) against an exact solution -----------------------

WALL_STARTS = (0.5, 12.0)  # D: either side of the measured minimum (about 3.5 at r0 = spacing)
# the reflected shock at twice the book's spacing (134 particles): each loss and gradient
# is a 3 000-step rollout, about 0.8 s here, against about 4x that at the book's spacing
WALL_PROBLEM = st.problem("wall", n_left=134)


def _fit_from_starts(
    rollout: Rollout,
    starts: tuple[float, ...],
    first: dict,
    names: tuple,
    measure,
    *,
    iterations: int,
    optimizer: str,
    learning_rate: float,
    tol: float,
    eps: float,
    check: bool,
    agree: float,
    scan: int,
    progress=None,
) -> dict:
    """Fit ``names`` of ``rollout`` from each start D (the others from ``first``): the body
    of a wall calibration's summary.

    Per start ``params_initial``, ``params_final``, ``loss_initial``, ``loss_final``,
    ``l1_initial`` and ``l1_final`` (``measure(params)``: the L1 against the exact
    solution), the first start's at the top level; ``same_minimum`` (the final D within
    ``agree`` of each other, relative) with their ``d_spread``; ``scan`` > 0: the loss at
    that many D, log-spaced from half the smallest start to 1.5 times the largest (one
    batched call, the other parameters at their starts), and ``scan_minima``, its interior
    local minima; ``check``: ``grad_check`` at every start.  ``_rows``: the full rows, each
    fit's history with them.
    """
    rows = []
    for d0 in starts:
        start = {n: {**first, "wall_d": d0}[n] for n in names}
        res = fit(
            rollout,
            start=start,
            iterations=iterations,
            optimizer=optimizer,
            learning_rate=learning_rate,
            tol=tol,
            progress=progress,
        )
        l1_before = measure(start)
        l1_after = measure(res["params"])
        rows.append(
            {
                "params_initial": start,
                "params_final": res["params"],
                "loss_initial": res["history"][0]["loss"],
                "loss_final": res["loss"],
                "l1_initial": l1_before,
                "l1_final": l1_after,
                "grad_norm_final": res["grad_norm"],
                "iterations": res["iterations"],
                "history": res["history"],
                "grad_start": res["grad_start"],
            }
        )
    ds = [r["params_final"]["wall_d"] for r in rows]
    spread = (max(ds) - min(ds)) / (sum(ds) / len(ds))
    summary = {
        "fitted": list(names),
        **{k: rows[0][k] for k in rows[0] if k not in ("history", "grad_start")},
        "starts": [
            {k: v for k, v in r.items() if k not in ("history", "grad_start")} for r in rows
        ],
        "same_minimum": bool(spread <= agree),
        "d_spread": spread,
        "max_iterations": iterations,
        "optimizer": optimizer,
    }
    if scan:
        ds = np.geomspace(min(starts) / 2, max(starts) * 1.5, scan)
        others = {n: v for n, v in rows[0]["params_initial"].items() if n != "wall_d"}
        along = jax.jit(jax.vmap(lambda d: rollout.loss(rollout.base._replace(**others, wall_d=d))))
        losses = np.asarray(along(jnp.asarray(ds, rollout.dtype)))
        inner = [
            float(ds[k])
            for k in range(1, scan - 1)
            if losses[k] < losses[k - 1] and losses[k] < losses[k + 1]
        ]
        summary["scan"] = {"wall_d": ds.tolist(), "loss": losses.tolist()}
        summary["scan_minima"] = inner
    if check:
        # AD: the gradient each fit took its first step with; FD: central differences
        points = [tuple(r["params_initial"][n] for n in names) for r in rows]
        grads = [r["grad_start"] for r in rows]
        if any(g is None for g in grads):  # no iterations: take the gradient here
            grads = None
        summary["grad_check"] = grad_check(rollout, points, eps=eps, names=names, grads=grads)
    summary["_rows"] = rows
    return summary


def calibrate_wall(
    cfg: st.ShockTube | None = None,
    *,
    starts: tuple[float, ...] = WALL_STARTS,
    fit_r0: bool = False,
    fit_ab: bool = False,
    iterations: int = 12,
    optimizer: str = "lbfgs",
    learning_rate: float = 0.3,
    tol: float = 1e-7,
    eps: float = 1e-6,
    check: bool = True,
    agree: float = 0.05,
    scan: int = 16,
    out=None,
    progress=None,
) -> dict:
    """Fit the Lennard-Jones wall's D (eq. 12) on the reflected shock, from several starts.

    ``cfg``: a shock tube with ``wall="lj"`` (default: ``WALL_PROBLEM``), whose window
    is the state at rest behind the reflected shock, exact by the Riemann problem of the
    inflow against its mirror.  Each start D fits D (with ``fit_r0`` also r0, from the
    spacing; with ``fit_ab`` also alpha, beta, from ``cfg``'s) by autodiff through the
    whole rollout.  Returns the summary of ``jsph calibrate --wall --json``: per start
    ``params_initial``, ``params_final``, ``loss_initial``, ``loss_final``, ``l1_initial``
    and ``l1_final`` (forward runs), the first start's at the top level, ``grad_check``
    (AD against central differences at every start, float64) and ``same_minimum``: whether
    the final D agree within ``agree`` (relative), with their ``d_spread``.  ``scan`` > 0
    adds the loss at that many D, log-spaced from half the smallest start to 1.5 times the
    largest (one batched call; the other parameters at their starts), and ``scan_minima``,
    its interior local minima: where the starts end apart, these say why.
    """
    t0 = time.perf_counter()
    cfg = WALL_PROBLEM if cfg is None else cfg
    if cfg.wall != "lj":
        raise ValueError(
            f"the wall calibration fits eq. (12)'s D: it needs wall='lj', got wall={cfg.wall!r}"
        )
    if len(starts) < 1 or not all(d > 0 for d in starts):
        raise ValueError(f"starts must be one or more D > 0, got {starts}")
    cfg.validate()
    dx, r0 = cfg.spacing(), cfg.wall_range()
    cfg = cfg.replace(wall_r0=r0)
    if cfg.dt is None:
        # A fixed step: the CFL step depends on D through eq. (12)'s rate, and the switches
        # of its minimum between particles make the loss rough in D (measured: at 133
        # particles the CFL loss wiggles by 0.3 % between D = 3 and 3.25, and its gradient
        # keeps one sign from D = 0.5 to 14; with a fixed step it is smooth, one minimum
        # near D = 3.7).  The step is the smallest the CFL rule took at the stiffest start.
        stiff = st.run(cfg.replace(wall_d=max(starts) * 1.25))
        n = math.ceil(cfg.t_end / stiff["dt_min"])
        cfg = cfg.replace(dt=cfg.t_end / n)
    rollout = prepare(cfg.replace(wall_d=max(starts)))
    names = ("wall_d",) + (("wall_r0",) if fit_r0 else ()) + (("alpha", "beta") if fit_ab else ())
    first = {"wall_r0": r0, "alpha": cfg.alpha, "beta": cfg.beta}
    finals = []

    def measure(params: dict) -> dict:  # a forward run of the problem (the CFL step)
        res = st.run(cfg.replace(**params))
        finals.append(res["final"])
        return res["l1"]

    summary = {
        "problem": {
            "left": cfg.left,
            "wall": cfg.wall,
            "t_end": cfg.t_end,
            "window": cfg.window,
            "n_particles": cfg.counts()[0],
            "spacing": dx,
            "dt": cfg.dt,
            "scan_steps": rollout.n_steps,
        },
        **_fit_from_starts(
            rollout, starts, first, names, measure,
            iterations=iterations, optimizer=optimizer, learning_rate=learning_rate, tol=tol,
            eps=eps, check=check, agree=agree, scan=scan, progress=progress,
        ),
    }  # fmt: skip
    finals = finals[1::2]  # each start's run after its fit
    rows = summary.pop("_rows")
    summary["wall_s"] = time.perf_counter() - t0
    if out is not None:
        import json
        from pathlib import Path

        from . import plot

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        hist = [r["history"] for r in rows]
        (out / "wall_calibration_history.json").write_text(json.dumps(hist, indent=1))
        fig = plot.wall_fit(out, cfg, hist, finals, summary.get("scan"))
        summary["files"] = {"figure": str(fig)}
    return summary


# --- the wall-force strength D of eq. (12) on a box of gas at rest -----------------------


@dataclass(frozen=True, eq=False)
class WallRollout:
    """A wall-bounded gas at rest (``scenes.box`` with Lennard-Jones walls), all fixed but D.

    ``loss(log_d)`` after ``n_steps`` steps (steps past t_end are no-ops):

        L = mean_near ((rho_a - <rho>_core) / rho_0)^2 + mean_fluid |v_a|^2 / c_0^2
            + 10 sum_fluid relu(-d_a / s)^2

    the near-wall density error against the core, the kinetic energy the wall stirred up,
    and a leakage penalty (d_a the signed distance into the fluid, s the spacing).  NaN when
    the rollout overflowed its neighbour list or did not reach t_end.
    """

    scene: Any
    search: Any
    particles: Any
    nbrs: Any
    base: Params
    n_steps: int
    t_end: float
    near: Any  # [N] bool: fluid within two spacings of a wall at t = 0
    core: Any  # [N] bool: fluid farther than four spacings from every wall
    spacing: float
    c0: float

    def final(self, log_d) -> integrate.Carry:
        prm = self.base._replace(wall_d=jnp.exp(log_d))
        step = jax.checkpoint(integrate.make_step(self.scene, self.search))
        c = integrate.start_carry(
            self.scene, self.search, self.particles, self.nbrs, prm, self.t_end
        )
        return integrate.scan_steps(step, c, prm, self.n_steps)

    def loss_of(self, c: integrate.Carry):
        p = integrate.density_at(self.scene, self.search, c.particles, c.nbrs, self.base)
        fluid = self.particles.mobile
        rho0 = self.particles.rho[0]
        core_rho = jnp.sum(jnp.where(self.core, p.rho, 0.0)) / jnp.sum(self.core)
        near = jnp.sum(jnp.where(self.near, ((p.rho - core_rho) / rho0) ** 2, 0.0)) / jnp.sum(
            self.near
        )
        ke = jnp.sum(jnp.where(fluid, jnp.sum(p.v**2, -1), 0.0)) / jnp.sum(fluid) / self.c0**2
        dist = jnp.min(jnp.stack([s.distance(p.x) for s in self.scene.walls.surfaces]), axis=0)
        leak = jnp.sum(jnp.where(fluid, jax.nn.relu(-dist / self.spacing) ** 2, 0.0))
        loss = near + ke + 10.0 * leak
        ok = ~c.overflow & (c.particles.t >= self.t_end * (1 - 1e-9)) & (c.bad_step < 0)
        return jnp.where(ok, loss, jnp.nan)

    def loss(self, log_d):
        return self.loss_of(self.final(log_d))


def prepare_walls(*, n: int = 12, t_end: float = 0.2, wall_d: float = 1.0,
                  native: bool | None = None) -> WallRollout:  # fmt: skip
    """The 2D LJ-walled box of ``scenes.box`` as a ``WallRollout`` (host: counts the steps).
    ``native``: its compiled search and sums (None: wherever they build)."""
    from . import native as compiled
    from .scenes import box

    scene, p, base, search = box.build(dim=2, n=n, boundary="lj", wall_d=wall_d,
                                       native=compiled.resolve(native))  # fmt: skip
    res = integrate.run(scene, p, base, t_end=t_end, search=search, keep_frames=False)
    nbrs = integrate.allocate(scene, search, p, extra=8)
    s = 1.0 / n
    dist = np.min(np.stack([np.asarray(w.distance(p.x)) for w in scene.walls.surfaces]), axis=0)
    fluid = np.asarray(p.mobile)
    if not (fluid & (dist > 4 * s)).any():
        raise ValueError(
            f"n={n} leaves no core (fluid over 4 spacings from the walls): use n >= 10"
        )
    c0 = float(scene.eos.sound_speed(p.rho[:1], p.e[:1])[0])
    return WallRollout(
        scene=scene,
        search=search,
        particles=p,
        nbrs=nbrs,
        base=base,
        n_steps=int(res.steps * 1.5) + 5,
        t_end=t_end,
        near=jnp.asarray(fluid & (dist < 2 * s)),
        core=jnp.asarray(fluid & (dist > 4 * s)),
        spacing=s,
        c0=c0,
    )


def wall_grad_check(wr: WallRollout, d: float, eps: float = 1e-6) -> dict:
    """d loss / d log D by autodiff against a central difference (relative step eps)."""
    f = jax.jit(wr.loss)
    g = float(jax.jit(jax.grad(wr.loss))(jnp.log(d)))
    x = float(np.log(d))
    step = eps * max(abs(x), 1.0)
    fd = (float(f(x + step)) - float(f(x - step))) / (2 * step)
    return {"D": d, "grad": g, "fd": fd, "rel_err": abs(g - fd) / max(abs(fd), 1e-300), "eps": eps}


def fit_wall_strength(
    wr: WallRollout, d0: float, *, iterations: int = 15, lr: float = 0.3, progress=None
) -> dict:
    """Fit log D with optax Adam; returns the history and D, loss before and after."""
    vg = jax.jit(jax.value_and_grad(wr.loss))
    opt = optax.adam(lr)
    theta = jnp.log(jnp.asarray(d0, wr.particles.x.dtype))
    state = opt.init(theta)
    hist = []
    for it in range(iterations + 1):
        val, g = vg(theta)
        hist.append({"iter": it, "D": float(jnp.exp(theta)), "loss": float(val)})
        if progress is not None:
            progress(hist[-1])
        if not np.isfinite(float(val)) or it == iterations:
            break
        upd, state = opt.update(g, state)
        theta = optax.apply_updates(theta, upd)
    best = min((h for h in hist if np.isfinite(h["loss"])), key=lambda h: h["loss"])
    return {"history": hist, "before": hist[0], "best": best}


# --- D of eq. (12) in the pipe: the core against the exact 1D solution ---------------------


@dataclass(frozen=True, eq=False)
class PipeRollout(Rollout):
    """The pipe shock tube (``scenes.pipe_shock_tube``) as a ``Rollout``: measured on its
    core (r < R / 2) along the axis z, against the exact 1D solution of its Riemann problem.

    ``pipe`` is the ``PipeShockTube``; ``cfg`` its 1D problem (``PipeShockTube.reference``
    with its t_end and the rollout's fixed dt, None with the CFL rule).  In the loss each
    fluid particle weighs sigmoid((R/2 - r)/(``core_width`` s_L)) besides the window's
    weight, so that one crossing the core's edge changes the loss smoothly; the L1 takes
    the core as ``PipeShockTube.core_mask`` does (``core``).
    """

    pipe: Any = None
    core_width: float = 0.25

    def guarded(self, step):
        """The step, its ``overflow`` also set once a particle's kernel support outgrows
        the search's cut-off (its sums would miss pairs; ``integrate.run`` stops there)."""
        scene, limit = self.scene, self.search.r_cutoff

        def checked(c: integrate.Carry, params: Params) -> integrate.Carry:
            c = step(c, params)
            h = integrate.smoothing_length(scene, c.particles)
            reach = jnp.max(integrate.interaction_radius(scene, h))
            return c._replace(overflow=c.overflow | (reach > limit))

        return checked

    def axial(self, p) -> jax.Array:
        return p.x[:, 2]

    def selected(self, p) -> jax.Array:
        r = jnp.hypot(p.x[:, 0], p.x[:, 1])
        edge = self.pipe.radius / 2
        w = jax.nn.sigmoid((edge - r) / (self.core_width * self.pipe.spacings()[0]))
        return jnp.where(p.mobile, w, 0.0)

    def core(self, p) -> jax.Array:
        """The moving particles inside r < R / 2 (``PipeShockTube.core_mask``)."""
        return p.mobile & (jnp.hypot(p.x[:, 0], p.x[:, 1]) < self.pipe.radius / 2)

    def _l1_of(self, p) -> dict[str, jax.Array]:
        return st.window_l1(self.cfg, self.axial(p), self.core(p), self.fields(p), self.cfg.t_end)

    def fields(self, p) -> dict:
        pres = self.scene.eos.pressure(p.rho, p.e)
        return {"rho": p.rho, "v": p.v[:, 2], "p": pres, "e": p.e}

    def scale(self) -> dict:
        return {"wall_r0": self.pipe.spacings()[0]}


def prepare_pipe(
    pipe,
    *,
    dt: float | None = None,
    headroom: float = 1.5,
    chunk: int | None = None,
    wall_ds: tuple[float, ...] = (),
    dt_grad: str = "through",
) -> PipeRollout:
    """A ``PipeRollout`` of ``pipe`` (a ``PipeShockTube``).

    ``dt``: a fixed step (rounded down so that whole steps reach t_end); None: the CFL
    rule, the scan ``headroom`` times as long as a forward run at ``pipe``'s parameters
    takes (the steps past t_end are no-ops), differentiated as ``dt_grad`` says
    (``Rollout.dt_grad``; ``"through"``, the default: D sets the step through eq. (12)'s
    rate, and with the steps held fixed the derivative missed that: at t = 0.01 in the
    pipe of ``pipe_wall_problem(scale=0.04)`` it was up to 14 % off central differences
    of the loss, where through the step it agreed to 1e-8).  ``wall_ds``: other D the
    rollout must hold (the fits' starts): the scan as long as the longest of their runs
    needs, and the neighbour list's rows grown until the rollout fits at each (one that
    overflows at other parameters returns a NaN loss, never a wrong number).
    """
    from .scenes import pipe_shock_tube as pst

    scene, particles, params, search = pst.build(pipe)
    at = [params] + [params._replace(wall_d=jnp.asarray(d, params.wall_d.dtype)) for d in wall_ds]
    if dt is None:
        steps = [
            integrate.run(scene, particles, q, t_end=pipe.t_end, search=search,
                          keep_frames=False).steps
            for q in at
        ]  # fmt: skip
        n_steps = math.ceil(headroom * max(steps))
    else:
        n = math.ceil(pipe.t_end / dt)
        dt = pipe.t_end / n
        scene = dataclasses.replace(scene, dt=dt)
        n_steps = n + 1  # (a step past t_end is a no-op)
    ref = pipe.reference().replace(t_end=pipe.t_end, dt=dt)
    extra = 8
    rollout = PipeRollout(
        cfg=ref,
        scene=scene,
        search=search,
        particles=particles,
        nbrs=integrate.allocate(scene, search, particles, extra=extra),
        base=params,
        n_steps=n_steps,
        chunk=chunk or max(1, round(math.sqrt(n_steps))),
        scales=_exact_scales(ref),
        dt_grad=dt_grad,
        pipe=pipe,
    )
    final = jax.jit(rollout.final_carry)
    for q in at:
        for _ in range(10):
            carry = final(q)
            if not bool(carry.overflow):
                break
            extra *= 2  # (a new list shape: final compiles again)
            grown = integrate.allocate(scene, search, particles, extra=extra)
            rollout = dataclasses.replace(rollout, nbrs=grown)
            final = jax.jit(rollout.final_carry)
        check(rollout, carry)
    return rollout


# the pipe at the spacing of a tenth of the default size, half as long (2 541 particles
# aimed at, 1 566 on the rings), LJ walls alone, to t = 0.03: the shock has run 0.05 from
# the diaphragm, the rarefaction's head 0.035, the window |z| <= 0.1.  Each loss is a
# rollout of about 200 CFL steps, about 2.5 s here, its gradient about 50 s (the backward
# pass is XLA's over every list slot: LJ walls alone need a search cut-off of twice the
# kernel support, where h grows by the wall, about 730 slots a row)
PIPE_WALL_STARTS = (0.5, 8.0)


def pipe_wall_problem(**changes):
    """The pipe of ``calibrate_pipe_wall`` (LJ walls alone, at the spacing of a tenth of
    the default size over half its length, t = 0.03, backstop off), with ``changes``."""
    from .scenes import pipe_shock_tube as pst

    base = pst.PipeShockTube(boundary="lj", scale=0.05, length=0.3, t_end=0.03,
                             window=(-0.1, 0.1), backstop=False)  # fmt: skip
    return base.replace(**changes)


def calibrate_pipe_wall(
    pipe=None,
    *,
    starts: tuple[float, ...] = PIPE_WALL_STARTS,
    fit_r0: bool = False,
    fit_ab: bool = False,
    iterations: int = 12,
    optimizer: str = "lbfgs-backtracking",
    learning_rate: float = 0.3,
    tol: float = 1e-7,
    eps: float = 1e-6,
    check: bool = True,
    agree: float = 0.05,
    scan: int = 12,
    out=None,
    progress=None,
) -> dict:
    """Fit the LJ wall's D (eq. 12) in the pipe: the core's error against the exact 1D
    solution, by autodiff through the whole 3D rollout, from several starts.

    ``pipe``: a ``PipeShockTube`` with ``boundary="lj"`` (default: ``pipe_wall_problem()``).
    The loss is ``Rollout.loss`` on the core r < R / 2 (``PipeRollout``) at the pipe's
    t_end, with the CFL step, differentiated through the step (``prepare_pipe``) and
    checked against central differences of the loss itself.
    ``l1_initial``, ``l1_final``: the core's L1 at the start and the end of each fit, on
    that rollout; ``l1_1d``: the 1D run at the same axial resolution.  The optimiser is
    L-BFGS with a backtracking line search (``fit``): a gradient here costs about 20
    forward runs.  ``out``: the fits' histories and a figure there.  The other keys as
    ``calibrate_wall``'s.
    """
    from .scenes import pipe_shock_tube as pst

    t0 = time.perf_counter()
    pipe = pipe_wall_problem() if pipe is None else pipe
    if pipe.boundary != "lj":
        raise ValueError(
            "the pipe's wall calibration fits eq. (12)'s D of LJ walls alone: it needs "
            f"boundary='lj', got boundary={pipe.boundary!r}"
        )
    if len(starts) < 1 or not all(d > 0 for d in starts):
        raise ValueError(f"starts must be one or more D > 0, got {starts}")
    pipe = pipe.replace(backstop=False)
    pipe.validate()
    # the CFL step, differentiated through: a fixed step small enough for the stiffest
    # start is about 5e-6 (eq. 12's rate at D = 15 at scale 0.1), 10 000 steps to t = 0.05
    # where the CFL rule takes about 400
    rollout = prepare_pipe(pipe.replace(wall_d=max(starts)), wall_ds=tuple(starts), headroom=1.2)
    particles = rollout.particles
    s_l = pipe.spacings()[0]
    names = ("wall_d",) + (("wall_r0",) if fit_r0 else ()) + (("alpha", "beta") if fit_ab else ())
    first = {"wall_r0": pipe.wall_r0 * s_l, "alpha": pipe.alpha, "beta": pipe.beta}
    final = jax.jit(rollout.final)
    finals = []

    def measure(values: dict) -> dict:
        p, c = final(rollout.base._replace(**values))
        finals.append({"x": np.asarray(p.x), "rho": np.asarray(p.rho),
                       "mobile": np.asarray(rollout.core(p))})  # fmt: skip
        valid = bool(rollout.valid(c))
        return {k: float(v) if valid else float("nan") for k, v in rollout._l1_of(p).items()}

    ref = pst.reference_1d(pipe)
    summary = {
        "problem": {
            "boundary": pipe.boundary,
            "scale": pipe.scale,
            "t_end": pipe.t_end,
            "window": pipe.window,
            "n_mobile": int(np.sum(np.asarray(particles.mobile))),
            "n_wall": int(np.sum(~np.asarray(particles.mobile))),
            "spacing": s_l,
            "dt": rollout.cfg.dt,
            "scan_steps": rollout.n_steps,
            "l1_1d": ref["l1"],
        },
        **_fit_from_starts(
            rollout, starts, first, names, measure,
            iterations=iterations, optimizer=optimizer, learning_rate=learning_rate, tol=tol,
            eps=eps, check=check, agree=agree, scan=scan, progress=progress,
        ),
    }  # fmt: skip
    rows = summary.pop("_rows")
    summary["wall_s"] = time.perf_counter() - t0
    if out is not None:
        import json
        from pathlib import Path

        from . import plot

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        hist = [r["history"] for r in rows]
        (out / "pipe_wall_calibration_history.json").write_text(json.dumps(hist, indent=1))
        fig = plot.wall_fit(out, rollout.cfg, hist, finals[1::2], summary.get("scan"),
                            name="pipe_wall_calibration", axis=2)  # fmt: skip
        summary["files"] = {"figure": str(fig)}
    return summary
