"""The compiled pair sums (``jsph.native``, ``Scene.native``) give the JAX equations'
answers, their gradients, and refuse the scenes they do not cover."""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jsph import bench, integrate, kernels, native
from jsph.scene import Scene
from jsph.scenes import shock_tube as st


@pytest.fixture(scope="module", autouse=True)
def compiled():
    assert native.available(), native.why_unavailable()


@functools.lru_cache
def _box_columns(dim: int, side: int):
    """A box's neighbour columns (ghost images included) and a random flow on them."""
    scene, p, params, search = bench._pulse_box(dim, side, "float64")
    carry = integrate.initial_carry(scene, search, p, params, 10.0)
    h = integrate.smoothing_length(scene, carry.particles)
    _, xa, va, cols, _, m_cols = integrate._columns(scene, search, carry.particles,
                                                    carry.nbrs, h)  # fmt: skip
    idx = carry.nbrs.idx
    keys = jax.random.split(jax.random.PRNGKey(0), 5)
    m_pts = xa.shape[0]
    rnd = [1 + 0.2 * jax.random.uniform(k, (m_pts,), xa.dtype) for k in keys[:3]]
    va = va + 0.2 * jax.random.normal(keys[3], va.shape, va.dtype)
    include = jax.random.uniform(keys[4], (m_pts,)) > 0.1  # some columns left out
    return dict(x=xa, v=va, h=cols(h), m=m_cols, q=rnd[0], rho=rnd[1], c=rnd[2], idx=idx,
                include=include, kernel=scene.kernel)  # fmt: skip


@pytest.mark.parametrize("dim, side, kernel", [(2, 14, "quintic"), (3, 7, "cubic"),
                                               (2, 14, "wendland")])  # fmt: skip
@pytest.mark.parametrize("own", [False, True])
@pytest.mark.parametrize("once", [False, True], ids=["both-sides", "each-pair-once"])
@pytest.mark.slow
def test_passes_match_the_jax_equations(dim, side, kernel, own, once):
    """Each pair once (a mirror of the list's slots): the same sums, the other share of
    each pair going to the other row, its s_e into the other row's slot."""
    a = _box_columns(dim, side)
    kern = kernels.get(kernel)
    x, v, h, m, idx, inc = a["x"], a["v"], a["h"], a["m"], a["idx"], a["include"]
    mirror = None
    if once:
        mirror, missing = native.mirror(idx, x.shape[0])
        assert int(missing) == 0 and int(jnp.sum(mirror >= 0)) > idx.shape[0]
    rho = native.density(x, h, m, idx, kernel=kern, dim=dim, include=inc, once=once)
    ref = native._density_ref(kernel, dim, x, h, m, inc.astype(h.dtype), idx)
    np.testing.assert_allclose(rho, ref, rtol=1e-13)
    args = (x, v, h, m, a["q"], a["rho"], a["c"], idx)
    coef = dict(alpha=1.0, beta=2.0, eps=0.1)
    got = native.momentum(*args, **coef, kernel=kern, dim=dim, own=own, include=inc,
                          mirror=mirror)  # fmt: skip
    want = native._momentum_ref(kernel, dim, True, own, *args[:-1], inc.astype(h.dtype), idx,
                                jnp.asarray([1.0, 2.0, 0.1]))  # fmt: skip
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-11, atol=1e-12 * float(jnp.max(jnp.abs(w))))
    assert float(jnp.max(got[1])) > 0  # some pairs approach: the viscosity is exercised
    de = native.heating(x, v, got[2], idx, dim=dim)
    np.testing.assert_allclose(de, native._heating_ref(dim, x, v, want[2], idx), rtol=1e-10,
                               atol=1e-12 * float(jnp.max(jnp.abs(de))))  # fmt: skip


