"""Open ends (``jsph.openings``): particles cross them, the pool runs out by name, the
characteristic state lets a rarefaction out unchanged, and the open tube keeps the exact
solution after its waves have reached the ends."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from jsph import exact, integrate
from jsph import openings as op
from jsph.boundaries import BUFFER, FLUID, SPARE
from jsph.eos import Cole
from jsph.scene import Scene
from jsph.scenes import shock_tube as st
from jsph.state import Params, Particles

ENDS = op.Openings(
    ends=(op.OpenEnd(axis=0, position=0.0, side=1, depth=0.3),
          op.OpenEnd(axis=0, position=1.0, side=-1, depth=0.3)),
    park=10.0, gap=2.0,
)  # fmt: skip


def _particles(x, kind):
    n = len(x)
    return Particles.create(
        x=jnp.asarray(x, jnp.float64)[:, None],
        v=jnp.full((n, 1), 0.5),
        rho=jnp.arange(1.0, n + 1.0),
        e=jnp.ones(n),
        m=jnp.full(n, 0.1),
        h=jnp.full(n, 0.05),
        mobile=np.asarray(kind) == FLUID,
        kind=np.asarray(kind),
    )


def test_transfer_moves_particles_across_the_ends():
    """Fluid that crossed a plane becomes buffer; a buffer particle that entered becomes
    fluid and its copy takes a spare slot a buffer depth behind it (the first one, here the
    slot that a particle beyond an outer face freed in the same step); the counts say so."""
    x = [0.5, -0.05, 0.02, 1.35, 10.0, 12.0]
    kind = [FLUID, FLUID, BUFFER, BUFFER, SPARE, SPARE]
    q, k_in, k_out, short = op.transfer(ENDS, _particles(x, kind))
    assert (int(k_in), int(k_out), bool(short)) == (1, 1, False)
    np.testing.assert_array_equal(q.kind, [FLUID, BUFFER, FLUID, BUFFER, SPARE, SPARE])
    np.testing.assert_array_equal(q.mobile, [True, False, True, False, False, False])
    # the copy of particle 2 (rho 3), 0.3 behind it
    assert float(q.x[3, 0]) == pytest.approx(0.02 - 0.3)
    assert float(q.rho[3]) == 3.0 and float(q.v[3, 0]) == 0.5
    # with nothing entering, the slot freed waits at its own parking place, at rest
    q, k_in, k_out, _ = op.transfer(ENDS, _particles([0.5, 1.35], [FLUID, BUFFER]))
    assert (int(k_in), int(k_out)) == (0, 1)
    np.testing.assert_array_equal(q.kind, [FLUID, SPARE])
    assert float(q.x[1, 0]) == pytest.approx(ENDS.park + ENDS.gap) and float(q.v[1, 0]) == 0


def test_transfer_says_when_the_spare_slots_run_short():
    x = [0.5, 0.01, 0.02]
    q, k_in, _, short = op.transfer(ENDS, _particles(x, [FLUID, BUFFER, BUFFER]))
    assert int(k_in) == 2 and bool(short)
    np.testing.assert_array_equal(q.kind, [FLUID, FLUID, FLUID])  # no copy: nowhere to put it


def test_characteristic_state_passes_a_rarefaction_unchanged():
    """On the left rarefaction of the Liu & Liu tube J+ and the entropy are the undisturbed
    left state's: the characteristic state at the left end, against that far state, is the
    exact solution itself wherever the fan crosses the end; at rest it is the far state."""
    left, right = (1.0, 0.0, 1.0), (0.25, 0.0, 0.1795)
    end = op.OpenEnd(axis=0, position=-0.6, side=1, depth=0.01, far=left)
    xi = jnp.linspace(-1.15, -0.25, 50)  # inside the fan, at t = 1
    ex = exact.sample(xi, 1.0, exact.State(*left), exact.State(*right), 1.4)
    rho, v, p = op.characteristic(end, 1.4, ex["rho"], ex["u"][:, None], ex["p"])
    np.testing.assert_allclose(rho, ex["rho"], rtol=1e-12)
    np.testing.assert_allclose(v[:, 0], ex["u"], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(p, ex["p"], rtol=1e-12)
    rest = op.characteristic(end, 1.4, jnp.ones(3), jnp.zeros((3, 1)), jnp.ones(3))
    for a, want in zip(rest, (1.0, 0.0, 1.0), strict=True):
        np.testing.assert_allclose(a, want, atol=1e-14)


def test_bad_open_ends_are_refused_by_name():
    with pytest.raises(ValueError, match="side must be"):
        op.OpenEnd(axis=0, position=0.0, side=0, depth=0.1)
    with pytest.raises(ValueError, match="depth must be positive"):
        op.OpenEnd(axis=0, position=0.0, side=1, depth=0.0)
    with pytest.raises(ValueError, match="far state needs"):
        op.OpenEnd(axis=0, position=0.0, side=1, depth=0.1, far=(1.0, 0.0, -1.0))
    far = op.Openings(ends=(op.OpenEnd(0, 0.0, 1, 0.1, far=(1.0, 0.0, 1.0)),), park=5, gap=1)
    with pytest.raises(ValueError, match="needs an ideal gas"):
        Scene(dim=2, eos=Cole(), energy=False, density="continuity", openings=far)
    with pytest.raises(ValueError, match="axis must be in"):
        Scene(dim=1, openings=op.Openings(ends=(op.OpenEnd(1, 0.0, 1, 0.1),), park=5, gap=1))
    with pytest.raises(ValueError, match="ends='open' covers neither"):
        st.build(st.DEFAULT.replace(ends="open", switch=True))
    with pytest.raises(ValueError, match="open_condition must be one of"):
        st.build(st.DEFAULT.replace(ends="open", open_condition="sponge"))


def test_a_pool_too_small_stops_the_run_by_name():
    """The reflected shock with an inlet: the gas streams in from the first step, and with
    no spare slot the run stops, naming the pool, instead of dropping a particle."""
    cfg = st.problem("wall", wall="adami", ends="open", spare=0, t_end=0.01, native=False)
    with pytest.raises(integrate.SimulationError, match="ran out of spare slots"):
        st.run(cfg)


@pytest.mark.slow
def test_an_inlet_feeds_the_reflected_shock_on_either_backend():
    """The gas streaming onto the wall enters through an open left end: at t = 0.3, when a
    free end's rarefaction has long reached the window, the reflected state still holds
    (measured 2026-12-21: L1 rho 0.0016 against 0.68 with the free end); the compiled sums
    give XLA's run, transfers included."""
    cfg = st.problem("wall", wall="adami", ends="open", t_end=0.3, window=(-0.25, 0.0))
    runs = [st.run(cfg.replace(native=nat)) for nat in (False, True)]
    a, b = runs
    assert (a["backend"], b["backend"]) == ("xla", "native")
    assert a["l1"]["rho"] < 0.003 and a["spawned"] > 100 and a["removed"] == 0
    # the whole buffer streams in with the gas, none of it left behind at rest
    buffer = a["final"]["kind"] == BUFFER
    np.testing.assert_allclose(a["final"]["v"][buffer, 0], 1.0, atol=0.02)
    for k in ("x", "v", "rho", "e"):
        np.testing.assert_allclose(b["final"][k], a["final"][k], rtol=1e-9, atol=1e-11)
    free = st.run(cfg.replace(ends="free"))
    assert free["l1"]["rho"] > 50 * a["l1"]["rho"]


