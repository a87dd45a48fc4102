"""Compiled pair sums for the CPU: the density and momentum passes in C++ (``native_pairs.cc``).

XLA's CPU backend evaluates SPH's pair terms as about 25 separate loops over [R, K] arrays
(it does not repeat a division or a square root for two consumers), about 1 ns per element
per loop.  ``native_pairs.cc`` keeps each pair's terms in registers, one loop per pass,
rows split over the cores with OpenMP.  It is called through XLA's FFI (``jax.ffi``).

The forward passes are compiled; the gradients are those of the same equations written in
JAX (``physics``), through ``jax.custom_vjp``: the backward pass re-evaluates them.  So
``jax.grad`` through a rollout works as on the JAX path (reverse mode; no ``jax.jvp``).

The library is compiled on first use with the machine's C++ compiler (``$CXX``, else
``g++``) into ``$JSPH_NATIVE_DIR`` (default ``~/.cache/jsph/native``), keyed by the source,
the flags and jax's version; ``available()`` says whether that worked and
``why_unavailable()`` why not.

Functions
---------
density : rho_a = m_a W(0, h_a) + sum_b m_b W_ab                          # eq. (6)
momentum : dv_a = -sum_b m_b t_ab grad_a W_ab, Pi_ab in t_ab              # eqs. (5), (9)-(11)
heating : de_a = 1/2 sum_b s_ab u_ab . x_ab with momentum's pair factors    # eq. (8)
continuity : drho_a = sum_b m_b v_ab . grad_a W_ab (+ delta-SPH's diffusion)   # eq. (7)
lj : the wall force on the rows from their wall neighbours, and its rate        # eq. (12)
wall_extrapolation : the generalised wall's state from the fluid (Adami et al. 2012)
density_own, momentum_gradh : grad-h's own-h density (and d rho / d h) and momentum
grid_build : the cell search of ``neighbours.GridNeighbours`` (integer output, no gradient)
mirror : for each entry of a symmetric list, its slot in the other row (each pair once)
"""

from __future__ import annotations

import ctypes
import fcntl
import functools
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from . import boundaries as bd
from . import kernels, physics

__all__ = [
    "KERNELS",
    "available",
    "resolve",
    "covers",
    "why_unavailable",
    "density",
    "momentum",
    "heating",
    "continuity",
    "lj",
    "wall_extrapolation",
    "density_own",
    "momentum_gradh",
    "grid_build",
    "mirror",
]

SOURCE = Path(__file__).with_name("native_pairs.cc")
KERNELS = {"cubic": 0, "quintic": 1, "wendland": 2}  # the ids of native_pairs.cc
FLAGS = (
    "-O3",
    "-march=native",
    "-fno-math-errno",
    "-fno-trapping-math",
    "-fopenmp",
    "-shared",
    "-fPIC",
    "-std=c++17",
)

_state: dict = {}
# the passes of native_pairs.cc, each with a float32 and a float64 handler (Jsph<name>F32/F64)
PASSES = ("Density", "Momentum", "Heating", "Continuity", "Lj", "Extrapolate", "Grid",
          "DensityOwn", "MomentumGradH")  # fmt: skip


def _cache_dir() -> Path:
    return Path(os.environ.get("JSPH_NATIVE_DIR") or Path.home() / ".cache" / "jsph" / "native")


