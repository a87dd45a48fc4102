"""Failure that is clear, never silent; nothing lost (issue #6)."""

from __future__ import annotations

import dataclasses
import os
import re
import signal
import subprocess
import sys
import time

import jax.numpy as jnp
import numpy as np
import pytest
from test_cli import run_cli

from jsph import integrate, io
from jsph.boundaries import Plane, Walls
from jsph.eos import IdealGas
from jsph.scenes import box
from jsph.scenes import shock_tube as st
from jsph.state import Particles


@dataclasses.dataclass(frozen=True)
class Fragile(IdealGas):
    """An ideal gas whose pressure is NaN for 2.0 < e < 2.4: the rarefaction of the Liu &
    Liu problem (e from 2.5 down) enters that band a few steps in."""

    def pressure(self, rho, e):
        return jnp.where((e > 2.0) & (e < 2.4), jnp.nan, super().pressure(rho, e))


def test_non_finite_field_names_field_particle_step_and_time_and_keeps_frames(tmp_path):
    scene, p, params = st.build(st.BOOK)
    scene = dataclasses.replace(scene, eos=Fragile(1.4))
    writer = io.FrameWriter(tmp_path / "f.h5")
    with pytest.raises(integrate.SimulationError) as info:
        integrate.run(scene, p, params, t_end=0.2, chunk=5, on_frame=writer.append)
    msg = str(info.value)
    m = re.fullmatch(
        r"non-finite (\w+) at particle (\d+) \(fluid\) in step (\d+), the step from "
        r"t=([0-9.e-]+); the frames before it were kept\. .*",
        msg,
    )
    assert m, msg
    field, i, step, t = m.group(1), int(m.group(2)), int(m.group(3)), float(m.group(4))
    assert field in integrate.CHECKED
    assert not np.isfinite(getattr(info.value.particles, field)[i]).all()
    assert step >= 1 and t == pytest.approx(0.005 * (step - 1))
    frames = info.value.frames
    assert len(frames) >= 1 and frames[-1]["t"] <= t + 1e-12
    data = io.read_frames(tmp_path / "f.h5")  # the file holds the same frames, all finite
    assert len(data["t"]) == len(frames)
    assert np.isfinite(data["e"]).all() and np.isfinite(data["x"]).all()


def test_fixed_dt_above_the_limit_is_refused_at_the_start():
    with pytest.raises(ValueError, match=r"dt=0.01 is above the stability limit dt <= 0.00576"):
        st.run(st.BOOK.replace(dt=0.01))


def test_fixed_dt_that_outgrows_the_limit_stops_the_run(monkeypatch):
    # the book's dt = 0.005 reaches 1.18 x the Courant-1 limit at the shock (stable there);
    # with the refusal threshold lowered to 1 that must stop the run, naming the ratio
    monkeypatch.setattr(integrate, "COURANT_REFUSE", 1.0)
    with pytest.raises(integrate.SimulationError, match=r"dt / limit = 1\.1\d by t="):
        st.run(st.BOOK)
    monkeypatch.undo()
    assert 1.1 < st.run(st.BOOK)["courant_max"] < 1.25


def test_cfl_runs_report_their_courant_number():
    cfg = st.DEFAULT.replace(t_end=0.05)
    res = st.run(cfg)
    # cfl of the limit at the step's start: the limit shrinks within the step a little
    assert 0.5 * cfg.cfl < res["courant_max"] <= 1.5 * cfg.cfl


def test_overlapping_particles_in_2d_rejected():
    scene, p, params, search = box.build(dim=2, n=6, boundary="ghost")
    bad = p._replace(x=p.x.at[5].set(p.x[2]))
    with pytest.raises(ValueError, match="overlapping particles: two or more particles at"):
        integrate.run(scene, bad, params, t_end=0.1, search=search)


def test_fluid_outside_closed_walls_rejected():
    scene, p, params, search = box.build(dim=2, n=6, boundary="ghost")
    wall = next(s for s in scene.walls.surfaces if isinstance(s, Plane))
    beyond = float(wall.position) - 0.01 * wall.side  # just past the wall
    bad = p._replace(x=p.x.at[0, wall.axis].set(beyond))
    assert isinstance(scene.walls, Walls)
    with pytest.raises(ValueError, match=r"fluid particle 0 at x=.* is outside the walls"):
        integrate.run(scene, bad, params, t_end=0.1, search=search)


