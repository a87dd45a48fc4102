"""Two phases (issue #8): an EOS per phase, the interface forms, the penalty force, and two
fluids at rest in a box that do not interpenetrate."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from jsph import physics
from jsph.eos import Cole, Phases
from jsph.scenes import common, layers


def test_phases_pick_each_particles_eos():
    water, gas = Cole(rho0=1000.0, c0=30.0, p_b=100.0), Cole(rho0=1.0, c0=20.0, gamma=1.4)
    eos = Phases((water, gas)).bind(jnp.array([0, 1, 0]))
    rho = jnp.array([1000.0, 1.0, 1010.0])
    np.testing.assert_allclose(
        np.asarray(eos.pressure(rho, 0.0)),
        [100.0, 0.0, float(water.pressure(1010.0))],
    )
    np.testing.assert_allclose(np.asarray(eos.sound_speed(rho, 0.0))[:2], [30.0, 20.0])
    np.testing.assert_allclose(np.asarray(eos.density(eos.pressure(rho, 0.0), 0.0)), rho)
    with pytest.raises(ValueError, match="at least two"):
        Phases((water,))


def _pairs(x, h=0.12):
    from jsph import kernels

    n = len(x)
    idx = np.array([[j for j in range(n) if j != a] for a in range(n)])
    return physics.geometry(jnp.asarray(x), jnp.full(n, h), jnp.asarray(idx),
                            kernels.CubicSpline(), 2)  # fmt: skip


def test_interface_terms_conserve_momentum_and_energy():
    """Random pairs of a heavy and a light fluid: sum m a = 0 for the pressure and penalty
    forces, and the pressure force's power equals minus the rate of the internal energy
    sum_a m_a e(rho_a) implied by the matching continuity equation (de/drho = p / rho^2)."""
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 0.3, (24, 2))
    v = jnp.asarray(rng.normal(size=(24, 2)))
    phase = jnp.asarray((x[:, 1] > 0.15).astype(np.int32))
    rho = jnp.where(phase == 0, 1000.0, 1.0) * jnp.asarray(rng.uniform(0.99, 1.01, 24))
    m = rho * 0.05**2
    p = jnp.asarray(rng.uniform(50.0, 150.0, 24))
    pairs = _pairs(x)
    acc = physics.interface_pressure_rate(pairs, m, rho, p)
    np.testing.assert_allclose(np.asarray(jnp.sum(m[:, None] * acc, 0)), 0.0, atol=1e-9)
    power = float(jnp.sum(m[:, None] * v * acc))
    drho = physics.interface_continuity_rate(pairs, m, rho, v)
    internal = float(jnp.sum(m * p / rho**2 * drho))
    assert abs(power + internal) < 1e-9 * abs(power)
    pen = physics.penalty_acceleration(pairs, m, phase, 10.0, 0.1, 12, 4)
    np.testing.assert_allclose(np.asarray(jnp.sum(m[:, None] * pen, 0)), 0.0, atol=1e-9)


def test_penalty_pushes_different_phases_apart_only():
    x = np.array([[0.0, 0.0], [0.05, 0.0], [0.0, 0.05]])
    pairs = _pairs(x)
    m = jnp.array([1.0, 1.0, 1.0])
    pen = np.asarray(physics.penalty_acceleration(pairs, m, jnp.array([0, 1, 0]), 1.0, 0.1, 12, 4))
    assert pen[1, 0] > 0 and pen[0, 0] < 0  # 0 and 1 (different phases) repel along x
    assert abs(pen[0, 1]) < 1e-12  # 0 and 2 (same phase) do not: no y push on 0
    assert pen[2, 1] > 0 and pen[2, 0] == pytest.approx(-pen[2, 1])  # 2 is pushed off 1


def test_scene_of_phases_refuses_what_it_cannot_do():
    scene, *_ = layers.build(layers.Layers(n=8))
    with pytest.raises(ValueError, match="several phases needs density='continuity'"):
        dataclasses.replace(scene, density="summation")
    with pytest.raises(ValueError, match="penalty=True is a force between phases"):
        dataclasses.replace(scene, eos=Cole(), penalty=True)
    with pytest.raises(ValueError, match="the gas must be lighter"):
        layers.Layers(rho_gas=2000.0).validate()


@pytest.mark.parametrize("rho_gas", [5.0, 1.0])
@pytest.mark.slow
def test_two_phases_at_rest_do_not_interpenetrate(rho_gas):
    """Water under steam (1000 : 5, a 10 bar geothermal line) or air (1000 : 1) in a closed
    box for 0.5 s (about 11 water sound crossings): no particle ends up among the other
    phase, the interface stays put, the water's pressure stays hydrostatic within 2 % of
    rho g depth, nothing leaks.  Measured at 20 x 20 to t = 2 s: 0 interpenetrated,
    pressure error <= 1.1 % for both ratios."""
    res = layers.run(layers.Layers(n=16, rho_gas=rho_gas, t_end=0.5, frames=6))
    assert res["leaked"] == 0
    assert res["interpenetrated"] == 0
    assert res["interface_drift"] < 0.1 * layers.Layers(n=16).spacing
    assert res["pressure_error"] < 0.02
    for r in res["rows"]:
        lo, hi = r["gas_rho_range"]
        assert 0.99 * rho_gas < lo and hi < 1.01 * rho_gas


def test_interpenetrated_counts_particles_inside_the_other_phase():
    g = (np.arange(10) + 0.5) * 0.1
    x = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    phase = (x[:, 1] > 0.5).astype(int)
    assert common.interpenetrated(x, phase, 0.25) == 0
    phase[np.argmin(np.linalg.norm(x - [0.45, 0.25], axis=1))] = 1  # a gas particle in water
    assert common.interpenetrated(x, phase, 0.25) == 1


@pytest.mark.slow
def test_layers_cli_json(tmp_path):
    import json

    from test_cli import run_cli

    r = run_cli("layers", "--n=8", "--t-end=0.05", "--json", "--quiet", f"--out={tmp_path}")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    for key in ("n_particles", "leaked", "interpenetrated", "s_per_step", "pressure_error"):
        assert key in out
    assert out["n_particles"] == 64 and out["leaked"] == 0 and out["interpenetrated"] == 0
    assert (tmp_path / "layers.h5").is_file() and (tmp_path / "layers.xdmf").is_file()
    import h5py

    with h5py.File(tmp_path / "layers.h5") as f:
        assert sorted(set(f["phase"][()])) == [0, 1]
    bad = run_cli("layers", "--rho-gas=2000", "--quiet")
    assert bad.returncode == 2 and "the gas must be lighter" in bad.stderr


def _near_pairs(x, h):
    """Pairs within the cubic spline's support, by brute force."""
    from jsph import kernels

    kern = kernels.CubicSpline()
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    near = (d < kern.support * h) & (d > 0)
    idx = np.full((len(x), near.sum(1).max()), len(x))
    for a in range(len(x)):
        js = np.nonzero(near[a])[0]
        idx[a, : len(js)] = js
    return physics.geometry(jnp.asarray(x), jnp.full(len(x), h), jnp.asarray(idx), kern, 2)