@pytest.mark.slow
def test_grad_h_passes_match_the_jax_equations():
    """grad-h's own-h density (and d rho / d h) and momentum, each row with its own h,
    against ``physics.own_h_sums`` and ``physics.grad_h_momentum_rate`` (through the refs),
    and their gradients.  In 2D, where the rows have many neighbours of several h (the
    tube runs it in 1D, below; the loops are the same for every dimension)."""
    dim, side, kernel = 2, 14, "quintic"
    a = _box_columns(dim, side)
    kern = kernels.get(kernel)
    x, v, h, m, idx, inc = a["x"], a["v"], a["h"], a["m"], a["idx"], a["include"]
    h_own = h * a["c"] ** 0.1  # own h a few % off the searched one, as after the solve
    got = native.density_own(x, h_own, m, idx, kernel=kern, dim=dim, include=inc)
    want = native._density_own_ref(kernel, dim, x, h_own, m, inc.astype(h.dtype), idx)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-13 * float(jnp.max(jnp.abs(w))))
    args = (x, v, h_own, m, a["q"], a["rho"], a["c"])
    coef = dict(alpha=1.0, beta=2.0, eps=0.1)
    got = native.momentum_gradh(*args, h, idx, **coef, kernel=kern, dim=dim, include=inc)
    want = native._momentum_gradh_ref(kernel, dim, True, *args, inc.astype(h.dtype), h, idx,
                                      jnp.asarray([1.0, 2.0, 0.1]))  # fmt: skip
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-11, atol=1e-12 * float(jnp.max(jnp.abs(w))))
    assert float(jnp.max(got[1])) > 0
    # the gradients (jax.custom_vjp): every input's, as the JAX equations'
    wts = [jax.random.normal(jax.random.PRNGKey(i), g.shape, g.dtype) for i, g in enumerate(got)]
    coef_v = jnp.asarray([1.0, 2.0, 0.1])

    def loss(fn, x_, h_, m_, q_, hv_, cf):
        out = fn(x_, v, h_, m_, q_, a["rho"], a["c"], hv_, cf)
        return sum(jnp.sum(w * o) for w, o in zip(wts, out, strict=True))

    def nat(x_, v_, h_, m_, q_, rho_, c_, hv_, cf):
        return native.momentum_gradh(x_, v_, h_, m_, q_, rho_, c_, hv_, idx, alpha=cf[0],
                                     beta=cf[1], eps=cf[2], kernel=kern, dim=dim,
                                     include=inc)  # fmt: skip

    def ref(x_, v_, h_, m_, q_, rho_, c_, hv_, cf):
        return native._momentum_gradh_ref(kernel, dim, True, x_, v_, h_, m_, q_, rho_, c_,
                                          inc.astype(h.dtype), hv_, idx, cf)  # fmt: skip

    at = (x, h_own, m, a["q"], h, coef_v)
    g_nat = jax.grad(functools.partial(loss, nat), argnums=range(6))(*at)
    g_ref = jax.grad(functools.partial(loss, ref), argnums=range(6))(*at)
    for g, w in zip(g_nat, g_ref, strict=True):
        assert float(jnp.max(jnp.abs(w))) > 0
        np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-12 * float(jnp.max(jnp.abs(w))))
    g_d = jax.grad(
        lambda hh: jnp.sum(
            wts[1][:, None]
            * jnp.stack(native.density_own(x, hh, m, idx, kernel=kern, dim=dim, include=inc), 1)
        )
    )(h_own)
    g_r = jax.grad(
        lambda hh: jnp.sum(
            wts[1][:, None]
            * jnp.stack(native._density_own_ref(kernel, dim, x, hh, m, inc.astype(h.dtype), idx), 1)
        )
    )(h_own)
    np.testing.assert_allclose(g_d, g_r, rtol=1e-12, atol=1e-12 * float(jnp.max(jnp.abs(g_r))))


@pytest.mark.slow
def test_grad_h_shock_tube_native_matches_jax():
    """The grad-h tube (Newton solve over the compiled own-h density, the compiled grad-h
    momentum and its energy through ``heating``): the JAX path's states and energy."""
    cfg = st.DEFAULT.replace(grad_h=True, t_end=0.03)
    a, b = st.run(cfg.replace(native=False)), st.run(cfg.replace(native=True))
    assert a["backend"] == "xla" and b["backend"] == "native"
    assert a["steps"] == b["steps"] > 5
    for k in ("x", "v", "rho", "e", "h"):
        np.testing.assert_allclose(b["final"][k], a["final"][k], rtol=1e-10, atol=1e-12)
    assert b["energy_drift"] < 1e-10


