import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jsph import integrate, physics
from jsph import neighbours as nb
from jsph.neighbours import SortedNeighbours
from jsph.scenes import shock_tube as st

# L1 of the book's Fortran code on this case (all fields at t = 0.2), shared/validation
BOOK_CODE = {"rho": 0.0160, "v": 0.0223, "p": 0.0188, "e": 0.0262}
# the same taken at consistent times: the default must beat these by 25 %
BOOK_CONSISTENT = {"rho": 0.0145, "v": 0.0214, "p": 0.0171, "e": 0.0255}


@pytest.fixture(scope="module")
def book():
    return st.run(st.BOOK)


@pytest.fixture(scope="module")
def default():
    return st.run(st.DEFAULT)


def test_book_layout_is_the_books():
    scene, p, params = st.build(st.BOOK)
    x = np.asarray(p.x[:, 0])
    assert p.n == 400 and scene.dt == 0.005 and scene.kernel.name == "cubic"
    np.testing.assert_allclose(np.asarray(p.m), 0.001875)
    np.testing.assert_allclose(np.diff(x[:320]), 0.001875)
    np.testing.assert_allclose(np.diff(x[320:]), 0.0075)
    assert x[0] == pytest.approx(-0.6) and x[-1] == pytest.approx(0.6)
    np.testing.assert_allclose(np.asarray(p.e[:320]), 2.5)
    np.testing.assert_allclose(np.asarray(p.e[320:]), 1.795)


def test_book_reproduces_the_books_code(book):
    assert book["steps"] == 40
    for k, ref in BOOK_CODE.items():
        assert 0.6 * ref <= book["l1"][k] <= 1.2 * ref, (k, book["l1"][k], ref)


def test_default_beats_the_book_by_a_quarter(default):
    for k, ref in BOOK_CONSISTENT.items():
        assert default["l1"][k] <= 0.75 * ref + 1e-12, (k, default["l1"][k], ref)


@pytest.mark.parametrize("which", ["book", "default"])
def test_energy_and_mass_conserved(which, request):
    res = request.getfixturevalue(which)
    first, final = res["frames"][0], res["frames"][-1]
    assert np.sum(first["m"]) == np.sum(final["m"])  # mass: exact, masses never change
    assert res["energy_drift"] < 1e-4


def test_book_momentum_conserved_to_roundoff(book):
    # free ends: no external force, so total momentum stays at its initial value, zero
    final = book["frames"][-1]
    mom = integrate.total_momentum(final["m"], final["v"], final["mobile"])[0]
    scale = np.sum(final["m"] * np.abs(final["v"][:, 0]))
    assert abs(mom) < 1e-12 * scale


def test_default_momentum_pairwise_and_wall_impulse(default):
    scene, p, params = st.build(st.DEFAULT)
    # pair forces are antisymmetric: summed over every particle, fixed ones included, zero
    search = SortedNeighbours()
    nbrs = search.allocate(p.x, float(scene.kernel.support * jnp.max(p.h)))
    carry = integrate.initial_carry(scene, search, p, params, 0.2, nbrs)
    q = carry.particles
    h = q.h
    pairs = physics.geometry(q.x, h, carry.nbrs.idx, scene.kernel, 1)
    rho = physics.summation_density(pairs, q.m, h, scene.kernel, 1)
    rho = jnp.where(q.mobile, rho, q.rho)
    pres = scene.eos.pressure(rho, q.e)
    a = physics.momentum_rate(pairs, q.m, physics.pressure_term(pairs, pres, rho))
    total = float(jnp.sum(q.m * a[:, 0]))
    assert abs(total) < 1e-12 * float(jnp.sum(q.m * jnp.abs(a[:, 0])))
    # the fixed ends hold the initial pressures, so the fluid gains (p_L - p_R) t of momentum
    final = default["frames"][-1]
    mom = integrate.total_momentum(final["m"], final["v"], final["mobile"])[0]
    expected = (st.DEFAULT.left[2] - st.DEFAULT.right[2]) * 0.2
    assert mom == pytest.approx(expected, rel=1e-3)


def test_scan_equals_step_by_step():
    cfg = st.DEFAULT.replace(t_end=0.02)
    scene, p, params = st.build(cfg)
    search = SortedNeighbours()
    carry0 = integrate.initial_carry(scene, search, p, params, cfg.t_end)
    step = jax.jit(integrate.make_step(scene, search))
    c = carry0
    for _ in range(30):
        c = step(c, params)
    s = jax.jit(
        lambda c0, prm: integrate.scan_steps(integrate.make_step(scene, search), c0, prm, 30)
    )(carry0, params)
    assert int(s.steps) == int(c.steps) == 30
    for name in ("x", "v", "rho", "e"):
        np.testing.assert_allclose(
            getattr(s.particles, name), getattr(c.particles, name), rtol=1e-13, atol=1e-15
        )


