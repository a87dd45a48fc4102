"""jax-md's cell list as a scene's neighbour search: the same pairs, the same runs."""

import json

import jax.numpy as jnp
import numpy as np
import pytest

from jsph import boundaries as bd
from jsph import cli, integrate, native
from jsph import neighbours as nb
from jsph.scenes import box, kelvin_helmholtz, pipe_flow, pipe_shock_tube, tank

SLOW = pytest.mark.slow


def _support_pairs(idx, x, radius, rows):
    """The listed pairs (a, b), a < rows, inside the pair-mean support (R_a + R_b) / 2."""
    idx, x, radius = np.asarray(idx), np.asarray(x), np.asarray(radius)
    a = np.repeat(np.arange(rows), idx.shape[1])
    b = idx[:rows].reshape(-1)
    ok = b < len(x)
    a, b = a[ok], b[ok]
    near = np.linalg.norm(x[a] - x[b], axis=1) < 0.5 * (radius[a] + radius[b])
    return set(zip(a[near].tolist(), b[near].tolist(), strict=True))


def _lists(scene, search, p):
    """The list each search allocates for ``p`` and the points and radii it was built on."""
    h = integrate.smoothing_length(scene, p)
    radius = integrate.interaction_radius(scene, h)
    out = {}
    for kind in nb.SEARCHES:
        lst = integrate.allocate(scene, nb.choose(search, kind), p)
        x, r = p.x, radius
        if isinstance(lst, bd.GhostList):
            x, _ = bd.augment(scene.walls, p.x, p.v, lst.src)
            r = bd.extend(radius, lst.src)
        out[kind] = (lst, x, r)
    return out


@pytest.mark.parametrize(
    "make",
    [
        pytest.param(  # the ghost images' lists: the tank's run them in the fast suite
            lambda: box.build(dim=2, n=12, boundary="ghost"), id="box-2d-ghost", marks=SLOW
        ),
        pytest.param(lambda: box.build(dim=2, n=12, boundary="lj+dynamic"), id="box-2d-walls"),
        pytest.param(
            lambda: box.build(dim=3, n=6, boundary="ghost"), id="box-3d-ghost", marks=SLOW
        ),
        pytest.param(lambda: tank.build(tank.Tank(n=8, settle=0.0)), id="tank"),
        pytest.param(  # periodic ends' images beside free-slip plates' mirrors
            lambda: kelvin_helmholtz.build(kelvin_helmholtz.KelvinHelmholtz(n=16)),
            id="shear-layer",
            marks=SLOW,
        ),
        pytest.param(  # a pipe's mirror images, periodic ends' and both at once
            lambda: pipe_flow.build(pipe_flow.PipeFlow(n=8, length=0.5)), id="pipe-section"
        ),
        pytest.param(
            lambda: pipe_shock_tube.build(
                pipe_shock_tube.PipeShockTube(
                    boundary="ghost", n_fluid=1500, length=0.15, window=(-0.1, 0.1), native=False
                )
            ),
            id="pipe",
            marks=SLOW,
        ),
    ],
)
def test_jax_md_lists_the_grid_searchs_pairs(make):
    scene, p, _, search = make()
    lists = _lists(scene, search, p)
    sets = {}
    for kind, (lst, x, r) in lists.items():
        assert not bool(lst.did_buffer_overflow), kind
        sets[kind] = _support_pairs(lst.idx, x, r, p.n)
    assert sets["grid"] and sets["jax-md"] == sets["grid"]
    # empty image slots sit at sites of their own: no row lists one
    lst, x, _ = lists["jax-md"]
    if isinstance(lst, bd.GhostList):
        live = np.asarray(bd.live_points(p.x, lst.src))
        idx = np.asarray(lst.idx)
        listed = idx[idx < len(live)]
        assert live[listed].all()


@pytest.mark.slow
def test_a_run_on_jax_md_is_the_run_on_the_grid():
    scene, p, params, search = box.build(dim=2, n=8, boundary="ghost")
    p = p._replace(v=p.v + 0.3 * jnp.sin(3 * p.x[:, ::-1]) * p.mobile[:, None])  # pairs change
    runs = {k: integrate.run(scene, p, params, t_end=0.1, search=nb.choose(search, k))
            for k in nb.SEARCHES}  # fmt: skip
    assert runs["jax-md"].search == "jax-md" and runs["grid"].search == "grid"
    assert runs["jax-md"].rebuilds >= 1  # the list was rebuilt inside the scan
    a, b = runs["grid"].particles, runs["jax-md"].particles
    for field in ("x", "v", "rho", "e"):
        np.testing.assert_allclose(getattr(b, field), getattr(a, field), rtol=1e-10, atol=1e-12)


def test_jax_md_refuses_a_point_outside_its_box_and_flags_one_that_leaves():
    search = nb.CellNeighbours(lo=(0.0, 0.0), hi=(1.0, 1.0), r_cutoff=0.1, skin=0.02)
    x = jnp.asarray(np.random.default_rng(1).uniform(0.1, 0.9, (200, 2)))
    with pytest.raises(ValueError, match="point 3 at .* outside the jax-md search box"):
        search.allocate(x.at[3].set(jnp.asarray([1.5, 0.5])))
    lst = search.allocate(x)
    assert not bool(lst.did_buffer_overflow)
    moved = search.update(x.at[7].set(jnp.asarray([-0.2, 0.5])), lst)
    assert bool(moved.did_buffer_overflow)  # jax-md's cells wrap: its pairs would be lost
    # an empty slot (live False) may lie anywhere
    parked = search.allocate(x.at[199].set(1e3), rows=150, live=jnp.arange(200) < 199)
    assert not bool(parked.did_buffer_overflow)


def test_choose_names_the_search_and_refuses_1d():
    grid = nb.GridNeighbours(lo=(0.0, 0.0), hi=(1.0, 1.0), r_cutoff=0.1)
    assert nb.choose(grid, "grid") is grid
    assert isinstance(nb.choose(grid, "jax-md"), nb.CellNeighbours)
    with pytest.raises(ValueError, match="search must be one of grid, jax-md"):
        nb.choose(grid, "cells")
    with pytest.raises(ValueError, match="no 1D cell lists"):
        nb.choose(nb.GridNeighbours(lo=(0.0,), hi=(1.0,), r_cutoff=0.1), "jax-md")
    with pytest.raises(ValueError, match="search must be one of"):
        tank.Tank(search="cells").validate()


def test_cli_search_jax_md_reports_it_and_matches_the_grid(capsys):
    out = {}
    for kind in nb.SEARCHES:
        argv = ["hydrostatic", "--n", "8", "--t-end", "0.05", "--settle", "0"]
        assert cli.main([*argv, "--search", kind, "--json", "--quiet"]) == 0
        out[kind] = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    grid = "grid (compiled)" if native.auto() else "grid"  # auto: the compiled grid search
    assert out["jax-md"]["search"] == "jax-md" and out["grid"]["search"] == grid
    assert out["jax-md"]["steps"] == out["grid"]["steps"]
    assert abs(out["jax-md"]["pressure_error"] - out["grid"]["pressure_error"]) < 1e-10
