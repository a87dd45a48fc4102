"""The benchmark's pieces: Pareto front, tables and figures, one measured point, the CLI."""

from __future__ import annotations

import csv
import json

import pytest
from test_cli import run_cli

from jsph import bench


def test_pareto_front_keeps_only_the_undominated():
    pts = [(1.0, 5.0), (2.0, 3.0), (2.5, 4.0), (3.0, 1.0), (0.5, 9.0), (4.0, 1.0)]
    assert sorted(bench.pareto(pts)) == [0, 1, 3, 4]
    # an error equal to round-off, at more cost: not on the front
    assert sorted(bench.pareto([(1.0, 0.002), (2.0, 0.002 * (1 + 1e-14))])) == [0]


def test_write_accuracy_tables_and_figure(tmp_path):
    rows = []
    for cfg, scale in (("a", 1.0), ("b", 0.5)):
        for k, n in enumerate((400, 800)):
            rows.append(
                {"config": cfg, "n": n, "steps": 10 * n, "compile_s": 1.0,
                 "wall_s": scale * 2**k, **{f"l1_{f}": 0.01 / 2**k for f in bench.FIELDS}}
            )  # fmt: skip
    rows.append({"config": "c", "n": 400, "note": "negative e at particle 3"})
    files = bench.write_accuracy(tmp_path, rows)
    with open(files["csv"]) as f:
        got = list(csv.DictReader(f))
    assert len(got) == 5 and got[-1]["note"].startswith("negative e")
    md = (tmp_path / "accuracy.md").read_text()
    # b is faster at the same error: its rows are the front, a's are not
    assert md.count("| ρ |") == 2
    assert "| b | 400 |" in md and "stopped: negative e" in md
    assert (tmp_path / "accuracy.png").stat().st_size > 10_000


@pytest.mark.slow
def test_one_measured_point_is_consistent():
    """A 2D box step: the rates follow from the step time and the counts, and the measured
    time is above XLA's flop floor (a floor above it would mean the count is wrong)."""
    r = bench.measure_step(2, 400, "float64", steps=10)
    assert r["n"] == 400 and r["pairs"] > 400 * 10 and not r["overflow"]
    assert r["particle_steps_per_s"] == pytest.approx(r["n"] / r["s_per_step"])
    assert r["pair_interactions_per_s"] == pytest.approx(r["pairs"] / r["s_per_step"])
    assert r["flops_per_pair"] > 20 and r["x_floor"] > 1
    assert r["rebuild_s"] > 0 and r["peak_rss_gb"] > 0
    from jsph import native  # the compiled sums where they build; each pair once either way

    assert r["path"] == ("native, pair once" if native.available() else "jax, pair once")
    assert r["pairs"] / 2 <= r["pairs_evaluated"] < 0.7 * r["pairs"]


@pytest.mark.slow
def test_flop_count_is_per_pair_not_per_rebuild():
    """The floor's flop count holds the physics only: per listed pair it is about the same
    at 4x the particles.  (It once held the ghost walls' list rebuild, whose cost does not
    follow the pairs: 811 flops per slot at 32^2 against 161 at 316^2.)"""
    import jax.numpy as jnp

    from jsph import integrate

    per_pair = []
    for side in (24, 48):
        scene, p, params, search = bench._pulse_box(2, side, "float64")
        carry = integrate.initial_carry(scene, search, p, params, 10.0)
        idx = integrate.grid_list(carry.nbrs).idx
        pairs = int(jnp.sum(idx < p.n + scene.walls.n_ghost))
        per_pair.append(bench._force_flops(scene, search, carry, params) / pairs)
    assert per_pair[1] == pytest.approx(per_pair[0], rel=0.15)


def test_bench_cli_refuses_an_unknown_part():
    r = run_cli("bench", "--parts=first,speed")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "unknown part(s) ['speed']" in r.stderr.strip()