SLOW = pytest.mark.slow


@pytest.mark.parametrize("cfg", [st.DEFAULT, pytest.param(st.BOOK, marks=SLOW),
                                 pytest.param(st.DEFAULT.replace(energy_form="own"), marks=SLOW),
                                 pytest.param(st.DEFAULT.replace(density="continuity"),
                                              marks=SLOW),
                                 pytest.param(st.problem("wall", wall="lj"), marks=SLOW),
                                 pytest.param(st.problem("wall", wall="adami"), marks=SLOW)],
                         ids=["default", "book", "own-energy", "continuity", "lj-wall",
                              "adami-wall"])  # fmt: skip
def test_shock_tube_native_matches_jax(cfg):
    a = st.run(cfg.replace(t_end=0.05, native=False))
    b = st.run(cfg.replace(t_end=0.05, native=True))
    assert (a["backend"], b["backend"]) == ("xla", "native")
    assert a["steps"] == b["steps"] > 5
    for k in ("x", "v", "rho", "e"):
        np.testing.assert_allclose(b["final"][k], a["final"][k], rtol=1e-10, atol=1e-12)


@pytest.mark.slow
def test_float32_native_matches_jax():
    """(Also: a float32 run arrives at t_end; t + (t_end - t) once rounded back to t, 1e-9
    short of it, and the run stepped forever.)"""
    cfg = st.DEFAULT.replace(t_end=0.02, dtype="float32")
    a, b = st.run(cfg.replace(native=False)), st.run(cfg.replace(native=True))
    assert a["steps"] == b["steps"]
    for k in ("rho", "e"):
        np.testing.assert_allclose(b["final"][k], a["final"][k], rtol=2e-5)


@pytest.mark.slow
def test_gradient_through_a_native_rollout_is_the_jax_one():
    """The gradient of the L1 loss through the book's rollout: the compiled forward passes
    take the gradients of the JAX equations, so both paths give the same d loss / d (alpha,
    beta).  (On XLA's path the gradient program is the gradient checks' on the book's
    rollout, the one test_calibrate compiles: the shared disk cache can serve it.)"""
    from jsph import calibrate as cal

    grads = []
    for nat in (False, True):
        r = cal.prepare(st.BOOK.replace(native=nat))
        value_and_grad = cal._loss_fns(r, cal.NAMES)[1]
        grads.append(np.asarray(value_and_grad(jnp.asarray([1.0, 1.0]))[1]))
    assert np.all(np.isfinite(grads[0])) and np.all(np.abs(grads[0]) > 0)
    np.testing.assert_allclose(grads[1], grads[0], rtol=1e-9)


@pytest.mark.parametrize("dim, side", [(2, 12), (3, 6)])
@pytest.mark.slow
def test_box_step_native_matches_jax(dim, side):
    """The box with ghost walls and a pressure pulse (the throughput benchmark's scene),
    with the lists built by either search (the ghost images' rebuilds included), and the
    compiled sums over both sides of each pair or each pair once: each the XLA path's run
    (computed once)."""
    scene, p, params, search = bench._pulse_box(dim, side, "float64")
    a = integrate.run(scene, p, params, t_end=0.1, search=search)
    for search_native, once in ((False, False), (True, False), (True, True)):
        nat_search = dataclasses.replace(search, split=False, native=search_native, mirror=once)
        b = integrate.run(dataclasses.replace(scene, native=True), p, params, t_end=0.1,
                          search=nat_search)  # fmt: skip
        assert a.steps == b.steps > 3
        for k in ("x", "v", "e", "rho"):
            np.testing.assert_allclose(getattr(b.particles, k), getattr(a.particles, k),
                                       rtol=1e-10, atol=1e-13, err_msg=f"{k} {search_native=} "
                                       f"{once=}")  # fmt: skip


