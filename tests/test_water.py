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


@pytest.mark.parametrize("boundary", ["ghost", pytest.param("adami", marks=pytest.mark.slow)])
def test_small_tank_stays_hydrostatic(boundary):
    """16 x 16 particles for about 9 sound-crossing times: interior pressure within 2.5 % of
    rho0 g H of rho0 g (H - y), nothing leaks, the kinetic energy stays a tiny fraction of
    the potential energy.  Measured: ghost walls 0.4-1.5 % at 16 x 16 (12 x 12: 2.9-3.5 %;
    20 x 20 to t = 0.5 s: 1.1-1.7 %), kinetic energy <= 4.3e-7 of the potential; the
    generalised wall (adami) 0.6-1.2 %, 3.6e-7."""
    cfg = tank.Tank(n=16, t_end=0.2, frames=5, settle=0.0, boundary=boundary)
    res = tank.run(cfg)
    assert res["leaked"] == 0 and res["crossed"] == 0
    potential = cfg.rho0 * cfg.g * cfg.height**2 * cfg.width / 2
    for row in res["rows"][1:]:
        assert row["p_err"] < 0.025, row
        assert row["kinetic"] < 1e-5 * potential, row
    fluid = res["final"]["kind"] == 0
    y = res["final"]["x"][fluid, 1]
    assert y.max() < 1.02 * cfg.height and y.min() > 0


