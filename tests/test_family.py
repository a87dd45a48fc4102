"""Calibration over a family of problems, and gradients through CFL rollouts."""

import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_cli import run_cli

from jsph import calibrate as cal
from jsph import family
from jsph.scenes import sedov
from jsph.scenes import shock_tube as st


@pytest.fixture(scope="module")
def short_cfl():
    """The default scheme (CFL steps) on the Liu & Liu tube at half the particles, to 0.05."""
    return cal.prepare(st.DEFAULT.replace(n_left=160, n_right=40, t_end=0.05))


def _ab(r, ab):
    return r.base._replace(alpha=ab[0], beta=ab[1])


@pytest.mark.slow
def test_frozen_time_steps_are_the_replayed_schedule(short_cfl):
    """With dt_grad="frozen" the loss is the CFL run's and its gradient is that of the same
    rollout with the forward run's time steps replayed as constants; "through" differs."""
    r = short_cfl
    ab = jnp.array([1.0, 1.0])
    _, value_and_grad, schedule_at, _ = cal._loss_fns(r, cal.NAMES)  # grad_check's, below
    schedule = schedule_at(ab)
    assert int(jnp.sum(schedule > 0)) > 10 and float(jnp.min(schedule)) > 0  # CFL, not fixed
    frozen = value_and_grad(ab)
    replay = jax.jit(jax.value_and_grad(lambda ab: r.loss_on(_ab(r, ab), schedule)))(ab)
    np.testing.assert_allclose(frozen[0], replay[0], rtol=1e-13)  # two programs: round-off
    np.testing.assert_allclose(frozen[1], replay[1], rtol=1e-12)
    through = r.replace(dt_grad="through")
    g = jax.jit(jax.grad(lambda ab: through.loss(_ab(through, ab))))(ab)
    assert float(jnp.max(jnp.abs(g - frozen[1]))) > 1e-3 * float(jnp.linalg.norm(g))


@pytest.mark.slow
def test_cfl_gradient_matches_differences_with_the_schedule_held(short_cfl):
    g = cal.grad_check(short_cfl, [(1.0, 1.0), (0.6, 1.4)], eps=1e-6)
    assert g["dt_grad"] == "schedule held fixed"
    assert g["max_rel_err"] <= 1e-5, g


def test_rollout_refuses_an_unknown_time_step_derivative():
    with pytest.raises(ValueError, match="dt_grad must be one of"):
        cal.Rollout(None, None, None, None, None, None, 1, 1, dt_grad="smooth")


def test_the_family_loss_is_one_at_the_start_and_the_max_follows_the_worst():
    def combine(rel, aggregate, tau=0.02):
        fam = family.Family(names=(), rollouts=(), loss0=(), aggregate=aggregate,
                            temperature=tau)  # fmt: skip
        return float(fam.combine(jnp.asarray(rel)))

    assert combine([1.0, 1.0, 1.0], "max") == pytest.approx(1.0, rel=1e-14)
    assert combine([0.8, 1.2], "mean") == pytest.approx(1.0)
    # tau (log sum exp(r / tau) - log K) -> max r - tau log K as tau -> 0
    assert combine([0.8, 1.2], "max", 1e-3) == pytest.approx(1.2 - 1e-3 * np.log(2), rel=1e-9)
    assert combine([0.8, 1.2], "mean") < combine([0.8, 1.2], "max") < 1.2
    with pytest.raises(ValueError, match="aggregate must be one of"):
        combine([1.0], "median")


def test_family_refuses_bad_problems_before_compiling():
    with pytest.raises(ValueError, match="held-out"):
        family.prepare_family(train=("liu", "toro4"))
    with pytest.raises(ValueError, match="unknown training problem"):
        family.prepare_family(train=("sod",))
    with pytest.raises(ValueError, match="calibrate --wall"):
        family.prepare_family(train=("wall",))


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--problem", "toro1"], "drop --problem"),
        (["--heldout", "toro9"], "unknown held-out problem 'toro9'"),
        (["--starts", "1,1,2"], "alpha,beta pairs"),
        (["--size", "0"], "--size must be > 0"),
    ],
)
def test_cli_family_refuses_bad_options(argv, message):
    r = run_cli("calibrate", "--family", "--quiet", *argv)
    assert r.returncode != 0 and message in r.stderr, r.stderr


def test_sedov_refuses_negative_viscosity():
    with pytest.raises(ValueError, match="beta must be >= 0"):
        sedov.Sedov(beta=-1.0).validate()


@pytest.mark.slow
def test_cli_calibrate_family_json(tmp_path):
    """A small family fit (one training problem at a tenth of the book's particles, one
    held-out problem) through the CLI, with every key of the summary it documents."""
    r = subprocess.run(
        [sys.executable, "-m", "jsph", "calibrate", "--family", "--train", "liu",
         "--heldout", "contact", "--size", "0.1", "--iterations", "1", "--starts", "1,1,0.6,1.6",
         "--quiet", "--json", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    for key in ("params_initial", "params_final", "loss_initial", "loss_final", "train",
                "heldout", "grad_check", "starts", "same_minimum", "success"):  # fmt: skip
        assert key in s, key
    assert s["params_initial"] == {"alpha": 1.0, "beta": 1.0}
    assert s["loss_initial"] == pytest.approx(1.0, rel=1e-9)  # each loss relative to its own
    assert s["loss_final"] < s["loss_initial"]
    assert set(s["train"]) == {"liu"} and set(s["heldout"]) == {"contact"}
    for row in [*s["train"].values(), *s["heldout"].values()]:
        assert set(row["before"]) == set(row["after"]) == {"rho", "v", "p", "e"}
        ratio = np.mean([row["after"][k] / row["before"][k] for k in row["before"]])
        assert row["ratio"] == pytest.approx(ratio)
    assert [f["params_initial"] for f in s["starts"]] == [
        {"alpha": 1.0, "beta": 1.0},
        {"alpha": 0.6, "beta": 1.6},
    ]
    assert s["grad_check"]["max_rel_err"] <= 1e-5
    assert (tmp_path / "family_calibration.png").exists()
    assert json.loads((tmp_path / "family_calibration.json").read_text())["train"] == s["train"]