@pytest.mark.parametrize(
    "changes, named",
    [({"switch": True}, "switch"), ({"laminar": True, "energy": False}, "laminar"),
     ({"kernel": kernels.Gaussian()}, "kernel 'gaussian'"),
     ({"conductivity": True}, "conductivity")],
)  # fmt: skip
def test_native_refuses_what_it_does_not_cover(changes, named):
    with pytest.raises(ValueError, match="native=True does not cover") as err:
        Scene(native=True, **changes)
    assert named in str(err.value)


def test_pipe_asked_for_compiled_sums_refuses_what_they_do_not_cover():
    """native=True is a request: the pipe with a kernel the compiled sums lack refuses it by
    name instead of running XLA's sums; auto (None) takes XLA's sums for it."""
    from jsph.scenes import pipe_shock_tube as pst

    cfg = pst.PipeShockTube(n_fluid=3000, length=0.15, window=(-0.1, 0.1), kernel="gaussian",
                            layout="rings")  # (the layout is not what this is about)  # fmt: skip
    with pytest.raises(ValueError, match="native=True does not cover kernel 'gaussian'"):
        pst.build(cfg.replace(native=True))
    assert not pst.build(cfg)[0].native


def test_auto_backend_takes_the_compiled_sums_where_they_cover_and_build(monkeypatch):
    """native=None (every preset's): compiled where they cover the scheme, XLA's path for a
    scheme they do not cover, and XLA's path everywhere when they cannot be built."""
    from jsph.scenes import pipe_shock_tube as pst

    assert st.build(st.DEFAULT)[0].native and st.build(st.BOOK)[0].native
    assert not st.build(st.DEFAULT.replace(switch=True))[0].native
    with pytest.raises(ValueError, match="native=True does not cover switch"):
        st.build(st.DEFAULT.replace(switch=True, native=True))
    monkeypatch.setitem(native._state, "ok", False)
    monkeypatch.setitem(native._state, "why", "no C++ compiler 'g++' on PATH (set $CXX)")
    assert not st.build(st.DEFAULT)[0].native
    res = st.run(st.DEFAULT.replace(t_end=0.005))
    assert res["backend"] == "xla" and res["steps"] > 3
    scene, _, _, search = pst.build(pst.PipeShockTube(scale=0.08))
    assert not scene.native and not search.native


def test_a_missing_compiler_is_named_before_tracing(monkeypatch):
    """Without the library (here: as if g++ were missing), a native scene and the compiled
    search both refuse at allocation, on the host, with the compiler's reason."""
    from jsph import neighbours as nb

    monkeypatch.setitem(native._state, "ok", False)
    monkeypatch.setitem(native._state, "why", "no C++ compiler 'g++' on PATH (set $CXX)")
    scene, p, params, search = bench._pulse_box(2, 6, "float64")
    with pytest.raises(RuntimeError, match="Scene\\(native=True\\).*no C\\+\\+ compiler"):
        integrate.initial_carry(dataclasses.replace(scene, native=True), search, p, params, 0.1)
    grid = nb.GridNeighbours(lo=(0.0, 0.0), hi=(1.0, 1.0), r_cutoff=0.1, native=True)
    with pytest.raises(RuntimeError, match="compiled search is unavailable.*no C\\+\\+"):
        grid.allocate(jnp.zeros((4, 2)))


@pytest.mark.parametrize("boundary", ["ghost", "adami", "lj+dynamic"])
@pytest.mark.slow
def test_pipe_native_matches_jax(boundary):
    """The pipe shock tube (1 500 fluid particles, a list rebuild included) on the compiled
    search and sums: ghost walls, generalised walls, LJ walls (eq. 12) with dynamic
    particles."""
    from jsph.scenes import pipe_shock_tube as pst

    cfg = pst.PipeShockTube(boundary=boundary, n_fluid=1500, length=0.15, window=(-0.1, 0.1))
    runs = []
    for nat in (False, True):
        scene, p, params, search = pst.build(cfg.replace(native=nat))
        assert search.native == nat and scene.native == nat
        runs.append(integrate.run(scene, p, params, t_end=0.008, search=search,
                                  keep_frames=False))  # fmt: skip
    a, b = runs
    assert a.steps == b.steps > 8 and a.rebuilds == b.rebuilds > 0
    for k in ("x", "v", "rho", "e"):
        np.testing.assert_allclose(getattr(b.particles, k), getattr(a.particles, k),
                                   rtol=1e-10, atol=1e-13)  # fmt: skip