def test_a_run_of_some_parts_keeps_the_others_record(tmp_path):
    path = tmp_path / "bench.json"
    bench._write_summary(path, {"first_result_s": 8.0}, ("first",))
    bench._write_summary(path, {"throughput_3d": {"n": 10}}, ("throughput",))
    s = json.loads(path.read_text())
    assert s["first_result_s"] == 8.0 and s["throughput_3d"] == {"n": 10}
    assert set(s["dates"]) == {"first", "throughput"} and s["parts"] == ["throughput"]


def test_resumed_sweep_keeps_the_points_it_has_and_runs_the_missing(tmp_path):
    name = "centred, CFL 0.5"
    kept = {"config": name, "n": 400, "steps": 1, "compile_s": 1.0, "wall_s": 9.0,
            "date": "2026-01-01", **{f"l1_{f}": 0.5 for f in bench.FIELDS}}  # fmt: skip
    other = {"config": "book (cubic, h 1.5 dx, dt fixed)", "n": 400, "note": "stopped here"}
    bench.write_accuracy(tmp_path, [kept, other])
    logged = []
    rows = bench.accuracy([name], range(2), out=tmp_path, log=logged.append, resume=True)
    assert [(r["config"], r["n"]) for r in rows] == [
        (other["config"], 400), (name, 400), (name, 800)
    ]  # fmt: skip
    assert rows[1] == kept  # read back as it was written, not re-measured
    assert rows[2]["steps"] > 1000 and rows[2]["l1_rho"] < 0.002 and rows[2]["date"] != "2026-01-01"
    assert sum("N=" in s for s in logged) == 1
    assert bench.read_accuracy(tmp_path) == rows


def test_bench_cli_refuses_an_unknown_configuration_before_running():
    r = run_cli("bench", "--parts=accuracy", "--config", "centred, CFL 0.9")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "unknown configuration(s) ['centred, CFL 0.9']" in r.stderr
    r = run_cli("bench", "--parts=accuracy", "--max-n", "100")
    assert r.returncode == 2 and "--max-n must be at least 400" in r.stderr


def test_constant_h_configs_scale_h_and_dt_with_the_spacing():
    """ "book" configurations keep the given h and dt at resolution 1 and shrink both with
    dx; the book's own row is the book's scheme; every configuration validates."""
    from jsph.scenes import shock_tube as st

    book = bench.shock_tube_config("book (cubic, h 1.5 dx, dt fixed)", 1)
    assert book == st.BOOK.replace(native=False)  # the sweep's XLA rows are XLA's path
    q = bench.shock_tube_config("quintic, h 0.0075, dt 0.0025, fixed ends, native", 4)
    assert (q.kernel, q.ends, q.native, q.resolution) == ("quintic", "fixed", True, 4)
    assert q.h == pytest.approx(0.0075 / 4) and q.dt == pytest.approx(0.0025 / 4)
    f = bench.shock_tube_config("book, fixed ends", 2)
    assert f == st.BOOK.replace(ends="fixed", resolution=2, h=st.BOOK.h / 2, dt=st.BOOK.dt / 2,
                                native=False)  # fmt: skip
    for name in (
        "default, native, float32",
        "quintic, h 0.0075, dt 0.0025, fixed ends, native, float32",
    ):
        assert bench.shock_tube_config(name, 2).dtype == "float32"
    for changes in bench.CONFIGS.values():
        for res in (1, 128):
            bench.shock_tube_config(changes, res).validate()
    with pytest.raises(ValueError, match="no sweep configuration 'cubic'"):
        bench.shock_tube_config("cubic")


def test_peak_is_measured_on_this_machine():
    """The floor's peak is a timed matrix product, in flop/s of the precision asked for."""
    p32, p64 = bench.peak_flops("float32", n=256, repeat=2), bench.peak_flops("float64", n=256)
    assert 1e8 < p64 and 1e8 < p32 < 1e14  # at least 0.1 GFLOP/s, below any CPU's peak
    assert bench.peak_flops("float32", n=256, repeat=2) == p32  # measured once a process
