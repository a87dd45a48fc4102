"""Blast problems of issue #6: Woodward-Colella between reflecting walls (1D), Sedov-Taylor."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest
from test_cli import run_cli

from jsph import integrate
from jsph.scenes import blast_waves as bw
from jsph.scenes import sedov


def test_h_max_caps_the_adaptive_smoothing_length():
    scene, p, _, _ = bw.build(bw.BlastWaves(n=100))
    thin = p._replace(rho=p.rho.at[3].set(1e-3))  # h would be 1000 spacings
    h = integrate.smoothing_length(scene, thin)
    assert float(h[3]) == pytest.approx(scene.h_max)
    assert float(h[4]) == pytest.approx(0.01)  # eta m / rho at rho = 1
    uncapped = integrate.smoothing_length(dataclasses.replace(scene, h_max=None), thin)
    assert float(uncapped[3]) == pytest.approx(10.0)


@pytest.mark.slow
def test_1d_ghost_walls_keep_a_gas_at_rest():
    """Reflecting walls in 1D: a uniform gas between them stays uniform and at rest."""
    cfg = bw.BlastWaves(n=100)
    scene, p, params, search = bw.build(cfg)
    p = p._replace(e=jnp.full(p.n, 2.5))
    res = integrate.run(scene, p, params, t_end=0.05, search=search)
    fr = res.frames[-1]
    assert res.leaked == 0
    assert np.max(np.abs(fr["v"])) < 1e-10
    assert np.ptp(fr["rho"]) < 1e-10 and fr["rho"][0] == pytest.approx(1.0, rel=1e-3)


@pytest.mark.slow
def test_blast_waves_start_and_the_walls_hold():
    """The first blast leaves the left wall, the walls hold every particle, rho and e stay
    positive, and the energy in the box is conserved (the walls do no work)."""
    cfg = bw.BlastWaves(n=200, t_end=0.004)
    res = bw.run(cfg, reference=None)
    fr = res["final"]
    assert res["leaked"] == 0 and res["min_rho"] > 0 and res["min_e"] > 0
    x = fr["x"][:, 0]
    assert np.all((x > 0) & (x < 1))
    assert fr["v"][:, 0].max() > 5  # the left blast moves right at ~ 20
    e_tot = np.sum(fr["m"] * (0.5 * fr["v"][:, 0] ** 2 + fr["e"]))
    e0 = np.sum(cfg.n**-1 * bw.initial_pressure((np.arange(cfg.n) + 0.5) / cfg.n) / 0.4)
    assert e_tot == pytest.approx(e0, rel=1e-3)


@pytest.mark.slow
def test_blast_waves_converge_to_the_reference():
    """At t = 0.038, L1 against the stored 3200-particle run falls from 200 to 400 particles.

    Measured (L1 rho, v, p, e): 200: .140, .229, 6.93, 8.09; 400: .0706, .111, 3.54, 3.82.
    """
    ref = bw.read_reference()
    l1 = [bw.run(bw.BlastWaves(n=n), reference=ref)["l1"] for n in (200, 400)]
    for k in bw.FIELDS:
        assert l1[1][k] < 0.8 * l1[0][k], (k, l1)
    assert l1[0]["rho"] < 0.5  # the density peak near x = 0.78 is about 6


def test_sedov_validation_names_the_problem():
    with pytest.raises(ValueError, match="h_cap must be in"):
        sedov.Sedov(h_cap=3.0).validate()
    with pytest.raises(ValueError, match="2D or 3D"):
        sedov.Sedov(dim=1).validate()
    with pytest.raises(ValueError, match="must stay inside"):
        sedov.Sedov(t_end=1.0).validate()


@pytest.mark.slow
def test_sedov_2d_shock_radius_and_energy():
    """2D, 32 particles across: the density peak within 8 % of the self-similar radius over
    the second half of the run; E conserved; the blast empties the centre."""
    res = sedov.run(sedov.Sedov(dim=2, n=32))
    assert res["radius_err_late"] < 0.08
    fr = res["final"]
    mob = fr["mobile"]
    e_tot = np.sum(fr["m"][mob] * (0.5 * np.sum(fr["v"][mob] ** 2, 1) + fr["e"][mob]))
    assert e_tot == pytest.approx(1.0 + 1e-5 / 0.4, rel=1e-6)
    assert res["min_rho"] < 0.2 and res["min_e"] > 0 and res["leaked"] == 0


@pytest.mark.parametrize(
    "command, args, message",
    [
        ("blast-waves", ["--n=10"], "need at least 50 particles, got n=10"),
        ("blast-waves", ["--t-end=0.01"], "the stored reference is at t = 0.038"),
        ("sedov", ["--dim=1"], "the Sedov blast here is 2D or 3D, got dim=1"),
        ("sedov", ["--h-cap=3"], "h_cap must be in [1, 2]"),
    ],
)
@pytest.mark.slow
def test_blast_cli_failures_are_one_line(command, args, message):
    r = run_cli(command, *args, "--quiet")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.strip().splitlines() if not ln.startswith("jsph: building")]
    assert len(lines) == 1 and message in lines[0]