def _build() -> Path:
    """Compile ``native_pairs.cc`` (once per source, flags and jax version) and return it."""
    cxx = os.environ.get("CXX", "g++")
    if shutil.which(cxx) is None:
        raise RuntimeError(f"no C++ compiler {cxx!r} on PATH (set $CXX)")
    src = SOURCE.read_bytes()
    key = hashlib.sha256(src + " ".join((cxx, *FLAGS, jax.__version__)).encode()).hexdigest()
    lib = _cache_dir() / f"jsph_pairs_{key[:16]}.so"
    if lib.exists():
        return lib
    lib.parent.mkdir(parents=True, exist_ok=True)
    # one build at a time: a second process (a test worker, a notebook) waits for the
    # first's library instead of compiling the same one beside it
    with open(lib.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if lib.exists():
            return lib
        print(f"jsph: building the compiled pair sums with {cxx} (once; about 30 s) into {lib}",
              file=sys.stderr, flush=True)  # fmt: skip
        with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:  # build, then move: no torn file
            out = Path(tmp) / lib.name
            cmd = [cxx, *FLAGS, "-isystem", jax.ffi.include_dir(), str(SOURCE), "-o", str(out)]
            r = subprocess.run(cmd, capture_output=True, text=True)
            if r.returncode != 0:
                raise RuntimeError(f"{' '.join(cmd)} failed:\n{r.stderr[-2000:]}")
            os.replace(out, lib)
    return lib


def _load() -> bool:
    if "ok" in _state:
        return _state["ok"]
    try:
        lib = ctypes.cdll.LoadLibrary(str(_build()))
        for name in PASSES:
            for dt in ("F32", "F64"):
                fn = getattr(lib, f"Jsph{name}{dt}")
                jax.ffi.register_ffi_target(
                    f"jsph_{name.lower()}_{dt.lower()}", jax.ffi.pycapsule(fn), platform="cpu"
                )
        jax.ffi.register_ffi_target(
            "jsph_mirror", jax.ffi.pycapsule(lib.JsphMirror), platform="cpu"
        )
        _state.update(ok=True, lib=lib, why=None)
    except (OSError, RuntimeError, AttributeError) as err:
        _state.update(ok=False, why=str(err))
    return _state["ok"]


def available() -> bool:
    """Whether the compiled pair sums can run here (compiles them on the first call)."""
    return _load()


def auto() -> bool:
    """Whether ``native=None`` (auto) takes the compiled passes: they are registered for
    the CPU, so only where JAX computes on the CPU, and only where they build."""
    return jax.default_backend() == "cpu" and available()


def resolve(native: bool | None) -> bool:
    """A configuration's ``native`` setting resolved for the compiled search: None (auto) is
    ``auto()``, wherever the passes build and JAX computes on the CPU; True or False as
    given."""
    return auto() if native is None else bool(native)


def covers(native: bool | None, scene) -> bool:
    """A configuration's ``native`` setting resolved for the compiled pair sums of ``scene``
    (``Scene.native``): True or False as given (True then refuses, naming them, the terms
    they do not cover), None (auto) wherever they cover the scene and build here."""
    if native is not None:
        return bool(native)
    return not scene.native_gaps() and auto()


def why_unavailable() -> str | None:
    """Why ``available()`` is False (the compiler's message), or None."""
    _load()
    return _state.get("why")


def _target(name: str, dtype=None) -> str:
    """The registered FFI target (``dtype``'s variant; None: a target for integers only)."""
    if not _load():
        raise RuntimeError(f"jsph's compiled pair sums are unavailable: {_state['why']}")
    if dtype is None:
        return f"jsph_{name}"
    return f"jsph_{name}_{'f64' if jnp.dtype(dtype) == jnp.float64 else 'f32'}"


class _Coef(NamedTuple):  # what physics.viscosity reads of Params
    alpha: Array
    beta: Array
    eps: Array


def _geometry(kname: str, dim: int, x, h, inc, idx) -> physics.Pairs:
    return physics.geometry(x, h, idx, kernels.get(kname), dim, include=inc > 0)


# ---- density ---------------------------------------------------------------------------


def _density_ref(kname: str, dim: int, x, h, m, inc, idx) -> Array:
    """The JAX form of ``density`` (its gradient is the compiled pass's)."""
    pairs = _geometry(kname, dim, x, h, inc, idx)
    return physics.summation_density(pairs, m, h, kernels.get(kname), dim)


def _density_call(kname: str, dim: int, once: bool, x, h, m, inc, idx) -> Array:
    call = jax.ffi.ffi_call(
        _target("density", x.dtype),
        jax.ShapeDtypeStruct(idx.shape[:1], x.dtype),
        vmap_method="sequential",
    )
    sigma = kernels.get(kname).sigma(dim)
    pts = jnp.concatenate([x, h[:, None], m[:, None], inc[:, None]], axis=1)
    return call(pts, idx.astype(jnp.int32), dim=np.int64(dim),
                kernel=np.int64(KERNELS[kname]), sigma=np.float64(sigma), once=once)  # fmt: skip


@functools.partial(jax.custom_vjp, nondiff_argnums=(0, 1, 2))
def _density(kname, dim, once, x, h, m, inc, idx):
    return _density_call(kname, dim, once, x, h, m, inc, idx)


def _density_fwd(kname, dim, once, x, h, m, inc, idx):
    return _density_call(kname, dim, once, x, h, m, inc, idx), (x, h, m, inc, idx)


def _density_bwd(kname, dim, once, res, g):
    x, h, m, inc, idx = res
    _, vjp = jax.vjp(lambda x_, h_, m_: _density_ref(kname, dim, x_, h_, m_, inc, idx), x, h, m)
    return (*vjp(g), None, None)


_density.defvjp(_density_fwd, _density_bwd)


def density(x: Array, h: Array, m: Array, idx: Array, *, kernel: kernels.Kernel, dim: int,
            include: Array | None = None, once: bool = False) -> Array:  # fmt: skip
    """rho_a = m_a W(0, h_a) + sum_b m_b W(r_ab, h_ab) for the rows of ``idx``.  # eq. (6)

    Parameters
    ----------
    x, h, m : [M, d], [M], [M] the points (particles, then any images): positions,
        smoothing lengths, masses.
    idx : [R, K] neighbour list of the first R points; M marks an empty slot.
    kernel, dim : the kernel (cubic, quintic or Wendland C2) and the dimension.
    include : [M] bool, the points that take part in the sums (default all).
    once : evaluate each pair once, from the row of its lower index (the other share goes
        to a per-thread buffer).  Only for a list symmetric among its rows (b in row a iff
        a in row b, for a, b < R), as the grid search's are; points >= R are images.

    Returns
    -------
    [R] the summation density, h_ab = (h_a + h_b) / 2, as ``physics.summation_density``.
    """
    inc = jnp.ones_like(h) if include is None else include.astype(h.dtype)
    return _density(kernel.name, dim, bool(once), x, h, m, inc, idx)


# ---- momentum --------------------------------------------------------------------------


def _momentum_ref(kname, dim, viscous, own, x, v, h, m, q, rho, c, inc, idx, coef):
    """The JAX form of ``momentum``: acceleration, mu_max and the energy's pair factors."""
    pairs = _geometry(kname, dim, x, h, inc, idx)
    t_ab = physics.rows(q, pairs)[:, None] + physics.gather(q, idx)
    mu_max = jnp.zeros(idx.shape[0], x.dtype)
    if viscous:
        pi, mu = physics.viscosity(pairs, v, rho, c, _Coef(*coef))
        t_ab = t_ab + pi
        mu_max = jnp.max(mu, axis=1)
    acc = physics.momentum_rate(pairs, m, t_ab)
    t_e = t_ab - physics.gather(q, idx) + physics.rows(q, pairs)[:, None] if own else t_ab
    dwdr = jnp.where(pairs.mask, kernels.get(kname).dw_dr(pairs.r, pairs.h, dim), 0.0)
    s_e = physics.gather(m, idx) * jnp.where(pairs.mask, t_e, 0.0) * dwdr / pairs.r
    return acc, mu_max, s_e


def _momentum_call(kname, dim, viscous, own, once, x, v, h, m, q, rho, c, inc, idx, mirror,
                   coef):  # fmt: skip
    r, k = idx.shape
    call = jax.ffi.ffi_call(
        _target("momentum", x.dtype),
        (
            jax.ShapeDtypeStruct((r, dim), x.dtype),
            jax.ShapeDtypeStruct((r,), x.dtype),
            jax.ShapeDtypeStruct((r, k), x.dtype),
        ),
        vmap_method="sequential",
    )
    sigma = kernels.get(kname).sigma(dim)
    pts = jnp.concatenate([x, v, jnp.stack([h, m, q, rho, c, inc], axis=1)], axis=1)
    return call(pts, idx.astype(jnp.int32), mirror.astype(jnp.int32), coef, dim=np.int64(dim),
                kernel=np.int64(KERNELS[kname]), sigma=np.float64(sigma), viscous=viscous,
                own=own, once=once)  # fmt: skip


@functools.partial(jax.custom_vjp, nondiff_argnums=(0, 1, 2, 3, 4))
def _momentum(kname, dim, viscous, own, once, x, v, h, m, q, rho, c, inc, idx, mirror, coef):
    return _momentum_call(kname, dim, viscous, own, once, x, v, h, m, q, rho, c, inc, idx,
                          mirror, coef)  # fmt: skip


def _momentum_fwd(kname, dim, viscous, own, once, *args):
    return _momentum_call(kname, dim, viscous, own, once, *args), args


def _momentum_bwd(kname, dim, viscous, own, once, res, g):
    x, v, h, m, q, rho, c, inc, idx, _, coef = res

    def ref(x_, v_, h_, m_, q_, rho_, c_, coef_):
        return _momentum_ref(kname, dim, viscous, own, x_, v_, h_, m_, q_, rho_, c_, inc, idx,
                             coef_)  # fmt: skip

    _, vjp = jax.vjp(ref, x, v, h, m, q, rho, c, coef)
    gx, gv, gh, gm, gq, grho, gc, gcoef = vjp(g)
    return gx, gv, gh, gm, gq, grho, gc, None, None, None, gcoef


_momentum.defvjp(_momentum_fwd, _momentum_bwd)


def momentum(x: Array, v: Array, h: Array, m: Array, q: Array, rho: Array, c: Array,
             idx: Array, *, alpha, beta, eps, kernel: kernels.Kernel, dim: int,
             viscous: bool = True, own: bool = False, include: Array | None = None,
             mirror: Array | None = None) -> tuple[Array, Array, Array]:  # fmt: skip
    """The momentum equation's pair sum, with Monaghan's viscosity, for the rows of ``idx``.

        t_ab = q_a + q_b + Pi_ab,  q = P / rho^2                      # eq. (5) bracket
        Pi_ab = (-alpha c_ab phi_ab + beta phi_ab^2) / rho_ab  if v_ab . x_ab < 0   # eq. (9)
        phi_ab = h_ab v_ab . x_ab / (r_ab^2 + (eps h_ab)^2)             # eq. (10)
        dv_a = -sum_b m_b t_ab grad_a W_ab                              # eqs. (5), (11)

    Parameters
    ----------
    x, v, h, m, q, rho, c : per point [M, ...]: position, velocity, smoothing length, mass,
        P / rho^2, density and sound speed.
    idx : [R, K] neighbour list of the first R points; M marks an empty slot.
    alpha, beta, eps : the viscosity's coefficients (differentiable).
    viscous : include Pi_ab.  own : the energy bracket t^e_ab = 2 q_a + Pi_ab instead of t_ab.
    mirror : [R, K] (``mirror``): evaluate each pair once, as ``density(once=True)``; for
        b = idx[a, k] < R with b > a, ``mirror[a, k]`` is the slot of a in row b, where the
        pair's s_e for b is written.

    Returns
    -------
    acc : [R, d] the pair sum above.
    mu_max : [R] max_b (-phi_ab) over approaching pairs (0 if none), for the time step.
    s_e : [R, K] m_b t^e_ab (dW/dr)_ab / r_ab, so that with any velocities u
        de_a/dt = 1/2 sum_b s_ab u_ab . x_ab  (eq. 8; ``heating``).
    """
    inc = jnp.ones_like(h) if include is None else include.astype(h.dtype)
    coef = jnp.stack([jnp.asarray(a, x.dtype) for a in (alpha, beta, eps)])
    once = mirror is not None
    mirror = jnp.zeros(1, jnp.int32) if mirror is None else mirror
    return _momentum(kernel.name, dim, bool(viscous), bool(own), once, x, v, h, m, q, rho, c,
                     inc, idx, mirror, coef)  # fmt: skip


# ---- heating ---------------------------------------------------------------------------


def _heating_ref(dim: int, x, u, s_e, idx) -> Array:
    """The JAX form of ``heating``."""
    probe = physics.Pairs(idx, None, None, None, None, None, None, None)
    uab = physics.rows(u, probe)[:, None, :] - physics.gather(u, idx)
    xab = physics.rows(x, probe)[:, None, :] - physics.gather(x, idx)
    return 0.5 * jnp.sum(s_e * jnp.sum(uab * xab, axis=-1), axis=1)


def _heating_call(dim: int, x, u, s_e, idx) -> Array:
    call = jax.ffi.ffi_call(
        _target("heating", x.dtype),
        jax.ShapeDtypeStruct(idx.shape[:1], x.dtype),
        vmap_method="sequential",
    )
    return call(jnp.concatenate([x, u], axis=1), idx.astype(jnp.int32), s_e, dim=np.int64(dim))


@functools.partial(jax.custom_vjp, nondiff_argnums=(0,))
def _heating(dim, x, u, s_e, idx):
    return _heating_call(dim, x, u, s_e, idx)


def _heating_fwd(dim, x, u, s_e, idx):
    return _heating_call(dim, x, u, s_e, idx), (x, u, s_e, idx)


def _heating_bwd(dim, res, g):
    x, u, s_e, idx = res
    _, vjp = jax.vjp(lambda x_, u_, s_: _heating_ref(dim, x_, u_, s_, idx), x, u, s_e)
    return (*vjp(g), None)


_heating.defvjp(_heating_fwd, _heating_bwd)


def heating(x: Array, u: Array, s_e: Array, idx: Array, *, dim: int) -> Array:
    """de_a/dt = 1/2 sum_b s_ab u_ab . x_ab for the rows of ``idx``.  # eq. (8)

    Parameters
    ----------
    x, u : [M, d] the points' positions (as at ``momentum``) and velocities.
    s_e : [R, K] ``momentum``'s pair factors m_b t^e_ab (dW/dr)_ab / r_ab (0 off the list).
    idx : [R, K] the neighbour list ``momentum`` was given.
    """
    return _heating(dim, x, u, s_e, idx)


# ---- continuity ------------------------------------------------------------------------


def _continuity_ref(kname, dim, diffuse, x, v, h, m, rho, c, inc, idx, delta) -> Array:
    """The JAX form of ``continuity``."""
    pairs = _geometry(kname, dim, x, h, inc, idx)
    rate = physics.continuity_rate(pairs, m, v)
    if diffuse:
        rate = rate + physics.density_diffusion(pairs, m, rho, c, delta[0])
    return rate


def _continuity_call(kname, dim, diffuse, x, v, h, m, rho, c, inc, idx, delta) -> Array:
    call = jax.ffi.ffi_call(
        _target("continuity", x.dtype),
        jax.ShapeDtypeStruct(idx.shape[:1], x.dtype),
        vmap_method="sequential",
    )
    sigma = kernels.get(kname).sigma(dim)
    pts = jnp.concatenate([x, v, jnp.stack([h, m, rho, c, inc], axis=1)], axis=1)
    return call(pts, idx.astype(jnp.int32), delta, dim=np.int64(dim),
                kernel=np.int64(KERNELS[kname]), sigma=np.float64(sigma),
                diffuse=diffuse)  # fmt: skip


@functools.partial(jax.custom_vjp, nondiff_argnums=(0, 1, 2))
def _continuity(kname, dim, diffuse, x, v, h, m, rho, c, inc, idx, delta):
    return _continuity_call(kname, dim, diffuse, x, v, h, m, rho, c, inc, idx, delta)


def _continuity_fwd(kname, dim, diffuse, *args):
    return _continuity_call(kname, dim, diffuse, *args), args


def _continuity_bwd(kname, dim, diffuse, res, g):
    x, v, h, m, rho, c, inc, idx, delta = res

    def ref(x_, v_, h_, m_, rho_, c_, delta_):
        return _continuity_ref(kname, dim, diffuse, x_, v_, h_, m_, rho_, c_, inc, idx, delta_)

    _, vjp = jax.vjp(ref, x, v, h, m, rho, c, delta)
    gx, gv, gh, gm, grho, gc, gdelta = vjp(g)
    return gx, gv, gh, gm, grho, gc, None, None, gdelta


_continuity.defvjp(_continuity_fwd, _continuity_bwd)


def continuity(x: Array, v: Array, h: Array, m: Array, rho: Array, c: Array, idx: Array, *,
               kernel: kernels.Kernel, dim: int, delta=None,
               include: Array | None = None) -> Array:  # fmt: skip
    """The continuity density's rate for the rows of ``idx``, with delta-SPH's diffusion:

        drho_a/dt = sum_b m_b v_ab . grad_a W_ab                            # eq. (7)
                    + 2 delta h_ab c_ab sum_b (m_b / rho_b) (rho_a - rho_b)
                      x_ab . grad_a W_ab / (r_ab^2 + 0.01 h_ab^2)       (Molteni & Colagrossi)

    Parameters
    ----------
    x, v, h, m, rho, c : per point [M, ...]: position, velocity, smoothing length, mass,
        density and sound speed (rho and c are read only by the diffusion).
    idx : [R, K] neighbour list of the first R points; M marks an empty slot.
    delta : the diffusion's coefficient (differentiable), or None: no diffusion.
    include : [M] bool, the points that take part in the sums (default all).

    Returns
    -------
    [R] ``physics.continuity_rate`` (+ ``physics.density_diffusion``), h_ab the pair mean.
    """
    inc = jnp.ones_like(h) if include is None else include.astype(h.dtype)
    diffuse = delta is not None
    coef = jnp.reshape(jnp.asarray(0.0 if delta is None else delta, x.dtype), (1,))
    return _continuity(kernel.name, dim, diffuse, x, v, h, m, rho, c, inc, idx, coef)


# ---- LJ walls ---------------------------------------------------------------------------


def _lj_ref(dim, n1, n2, x, v, wall, idx, coef):
    """The JAX form of ``lj``."""
    probe = physics.Pairs(idx, None, None, None, None, None, None, None)
    dx = physics.rows(x, probe)[:, None, :] - physics.gather(x, idx)
    listed = idx < x.shape[0]
    if dim == 1:  # as physics.geometry: |x_ab| without a square root, 1 on empty slots
        r = jnp.where(listed, jnp.abs(dx[..., 0]), 1.0)
    else:
        r = jnp.sqrt(jnp.where(listed, jnp.sum(dx * dx, axis=-1), 1.0))
    wall_pair = listed & physics.gather(wall > 0, idx)
    dv = physics.rows(v, probe)[:, None, :] - physics.gather(v, idx)
    d, r0 = coef[0], coef[1]
    acc = bd.lj_acceleration(dx, r, wall_pair, d, r0, n1, n2)
    return acc, bd.lj_frequency(dx, r, dv, wall_pair, d, r0, n1, n2)


def _lj_call(dim, n1, n2, x, v, wall, idx, coef):
    r = idx.shape[0]
    call = jax.ffi.ffi_call(
        _target("lj", x.dtype),
        (jax.ShapeDtypeStruct((r, dim), x.dtype), jax.ShapeDtypeStruct((r,), x.dtype)),
        vmap_method="sequential",
    )
    pts = jnp.concatenate([x, v, wall[:, None]], axis=1)
    return call(pts, idx.astype(jnp.int32), coef, dim=np.int64(dim), n1=np.int64(n1),
                n2=np.int64(n2))  # fmt: skip


@functools.partial(jax.custom_vjp, nondiff_argnums=(0, 1, 2))
def _lj(dim, n1, n2, x, v, wall, idx, coef):
    return _lj_call(dim, n1, n2, x, v, wall, idx, coef)


def _lj_fwd(dim, n1, n2, *args):
    return _lj_call(dim, n1, n2, *args), args


def _lj_bwd(dim, n1, n2, res, g):
    x, v, wall, idx, coef = res
    _, vjp = jax.vjp(lambda x_, v_, c_: _lj_ref(dim, n1, n2, x_, v_, wall, idx, c_), x, v, coef)
    gx, gv, gc = vjp(g)
    return gx, gv, None, None, gc


_lj.defvjp(_lj_fwd, _lj_bwd)


def lj(x: Array, v: Array, wall: Array, idx: Array, *, d_strength, r0, n1: int, n2: int,
       dim: int) -> tuple[Array, Array]:  # fmt: skip
    """The Lennard-Jones wall force on the rows of ``idx`` from their listed wall neighbours,
    and each row's highest rate in it (``boundaries.lj_acceleration``, ``lj_frequency``):

        f_ab = D [(r0/r)^n1 - (r0/r)^n2] x_ab / r^2  for r < r0             # eq. (12)

    Parameters
    ----------
    x, v : [M, d] the points' positions and velocities.
    wall : [M] bool, the wall particles (the only neighbours that push).
    idx : [R, K] neighbour list of the first R points; M marks an empty slot.
    d_strength, r0 : D and r0 of eq. (12) (differentiable).  n1, n2 : its exponents.

    Returns
    -------
    acc : [R, d] the summed force per unit mass.  rate : [R] the stiffness rate bounding dt.
    """
    coef = jnp.stack([jnp.asarray(a, x.dtype) for a in (d_strength, r0)])
    return _lj(dim, int(n1), int(n2), x, v, wall.astype(x.dtype), idx, coef)


# ---- generalised walls ------------------------------------------------------------------


def _extrapolate_ref(kname, dim, x, h, src, tgt, rho, f, g, idx):
    """The JAX form of ``wall_extrapolation``: [M, F + 2] (sum W, the fields, the lift)."""
    pairs = _geometry(kname, dim, x, h, jnp.ones_like(h), idx)
    den, (out,), lift = physics.wall_extrapolation(pairs, src > 0, tgt > 0, (f,), rho, g)
    return jnp.concatenate([den[:, None], out, lift[:, None]], axis=1)


def _extrapolate_call(kname, dim, x, h, src, tgt, rho, f, g, idx):
    call = jax.ffi.ffi_call(
        _target("extrapolate", x.dtype),
        jax.ShapeDtypeStruct((x.shape[0], f.shape[1] + 2), x.dtype),
        vmap_method="sequential",
    )
    sigma = kernels.get(kname).sigma(dim)
    pts = jnp.concatenate([x, jnp.stack([h, src, tgt, rho], axis=1), f], axis=1)
    sums = call(pts, idx.astype(jnp.int32), g, dim=np.int64(dim),
                kernel=np.int64(KERNELS[kname]), sigma=np.float64(sigma))  # fmt: skip
    den = sums[:, :1]
    return jnp.concatenate([den, sums[:, 1:] / jnp.where(den > 0, den, 1.0)], axis=1)


@functools.partial(jax.custom_vjp, nondiff_argnums=(0, 1))
def _extrapolate(kname, dim, x, h, src, tgt, rho, f, g, idx):
    return _extrapolate_call(kname, dim, x, h, src, tgt, rho, f, g, idx)


def _extrapolate_fwd(kname, dim, *args):
    return _extrapolate_call(kname, dim, *args), args


def _extrapolate_bwd(kname, dim, res, ct):
    x, h, src, tgt, rho, f, g, idx = res

    def ref(x_, h_, rho_, f_, g_):
        return _extrapolate_ref(kname, dim, x_, h_, src, tgt, rho_, f_, g_, idx)

    _, vjp = jax.vjp(ref, x, h, rho, f, g)
    gx, gh, grho, gf, gg = vjp(ct)
    return gx, gh, None, None, grho, gf, gg, None


_extrapolate.defvjp(_extrapolate_fwd, _extrapolate_bwd)


def wall_extrapolation(x: Array, h: Array, idx: Array, source: Array, target: Array,
                       values: tuple[Array, ...], rho: Array, g: Array | None, *,
                       kernel: kernels.Kernel, dim: int):  # fmt: skip
    """``physics.wall_extrapolation`` (Adami, Hu & Adams 2012, eqs. 22 and 27) compiled:
    the fields of the ``source`` rows Shepard-averaged onto the ``target`` columns,

        f_w = sum_a f_a W_wa / sum_a W_wa,   lift_w = g . sum_a rho_a x_wa W_wa / sum_a W_wa,

    W_wa at the pair-mean h, the sums scattered from the rows of ``idx`` onto its columns.

    Parameters
    ----------
    x, h : [M, d], [M] the points' positions and smoothing lengths.
    idx : [R, K] neighbour list of the first R points; M marks an empty slot.
    source, target : [M] bool, the points extrapolated from and onto.
    values : fields to extrapolate, [M] or [M, d] each.  rho : [M] (the lift).
    g : [d] gravity, or None.

    Returns
    -------
    (sum_a W_wa [M], the extrapolated fields, the lift [M]), as the JAX function's.
    """
    cols = [v[:, None] if v.ndim == 1 else v for v in values]
    f = jnp.concatenate(cols, axis=1)
    gv = jnp.zeros(dim, x.dtype) if g is None else jnp.asarray(g, x.dtype)
    res = _extrapolate(kernel.name, dim, x, h, source.astype(x.dtype),
                       target.astype(x.dtype), rho, f, gv, idx)  # fmt: skip
    out, at = [], 1
    for v in values:
        k = 1 if v.ndim == 1 else v.shape[1]
        out.append(res[:, at] if v.ndim == 1 else res[:, at : at + k])
        at += k
    return res[:, 0], tuple(out), res[:, -1]


# ---- grad-h ------------------------------------------------------------------------------


def _density_own_ref(kname: str, dim: int, x, h, m, inc, idx):
    """The JAX form of ``density_own``."""
    pairs = _geometry(kname, dim, x, h, inc, idx)
    return physics.own_h_sums(pairs, m, h[: idx.shape[0]], kernels.get(kname), dim)


def _density_own_call(kname: str, dim: int, x, h, m, inc, idx):
    r = idx.shape[0]
    call = jax.ffi.ffi_call(
        _target("densityown", x.dtype),
        (jax.ShapeDtypeStruct((r,), x.dtype), jax.ShapeDtypeStruct((r,), x.dtype)),
        vmap_method="sequential",
    )
    sigma = kernels.get(kname).sigma(dim)
    pts = jnp.concatenate([x, h[:, None], m[:, None], inc[:, None]], axis=1)
    return call(pts, idx.astype(jnp.int32), dim=np.int64(dim), kernel=np.int64(KERNELS[kname]),
                sigma=np.float64(sigma))  # fmt: skip


@functools.partial(jax.custom_vjp, nondiff_argnums=(0, 1))
def _density_own(kname, dim, x, h, m, inc, idx):
    return _density_own_call(kname, dim, x, h, m, inc, idx)


def _density_own_fwd(kname, dim, x, h, m, inc, idx):
    return _density_own_call(kname, dim, x, h, m, inc, idx), (x, h, m, inc, idx)


def _density_own_bwd(kname, dim, res, g):
    x, h, m, inc, idx = res
    _, vjp = jax.vjp(lambda *a: _density_own_ref(kname, dim, *a, inc, idx), x, h, m)
    return (*vjp(g), None, None)


_density_own.defvjp(_density_own_fwd, _density_own_bwd)


def density_own(x: Array, h: Array, m: Array, idx: Array, *, kernel: kernels.Kernel, dim: int,
                include: Array | None = None) -> tuple[Array, Array]:  # fmt: skip
    """rho_a = m_a W(0, h_a) + sum_b m_b W(r_ab, h_a), each row with its own h_a (grad-h),
    and d rho_a / d h_a, as ``physics.own_h_sums``.

    Parameters as ``density``'s (only the rows' own h enter).  Returns rho and
    d rho / d h, [R] each.
    """
    inc = jnp.ones_like(h) if include is None else include.astype(h.dtype)
    return _density_own(kernel.name, dim, x, h, m, inc, idx)


def _momentum_gradh_ref(kname, dim, viscous, x, v, h, m, q, rho, c, inc, hv, idx, coef):
    """The JAX form of ``momentum_gradh``."""
    kern = kernels.get(kname)
    pairs = _geometry(kname, dim, x, hv, inc, idx)  # pairs.h: the searched h, for Pi_ab
    dw_a, dw_b = physics.own_h_gradients(pairs, h, kern, dim)
    gh = physics.GradH(h=h, rho=None, omega=None, dw_a=dw_a, dw_b=dw_b)
    pi = jnp.zeros(idx.shape, x.dtype)
    mu_max = jnp.zeros(idx.shape[0], x.dtype)
    if viscous:
        pi, mu = physics.viscosity(pairs, v, rho, c, _Coef(*coef))
        mu_max = jnp.max(mu, axis=1)
    acc = physics.grad_h_momentum_rate(pairs, gh, m, q, pi)
    hr = physics.rows(h, pairs)[:, None]
    dwdr_a = jnp.where(pairs.mask, kern.dw_dr(pairs.r, hr, dim), 0.0)
    dwdr_b = jnp.where(pairs.mask, kern.dw_dr(pairs.r, physics.gather(h, idx), dim), 0.0)
    qa = physics.rows(q, pairs)[:, None]
    s_e = physics.gather(m, idx) * (2 * qa * dwdr_a + 0.5 * pi * (dwdr_a + dwdr_b)) / pairs.r
    return acc, mu_max, s_e


def _momentum_gradh_call(kname, dim, viscous, x, v, h, m, q, rho, c, inc, hv, idx, coef):
    r, k = idx.shape
    call = jax.ffi.ffi_call(
        _target("momentumgradh", x.dtype),
        (
            jax.ShapeDtypeStruct((r, dim), x.dtype),
            jax.ShapeDtypeStruct((r,), x.dtype),
            jax.ShapeDtypeStruct((r, k), x.dtype),
        ),
        vmap_method="sequential",
    )
    sigma = kernels.get(kname).sigma(dim)
    pts = jnp.concatenate([x, v, jnp.stack([h, m, q, rho, c, inc, hv], axis=1)], axis=1)
    return call(pts, idx.astype(jnp.int32), coef, dim=np.int64(dim),
                kernel=np.int64(KERNELS[kname]), sigma=np.float64(sigma),
                viscous=viscous)  # fmt: skip


@functools.partial(jax.custom_vjp, nondiff_argnums=(0, 1, 2))
def _momentum_gradh(kname, dim, viscous, x, v, h, m, q, rho, c, inc, hv, idx, coef):
    return _momentum_gradh_call(kname, dim, viscous, x, v, h, m, q, rho, c, inc, hv, idx, coef)


def _momentum_gradh_fwd(kname, dim, viscous, *args):
    return _momentum_gradh_call(kname, dim, viscous, *args), args


def _momentum_gradh_bwd(kname, dim, viscous, res, g):
    x, v, h, m, q, rho, c, inc, hv, idx, coef = res

    def ref(x_, v_, h_, m_, q_, rho_, c_, hv_, coef_):
        return _momentum_gradh_ref(kname, dim, viscous, x_, v_, h_, m_, q_, rho_, c_, inc, hv_,
                                   idx, coef_)  # fmt: skip

    _, vjp = jax.vjp(ref, x, v, h, m, q, rho, c, hv, coef)
    gx, gv, gh, gm, gq, grho, gc, ghv, gcoef = vjp(g)
    return gx, gv, gh, gm, gq, grho, gc, None, ghv, None, gcoef


_momentum_gradh.defvjp(_momentum_gradh_fwd, _momentum_gradh_bwd)


def momentum_gradh(x: Array, v: Array, h: Array, m: Array, q: Array, rho: Array, c: Array,
                   hv: Array, idx: Array, *, alpha, beta, eps, kernel: kernels.Kernel, dim: int,
                   viscous: bool = True, include: Array | None = None
                   ) -> tuple[Array, Array, Array]:  # fmt: skip
    """grad-h's momentum pair sum (Springel & Hernquist 2002), as
    ``physics.grad_h_momentum_rate``:

        dv_a = -sum_b m_b [q_a grad_a W(h_a) + q_b grad_a W(h_b)
                           + Pi_ab (grad_a W(h_a) + grad_a W(h_b)) / 2]

    with q = P / (Omega rho^2), and Pi_ab as ``momentum``'s at the pair mean of ``hv`` (the
    h the list was searched with).  Other parameters as ``momentum``'s.

    Returns
    -------
    acc, mu_max : as ``momentum``'s.
    s_e : [R, K] m_b [2 q_a (dW/dr)(h_a) + Pi_ab ((dW/dr)(h_a) + (dW/dr)(h_b)) / 2] / r_ab,
        so that de_a/dt = 1/2 sum_b s_ab u_ab . x_ab (``heating``) is
        ``physics.grad_h_energy_rate``.
    """
    inc = jnp.ones_like(h) if include is None else include.astype(h.dtype)
    coef = jnp.stack([jnp.asarray(a, x.dtype) for a in (alpha, beta, eps)])
    return _momentum_gradh(kernel.name, dim, bool(viscous), x, v, h, m, q, rho, c, inc, hv, idx,
                           coef)  # fmt: skip


# ---- neighbour search ------------------------------------------------------------------


def grid_build(x: Array, radius: Array, *, rows: int, capacity: int, lo, hi, shape, cell: float,
               k: int, skin: float, reach: float) -> tuple[Array, Array, Array]:  # fmt: skip
    """The sorted cell search of ``neighbours.GridNeighbours``, compiled (its ``native=True``).

    Row a (of the first ``rows`` points) lists b != a with
    |x_ab| < (radius_a + radius_b) / 2 + skin, from the cells within ``k`` of a's own, in the
    order of the JAX build: left-packed into ``capacity`` slots, M (the number of points)
    filling the rest.  A point beyond [lo - reach, hi + reach] on some axis joins no cell.
    Pairs at the search radius itself may round in or out differently (the last bit of
    |x_ab|^2); they lie a skin beyond the kernel's support.

    Returns
    -------
    idx : [rows, capacity] int32.
    max_count : the largest number of pairs a row found (past ``capacity``: overflow).
    max_run : the most points one column run of cells held, over the rows' searches.
    """
    call = jax.ffi.ffi_call(
        _target("grid", x.dtype),
        (
            jax.ShapeDtypeStruct((rows, capacity), jnp.int32),
            jax.ShapeDtypeStruct((2,), jnp.int32),
        ),
        vmap_method="sequential",
    )
    # integer output: nothing to differentiate (zero tangents keep jax.jvp out of the call)
    x, radius = jax.lax.stop_gradient(x), jax.lax.stop_gradient(radius)
    idx, stats = call(
        x,
        radius.astype(x.dtype),
        lo=np.asarray(lo, np.float64),
        hi=np.asarray(hi, np.float64),
        shape=np.asarray(shape, np.int64),
        cell=np.float64(cell),
        k=np.int64(k),
        skin=np.float64(skin),
        reach=np.float64(reach),
    )
    return idx, stats[0], stats[1]


def mirror(idx: Array, points: int) -> tuple[Array, Array]:
    """For each pair once: ``mirror[a, k]``, the slot of a in row b = idx[a, k] (b < R and
    b > a; else -1), and how many such a were missing from b's row (0 when the list is
    symmetric among its rows, as the grid search's are, short of an overflow)."""
    call = jax.ffi.ffi_call(
        _target("mirror"),
        (jax.ShapeDtypeStruct(idx.shape, jnp.int32), jax.ShapeDtypeStruct((1,), jnp.int32)),
        vmap_method="sequential",
    )
    out, missing = call(idx.astype(jnp.int32), points=np.int64(points))
    return out, missing[0]
