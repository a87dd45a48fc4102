import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jsph import calibrate as cal
from jsph.scenes import shock_tube as st


@pytest.fixture(scope="module")
def book():
    return cal.prepare(st.BOOK)


@pytest.mark.slow
def test_rollout_matches_the_host_driver(book):
    """The differentiable scan gives the run that `jsph shock-tube --book` gives."""
    p, c = jax.jit(book.final)(book.base)
    assert int(c.steps) == 40 and float(c.particles.t) == pytest.approx(0.2)
    ref = st.run(st.BOOK)
    l1 = {k: float(v) for k, v in jax.jit(book.l1)(book.base).items()}
    assert l1 == pytest.approx(ref["l1"], rel=1e-10)
    np.testing.assert_allclose(p.x, ref["final"]["x"], rtol=1e-12)


@pytest.mark.slow
def test_gradient_matches_central_differences(book):
    g = cal.grad_check(book, [(1.0, 1.0), (0.6, 1.4), (0.8, 0.6)], eps=1e-6)
    assert g["max_rel_err"] <= 1e-5, g
    for row in g["points"]:
        assert np.all(np.isfinite(row["grad"])) and np.linalg.norm(row["grad"]) > 0


@pytest.mark.slow
def test_gradient_finite_with_cfl_steps():
    """The default scheme's CFL step depends on alpha, beta; the gradient still exists."""
    r = cal.prepare(st.DEFAULT.replace(t_end=0.02))
    g = cal.grad_check(r, [(1.0, 1.0)], eps=1e-6)
    assert np.all(np.isfinite(g["points"][0]["grad"])) and g["max_rel_err"] <= 1e-5


@pytest.mark.slow
def test_fit_lowers_the_loss_and_keeps_params_positive(book):
    # a large step from a small start: a plain parametrisation would go negative
    res = cal.fit(book, alpha=0.05, beta=0.05, iterations=8, optimizer="adam", learning_rate=0.5)
    hist = res["history"]
    assert res["loss"] < hist[0]["loss"]
    assert all(h["alpha"] >= 0 and h["beta"] >= 0 for h in hist)


@pytest.mark.slow
def test_lbfgs_fit_reports_the_loss_at_its_final_parameters(book):
    """The final loss and gradient come from L-BFGS's state (no extra compile): they are
    those of a fresh evaluation at the parameters the fit returns."""
    res = cal.fit(book, alpha=1.0, beta=1.0, iterations=2)
    p = res["params"]
    loss = jax.jit(book.loss)(book.base._replace(alpha=p["alpha"], beta=p["beta"]))
    assert res["loss"] == pytest.approx(float(loss), rel=1e-9)
    assert res["loss"] < res["history"][0]["loss"] and res["grad_norm"] > 0


@pytest.mark.slow
def test_the_fits_first_gradient_is_the_gradient_at_its_start(book):
    """``fit``'s ``grad_start`` (d loss / d parameter, through the softplus) is the gradient
    of the loss at the start, so the wall calibration checks it against central differences
    instead of compiling the gradient a second time (both compiles are this file's)."""
    res = cal.fit(book, alpha=0.6, beta=1.4, iterations=1)
    g = cal.grad_check(book, [(0.6, 1.4)], eps=1e-6)["points"][0]
    np.testing.assert_allclose(res["grad_start"], g["grad"], rtol=1e-9)
    given = cal.grad_check(book, [(0.6, 1.4)], eps=1e-6, grads=[res["grad_start"]])
    assert given["max_rel_err"] <= 1e-5
    with pytest.raises(ValueError, match="1 gradients for 2 points"):
        cal.grad_check(book, [(0.6, 1.4), (1.0, 1.0)], grads=[res["grad_start"]])


def test_softplus_round_trip():
    th = cal.from_params(0.37, 2.5)
    p = cal.to_params(th, st.build(st.BOOK)[2])
    assert float(p.alpha) == pytest.approx(0.37) and float(p.beta) == pytest.approx(2.5)


@pytest.mark.slow
def test_sweep_vmap_equals_single_runs(book):
    sw = cal.sweep(book, [0.5, 1.0], [0.5, 1.0])
    assert sw["rho"].shape == (2, 2) and not sw["diverged"].any()
    single = jax.jit(book.l1)(book.base._replace(alpha=jnp.asarray(1.0), beta=jnp.asarray(0.5)))
    # row = beta index, column = alpha index
    assert sw["rho"][0, 1] == pytest.approx(float(single["rho"]), rel=1e-10)


def test_fit_rejects_non_positive_start(book):
    with pytest.raises(ValueError, match="alpha > 0"):
        cal.fit(book, alpha=0.0, beta=1.0, iterations=1)


