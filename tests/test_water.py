"""Water (issue #8, first part): Cole's EOS and a hydrostatic tank."""

from __future__ import annotations

import dataclasses

import pytest
from test_cli import run_cli

from jsph.eos import Cole
from jsph.scenes import tank


def test_cole_eos_zero_at_rho0_and_its_sound_speed():
    eos = Cole(rho0=1000.0, c0=44.0, gamma=7.0)
    assert float(eos.pressure(1000.0)) == 0.0
    assert float(eos.sound_speed(1000.0)) == pytest.approx(44.0)
    assert eos.b == pytest.approx(1000.0 * 44.0**2 / 7.0)
    # c^2 = dp/drho, by a central difference
    d = 1e-3
    dpdrho = (float(eos.pressure(1010.0 + d)) - float(eos.pressure(1010.0 - d))) / (2 * d)
    assert float(eos.sound_speed(1010.0)) ** 2 == pytest.approx(dpdrho, rel=1e-6)


def test_scene_gravity_needs_one_component_per_axis():
    scene, *_ = tank.build(tank.Tank(n=8))
    with pytest.raises(ValueError, match="gravity needs 2 components"):
        dataclasses.replace(scene, gravity=(0.0, -9.81, 0.0))


def test_small_tank_stays_hydrostatic():
    """16 x 16 particles for about 9 sound-crossing times: interior pressure within 2.5 % of
    rho0 g H of rho0 g (H - y), nothing leaks, the kinetic energy stays a tiny fraction of
    the potential energy.  Measured: 1.7-1.9 % at 16 x 16 (12 x 12: 2.9-3.5 %; 20 x 20 to
    t = 0.5 s: 1.1-1.7 %), kinetic energy <= 2.6e-3 J against 4905 J potential."""
    cfg = tank.Tank(n=16, t_end=0.2, frames=5)
    res = tank.run(cfg)
    assert res["leaked"] == 0
    potential = cfg.rho0 * cfg.g * cfg.height**2 * cfg.width / 2
    for row in res["rows"][1:]:
        assert row["p_err"] < 0.025, row
        assert row["kinetic"] < 1e-5 * potential, row
    y = res["final"]["x"][:, 1]
    assert y.max() < 1.02 * cfg.height and y.min() > 0


def test_hydrostatic_cli_json(tmp_path):
    import json

    r = run_cli("hydrostatic", "--n=10", "--t-end=0.05", "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    for key in ("n_particles", "leaked", "s_per_step", "pressure_error", "rows"):
        assert key in out
    assert out["leaked"] == 0 and out["n_particles"] == 100
    bad = run_cli("hydrostatic", "--n=2", "--quiet")
    assert bad.returncode == 2 and "need at least 4 particles across" in bad.stderr