def test_curvature_of_a_circle_is_one_over_its_radius():
    """The gradient of the smoothed colour of a disc of radius R = 0.3 (spacing 0.02) points
    inwards and the curvature there is 1/R within 5 % (measured +3.6 %; the operator alone,
    given exact normals, +0.03 %), zero far from the interface."""
    s, big_r = 0.02, 0.3
    g = (np.arange(40) + 0.5) * s - 0.4
    x = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    colour = jnp.asarray((np.linalg.norm(x, axis=1) < big_r).astype(float))
    pairs = _near_pairs(x, 1.2 * s)
    m, rho, h = jnp.full(len(x), s * s), jnp.ones(len(x)), jnp.full(len(x), 1.2 * s)
    from jsph import kernels

    smooth = physics.smoothed_colour(pairs, m, rho, colour, h, kernels.CubicSpline(), 2)
    n = physics.colour_gradient(pairs, m, rho, smooth)
    kappa = np.asarray(physics.curvature(pairs, m, rho, n, h, 2))
    r = np.linalg.norm(x, axis=1)
    band = np.abs(r - big_r) < 0.5 * s + 1e-12
    ring = np.abs(r - big_r) < 1.5 * s
    assert np.mean(kappa[band]) == pytest.approx(1 / big_r, rel=0.05)
    assert np.all(np.sum(np.asarray(n)[ring] * x[ring], axis=1) < 0)  # inward
    assert np.all(kappa[r < big_r - 3 * s] == 0) and np.all(kappa[r > big_r + 3 * s] == 0)


