"""Wall models judged on the same runs: the pipe shock tube and the pipe at rest with the
backstop off, the hydrostatic tank and the dam break.

Each wall of ``pipe_shock_tube.BOUNDARIES`` (ghost, dynamic, adami, lj, lj+dynamic) runs the
pipe shock tube at ``--scale`` (default 0.1: 5 082 fluid particles) to t = 0.2 and the pipe
of gas at rest (3 000 particles) to t = 0.2, with nothing putting crossers back; the water
walls (ghost, adami) run the hydrostatic tank and the dam break at their defaults.  A run
that stops is a result: the time it reached and why.  Writes ``walls_pipe.{csv,md,json}``
(``--name`` another stem).  A wall ``B@D`` is ``B`` with eq. (12)'s D (LJ walls).
``--shock-only`` runs the pipe shock tube alone, ``--with-1d`` adds the 1D reference run at
the same axial resolution (core L1 / 1D L1).

    python experiments/walls_pipe.py [--out results/experiments] [--scale 0.1]
    python experiments/walls_pipe.py --out experiments/results   # the tracked results
    python experiments/walls_pipe.py --out experiments/results --scale 1 --shock-only \
        --with-1d --name walls_pipe_default --walls ghost dynamic adami lj+dynamic lj lj@2.02
    python experiments/walls_pipe.py ... --update --walls lj     # rerun one row, keep the rest
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from jsph import integrate  # noqa: E402
from jsph.scenes import dam_break as db  # noqa: E402
from jsph.scenes import pipe_shock_tube as pst  # noqa: E402
from jsph.scenes import tank  # noqa: E402
from jsph.scenes.common import WATER_WALLS  # noqa: E402

PIPE_WALLS = ("ghost", "dynamic", "adami", "lj+dynamic", "lj")


def _stopped(err: integrate.SimulationError) -> dict:
    """A run that stopped: where (the state it stopped at) and why."""
    t = err.particles.t if err.particles is not None else err.frames[-1]["t"]
    return {"t_reached": float(t), "error": str(err).split(":")[0][:120]}


def _wall(spec: str) -> tuple[str, float]:
    """``B`` or ``B@D``: the boundary and eq. (12)'s D (1 unless given)."""
    boundary, _, d = spec.partition("@")
    return boundary, float(d) if d else 1.0


def pipe_shock(spec: str, scale: float, with_1d: bool = False, layout: str = "cored") -> dict:
    boundary, wall_d = _wall(spec)
    cfg = pst.PipeShockTube(boundary=boundary, scale=scale, backstop=False, wall_d=wall_d,
                            layout=layout)  # fmt: skip
    try:
        r = pst.run(cfg, with_1d=with_1d)
    except integrate.SimulationError as err:
        return {**_stopped(err), "crossed": err.leaked}
    ratio = (
        {f"core_over_1d_{k}": r["l1_core"][k] / r["l1_1d"][k] for k in ("rho", "v", "p", "e")}
        if with_1d
        else {}
    )
    return {
        **ratio,
        "t_reached": cfg.t_end,
        "steps": r["steps"],
        "s_per_step": r["s_per_step"],
        "crossed": r["crossed"],
        "n_mobile": r["n_mobile"],
        **{f"core_{k}": r["l1_core"][k] for k in ("rho", "v", "p", "e")},
        "all_rho": r["l1_all"]["rho"],
        "all_e": r["l1_all"]["e"],
        "plateau": r["plateau"]["rel_error"],
    }


def pipe_rest(spec: str, t_end: float = 0.2, layout: str = "cored") -> dict:
    boundary, wall_d = _wall(spec)
    cfg = pst.PipeShockTube(
        boundary=boundary, left=(1.0, 0.0, 1.0), right=(1.0, 0.0, 1.0), n_fluid=3000,
        length=0.15, window=(-0.1, 0.1), t_end=t_end, backstop=False, wall_d=wall_d,
        layout=layout,
    )  # fmt: skip
    scene, p, params, search = pst.build(cfg)
    try:
        res = integrate.run(scene, p, params, t_end=t_end, search=search, frame_dt=t_end / 10)
    except integrate.SimulationError as err:
        return _stopped(err)
    vmax = max(float(np.abs(f["v"][f["mobile"]]).max()) for f in res.frames)
    return {"t_reached": t_end, "vmax": vmax, "crossed": res.crossed, **res.speed(p.n)}


def water(boundary: str) -> dict:
    t = tank.run(tank.Tank(boundary=boundary, t_end=0.5))
    d = db.run(db.DamBreak(boundary=boundary))
    return {
        "tank_p_err": t["pressure_error"],
        "tank_p_err_mean": t["pressure_error_time_mean"],
        "tank_crossed": t["crossed"],
        "tank_s_per_step": t["s_per_step"],
        "dam_front_mm": d["front_error"]["Martin & Moyce 1952, a = 2.25 in"]["mean_abs"],
        "dam_front_ko": d["front_error"]["Koshizuka & Oka 1996"]["mean_abs"],
        "dam_crossed": d["crossed"],
        "dam_s_per_step": d["s_per_step"],
    }


def _fmt(v, spec: str) -> str:
    return "–" if v is None else format(v, spec)


