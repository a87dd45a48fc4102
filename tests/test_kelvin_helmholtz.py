"""The Kelvin-Helmholtz shear layer (``scenes.kelvin_helmholtz``): the linear-theory solver
against published and closed-form growth rates, the seeded mode, the refusals, and a short
run whose measured growth follows the theory."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from jsph import cli
from jsph.scenes import kelvin_helmholtz as kh


def test_linear_mode_matches_michalke():
    """One fluid, U = tanh(y) (dU = 2, d = 1), plates far away (y = +-15): the most unstable
    wave of Michalke (1964), k d = 0.4446, grows at 0.1897 dU / (2 d)."""
    k = 0.4446
    cfg = kh.KelvinHelmholtz(rho_heavy=1.0, rho_light=1.0, shear=2.0, thickness=1.0,
                             height=30.0, depth=15.0, length=2 * np.pi / k)  # fmt: skip
    mode = kh.linear_mode(cfg, nodes=400)
    assert mode["growth"] == pytest.approx(0.1897, rel=2e-3)
    assert mode["u0"] == pytest.approx(0.0, abs=1e-9)  # symmetric: the wave stands still


def test_linear_mode_tends_to_the_vortex_sheet():
    """As the shear layer thins, its growth tends to the vortex sheet's closed form (eq. KH),
    with a density jump and gravity: the gap closes as k d (halving d halves it, so the
    Richardson extrapolation 2 s(d / 2) - s(d) lands on the sheet to 1 %)."""
    cfg = kh.KelvinHelmholtz(rho_heavy=2.0, rho_light=1.0, g=2.0)
    sheet = kh.vortex_sheet(cfg)["growth"]
    thick = kh.linear_mode(dataclasses.replace(cfg, thickness=0.016), nodes=400)["growth"]
    thin = kh.linear_mode(dataclasses.replace(cfg, thickness=0.008), nodes=400)["growth"]
    assert thick < thin < sheet
    assert 2 * thin - thick == pytest.approx(sheet, rel=0.01)


def test_the_vortex_sheet_criterion():
    """Eq. (KH): at the critical velocity jump the wave neither grows nor oscillates; below
    it the wave is stable.  Without gravity or tension, 1:1 with deep layers, s = k dU / 2."""
    cfg = kh.KelvinHelmholtz(rho_heavy=2.0, rho_light=1.0, g=3.0, sigma=0.01)
    crit = kh.vortex_sheet(cfg)["shear_critical"]
    assert kh.vortex_sheet(dataclasses.replace(cfg, shear=crit))["s2"] == pytest.approx(0, abs=1e-9)
    below = kh.vortex_sheet(dataclasses.replace(cfg, shear=0.9 * crit))
    assert below["growth"] == 0 and below["omega"] > 0
    deep = kh.KelvinHelmholtz(rho_heavy=1.0, rho_light=1.0, height=8.0, depth=4.0, n=64)
    assert kh.vortex_sheet(deep)["growth"] == pytest.approx(np.pi, rel=1e-6)


def test_the_seeded_mode_is_the_interface_wave():
    """The displaced lattice's measured amplitude |eta_k| is the seeded A0, its volume is
    kept, and each layer moves with its side of the profile."""
    cfg = kh.KelvinHelmholtz(n=32)
    scene, p, params, _ = kh.build(cfg)
    fr = {k: np.asarray(getattr(p, k)) for k in ("x", "v", "m", "rho", "phase")}
    a = kh.interface_mode(cfg, fr)
    assert abs(a) == pytest.approx(cfg.amplitude / cfg.k, rel=0.02)
    heavy = fr["phase"] == kh.HEAVY
    volume = np.sum(fr["m"][heavy] / fr["rho"][heavy])
    assert volume == pytest.approx(cfg.depth * cfg.length, rel=1e-3)
    mode = kh.linear_mode(cfg)
    far = np.abs(fr["x"][:, 1] - cfg.depth) > 0.4
    want = mode["u0"] + np.where(heavy, -0.5, 0.5) * cfg.shear
    np.testing.assert_allclose(fr["v"][far, 0], want[far], atol=0.02)


@pytest.mark.parametrize(
    "change, message",
    [
        (dict(rho_heavy=0.5), "must be the heavier"),
        (dict(mode=0), "mode must be a positive integer"),
        (dict(length=1.01), "whole number of spacings"),
        (dict(depth=0.51), "whole number"),
        (dict(amplitude=0.5), "must be small"),
        (dict(thickness=0.0), "thickness must be positive"),
        (dict(g=-1.0), "g must be >= 0"),
        (dict(search="kd-tree"), "search"),
    ],
)
def test_refusals(change, message):
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(kh.KelvinHelmholtz(), **change).validate()


def test_a_stable_layer_needs_an_end_time():
    cfg = kh.KelvinHelmholtz(g=50.0, thickness=0.2)
    assert kh.linear_mode(cfg)["growth"] < 1e-6
    with pytest.raises(ValueError, match="give t_end"):
        cfg.end_time(kh.linear_mode(cfg)["growth"])


@pytest.mark.slow
def test_short_run_grows_exponentially_near_the_theory_rate(tmp_path):
    """A layer of d = 4 spacings (32 across a channel half as high, 2:1), 1.5 e-foldings
    (the default's 2 cost the suite a minute more): one exponential (the two halves' slopes
    within 25 % of each other), within 35 % of the layer's linear theory (measured -25 % to
    two e-foldings, as at 64 across the default channel, whose d is also 4 spacings;
    ``docs/water.md``); the wave stays put (it drifts at under 0.05 dU)."""
    cfg = kh.KelvinHelmholtz(n=32, height=0.5, depth=0.25, efolds=1.5)
    toml = tmp_path / "layer.toml"
    toml.write_text(
        'scene = "kelvin-helmholtz"\nn = 32\nheight = 0.5\ndepth = 0.25\nefolds = 1.5\n'
    )
    from test_cli import run_optimised

    res = run_optimised("run", str(toml))  # optimised code: the run is run-bound
    assert res["config"]["efolds"] == cfg.efolds and res["config"]["n"] == cfg.n
    fit = res["fit"]
    assert abs(res["growth_error"]) < 0.35, fit
    assert fit["halves"][1] == pytest.approx(fit["halves"][0], rel=0.25), fit
    assert abs(res["phase_speed"]) < 0.05 * cfg.shear


def test_cli_writes_the_files(tmp_path, capsys):
    """``jsph kelvin-helmholtz`` on a small, short layer: the JSON, HDF5 and figure."""
    code = cli.main(["kelvin-helmholtz", "--n", "32", "--t-end", "0.05", "--json", "--quiet",
                     "--out", str(tmp_path)])  # fmt: skip
    assert code == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert res["amplitude_0"] == pytest.approx(res["amplitude_0_seeded"], rel=0.02)
    assert res["theory"]["growth"] > 0 and res["t_end"] == 0.05
    assert (tmp_path / "kelvin_helmholtz.h5").exists()
    assert (tmp_path / "kelvin_helmholtz.png").exists()