def test_mismatched_lengths_rejected():
    scene, p, params = st.build(st.BOOK)
    with pytest.raises(ValueError, match="rho has 399 entries but x has 400 particles"):
        integrate.run(scene, p._replace(rho=p.rho[:-1]), params, t_end=0.2)


def test_restart_from_half_way_matches_the_uninterrupted_run(tmp_path):
    full = st.run(st.DEFAULT, out=tmp_path)
    path = tmp_path / "shock_tube.h5"
    n_frames = len(io.read_frames(path)["t"])
    state = io.read_state(path, frame=n_frames // 2)
    assert 0.05 < float(state["t"]) < 0.15
    part = st.run(st.DEFAULT, restart=state)
    assert part["steps"] == full["steps"]
    for k in ("x", "v", "rho", "e"):
        a, b = full["final"][k], part["final"][k]
        assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(a)), k


@pytest.mark.slow
def test_restart_with_generalised_walls_through_the_file(tmp_path):
    """A generalised wall's mass follows its density (fixed volume): the file keeps it per
    frame (/state/m), so a restart from the file continues the same run."""
    cfg = st.problem("wall", wall="adami")
    full = st.run(cfg, out=tmp_path)
    path = tmp_path / "shock_tube.h5"
    state = io.read_state(path, frame=len(io.read_frames(path)["t"]) // 2)
    wall = state["kind"] == 1
    assert not np.allclose(state["m"][wall], io.read_frames(path)["m"][wall])  # it moved
    part = st.run(cfg, restart=state)
    assert part["steps"] == full["steps"]
    for k in ("x", "v", "rho", "e", "m"):
        a, b = full["final"][k], part["final"][k]
        assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(a)), k


