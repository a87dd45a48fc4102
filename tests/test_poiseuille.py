"""Pipe flow through a velocity inlet and a pressure outlet (``scenes.poiseuille``): the
no-slip wall's continuation of the fluid's velocity, the rates of the exact developed flow,
the developed inlet profile, and a short run on both neighbour searches."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from jsph import boundaries as bd
from jsph import integrate
from jsph import neighbours as nb
from jsph import openings as op
from jsph.boundaries import FLUID, SPARE
from jsph.scenes import poiseuille as ps

SMALL = ps.Poiseuille(n=8, length=2.0, inlet="parabolic", density="continuity")


def test_no_slip_fit_continues_a_parabola_through_the_wall():
    """The weighted least-squares fit v = a d + b d^2 (v = 0 on the wall) of the fluid in
    reach, continued to a wall particle's depth, is exact for a parabola whatever the
    weights; with one distance only it falls back to the line through 0."""
    rng = np.random.default_rng(0)
    d = rng.uniform(0.1, 2.5, 40)
    wgt = rng.uniform(0.0, 1.0, 40)
    a, b = np.array([0.0, 0.0, 1.7]), np.array([0.0, 0.0, -0.4])
    v = a * d[:, None] + b * d[:, None] ** 2
    fields = bd.no_slip_moments(jnp.asarray(d), jnp.asarray(v))
    means = tuple(jnp.sum(f * (wgt if f.ndim == 1 else wgt[:, None]), 0)[None] / wgt.sum()
                  for f in fields)  # fmt: skip
    depth = jnp.asarray([1.3])
    got = np.asarray(bd.no_slip_fit(means, depth))[0]
    np.testing.assert_allclose(got, -a * 1.3 + b * 1.3**2, rtol=1e-12, atol=1e-12)
    one = bd.no_slip_moments(jnp.asarray([0.5]), jnp.asarray([[0.0, 0.0, 0.9]]))
    got = np.asarray(bd.no_slip_fit(one, depth))[0]
    np.testing.assert_allclose(got, [0.0, 0.0, -0.9 * 1.3 / 0.5], rtol=1e-12)


def test_the_exact_developed_flow_is_nearly_in_balance():
    """In the exact developed flow the pressure gradient and the viscous force cancel: on
    each ring of the window the mean axial acceleration is a few per cent of either, the
    ring beside the wall included (Adami's v_w = -v left it 23 % short of the drag).  With
    the continuity density, whose initial density is the exact one (the summation's is the
    ring lattice's, a few tenths of a per cent off)."""
    scene, p, params, search = ps.build(SMALL)
    nbrs = integrate.allocate(scene, search, p)
    q, *_ = integrate.evaluate(scene, search, p, nbrs, params)
    x, dv, kind = np.asarray(q.x), np.asarray(q.dv), np.asarray(q.kind)
    w = (kind == FLUID) & (x[:, 2] > 0.6) & (x[:, 2] < 1.4)
    ring = np.round(np.hypot(x[w, 0], x[w, 1]) / SMALL.spacing - 0.5).astype(int)
    scale = SMALL.gradient / SMALL.rho0  # the pressure's (and the viscous) acceleration
    worst = max(abs(dv[w][ring == k, 2].mean()) for k in np.unique(ring)) / scale
    assert worst < 0.1, worst


def test_developed_inlet_profile():
    """An end with ``radius`` imposes 2 U (1 - r^2 / R^2) about its axis (0 beyond R)."""
    end = op.OpenEnd(axis=2, position=0.0, side=1, depth=0.3, velocity=(0.0, 0.0, 1.5),
                     radius=0.5)  # fmt: skip
    ends = op.Openings(ends=(end,), park=10.0, gap=1.0)
    x = jnp.asarray([[0.0, 0.0, -0.1], [0.3, 0.0, -0.1], [0.0, 0.6, -0.1]])
    zeros = jnp.zeros(3)
    _, v, _ = op.buffer_state(ends, jnp.zeros(3, int), x, zeros + 1, jnp.zeros((3, 3)), zeros,
                              None)  # fmt: skip
    np.testing.assert_allclose(v[:, 2], [3.0, 3.0 * (1 - 0.36), 0.0])
    with pytest.raises(ValueError, match="radius"):
        op.OpenEnd(axis=2, position=0.0, side=1, depth=0.3, radius=0.5)


def test_config_refuses_what_it_cannot_run():
    for bad, match in (
        (dict(n=9), "even"),
        (dict(delta=0.1), "continuity"),
        (dict(inlet="swirl"), "inlet"),
        (dict(length=1.0, window=(0.5, 3.0)), "window"),
        (dict(samples=5), "samples"),
    ):
        with pytest.raises(ValueError, match=match):
            ps.Poiseuille(**bad).validate()


@pytest.mark.slow
def test_short_run_on_both_searches():
    """A short run from the plug: water enters and leaves (the slots in use change by what
    came in less what went out, no particle crosses the wall), and jax-md's cell list,
    whose box the parked spare slots lie outside, gives the grid search's state."""
    cfg = ps.Poiseuille(n=6, length=1.5, window=(0.5, 1.0), t_end=0.04, frames=2, samples=4,
                        average=1.0)  # fmt: skip
    out = {}
    for search in ("grid", "jax-md"):
        scene, p, params, grid = ps.build(dataclasses.replace(cfg, search=search))
        res = integrate.run(scene, p, params, t_end=cfg.t_end * cfg.time_scale, search=grid,
                            keep_frames=False)  # fmt: skip
        out[search] = res
        start = int(np.sum(np.asarray(p.kind) != SPARE))
    g, j = out["grid"], out["jax-md"]
    assert g.spawned >= 25 and g.removed > 0 and g.crossed == 0
    # every slot is water, buffer or spare: what came in and went out accounts for the rest
    end = int(np.sum(np.asarray(g.particles.kind) != SPARE))
    assert end == start + g.spawned - g.removed
    assert (g.spawned, g.removed) == (j.spawned, j.removed)
    live = np.asarray(g.particles.kind) != SPARE
    np.testing.assert_allclose(np.asarray(j.particles.x)[live], np.asarray(g.particles.x)[live],
                               rtol=0, atol=1e-10)  # fmt: skip


def test_jax_md_lists_the_grid_pairs_with_spare_slots_outside_its_box():
    """The spare slots wait outside the search box: jax-md's cell list (``park_rows``) puts
    them at sites of their own and lists, within the kernel's reach, the grid search's
    pairs of every other particle (a spare slot lists none)."""
    cfg = ps.Poiseuille(n=6, length=1.5, window=(0.5, 1.0))
    out = {}
    for search in ("grid", "jax-md"):
        scene, p, _, s = ps.build(dataclasses.replace(cfg, search=search))
        nbrs = integrate.allocate(scene, search=s, p=p)
        assert not bool(nbrs.did_buffer_overflow)
        out[search] = nbrs
    x = np.asarray(p.x)
    reach = cfg.support
    grid = nb.pairs_of(out["grid"].idx, reach, x=x)
    cell = nb.pairs_of(out["jax-md"].idx, reach, x=x)
    spare = np.nonzero(np.asarray(p.kind) == SPARE)[0]
    assert len(spare) > 0 and grid == cell
    assert not any(a in set(spare.tolist()) for a, _ in cell)


def test_cli_refuses_a_window_outside_the_pipe(capsys):
    from jsph.cli import main

    assert main(["poiseuille", "--n", "6", "--length", "1.5", "--quiet"]) == 2
    assert "measured window" in capsys.readouterr().err


@pytest.mark.slow
def test_cli_json_and_outputs(tmp_path, capsys):
    """``jsph poiseuille`` runs a short pipe and writes its frames and figure."""
    import json

    from jsph.cli import main

    args = ["poiseuille", "--n", "6", "--t-end", "0.05", "--json", "--quiet", "--out",
            str(tmp_path)]  # fmt: skip
    assert main(args) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert res["spawned"] > 0 and res["crossed"] == 0 and res["samples_averaged"] > 0
    assert (tmp_path / "poiseuille.h5").exists() and (tmp_path / "poiseuille.png").exists()
