"""Two phases (issue #8): an EOS per phase, the interface forms, the penalty force, and two
fluids at rest in a box that do not interpenetrate."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from jsph import physics
from jsph.eos import Cole, Phases
from jsph.scenes import layers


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
    assert layers.interpenetrated(x, phase, 0.25) == 0
    phase[np.argmin(np.linalg.norm(x - [0.45, 0.25], axis=1))] = 1  # a gas particle in water
    assert layers.interpenetrated(x, phase, 0.25) == 1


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