@pytest.mark.slow
def test_restart_in_a_wall_scene_matches_the_uninterrupted_run(tmp_path):
    scene, p, params, search = box.build(dim=2, n=8, boundary="ghost")
    p = p._replace(v=p.v.at[:, 0].set(0.1 * jnp.sin(7.0 * p.x[:, 1])))  # something to follow
    states = []
    full = integrate.run(
        scene, p, params, t_end=0.1, search=search, chunk=5, on_frame=lambda f, s: states.append(s)
    )
    fr = full.frames[len(full.frames) // 2]
    state = {**states[len(states) // 2], **{k: fr[k] for k in ("t", "x", "v", "e", "m")}}
    state.update(mobile=fr["mobile"], kind=fr["kind"])
    part = integrate.run(scene, p, params, t_end=0.1, search=search, chunk=5, resume=state)
    assert part.steps == full.steps
    for k in ("x", "v", "rho", "e"):
        a, b = np.asarray(getattr(full.particles, k)), np.asarray(getattr(part.particles, k))
        assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(a)), k


def test_restart_state_errors_are_clear(tmp_path):
    io.write_frames(tmp_path, "plain", st.run(st.BOOK)["frames"])
    with pytest.raises(ValueError, match="holds no restart state"):
        io.read_state(tmp_path / "plain.h5")
    r = run_cli("shock-tube", f"--restart={tmp_path / 'missing.h5'}", "--quiet")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "--restart: no such file" in r.stderr


@pytest.mark.slow
def test_cli_restart_appends_to_the_file(tmp_path):
    r = run_cli("shock-tube", "--t-end=0.1", f"--out={tmp_path}", "--quiet", "--json")
    assert r.returncode == 0, r.stderr
    path = tmp_path / "shock_tube.h5"
    n1 = len(io.read_frames(path)["t"])
    r = run_cli("shock-tube", f"--restart={path}", "--t-end=0.2", "--quiet", "--json")
    assert r.returncode == 0, r.stderr
    data = io.read_frames(path)
    t = data["t"]
    assert len(t) > n1 and np.all(np.diff(t) > 0)
    assert t[n1 - 1] == pytest.approx(0.1) and t[-1] == pytest.approx(0.2)
    assert data["config"]["t_end"] == 0.1 and data["summary"]["t_end"] == pytest.approx(0.2)
    assert np.isfinite(data["rho"]).all()


@pytest.mark.slow
def test_killed_run_leaves_a_readable_file_and_restarts_to_the_same_answer(tmp_path):
    """SIGKILL a CLI run part-way: the file holds every completed frame, and a restart
    from its last frame ends where an uninterrupted run ends."""
    args = ["shock-tube", "--resolution=4", "--quiet"]
    xdmf = tmp_path / "shock_tube.xdmf"
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    cmd = [sys.executable, "-m", "jsph", *args, f"--out={tmp_path}"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None:
        if xdmf.exists() and xdmf.read_text().count("<Grid Name=") >= 6:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be killed"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    data = io.read_frames(tmp_path / "shock_tube.h5")
    n = len(data["t"])
    assert n >= 5 and np.all(np.diff(data["t"]) > 0) and data["t"][-1] < 0.2
    assert "summary" not in data and data["config"]["resolution"] == 4
    assert np.isfinite(data["rho"]).all() and data["rho"].shape[0] == n
    r = run_cli("shock-tube", f"--restart={tmp_path / 'shock_tube.h5'}", "--quiet", "--json")
    assert r.returncode == 0, r.stderr
    again = io.read_frames(tmp_path / "shock_tube.h5")
    whole = st.run(st.DEFAULT.replace(resolution=4))["final"]
    for k in ("x", "v", "rho", "e"):
        a, b = whole[k], again[k][-1]
        assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(a)), k


def test_negative_values_parse_in_the_equals_form():
    from jsph.cli import build_parser, shock_tube_config

    args = build_parser().parse_args(
        ["shock-tube", "--left=1,-0.5,1", "--right=0.5,-0.5,0.4", "--window=-0.3,0.5"]
    )
    cfg = shock_tube_config(args)
    assert cfg.left == (1.0, -0.5, 1.0) and cfg.right == (0.5, -0.5, 0.4)
    assert cfg.window == (-0.3, 0.5)
    assert cfg.counts() == (320, 160)  # equal masses from the densities


def test_problems_are_named_and_unknown_ones_rejected():
    assert st.problem("toro3").left == (1.0, 0.0, 1000.0)
    r = run_cli("shock-tube", "--problem=toro9", "--quiet")
    assert r.returncode == 2 and "unknown problem 'toro9'" in r.stderr


def test_inflow_end_layers_drift_with_the_gas():
    """Fixed end particles keep their velocity and move with it (Toro 5: all gas moves)."""
    cfg = st.problem("toro5", t_end=0.01)
    res = st.run(cfg)
    fr0, fr1 = res["frames"][0], res["final"]
    fixed = ~fr0["mobile"]
    dx = fr1["x"][fixed, 0] - fr0["x"][fixed, 0]
    np.testing.assert_allclose(dx, fr0["v"][fixed, 0] * 0.01, rtol=1e-9)
    assert res["l1"]["rho"] < 0.5


def test_particles_create_rejects_inconsistent_kind():
    p = Particles.create(x=np.linspace(0, 1, 4), v=np.zeros(4), rho=1.0, e=1.0, m=0.25, h=0.3)
    with pytest.raises(ValueError, match="kind must be 0"):
        p._replace(kind=p.kind.at[1].set(4)).validate()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--gamma=1"], "gamma must be > 1, got gamma=1.0"),
        (["--left=0,0,1"], "left density must be positive, got rho=0.0"),
        (["--n-right=0"], "the right side is empty: n_right=0"),
        (["--book", "--dt=0.01"], "dt=0.01 is above the stability limit dt <= 0.005762"),
        (["--problem=toro3", "--t-end=0.002"], "negative e at particle 325 (fluid) in step 1"),
    ],
)
@pytest.mark.slow
def test_cli_failures_are_one_line_without_traceback(args, message):
    r = run_cli("shock-tube", *args, "--quiet")
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    # (the one-time build of the compiled sums says so on a machine's first use)
    lines = [ln for ln in r.stderr.strip().splitlines() if not ln.startswith("jsph: building")]
    assert len(lines) == 1 and lines[0].startswith("jsph: error: ") and message in lines[0]


@pytest.mark.slow
def test_compiled_function_cache_is_bounded_and_still_correct(monkeypatch):
    """~50 configurations in one process once hit the kernel's map limit ('LLVM compilation
    error: Cannot allocate memory'): the cache of compiled functions keeps the newest only."""
    monkeypatch.setattr(integrate, "CACHE_SIZE", 3)
    ref = st.run(st.BOOK.replace(t_end=0.02))["l1"]
    for kernel in ("quintic", "wendland", "gaussian"):
        st.run(st.BOOK.replace(t_end=0.02, kernel=kernel))
        assert len(integrate._CACHE) <= 3
    assert st.run(st.BOOK.replace(t_end=0.02))["l1"] == ref  # recompiled, same answer
