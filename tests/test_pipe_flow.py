"""Stratified two-phase pipe flow: the exact two-layer solution, the Taitel-Dukler balance and
the periodic 3D pipe section (``jsph pipe-flow``)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from jsph import stratified as st
from jsph.scenes import pipe_flow as pf

R = 0.5


def test_segment_geometry_and_its_inverse():
    half = st.segment(R, R)
    assert half.holdup == pytest.approx(0.5, abs=1e-14)
    assert half.s_i == pytest.approx(2 * R) and half.s_l == pytest.approx(math.pi * R)
    for holdup in (0.1, 0.37, 0.9):
        assert st.segment(R, st.depth_for_holdup(R, holdup)).holdup == pytest.approx(holdup)
    with pytest.raises(ValueError, match="depth"):
        st.segment(R, 1.2)


def test_one_fluid_is_hagen_poiseuille():
    f = st.two_layer(R, 0.3, 2.0, 2.0, gradient=3.0, cells=120)
    exact = math.pi * R**4 * 3.0 / (8 * 2.0)
    assert (f.q_l + f.q_g) / exact - 1 == pytest.approx(0, abs=1e-4)
    assert f.velocity(0.0, 0.0) == pytest.approx(3.0 * R**2 / (4 * 2.0), rel=1e-3)
    assert f.velocity(0.0, 0.6) == 0.0  # beyond the wall


def test_a_stiff_upper_layer_is_the_semicircular_duct():
    # the gas 1e6 times as viscous stands still: the liquid flows in a semicircular duct, whose
    # Poiseuille number (Fanning f times Re on the hydraulic diameter) is 15.767 (Shah & London)
    coarse, fine = (st.two_layer(R, R, 1.0, 1e6, 1.0, cells) for cells in (80, 160))
    area, dh = math.pi * R**2 / 2, 4 * (math.pi * R**2 / 2) / (math.pi * R + 2 * R)
    f_re = [dh**2 / (2 * f.q_l / area) for f in (coarse, fine)]
    assert abs(f_re[1] / 15.767 - 1) < 5e-4
    assert abs(f_re[1] / 15.767 - 1) < 0.5 * abs(f_re[0] / 15.767 - 1)  # converging


def test_flow_rates_give_back_the_depth_and_gradient():
    f = st.two_layer(R, 0.35, 100.0, 10.0, gradient=80.0, cells=120)
    back = st.for_flow_rates(R, f.q_l, f.q_g, 100.0, 10.0, cells=120)
    assert back.depth == pytest.approx(0.35, abs=1e-5)
    assert back.gradient == pytest.approx(80.0, rel=1e-4)
    with pytest.raises(ValueError, match="positive"):
        st.for_flow_rates(R, 0.0, 1.0, 1.0, 1.0)


def test_taitel_dukler_balances_both_layers():
    out = st.taitel_dukler(R, 0.013, 0.056, 100.0, 10.0)
    s = st.segment(R, out["depth"])
    u_l, u_g = 0.013 / s.a_l, 0.056 / s.a_g
    d_l, d_g = 4 * s.a_l / s.s_l, 4 * s.a_g / (s.s_g + s.s_i)
    tau_i = 8 * 10.0 * (u_g - u_l) / d_g
    liquid = (8 * 100.0 * u_l / d_l * s.s_l - tau_i * s.s_i) / s.a_l
    gas = (8 * 10.0 * u_g / d_g * s.s_g + tau_i * s.s_i) / s.a_g
    assert liquid == pytest.approx(out["gradient"], rel=1e-9)  # the same -dp/dz in each layer
    assert gas == pytest.approx(out["gradient"], rel=1e-9)
    assert out["holdup"] == pytest.approx(s.holdup)


@pytest.mark.parametrize(
    "change, match",
    [({"n": 9}, "even"), ({"holdup": 0.99}, "holdup"), ({"rho_steam": 2000.0}, "lighter"),
     ({"length": 0.05}, "reach"), ({"search": "kd"}, "search"), ({"drive": 0.0}, "drive")],
)  # fmt: skip
def test_bad_configurations_are_refused(change, match):
    with pytest.raises(ValueError, match=match):
        pf.PipeFlow(**change).validate()


def test_the_section_has_periodic_images_and_starts_hydrostatic():
    cfg = pf.PipeFlow(n=8, length=0.5)
    scene, p, _, _ = pf.build(cfg)
    types = scene.walls.image_types
    assert types == ((0,), (1,), (2,), (0, 1), (0, 2))  # pipe, both ends, pipe x each end
    x, rho, phase = np.asarray(p.x), np.asarray(p.rho), np.asarray(p.phase)
    pres = np.asarray(scene.eos.bind(p.phase).pressure(p.rho, p.e))
    level = cfg.depth - R
    water = phase == pf.WATER
    assert np.all(x[water, 1] < level) and np.all(x[~water, 1] >= level)
    # hydrostatic: dp/dy = -rho g in each phase, p = p_b at the top
    for k, rho_k in ((pf.WATER, cfg.rho_water), (pf.STEAM, cfg.rho_steam)):
        sel = phase == k
        slope = np.polyfit(x[sel, 1], pres[sel], 1)[0]
        assert slope == pytest.approx(-rho_k * cfg.g, rel=1e-6)
    assert rho[water].min() > 0.99 * cfg.rho_water


def test_cli_writes_the_files(tmp_path, capsys):
    """``jsph pipe-flow`` on a coarse, short section: the table, JSON, HDF5 and figure."""
    from jsph import cli

    code = cli.main(["pipe-flow", "--n", "8", "--t-end", "0.02", "--json", "--quiet", "--out",
                     str(tmp_path)])  # fmt: skip
    assert code == 0
    out = capsys.readouterr().out
    assert "| Taitel-Dukler, laminar |" in out
    res = json.loads(out.strip().splitlines()[-1])
    assert res["holdup"] == pytest.approx(0.46, abs=0.01)  # the rings' share below the level
    assert res["steps"] > 0 and res["q_water"] > 0 and res["q_steam"] > 0
    assert {"holdup", "gradient", "holdup_error"} <= set(res["taitel_dukler"])
    assert (tmp_path / "pipe_flow.h5").exists() and (tmp_path / "pipe_flow.png").exists()


@pytest.mark.slow
def test_coarse_section_develops_the_two_layer_flow():
    """The default section at 8 across (4 rows of each phase) to t = 3 s, the last fifth
    averaged: the flow rates near the exact two-layer flow at the fill's holdup (measured
    water +3.9 %, steam +13.2 %: the steam converges from above, +6.0 % at 12 across and
    +3.1 % at 16, ``docs/pipe-flow.md``), the exact solution fed the measured flow rates
    gives back the holdup within 4 % and the gradient within 10 % (measured -2.8 %, +8.1 %),
    no particle crossed the wall or into the other phase, the water's density holds."""
    from test_cli import run_optimised

    res = run_optimised("pipe-flow", "--n", "8")  # optimised code: the run is run-bound
    assert res["config"] == dataclasses.asdict(pf.PipeFlow(n=8))
    assert abs(res["q_water_error"]) < 0.06, res["q_water_error"]
    assert abs(res["q_steam_error"]) < 0.16, res["q_steam_error"]
    back = res["exact_for_flow_rates"]
    assert abs(back["holdup_error"]) < 0.04 and abs(back["gradient_error"]) < 0.10, back
    assert res["crossed"] == 0 and res["interpenetrated"] == 0
    assert abs(res["density_drift_water"]) < 1e-3