def test_warmup_call_is_discarded_and_timed_apart():
    """run(warmup=True) calls a newly compiled chunk once and throws the result away: the
    run ends where a plain one does, and only a fresh compile is warmed."""
    cfg = st.DEFAULT.replace(n_left=123, n_right=31, t_end=0.02)  # shapes of this test only
    warm = st.run(cfg, warmup=True)
    plain = st.run(cfg)  # the chunk is cached now: nothing to compile or warm
    assert warm["compile_s"] > 0 and warm["warmup_s"] > 0
    assert plain["compile_s"] == 0 and plain["warmup_s"] == 0
    assert warm["steps"] == plain["steps"] > 20  # more than one chunk
    for k in ("x", "v", "rho", "e"):
        np.testing.assert_array_equal(warm["final"][k], plain["final"][k])


def test_float32_runs_and_stays_close(default):
    res = st.run(st.DEFAULT.replace(dtype="float32"))
    assert res["final"]["x"].dtype == np.float32
    for k in st.FIELDS:
        assert res["l1"][k] == pytest.approx(default["l1"][k], rel=0.05, abs=2e-4)


@pytest.mark.parametrize(
    "change, message",
    [
        (dict(left=(0.0, 0.0, 1.0)), "left density must be positive"),
        (dict(right=(0.25, 0.0, -0.1)), "right pressure must be positive"),
        (dict(gamma=1.0), "gamma must be > 1"),
        (dict(n_right=0), "the right side is empty"),
        (dict(h=0.0), "smoothing length h must be positive"),
        (dict(window=(0.4, -0.4)), "window"),
        (dict(kernel="box"), "unknown kernel"),
    ],
)
def test_invalid_input_rejected(change, message):
    with pytest.raises(ValueError, match=message):
        st.run(st.DEFAULT.replace(**change))


def test_non_positive_mass_rejected_before_compiling():
    scene, p, params = st.build(st.BOOK)
    bad = p._replace(m=p.m.at[7].set(-1.0))
    with pytest.raises(ValueError, match="m must be positive, got m=-1.0 at particle 7"):
        integrate.run(scene, bad, params, t_end=0.2)


def test_overlapping_particles_rejected():
    scene, p, params = st.build(st.BOOK)
    bad = p._replace(x=p.x.at[3].set(p.x[4]))
    with pytest.raises(ValueError, match="overlapping particles"):
        integrate.run(scene, bad, params, t_end=0.2)


def test_overflow_reallocates_and_matches():
    """A run whose neighbour buffer overflows gives the result of one sized large enough."""
    cfg = st.DEFAULT.replace(t_end=0.05)
    scene, p, params = st.build(cfg)

    class Tight(SortedNeighbours):
        def allocate(self, x, cutoff, extra_capacity=0):
            return self.with_capacity(x, cutoff, 3)  # far too small

    tight = Tight()
    a = integrate.run(scene, p, params, t_end=cfg.t_end, search=tight)
    b = integrate.run(scene, p, params, t_end=cfg.t_end)
    assert a.reallocations >= 1 and b.reallocations == 0
    np.testing.assert_allclose(a.particles.rho, b.particles.rho, rtol=1e-12)
    np.testing.assert_allclose(a.particles.x, b.particles.x, rtol=1e-12)


@pytest.mark.slow
def test_convergence_default():
    """L1(rho) falls at every doubling of the particle count (same 4:1 spacing ratio), at
    an observed order above 0.7 over two doublings (measured 0.77: L1 rho 0.00206, 0.00105,
    0.00070 at 400, 800, 1 600 particles; the 3 200 of the convergence table, 0.75 of this
    test's time, are left to it, docs/shock-tube.md)."""
    l1 = [st.run(st.DEFAULT.replace(resolution=k))["l1"]["rho"] for k in (1, 2, 4)]
    for coarse, fine in zip(l1, l1[1:], strict=False):
        assert fine < coarse
    order = math.log2(l1[0] / l1[-1]) / 2
    assert order > 0.7, (l1, order)


def test_viscosity_switch_lowers_alpha_away_from_the_shock_and_keeps_the_error():
    """Morris-Monaghan switch (alpha_min 0.25, decay 0.1), measured: L1 rho 0.00340 against
    0.00346 without it, in 590 steps instead of 936 (the adaptive preset)."""
    cfg = st.ADAPTIVE.replace(switch=True)
    scene, p, params = st.build(cfg)
    res = integrate.run(scene, p, params, t_end=cfg.t_end)
    x, av = np.asarray(res.particles.x[:, 0]), np.asarray(res.particles.av)
    mob = np.asarray(res.particles.mobile)
    quiet = mob & (x < -0.45)  # undisturbed left gas: no compression since t = 0
    assert np.allclose(av[quiet], cfg.alpha_min, atol=1e-3)
    shock = 0.3  # Liu & Liu shock position at t = 0.2 (about 0.30)
    near = mob & (np.abs(x - shock) < 0.01)
    assert av[near].max() > 2 * cfg.alpha_min  # measured 0.55 at this weak shock
    assert ((av >= cfg.alpha_min - 1e-12) & (av <= cfg.alpha + 1e-12)).all()
    l1 = st.l1_errors(cfg, res.frames[-1])
    plain = st.run(st.ADAPTIVE)
    assert l1["rho"] <= 1.05 * plain["l1"]["rho"] and l1["v"] <= 1.05 * plain["l1"]["v"]
    assert res.steps < 0.75 * plain["steps"]