@pytest.mark.slow
def test_cli_calibrate_json(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "jsph",
            "calibrate",
            "--book",
            "--iterations",
            "3",
            "--quiet",
            "--json",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    for key in (
        "params_initial",
        "params_final",
        "loss_initial",
        "loss_final",
        "l1_initial",
        "l1_final",
        "grad_check",
        "heldout",
        "wall_s",
    ):
        assert key in s, key
    assert set(s["params_final"]) >= {"alpha", "beta"}
    assert set(s["grad_check"]) >= {"max_rel_err", "eps", "points"}
    assert len(s["heldout"]) >= 4
    assert {"problem", "l1_default", "l1_calibrated"} <= set(s["heldout"][0])
    assert s["loss_final"] < s["loss_initial"]
    assert (tmp_path / "calibration_loss.png").exists()
    assert (tmp_path / "calibration_profiles.png").exists()


WALL_FIT_KEYS = ("params_initial", "params_final", "loss_initial", "loss_final", "l1_initial",
                 "l1_final", "grad_check", "starts", "same_minimum", "d_spread")  # fmt: skip


def _wall_fit_summary(r: subprocess.CompletedProcess) -> dict:
    """The --json summary of a wall calibration that ran, with every key it must have."""
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    for key in WALL_FIT_KEYS:
        assert key in s, key
    return s


@pytest.mark.slow
def test_cli_calibrate_wall_json(tmp_path):
    """D of the LJ wall fitted against the exact reflected shock, from two starts (a small
    tube: 67 particles to t = 0.05, the window the 0.03 behind the wall)."""
    r = subprocess.run(
        [sys.executable, "-m", "jsph", "calibrate", "--wall", "--n-left", "67", "--t-end",
         "0.05", "--window=-0.03,0", "--iterations", "2", "--scan", "0", "--quiet", "--json",
         "--out",
         str(tmp_path)],
        capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    s = _wall_fit_summary(r)
    assert [row["params_initial"]["wall_d"] for row in s["starts"]] == list(cal.WALL_STARTS)
    for row in s["starts"]:
        assert row["loss_final"] < row["loss_initial"]
        assert set(row["l1_final"]) == {"rho", "v", "p", "e"}
    assert s["grad_check"]["max_rel_err"] <= 1e-5 and len(s["grad_check"]["points"]) == 2
    assert "scan" not in s  # --scan 0 (notebook 04 scans)
    assert (tmp_path / "wall_calibration.png").exists()


def test_wall_calibration_refuses_a_wall_without_d():
    with pytest.raises(ValueError, match="wall='lj'"):
        cal.calibrate_wall(st.problem("wall", wall="dynamic"))
    with pytest.raises(ValueError, match="D > 0"):
        cal.calibrate_wall(starts=(0.0, 1.0))


@pytest.mark.slow
def test_cli_calibrate_pipe_wall_json(tmp_path):
    """D of the LJ wall fitted in the pipe, its core against the exact 1D solution (a small
    pipe: 2 000 particles aimed at, to t = 0.003), from two starts, the gradient checked."""
    r = subprocess.run(
        [sys.executable, "-m", "jsph", "calibrate", "--wall", "--pipe", "--pipe-scale",
         "0.04", "--t-end", "0.003", "--starts", "0.5,4", "--iterations", "2", "--scan",
         "3", "--quiet", "--json", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    s = _wall_fit_summary(r)
    assert s["problem"]["boundary"] == "lj" and s["problem"]["t_end"] == 0.003
    assert [row["params_initial"]["wall_d"] for row in s["starts"]] == [0.5, 4.0]
    assert any(row["loss_final"] < row["loss_initial"] for row in s["starts"])
    for row in s["starts"]:
        assert all(np.isfinite(v) for v in row["l1_final"].values())
    g = s["grad_check"]
    assert g["max_rel_err"] <= 1e-5 and len(g["points"]) == 2
    assert g["dt_grad"] == "through the time step"
    assert len(s["scan"]["loss"]) == 3 and all(np.isfinite(s["scan"]["loss"]))
    assert (tmp_path / "pipe_wall_calibration.png").exists()


def test_pipe_wall_calibration_refuses_a_wall_without_d():
    with pytest.raises(ValueError, match="boundary='lj'"):
        cal.calibrate_pipe_wall(cal.pipe_wall_problem(boundary="adami"))
    with pytest.raises(ValueError, match="D > 0"):
        cal.calibrate_pipe_wall(starts=(0.0, 1.0))


@pytest.mark.slow
def test_wall_strength_gradient_matches_finite_differences_and_fit_improves():
    wr = cal.prepare_walls(n=10, t_end=0.05, wall_d=0.3)
    chk = cal.wall_grad_check(wr, 0.3, eps=1e-6)
    assert np.isfinite(chk["grad"]) and chk["grad"] != 0.0
    assert chk["rel_err"] <= 1e-4
    fit = cal.fit_wall_strength(wr, 0.3, iterations=3, lr=0.3)
    assert fit["best"]["loss"] < fit["before"]["loss"]