@pytest.mark.slow
def test_hydrostatic_cli_json(tmp_path):
    import json

    r = run_cli("hydrostatic", "--n=10", "--t-end=0.05", "--settle=0.05", "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    for key in ("n_particles", "leaked", "s_per_step", "pressure_error", "rows"):
        assert key in out
    assert out["leaked"] == 0 and out["n_particles"] == 100
    bad = run_cli("hydrostatic", "--n=2", "--quiet")
    assert bad.returncode == 2 and "need at least 4 particles across" in bad.stderr


def _lattice_pairs(n=16, s=0.1, eta=1.2):
    """A 2D square lattice with every pair within the kernel support listed (brute force)."""
    import jax.numpy as jnp
    import numpy as np

    from jsph import kernels, physics

    g = (np.arange(n) + 0.5) * s
    x = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    h = eta * s
    kern = kernels.CubicSpline()
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    near = (d < kern.support * h) & (d > 0)
    k = near.sum(1).max()
    idx = np.full((len(x), k), len(x))
    for a in range(len(x)):
        js = np.nonzero(near[a])[0]
        idx[a, : len(js)] = js
    pairs = physics.geometry(jnp.asarray(x), jnp.full(len(x), h), jnp.asarray(idx), kern, 2)
    interior = np.all((x > 3 * h) & (x < n * s - 3 * h), axis=1)
    return x, h, pairs, interior


def test_laminar_viscosity_is_nu_times_the_laplacian():
    """Morris's term on v_x = y^2 gives nu * d2v_x/dy2 = 2 nu in the interior, and zero on a
    linear (Couette) profile."""
    import jax.numpy as jnp
    import numpy as np

    from jsph import physics

    x, h, pairs, inner = _lattice_pairs()
    rho = jnp.full(len(x), 1000.0)
    m = rho * 0.1**2
    nu = 1e-3
    quad = jnp.stack([jnp.asarray(x[:, 1] ** 2), jnp.zeros(len(x))], -1)
    lin = jnp.stack([jnp.asarray(x[:, 1]), jnp.zeros(len(x))], -1)
    a_quad = np.asarray(physics.laminar_viscosity(pairs, m, rho, quad, nu))[inner]
    a_lin = np.asarray(physics.laminar_viscosity(pairs, m, rho, lin, nu))[inner]
    np.testing.assert_allclose(a_quad[:, 0], 2 * nu, rtol=0.03)
    np.testing.assert_allclose(a_quad[:, 1], 0.0, atol=1e-3 * nu)
    np.testing.assert_allclose(a_lin, 0.0, atol=1e-3 * nu)


def test_density_diffusion_is_delta_h_c_times_the_laplacian():
    """On rho = rho0 (1 + b x^2) the delta-SPH term is delta h c * 2 rho0 b in the interior,
    zero on a linear profile; it sums to zero over all particles (mass is conserved)."""
    import jax.numpy as jnp
    import numpy as np

    from jsph import physics

    x, h, pairs, inner = _lattice_pairs()
    b, c, delta = 1e-3, 40.0, 0.1
    rho = jnp.asarray(1000.0 * (1 + b * x[:, 0] ** 2))
    m = jnp.full(len(x), 1000.0 * 0.1**2)
    cs = jnp.full(len(x), c)
    rate = np.asarray(physics.density_diffusion(pairs, m, rho, cs, delta))
    np.testing.assert_allclose(rate[inner], delta * h * c * 2 * 1000.0 * b, rtol=0.05)
    lin = jnp.asarray(1000.0 * (1 + b * x[:, 0]))
    rate_lin = np.asarray(physics.density_diffusion(pairs, m, lin, cs, delta))
    # not exactly zero: the volumes m_b / rho_b vary along a density gradient (measured:
    # 1e-3 of the quadratic profile's answer)
    assert np.abs(rate_lin[inner]).max() < 2e-3 * delta * h * c * 2 * 1000.0 * b
    # equal volumes m/rho: the pair terms cancel when rho is nearly uniform
    assert abs(float(np.sum(np.asarray(m) / np.asarray(rho) * rate))) < 1e-6 * np.abs(rate).sum()


def test_ghost_images_under_gravity_carry_the_hydrostatic_pressure():
    """An image below the floor at depth y carries p_src + rho_src g 2 y, so the pressure
    gradient across the floor is rho g, not zero; it keeps its source's density (volume)."""
    import numpy as np

    from jsph import integrate

    cfg = tank.Tank(n=8)
    scene, p, params, search = tank.build(cfg)
    nbrs = integrate.allocate(scene, search, p)
    f, _ = integrate.forces(scene, search, p, nbrs, params)
    n = p.n
    src = np.asarray(nbrs.src)
    filled = src < n
    gx, _ = __import__("jsph.boundaries", fromlist=["images"]).images(
        scene.walls, p.x, p.v, nbrs.src
    )
    below = filled & (np.asarray(gx)[:, 1] < 0) & (np.asarray(gx)[:, 0] > 0)
    below &= np.asarray(gx)[:, 0] < cfg.width  # floor images, not corners
    assert below.sum() > 0
    ys = np.asarray(p.x)[src[below], 1]
    p_src = np.asarray(f.pressure)[src[below]]
    rho_src = np.asarray(f.rho)[src[below]]
    p_img = np.asarray(f.p_cols)[n:][below]
    np.testing.assert_allclose(p_img, p_src + rho_src * cfg.g * 2 * ys, rtol=1e-10)
    rho_img = np.asarray(f.rho_cols)[n:][below]
    np.testing.assert_array_equal(rho_img, rho_src)


def test_empty_image_slots_stay_put():
    """Parked image slots sit at a fixed point whatever the particles do, so they never
    trigger a list rebuild (they used to follow max |x|: a rebuild every 3 steps in the dam
    break instead of every 14)."""
    import jax.numpy as jnp
    import numpy as np

    from jsph import boundaries as bd

    scene, p, *_ = tank.build(tank.Tank(n=8))
    src = jnp.full(scene.walls.n_ghost, p.n)
    a, _ = bd.images(scene.walls, p.x, p.v, src)
    b, _ = bd.images(scene.walls, p.x * 1.5, p.v, src)
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert float(a.min()) > 10 * cfg_max(p)


def cfg_max(p):
    import numpy as np

    return float(np.abs(np.asarray(p.x)).max())


def test_scene_refuses_unsupported_water_terms():
    scene, *_ = tank.build(tank.Tank(n=8))
    with pytest.raises(ValueError, match="laminar=True needs energy=False"):
        dataclasses.replace(scene, laminar=True, energy=True)
    with pytest.raises(ValueError, match="delta_sph=True needs density='continuity'"):
        dataclasses.replace(scene, delta_sph=True, density="summation")
    with pytest.raises(ValueError, match="delta must be >= 0"):
        tank.Tank(n=8, delta=-0.1).validate()


@pytest.mark.parametrize("boundary", ["ghost", "adami"])
@pytest.mark.slow
def test_reduced_dam_break_front_against_martin_moyce(boundary):
    """10 particles across the column to T = 1.8: at T = 1.602 the front leads Martin &
    Moyce's 1.884 by 0 to 0.35 (measured with ghost walls +0.17 here, +0.26 at 20 across, and
    the lead grows with resolution: SPH with a free-slip floor runs ahead of the experiment,
    which had a gate to lift and a rough floor; with the generalised wall +0.034).  The
    transcriptions of the experiment differ by ~0.1."""
    import numpy as np

    from jsph.scenes import dam_break as db

    res = db.run(db.DamBreak(n=10, t_end_T=1.8, frames=19, boundary=boundary))
    assert res["leaked"] == 0 and res["crossed"] == 0
    z = float(np.interp(1.602, res["T"], res["Z"]))
    assert 1.884 <= z <= 1.884 + 0.35, z
    err = res["front_error"]["Martin & Moyce 1952, a = 1.125 in"]
    assert err["points"] == 3 and err["mean_abs"] < 0.3


@pytest.mark.slow
def test_dam_break_cli_json(tmp_path):
    import json

    r = run_cli("dam-break", "--n=6,8", "--t-end-T=0.5", "--json", "--quiet", f"--out={tmp_path}")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    for key in ("n_particles", "leaked", "s_per_step", "front_error", "runs"):
        assert key in out
    assert out["leaked"] == 0 and out["crossed"] == 0 and len(out["runs"]) == 2
    # 8 x 16 water; the default generalised walls add 3 layers around a tank 40 x 20 cells
    assert out["n_fluid"] == 128 and out["n_particles"] == 128 + 46 * 23 - 40 * 20
    assert (tmp_path / "dam_break.png").is_file() and (tmp_path / "dam_break_n8.h5").is_file()
    assert (tmp_path / "dam_break_n8.xdmf").is_file()
    bad = run_cli("dam-break", "--n=2", "--quiet")
    assert bad.returncode == 2 and "need at least 4 particles across" in bad.stderr


@pytest.mark.slow
def test_small_3d_tank_stays_hydrostatic():
    """10^3 particles for 9 sound-crossing times.  The column rings in its quarter-wave mode
    (period 4 H / c0), so the instantaneous interior error peaks at 2.4 % of rho0 g H
    (measured; 4.7 % before the ghost images carried the hydrostatic pressure), while the
    state averaged over the second half is within 1.1 %."""
    cfg = tank.Tank(dim=3, n=10, t_end=0.2, frames=8, settle=0.0)
    res = tank.run(cfg)
    assert res["leaked"] == 0 and res["n_particles"] == 1000
    assert res["pressure_error"] < 0.03
    assert res["pressure_error_time_mean"] < 0.015
    potential = cfg.rho0 * cfg.g * cfg.height**2 * cfg.width**2 / 2
    assert max(r["kinetic"] for r in res["rows"]) < 1e-5 * potential


@pytest.mark.slow
def test_settled_3d_tank_is_within_2_percent_at_every_frame():
    """After 0.2 s of damped settling the 3D tank no longer rings: 12^3 for 0.5 s (22 sound
    crossings), every frame within 2 % of rho0 g H (measured 1.23-1.24 %; 16^3: 1.23 %),
    the kinetic energy tiny (2e-8 J), nothing leaked."""
    cfg = tank.Tank(dim=3, n=12, t_end=0.5, frames=6, settle=0.2)
    res = tank.run(cfg)
    assert res["leaked"] == 0
    assert all(r["p_err"] < 0.02 for r in res["rows"])
    assert max(r["kinetic"] for r in res["rows"]) < 1e-6


@pytest.mark.slow
def test_jsph_run_takes_a_water_scene_file(tmp_path):
    import json

    f = tmp_path / "tank.toml"
    f.write_text(f'scene = "hydrostatic"\nn = 8\nt_end = 0.02\n[output]\nout = "{tmp_path}/o"\n')
    r = run_cli("run", str(f), "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["n_particles"] == 64 and out["leaked"] == 0
    assert (tmp_path / "o" / "tank2d.h5").is_file() and (tmp_path / "o" / "tank2d.png").is_file()