@pytest.mark.parametrize(
    "scene_kind, boundary, delta",
    [pytest.param("tank", "ghost", None, marks=SLOW), ("tank", "adami", 0.1),
     pytest.param("dam-break", "adami", None, marks=SLOW),
     pytest.param("dam-break", "ghost", 0.1, marks=SLOW)],
)  # fmt: skip
def test_water_native_matches_jax(scene_kind, boundary, delta):
    """Water (continuity density, eq. 7, with delta-SPH's diffusion or without; gravity;
    ghost or generalised walls; the settling damping) on the compiled search and sums equals
    XLA's path over a run with list rebuilds: the tank shaken off its layout, the dam
    break's collapsing column."""
    from jsph.scenes import dam_break as db
    from jsph.scenes import tank

    if scene_kind == "tank":
        cfg, mod, t_end = tank.Tank(n=10, settle=0.0, delta=delta, boundary=boundary), tank, 0.1
    else:
        cfg, mod, t_end = db.DamBreak(n=6, delta=delta, boundary=boundary), db, 0.15
    runs = []
    for nat in (False, True):
        scene, p, params, search = mod.build(dataclasses.replace(cfg, native=nat))
        assert scene.native == nat and search.native == nat
        if scene_kind == "tank":  # off the layout, so that the water moves and lists rebuild
            p = p._replace(v=jnp.where(p.mobile[:, None], jnp.sin(9.0 * p.x[:, ::-1]), 0))
            if boundary == "ghost":  # the tank's settling run: a damping -v / tau
                scene = dataclasses.replace(scene, damping=0.5)
        runs.append(integrate.run(scene, p, params, t_end=t_end, search=search,
                                  keep_frames=False))  # fmt: skip
    a, b = runs
    assert a.backend == "xla" and b.backend == "native"
    assert a.steps == b.steps > 10
    moved = np.max(np.linalg.norm(np.asarray(b.particles.x - p.x), axis=1))
    assert moved > search.skin  # the list was rebuilt on the way
    for k in ("x", "v", "rho"):
        np.testing.assert_allclose(getattr(b.particles, k), getattr(a.particles, k),
                                   rtol=1e-10, atol=1e-12, err_msg=k)  # fmt: skip


@pytest.mark.slow
def test_water_native_gradient_is_the_jax_one():
    """d(loss)/d(alpha, delta) through a short tank rollout with generalised walls: the
    compiled continuity and extrapolation passes' VJPs against XLA's path."""
    from jsph.scenes import tank

    cfg = tank.Tank(n=8, settle=0.0, delta=0.1, boundary="adami")
    grads = []
    for nat in (False, True):
        scene, p, params, search = tank.build(dataclasses.replace(cfg, native=nat))
        scene = dataclasses.replace(scene, dt=2e-4)
        p = p._replace(v=jnp.where(p.mobile[:, None], 0.2 * jnp.sin(9.0 * p.x[:, ::-1]), 0))
        carry = integrate.initial_carry(scene, search, p, params, 1.0)
        step = integrate.make_step(scene, search)

        def loss(pr, carry=carry, step=step):
            out = integrate.scan_steps(step, carry, pr, 20)
            return jnp.sum(out.particles.rho * out.particles.x[:, 0])

        grads.append(jax.grad(loss)(params))
    for name in ("alpha", "delta"):
        a, b = getattr(grads[0], name), getattr(grads[1], name)
        assert abs(float(a)) > 0
        np.testing.assert_allclose(float(b), float(a), rtol=1e-10, err_msg=name)