@pytest.mark.slow
def test_open_tube_keeps_the_exact_solution_after_the_waves_reach_the_ends():
    """Liu & Liu's tube at t = 0.6, when the rarefaction has reached the left end and the
    shock has left through the right: the open ends keep L1 over the whole tube near a tube
    long enough that nothing reached its ends, the fixed ends do not (measured 2026-12-21,
    L1 rho: open 0.0017, zero-gradient 0.0080, fixed 0.053, the 2.5x longer tube 0.0008)."""
    cfg = st.DEFAULT.replace(ends="open", t_end=0.6, window=(-0.6, 0.6))
    res = st.run(cfg)
    assert res["l1"]["rho"] < 0.0025 and res["l1"]["v"] < 0.004
    assert res["spawned"] > 0 and res["removed"] > 0 and res["energy_drift"] is None
    fixed = st.run(cfg.replace(ends="fixed"))
    assert fixed["l1"]["rho"] > 10 * res["l1"]["rho"]


@pytest.mark.slow
def test_an_open_run_restarts_to_the_same_answer(tmp_path):
    """Halfway through, kinds and slots in flux: the restart's final state is the run's."""
    from jsph import io

    cfg = st.problem("wall", wall="adami", ends="open", t_end=0.1, native=False)
    full = st.run(cfg, out=tmp_path)
    path = tmp_path / "shock_tube.h5"
    state = io.read_state(path, frame=len(io.read_frames(path)["t"]) // 2)
    assert np.sum(state["kind"] == SPARE) < np.sum(st.build(cfg)[1].kind == SPARE)
    part = st.run(cfg, restart=state)
    assert part["spawned"] == full["spawned"]
    for k in ("x", "v", "rho", "e"):
        np.testing.assert_allclose(part["final"][k], full["final"][k], rtol=1e-12, atol=1e-13)


def test_cli_open_ends_json(capsys):
    """`jsph shock-tube --ends open --json`: what came in and went out, no energy drift
    (energy flows through the ends), the spare slots left; bad input refused by name."""
    import json

    from jsph import cli

    assert cli.main(["shock-tube", "--ends", "open", "--t-end", "0.05", "--spare", "40",
                     "--quiet", "--json"]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "open ends: 0 particles came in, 0 went out (40 spare slots left)" in out
    res = json.loads(out.strip().splitlines()[-1])
    assert res["energy_drift"] is None and res["n_spare"] == 40
    assert res["config"]["ends"] == "open" and res["config"]["open_condition"] == "characteristic"
    assert cli.main(["shock-tube", "--ends", "open", "--spare", "-1", "--quiet"]) == 2
    assert "spare must be a count >= 0" in capsys.readouterr().err


def test_a_velocity_inlet_of_water_imposes_its_velocity_and_keeps_the_pressure_the_waters():
    """A barotropic fluid (Cole's EOS, which has a gamma of its own) at an inlet with an
    imposed velocity: the buffer moves at that velocity, its pressure is the water's beside
    the plane (within the range of the water in reach) and its density follows from the
    EOS at that pressure."""
    eos = Cole(rho0=1000.0, c0=10.0)
    dx, n_fluid, n_buf = 0.01, 40, 4
    inlet = op.OpenEnd(axis=0, position=0.0, side=1, depth=n_buf * dx, velocity=(0.3,))
    scene = Scene(dim=1, eos=eos, energy=False, density="continuity", viscosity=False,
                  openings=op.Openings(ends=(inlet,), park=10.0, gap=1.0))  # fmt: skip
    x = np.concatenate([(np.arange(n_fluid) + 0.5) * dx, -(np.arange(n_buf) + 0.5) * dx])
    kind = np.r_[np.full(n_fluid, FLUID), np.full(n_buf, BUFFER)]
    rho = 1000.0 * (1 + 1e-3 * x / x.max())  # a gentle gradient: p grows with x
    p = Particles.create(x=x[:, None], v=np.zeros((len(x), 1)), rho=rho, e=np.zeros(len(x)),
                         m=rho * dx, h=np.full(len(x), 1.3 * dx), mobile=kind == FLUID,
                         kind=kind)  # fmt: skip
    q = integrate.initial_carry(scene, integrate.sorted_search(scene), p, Params(), 1.0).particles
    buf = np.asarray(q.kind) == BUFFER
    np.testing.assert_allclose(np.asarray(q.v)[buf, 0], 0.3)
    pres = np.asarray(eos.pressure(q.rho))
    reach = np.asarray(eos.pressure(jnp.asarray(rho[:4])))  # the water within 2.6 dx
    assert np.all((pres[buf] >= reach.min() - 1e-9) & (pres[buf] <= reach.max() + 1e-9))