@pytest.mark.parametrize("switch", [True, pytest.param("learned", marks=pytest.mark.slow)])
def test_switch_state_survives_a_restart(tmp_path, switch):
    """A restart halfway gives the same final state (the learned switch also reads the
    stored accelerations, through d(div v)/dt)."""
    from jsph import io

    cfg = st.ADAPTIVE.replace(switch=switch, t_end=0.1)
    full = st.run(cfg, out=tmp_path)
    path = tmp_path / "shock_tube.h5"
    state = io.read_state(path, frame=len(io.read_frames(path)["t"]) // 2)
    assert "av" in state
    part = st.run(cfg, restart=state)
    np.testing.assert_array_equal(part["final"]["x"], full["final"]["x"])


def test_centred_layout_closes_the_gap_at_the_diaphragm():
    _, book, _ = st.build(st.DEFAULT.replace(ends="free", layout="book"))
    _, cen, _ = st.build(st.DEFAULT.replace(ends="free", layout="centred"))
    dxl, dxr = 0.6 / 320, 0.6 / 80
    for p, gap in ((book, dxl + dxr), (cen, 0.5 * (dxl + dxr))):
        x = np.sort(np.asarray(p.x[:, 0]))
        i = np.searchsorted(x, 0.0)
        assert x[i] - x[i - 1] == pytest.approx(gap)
    x = np.asarray(cen.x[:, 0])
    assert x.min() == pytest.approx(-0.6 + 0.5 * dxl) and x.max() == pytest.approx(0.6 - 0.5 * dxr)


@pytest.mark.slow
def test_negative_energy_stops_the_run_and_the_own_pressure_form_keeps_it_positive():
    """Toro 3 (pressure jump 1e5), centred layout: eq. (8) as written drives the first cold
    particle's e negative in the first step; with the particle's own pressure it stays
    positive and the total energy is still conserved."""
    cfg = st.problem("toro3", t_end=0.002)
    with pytest.raises(integrate.SimulationError, match=r"negative e at particle \d+ \(fluid\)"):
        st.run(cfg)
    res = st.run(cfg.replace(energy_form="own"))
    assert res["min_e"] > 0 and res["min_rho"] > 0
    assert res["energy_drift"] < 1e-6


@pytest.mark.slow
@pytest.mark.parametrize(
    "name, bound",  # measured L1(rho) at the default resolution: 0.0100, 0.0376
    [("noh", 0.013), ("toro3", 0.045)],
)
def test_hard_problems_complete_positive_and_bounded(name, bound):
    res = st.run(st.problem(name, energy_form="own"))
    assert res["min_rho"] > 0 and res["min_e"] > 0
    assert res["l1"]["rho"] < bound


@pytest.mark.slow
def test_grad_h_solves_h_and_rho_together_and_conserves_energy():
    """grad-h: after the solve every moving particle has rho = m (eta / h) (1D) to 1e-6, the
    grad-h factor Omega is 1 in the uniform states and not at the shock, and the total
    energy is conserved as with the pair-mean h."""
    cfg = st.DEFAULT.replace(grad_h=True, t_end=0.1)
    res = st.run(cfg)
    fr = res["final"]
    mob = fr["mobile"]
    assert res["energy_drift"] < 1e-10
    scene, p, params = st.build(cfg)
    assert scene.h_mode == "gradh"
    search = integrate.sorted_search(scene)
    state = p._replace(
        x=jnp.asarray(fr["x"]), rho=jnp.asarray(fr["rho"]), h=jnp.asarray(fr["h"]),
        e=jnp.asarray(fr["e"]), v=jnp.asarray(fr["v"]),
    )  # fmt: skip
    nbrs = integrate.allocate(scene, search, state)
    f, _ = integrate.forces(scene, search, state, nbrs, params)
    h, rho, omega = (np.asarray(a) for a in (f.h, f.rho, f.omega))
    rel = np.abs(rho * h / (cfg.eta * np.asarray(p.m)) - 1)[mob]
    assert rel.max() < 1e-6
    x = fr["x"][:, 0]
    calm = mob & (np.abs(x + 0.45) < 0.05)  # undisturbed left state
    assert np.abs(omega[calm] - 1).max() < 1e-3
    assert np.abs(omega[mob] - 1).max() > 0.05  # the jumps make Omega differ from 1


def test_grad_h_refuses_a_search_by_the_mean_h():
    scene, p, params = st.build(st.DEFAULT.replace(grad_h=True))
    grid = nb.GridNeighbours(lo=(-1.0,), hi=(1.0,), r_cutoff=0.1)
    for search in (grid, nb.SortedNeighbours()):
        with pytest.raises(ValueError, match="either particle's own kernel"):
            integrate.run(scene, p, params, t_end=0.01, search=search)
    with pytest.raises(ValueError, match="grad_h needs the adaptive h"):
        st.BOOK.replace(grad_h=True).validate()