def test_interface_viscosity_with_one_fluid_is_morris():
    s = 0.1
    g = (np.arange(10) + 0.5) * s
    x = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    pairs = _near_pairs(x, 1.2 * s)
    rho = jnp.full(len(x), 1000.0)
    m = rho * s * s
    v = jnp.asarray(np.stack([x[:, 1] ** 2, np.sin(x[:, 0])], -1))
    nu = 1e-3
    a = physics.interface_viscosity(pairs, m, rho, v, rho * nu)
    b = physics.laminar_viscosity(pairs, m, rho, v, nu)
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-15)


def test_no_slip_images_reverse_the_whole_velocity():
    from jsph.boundaries import Plane, Walls, images

    walls = Walls(surfaces=(Plane(1, 0.0, 1, no_slip=True), Plane(0, 0.0, 1)), ghost=True,
                  ghost_capacity=1, ghost_reach=1.0)  # fmt: skip
    x = jnp.array([[0.3, 0.2]])
    v = jnp.array([[1.0, 2.0]])
    src = jnp.zeros(walls.n_ghost, jnp.int32)
    gx, gv = images(walls, x, v, src)
    kinds = [combo for combo, _, _ in walls.slots()]
    got = {c: (np.asarray(gx)[i], np.asarray(gv)[i]) for i, c in enumerate(kinds)}
    np.testing.assert_allclose(got[(0,)][1], [-1.0, -2.0])  # the no-slip floor
    np.testing.assert_allclose(got[(1,)][1], [-1.0, 2.0])  # the free-slip side
    _, gn = images(walls, x, v, src, velocity=False)  # a normal vector mirrors geometrically
    np.testing.assert_allclose(np.asarray(gn)[0], [1.0, -2.0])


@pytest.mark.slow
def test_bubble_starts_to_rise_and_stays_whole():
    """Hysing case 1 at 16 across to t = 0.3: the bubble rises (V_c > 0 and growing), keeps
    its area within 0.5 %, no particle crosses into the other fluid, nothing leaks.
    (The full case, 40 across to t = 3, is in experiments/two_phase.py.)"""
    from jsph.scenes import bubble

    res = bubble.run(bubble.Bubble(n=16, t_end=0.3, frames=4))
    assert res["leaked"] == 0 and res["interpenetrated"] == 0
    assert res["area_change"] < 0.005
    v = [r["V_c"] for r in res["rows"]]
    assert 0 < v[1] < v[2] < v[3] < 0.25
    assert res["rows"][-1]["y_c"] > 0.5


@pytest.mark.slow
def test_bubble_cli_json(tmp_path):
    import json

    from test_cli import run_cli

    r = run_cli("bubble", "--n=8", "--t-end=0.05", "--json", "--quiet", f"--out={tmp_path}")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    for key in ("n_particles", "leaked", "interpenetrated", "s_per_step", "comparison"):
        assert key in out
    assert out["n_particles"] == 128 and out["leaked"] == 0
    assert (tmp_path / "bubble_case1.png").is_file() and (tmp_path / "bubble_case1.xdmf").is_file()
    bad = run_cli("bubble", "--case=3", "--quiet")
    assert bad.returncode == 2 and "case must be 1 or 2" in bad.stderr


@pytest.mark.slow
def test_penalty_strength_is_differentiable_through_a_rollout():
    """d(kinetic energy after 30 steps)/dD of the penalty force, by jax.grad through the
    scanned rollout, against a central difference (the force is active: r0 = 1.2 spacing,
    so the interface neighbours at one spacing repel)."""
    import jax

    from jsph import integrate

    cfg = layers.Layers(n=8, penalty=1.0)
    scene, p, params, search = layers.build(cfg)
    params = params._replace(phase_r0=jnp.asarray(1.2 * cfg.spacing))
    carry = integrate.initial_carry(scene, search, p, params, t_end=1.0)
    step = integrate.make_step(scene, search)

    def kinetic(d):
        c = integrate.scan_steps(step, carry, params._replace(phase_d=d), 30)
        q = c.particles
        return 0.5 * jnp.sum(q.m * jnp.sum(q.v * q.v, axis=-1))

    d0 = jnp.asarray(1.0 * cfg.g * cfg.spacing)
    grad = float(jax.jit(jax.grad(kinetic))(d0))
    eps = 1e-4 * float(d0)
    fd = (float(kinetic(d0 + eps)) - float(kinetic(d0 - eps))) / (2 * eps)
    assert grad > 0 and grad == pytest.approx(fd, rel=1e-4)
