import contextlib
import io as text_io
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from jsph import cli, io


def run_cli(*args) -> subprocess.CompletedProcess:
    """``jsph ARGS`` run in this process: its exit code (argparse's refusals included),
    stdout and stderr, as a subprocess gives them, without a subprocess's 2.5 s of imports
    and with the programs this process compiled before.  An exception the CLI does not turn
    into a one-line error raises here, failing the test.  ``python -m jsph`` itself is run
    as a subprocess by the cache test below and test_calibrate's CLI runs."""
    out, err = text_io.StringIO(), text_io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = cli.main(list(args))
        except SystemExit as stop:  # argparse: 2 on a refused option, 0 after --help
            code = stop.code if isinstance(stop.code, int) else int(stop.code is not None)
    return subprocess.CompletedProcess(["jsph", *args], code, out.getvalue(), err.getvalue())


def run_optimised(*args, timeout: int = 900) -> dict:
    """``python -m jsph ARGS --json --quiet`` in a subprocess on XLA's default (optimised)
    compile, for the run-bound physics checks: the suite's unoptimised code (conftest) ran
    the 8-across pipe section in 282 s against 74 s.  Returns the JSON summary."""
    import json
    import os
    import sys

    env = {**os.environ, "XLA_FLAGS": ""}
    r = subprocess.run([sys.executable, "-m", "jsph", *args, "--json", "--quiet"], env=env,
                       capture_output=True, text=True, timeout=timeout)  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_shock_tube_json_and_outputs(tmp_path):
    r = run_cli("shock-tube", "--book", "--out", str(tmp_path), "--json", "--quiet", "--animate")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    for key in ("n_particles", "steps", "t_end", "compile_s", "wall_s", "l1"):
        assert key in summary
    assert summary["n_particles"] == 400 and summary["steps"] == 40
    assert set(summary["l1"]) == {"rho", "v", "p", "e"}
    assert "| rho |" in r.stdout  # the error table
    data = io.read_frames(tmp_path / "shock_tube.h5")
    f = data["t"].shape[0]
    assert data["x"].shape == (f, 400, 1) and data["rho"].shape == (f, 400)
    assert data["t"][-1] == pytest.approx(0.2)
    assert data["summary"]["l1"] == summary["l1"]
    # the last frame's fields are those the L1 was measured on
    from jsph.scenes import shock_tube as st

    fr = {k: data[k][-1] for k in ("x", "v", "rho", "p", "e")}
    fr.update(t=data["t"][-1], mobile=data["mobile"].astype(bool))
    l1 = st.l1_errors(st.BOOK, fr)
    assert l1 == pytest.approx(summary["l1"], rel=1e-12)
    assert (tmp_path / "shock_tube.png").stat().st_size > 10_000
    assert (tmp_path / "shock_tube.gif").stat().st_size > 10_000
    assert (tmp_path / "shock_tube.xdmf").exists()


def test_bad_input_gives_one_line_and_no_traceback():
    r = run_cli("shock-tube", "--left=1,0,-1", "--quiet")
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert r.stderr.strip() == "jsph: error: left pressure must be positive, got p=-1.0"


def test_options_override_the_default():
    args = cli.build_parser().parse_args(
        [
            "shock-tube",
            "--left=2,-0.5,3",
            "--window=-0.3,0.5",
            "--kernel",
            "wendland",
            "--h",
            "0.02",
            "--dt",
            "0.001",
            "--density",
            "continuity",
            "--alpha",
            "0.5",
            "--beta",
            "2",
            "--n-left",
            "100",
            "--n-right",
            "50",
            "--t-end",
            "0.1",
        ]
    )
    cfg = cli.shock_tube_config(args)
    assert cfg.left == (2.0, -0.5, 3.0) and cfg.window == (-0.3, 0.5)
    assert (cfg.kernel, cfg.h, cfg.dt, cfg.density) == ("wendland", 0.02, 0.001, "continuity")
    assert (cfg.alpha, cfg.beta, cfg.n_left, cfg.n_right, cfg.t_end) == (0.5, 2.0, 100, 50, 0.1)
    book = cli.shock_tube_config(cli.build_parser().parse_args(["shock-tube", "--book"]))
    assert (book.kernel, book.h, book.dt, book.ends) == ("cubic", 0.015, 0.005, "free")


