"""Periodic ends, the imposed pressure gradient and the stratified channel (issue #8)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from jsph import integrate, kernels
from jsph.boundaries import Plane, Walls, beyond, images, reflect_back
from jsph.eos import Cole
from jsph.scene import Scene
from jsph.scenes import channel
from jsph.scenes.common import ghost_box_search
from jsph.state import Params, Particles


def _periodic_walls(reach=0.3, cap=4):
    return Walls(
        surfaces=(Plane(0, 0.0, 1, period=1.0), Plane(0, 1.0, -1, period=1.0),
                  Plane(1, 0.0, 1), Plane(1, 1.0, -1)),
        ghost=True, ghost_capacity=cap, ghost_reach=reach,
    )  # fmt: skip


def test_periodic_images_are_shifted_copies_and_crossings_wrap():
    walls = _periodic_walls()
    x = jnp.array([[0.1, 0.5], [0.95, 0.5]])
    v = jnp.array([[1.0, 2.0], [3.0, 4.0]])
    slots = {combo: a for combo, a, _ in walls.slots()}
    src = jnp.full(walls.n_ghost, 2).at[slots[(0,)]].set(0).at[slots[(1,)]].set(1)
    gx, gv = images(walls, x, v, src)
    np.testing.assert_allclose(np.asarray(gx[slots[(0,)]]), [1.1, 0.5])  # near 0 -> +L
    np.testing.assert_allclose(np.asarray(gx[slots[(1,)]]), [-0.05, 0.5])  # near L -> -L
    np.testing.assert_allclose(np.asarray(gv[slots[(0,)]]), [1.0, 2.0])  # velocity kept
    out = jnp.array([[1.02, 0.5], [-0.01, 0.4], [0.5, -0.01]])
    rx, rv, count = reflect_back(walls, out, jnp.ones_like(out), jnp.ones(3, bool))
    np.testing.assert_allclose(np.asarray(rx), [[0.02, 0.5], [0.99, 0.4], [0.5, 0.01]])
    assert int(count) == 1  # only the wall reflection counts, not the wraps
    assert not bool(beyond(walls, jnp.array([[1.02, 0.5]]))[0])
    with pytest.raises(ValueError, match="a periodic end needs ghost=True"):
        Walls(surfaces=(Plane(0, 0.0, 1, period=1.0),), ghost=False)


@pytest.mark.slow
def test_uniform_flow_through_periodic_ends_stays_uniform():
    """Water moving at 1 m/s through a periodic box between free-slip plates for 0.3 s (the
    whole box crosses its own ends 0.3 times, every particle near the ends uses images):
    the velocity and the density stay uniform, and nothing leaks."""
    s, n = 0.05, 20
    g = (np.arange(n) + 0.5) * s
    x = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    kern = kernels.CubicSpline()
    h = 1.2 * s
    search, reach = ghost_box_search((1.0, 1.0), h, kern)
    walls = _periodic_walls(reach, len(x))
    scene = Scene(dim=2, kernel=kern, eos=Cole(rho0=1000.0, c0=20.0), density="continuity",
                  energy=False, walls=walls)  # fmt: skip
    p = Particles.create(x=jnp.asarray(x), v=jnp.tile(jnp.array([1.0, 0.0]), (len(x), 1)),
                         rho=1000.0, e=0.0, m=1000.0 * s * s, h=h)  # fmt: skip
    params = Params(alpha=jnp.asarray(0.1), beta=jnp.asarray(0.0))
    res = integrate.run(scene, p, params, t_end=0.3, search=search)
    fin = res.frames[-1]
    assert res.leaked == 0
    np.testing.assert_allclose(fin["v"], np.tile([1.0, 0.0], (len(x), 1)), atol=1e-8)
    np.testing.assert_allclose(fin["rho"], 1000.0, rtol=1e-9)
    assert fin["x"][:, 0].min() >= 0 and fin["x"][:, 0].max() < 1.0
    # the lattice moved 0.3 m: every particle is 0.3 (mod 1) from where it started
    shift = (fin["x"][:, 0] - x[:, 0]) % 1.0
    np.testing.assert_allclose(shift, 0.3, atol=1e-9)


def test_exact_two_layer_profile_satisfies_its_conditions():
    cfg = channel.Channel()
    d, eps = cfg.depth, 1e-7
    u = lambda y: float(channel.exact_profile(cfg, y))  # noqa: E731
    assert u(0.0) == 0 and abs(u(cfg.height)) < 1e-12
    assert u(d - eps) == pytest.approx(u(d + eps), abs=1e-6)
    s_low = cfg.mu_water * (u(d - eps) - u(d - 2 * eps)) / eps
    s_high = cfg.mu_steam * (u(d + 2 * eps) - u(d + eps)) / eps
    assert s_low == pytest.approx(s_high, rel=1e-4)
    # one fluid: plane Poiseuille, u_max = G H^2 / (8 mu)
    one = channel.Channel(mu_steam=cfg.mu_water)
    assert float(channel.exact_profile(one, 0.5)) == pytest.approx(80.0 / (8 * 100.0))


def test_scene_drive_needs_one_component_per_axis():
    with pytest.raises(ValueError, match="drive needs 2 components"):
        Scene(dim=2, drive=(1.0,))


@pytest.mark.slow
def test_stratified_channel_approaches_the_two_layer_solution():
    """Water under steam (1000:5, viscosities 100:10) driven by 80 Pa/m between no-slip
    plates, 10 particles across, to t = 6 s (about 6 of the water layer's viscous times):
    the flow rates are within 6 % of the exact two-layer Poiseuille ones (measured: water
    +0.1 %, steam +3.9 %; at 20 across +0.4 % and -1.8 %, and +1.4 %, -0.7 % at t = 12 s),
    the largest profile error is under 15 % of the peak speed, the phases stay apart,
    nothing leaks."""
    res = channel.run(channel.Channel(n=10, t_end=6.0, frames=4))
    assert res["leaked"] == 0 and res["interpenetrated"] == 0
    assert abs(res["q_steam"] / res["q_steam_exact"] - 1) < 0.06
    assert abs(res["q_water"] / res["q_water_exact"] - 1) < 0.06
    assert res["profile_error"] < 0.15
    # the correlation, for the measured flow rates, asks for more than the imposed gradient
    assert res["lockhart_martinelli"]["G_LM"] > res["drive"]


@pytest.mark.slow
def test_channel_cli_json(tmp_path):
    import json

    from test_cli import run_cli

    r = run_cli("channel", "--n=8", "--t-end=0.05", "--json", "--quiet", f"--out={tmp_path}")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    for key in ("n_particles", "leaked", "interpenetrated", "s_per_step", "lockhart_martinelli"):
        assert key in out
    assert out["leaked"] == 0 and (tmp_path / "channel.png").is_file()
    bad = run_cli("channel", "--n=4", "--quiet")
    assert bad.returncode == 2 and "need at least 8 particles across" in bad.stderr