def table(rows: dict) -> list[str]:
    lines = [
        "| wall | pipe shock: reached t | crossed | L1 core ρ, v, p, e | L1 all ρ | plateau "
        "error | s/step | pipe at rest: max abs(v) | crossed |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    ratios = any("core_over_1d_rho" in r["shock"] for r in rows["pipe"].values())
    rests = any("rest" in r for r in rows["pipe"].values())
    if ratios:  # core L1 / the 1D run's, after the core L1
        lines[0] = lines[0].replace(" | L1 all ρ", " | core / 1D ρ, v, p, e | L1 all ρ")
        lines[1] += "---|"
    if not rests:  # the shock tube alone
        lines[0] = lines[0].replace(" pipe at rest: max abs(v) | crossed |", "")
        lines[1] = lines[1][: -len("---|---|")]
    for b, r in rows["pipe"].items():
        s, q = r["shock"], r.get("rest")
        core = ", ".join(_fmt(s.get(f"core_{k}"), ".4f") for k in ("rho", "v", "p", "e"))
        over = ", ".join(_fmt(s.get(f"core_over_1d_{k}"), ".2f") for k in ("rho", "v", "p", "e"))
        if q is None:
            rest = ""
        else:
            at_rest = f"{q['vmax']:.3g}" if "vmax" in q else f"stopped at t = {q['t_reached']:.3g}"
            rest = f"{at_rest} | {_fmt(q.get('crossed'), 'd')}"
        lines.append(
            f"| {b} | {s['t_reached']:.3g} | {_fmt(s.get('crossed'), 'd')} | "
            + (core if "core_rho" in s else "stopped (see the JSON)")
            + (f" | {over if 'core_rho' in s else '–'}" if ratios else "")
            + f" | {_fmt(s.get('all_rho'), '.4f')} | {_fmt(s.get('plateau'), '.2%')} | "
            f"{_fmt(s.get('s_per_step'), '.3f')} |" + (f" {rest} |" if rest else "")
        )
    if not rows["water"]:
        return lines
    lines += [
        "",
        "| wall | tank: pressure error (largest, time mean) | crossed | s/step | dam break: "
        "front error (Martin & Moyce 2.25 in, Koshizuka & Oka) | crossed | s/step |",
        "|---|---|---|---|---|---|---|",
    ]
    for b, r in rows["water"].items():
        lines.append(
            f"| {b} | {r['tank_p_err']:.2%}, {r['tank_p_err_mean']:.2%} | {r['tank_crossed']} | "
            f"{r['tank_s_per_step'] * 1e3:.2f} ms | {r['dam_front_mm']:.3f}, "
            f"{r['dam_front_ko']:.3f} | {r['dam_crossed']} | {r['dam_s_per_step'] * 1e3:.2f} ms |"
        )
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/experiments"))
    ap.add_argument("--scale", type=float, default=0.1, help="pipe shock tube size (0.1)")
    ap.add_argument("--walls", nargs="*", default=PIPE_WALLS, help="pipe walls to run")
    ap.add_argument("--shock-only", action="store_true", help="only the pipe shock tube")
    ap.add_argument("--with-1d", action="store_true", help="and its 1D reference run")
    ap.add_argument("--name", default="walls_pipe", help="stem of the files written")
    ap.add_argument("--tables", action="store_true", help="only remake the tables from the JSON")
    ap.add_argument("--update", action="store_true",
                    help="rerun the walls given and keep the other rows of the JSON")  # fmt: skip
    ap.add_argument("--layout", choices=pst.LAYOUTS, default="cored",
                    help="the pipe's particle layout (cored)")  # fmt: skip
    args = ap.parse_args()
    for spec in args.walls:  # bad input refused before anything runs
        boundary, _ = _wall(spec)
        if boundary not in pst.BOUNDARIES:
            ap.error(f"--walls: {spec!r} is not one of {pst.BOUNDARIES} (optionally @D)")
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    stem = args.out / args.name
    if args.tables:
        rows = json.loads(stem.with_suffix(".json").read_text())
    else:
        rows = {"pipe": {}, "water": {}, "scale": args.scale, "layout": args.layout}
        if args.update:  # the other rows as they were (same scale and layout)
            old = json.loads(stem.with_suffix(".json").read_text())
            if (old["scale"], old.get("layout", "fcc")) != (args.scale, args.layout):
                ap.error(f"--update: {stem}.json is of another scale or layout")
            rows = {**old, "pipe": dict(old["pipe"])}
        for b in args.walls:
            rows["pipe"][b] = {"shock": pipe_shock(b, args.scale, args.with_1d, args.layout)}
            if not args.shock_only:
                rows["pipe"][b]["rest"] = pipe_rest(b, layout=args.layout)
            print(b, rows["pipe"][b], flush=True)
        for b in () if args.shock_only else WATER_WALLS:
            rows["water"][b] = water(b)
            print(b, rows["water"][b], flush=True)
        rows["total_s"] = time.perf_counter() - t0 + (rows.get("total_s", 0) if args.update else 0)
        stem.with_suffix(".json").write_text(json.dumps(rows, indent=1))
    with open(stem.with_suffix(".csv"), "w", newline="") as fh:
        flat = [
            {"wall": b, **{f"shock_{k}": v for k, v in r["shock"].items()},
             **{f"rest_{k}": v for k, v in r.get("rest", {}).items() if not isinstance(v, dict)}}
            for b, r in rows["pipe"].items()
        ]  # fmt: skip
        keys = sorted({k for row in flat for k in row}, key=lambda k: (k != "wall", k))
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(flat)
    lines = table(rows)
    total = f"; total {rows['total_s']:.0f} s" if "total_s" in rows else ""
    layout = rows.get("layout", "fcc")  # (files from before the ring layout: FCC)
    lines += ["", f"Pipe shock tube at scale {rows['scale']}, {layout} layout{total}."]
    stem.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