def test_python_api_matches_cli_defaults():
    from jsph.scenes import shock_tube as st

    cfg = cli.shock_tube_config(cli.build_parser().parse_args(["shock-tube"]))
    assert cfg == st.DEFAULT
    assert np.isfinite(st.run(cfg.replace(t_end=0.01))["l1"]["rho"])


@pytest.mark.slow
def test_progress_bar_on_a_terminal_only():
    import os

    # a pseudo-terminal for the child's stderr; Popen's fork+exec is safe beside JAX threads
    master, slave = os.openpty()
    proc = subprocess.Popen(
        [sys.executable, "-m", "jsph", "shock-tube", "--book"],
        stdout=subprocess.PIPE,
        stderr=slave,
        stdin=subprocess.DEVNULL,
    )
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 65536)
        except OSError:  # EIO: the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    proc.communicate(timeout=600)
    os.close(master)
    text = b"".join(chunks).decode(errors="replace")
    assert proc.returncode == 0
    assert "shock-tube [" in text and "100.0%" in text
    piped = run_cli("shock-tube", "--book")
    assert "shock-tube [" not in piped.stderr + piped.stdout


@pytest.mark.slow
def test_pipe_shock_tube_json_and_outputs(tmp_path):
    r = run_cli(
        "pipe-shock-tube", "--scale", "0.08", "--t-end", "0.02", "--out", str(tmp_path),
        "--json", "--quiet",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    for key in ("n_particles", "n_boundary", "steps", "compile_s", "wall_s", "s_per_step",
                "leaked", "crossed", "reflections", "l1_core", "l1_all", "l1_1d"):  # fmt: skip
        assert key in s
    # the default wall, the generalised one, with nothing put back
    assert s["boundary"] == "adami" and s["backstop"] is False and s["reflections"] == 0
    assert s["crossed"] == 0 and s["leaked"] == 0 and s["n_boundary"] > 0
    assert set(s["l1_core"]) == set(s["l1_all"]) == {"rho", "v", "p", "e"}
    data = io.read_frames(tmp_path / "pipe_shock_tube.h5")
    assert data["x"].shape[1:] == (s["n_particles"] + s["n_boundary"], 3)
    assert data["t"][-1] == pytest.approx(0.02)
    assert (tmp_path / "pipe_shock_tube.png").stat().st_size > 10_000
    assert (tmp_path / "pipe_shock_tube.xdmf").exists()


def test_pipe_shock_tube_rejects_bad_boundary():
    r = run_cli("pipe-shock-tube", "--boundary", "teflon", "--quiet")
    assert r.returncode == 2
    assert "boundary must be one of" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.slow
def test_compilation_cache_serves_a_second_process(tmp_path):
    """With the disk cache on, a second fresh process reads its compiles from it (with
    JAX_LOG_COMPILES JAX logs each cache hit; a comparison of compile times, the test before,
    failed on a loaded machine)."""
    # users' XLA flags, not the tests' (tests/conftest.py): compiled as the tests compile,
    # the book's programs took under the cache's 0.5 s and none was kept
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    env.update(JSPH_CACHE="on", JSPH_CACHE_DIR=str(tmp_path / "xla"), JAX_LOG_COMPILES="1")
    runs, hits = [], []
    for _ in range(2):
        r = subprocess.run(
            [sys.executable, "-m", "jsph", "shock-tube", "--book", "--json", "--quiet"],
            capture_output=True, text=True, timeout=600, env=env,
        )  # fmt: skip
        assert r.returncode == 0, r.stderr
        runs.append(json.loads(r.stdout.strip().splitlines()[-1]))
        hits.append(r.stderr.count("Persistent compilation cache hit"))
    assert any((tmp_path / "xla").iterdir())
    assert hits[0] == 0 and hits[1] >= 1, hits
    assert runs[1]["l1"] == runs[0]["l1"]


def test_negative_numbers_in_the_space_form():
    argv = ["shock-tube", "--left", "1,-2,0.4", "--window", "-0.3,0.5", "--gamma", "1.4"]
    cfg = cli.shock_tube_config(cli.build_parser().parse_args(cli.join_negative_values(argv)))
    assert cfg.left == (1.0, -2.0, 0.4) and cfg.window == (-0.3, 0.5) and cfg.gamma == 1.4
    assert cli.join_negative_values(["--t-end", "0.1", "--json"]) == ["--t-end", "0.1", "--json"]


def test_presets_and_backends_from_the_command_line():
    from jsph.scenes import shock_tube as st

    def cfg(*argv):
        return cli.shock_tube_config(cli.build_parser().parse_args(["shock-tube", *argv]))

    assert cfg("--preset", "adaptive") == st.ADAPTIVE and cfg("--preset", "book") == st.BOOK
    assert cfg().native is None  # auto
    assert cfg("--backend", "xla").native is False and cfg("--native").native is True
    assert cfg("--backend", "native") == cfg("--native")
    with pytest.raises(cli.CliError, match="not both"):
        cfg("--backend", "xla", "--native")


@pytest.mark.slow
def test_pipe_restart_continues_the_uninterrupted_run(tmp_path, capsys):
    """A pipe run restarted from a middle frame's state ends where the run did; --restart
    takes the file's configuration and the options given (here --t-end), and appends."""
    from jsph.scenes import pipe_shock_tube as pst

    argv = ["pipe-shock-tube", "--scale", "0.08", "--no-1d", "--frames", "5", "--quiet"]
    assert cli.main([*argv, "--t-end", "0.04", "--out", str(tmp_path)]) == 0
    h5 = tmp_path / "pipe_shock_tube.h5"
    full = io.read_frames(h5)
    state = io.read_state(h5, frame=len(full["t"]) // 2)
    assert 0 < float(state["t"]) < 0.04
    part = pst.run(pst.from_dict(state["config"]), restart=state, with_1d=False)["final"]
    # equal to rounding: the restart's first rates come from the start program, not the
    # chunk's (1.0e-14 measured on a coordinate of 4e-7, unoptimised code); the generalised
    # wall particles' too, whose sums take no h beyond the one their list was built with
    # (integrate.extrapolated_walls)
    for k in ("x", "v", "rho", "e"):
        np.testing.assert_allclose(part[k], full[k][-1], rtol=1e-12, atol=1e-13, err_msg=k)
    capsys.readouterr()
    assert cli.main(["pipe-shock-tube", "--restart", str(h5), "--t-end", "0.05", "--no-1d",
                     "--quiet", "--json"]) == 0  # fmt: skip
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["config"]["scale"] == 0.08 and summary["t_end"] == pytest.approx(0.05)
    t = io.read_frames(h5)["t"]
    assert t[-1] == pytest.approx(0.05) and np.all(np.diff(t) > 0) and len(t) > len(full["t"])


def test_scene_file_bad_output_and_float32(tmp_path, capsys):
    from jsph import scenefile

    bad = tmp_path / "bad.toml"
    bad.write_text('scene = "shock-tube"\n[output]\nout = 3\n')
    with pytest.raises(scenefile.SceneFileError, match="'out' of \\[output\\] must be a folder"):
        scenefile.load(bad)
    good = tmp_path / "sod.toml"
    good.write_text('scene = "shock-tube"\nt_end = 0.01\n')
    assert cli.main(["run", str(good), "--float32", "--json", "--quiet"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["config"]["dtype"] == "float32"


@pytest.mark.slow
def test_scene_file_of_a_two_phase_scene_runs_it(tmp_path, capsys):
    """jsph run takes any scene's file: here the layers, small, with the scene's defaults
    for the rest; --animate is refused where the scene has no animation."""
    f = tmp_path / "layers.toml"
    f.write_text('scene = "layers"\nn = 8\nt_end = 0.02\n')
    assert cli.main(["run", str(f), "--animate", "--quiet"]) == 2
    assert "--animate is for shock-tube scene files, not layers" in capsys.readouterr().err
    assert cli.main(["run", str(f), "--json", "--quiet", "--out", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["leaked"] == 0 and out["interpenetrated"] == 0 and out["search"] == "grid"
    assert out["config"]["n"] == 8 and out["config"]["t_end"] == 0.02
