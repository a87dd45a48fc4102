"""Two phases: water under steam or air at rest, and Hysing et al.'s rising bubble.

Layers: 20 x 20 in a closed box to t = 2 s at 1000:5 (saturated steam at 10 bar) and
1000:1 (air): interpenetrated, interface drift, water pressure error, leaked.  Bubble:
case 1 at 20 and 40 particles across to t = 3: V_c max and its time, circularity min,
y_c(3), each against the benchmark's TP2D row; interpenetrated, area change, leaked.
Case 2 (1000:1) at 20 and 40 across: the first V_c maximum and its time and y_c(3), the
measures on which the benchmark's codes agree (its filaments after t ~ 2 make c_min
code-dependent, and the convex-hull circularity cannot see them).
Channel: stratified water-steam flow driven by 80 Pa/m at 10 and 20 across to t = 6 s:
flow rates against the exact two-layer solution, and the Lockhart-Martinelli gradient for
them against the imposed one.  Every row records steps, wall time and particle-steps per
second.  Outputs, under ``--out`` (default ``results/experiments``):
``two_phase.{csv,md}`` (rewritten after every row) and the figures under ``two_phase/``.

    python experiments/two_phase.py           # about 15 min on 2 cores
    python experiments/two_phase.py --quick   # the small rows only
    python experiments/two_phase.py --out experiments/results   # the tracked results
    python experiments/two_phase.py --only bubble2 --out experiments/results  # one group,
                                        # the other groups' rows kept from the CSV
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

from jsph.scenes import bubble, channel, layers  # noqa: E402

GROUPS = ("layers", "bubble1", "bubble2", "channel")

COLUMNS = (
    "scene", "n", "n_particles", "measure", "sph", "reference", "error", "interpenetrated",
    "leaked", "steps", "wall_s", "particle_steps_per_s",
)  # fmt: skip


def _write(rows: list[dict], out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "two_phase.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for r in rows:
        cells = [f"{r[k]:.3g}" if isinstance(r[k], float) else str(r[k]) for k in COLUMNS]
        lines.append("| " + " | ".join(cells) + " |")
    (out / "two_phase.md").write_text("\n".join(lines) + "\n")


def _common(res: dict, scene: str, n: int) -> dict:
    return {
        "scene": scene, "n": n, "n_particles": res["n_particles"],
        "interpenetrated": res["interpenetrated"], "leaked": res["leaked"],
        "steps": res["steps"], "wall_s": res["wall_s"],
        "particle_steps_per_s": res["particle_steps_per_s"],
    }  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", type=Path, default=Path("results/experiments"))
    ap.add_argument("--only", action="append", choices=GROUPS,
                    help="run this group only (repeatable); the others' rows are kept")  # fmt: skip
    args = ap.parse_args()
    figs = args.out / "two_phase"
    rows: list[dict] = []
    run = set(args.only or GROUPS)
    if args.only and (args.out / "two_phase.csv").exists():
        with open(args.out / "two_phase.csv", newline="") as f:
            kept = [r for r in csv.DictReader(f) if _group(r["scene"]) not in run]
        rows = [{k: _number(v) for k, v in r.items()} for r in kept]
    if "layers" in run:
        _layers(rows, args, figs)
    for case in (1, 2):
        if f"bubble{case}" in run:
            _bubble(rows, args, figs, case)
    if "channel" in run:
        _channel(rows, args, figs)


def _group(scene: str) -> str:
    if scene.startswith("bubble case"):
        return "bubble" + scene.split()[-1]
    return scene.split()[0]


def _number(v: str):
    try:
        return int(v)
    except ValueError:
        try:
            return float(v)
        except ValueError:
            return v


def _layers(rows: list[dict], args, figs: Path) -> None:
    for rho_gas in (5.0, 1.0):
        cfg = layers.Layers(n=20, rho_gas=rho_gas, t_end=0.5 if args.quick else 2.0)
        res = layers.run(cfg, out=figs / f"layers_1000_{rho_gas:g}")
        base = _common(res, f"layers 1000:{rho_gas:g}", 20)
        rows.append(
            base
            | {
                "measure": "water pressure error (max over frames)",
                "sph": res["pressure_error"],
                "reference": 0.0,
                "error": "-",
            }
        )
        rows.append(base | {"measure": "interface drift (m)", "sph": res["interface_drift"],
                            "reference": 0.0, "error": "-"})  # fmt: skip
        print(rows[-1], flush=True)
        _write(rows, args.out)


# each case's measures: jsph's key -> the benchmark's (case 2: its first V_c maximum; its
# filaments after t ~ 2 make c_min code-dependent, and the convex hull cannot see them)
BUBBLE_MEASURES = {
    1: {k: k for k in ("V_c_max", "t_V_c_max", "c_min", "t_c_min", "y_c_t3")},
    2: {"V_c_max": "V_c_max1", "t_V_c_max": "t_V_c_max1", "y_c_t3": "y_c_t3"},
}


def _bubble(rows: list[dict], args, figs: Path, case: int) -> None:
    for n in (20,) if args.quick else (20, 40):
        res = bubble.run(bubble.Bubble(case=case, n=n), out=figs / f"bubble_case{case}_n{n}")
        sph = res["comparison"]["sph"]
        ref = next(iter(bubble.reference(case).values()))  # TP2D, finest grid
        base = _common(res, f"bubble case {case}", n)
        measures = BUBBLE_MEASURES[case]
        for key, rkey in measures.items():
            rows.append(base | {"measure": key, "sph": sph[key], "reference": ref[rkey],
                                "error": f"{100 * (sph[key] / ref[rkey] - 1):+.1f} %"})  # fmt: skip
        rows.append(base | {"measure": "bubble area change (max)", "sph": res["area_change"],
                            "reference": 0.0, "error": "-"})  # fmt: skip
        print(rows[-len(measures) - 1 :], flush=True)
        _write(rows, args.out)


def _channel(rows: list[dict], args, figs: Path) -> None:
    for n in (10,) if args.quick else (10, 20):
        res = channel.run(channel.Channel(n=n, t_end=6.0), out=figs / f"channel_n{n}")
        base = _common(res, "channel 1000:5", n)
        for key in ("q_water", "q_steam"):
            ref = res[key + "_exact"]
            rows.append(base | {"measure": f"{key} (m^2/s)", "sph": res[key], "reference": ref,
                                "error": f"{100 * (res[key] / ref - 1):+.1f} %"})  # fmt: skip
        lm = res["lockhart_martinelli"]["G_LM"]
        rows.append(base | {"measure": "Lockhart-Martinelli -dp/dx (Pa/m)", "sph": lm,
                            "reference": res["drive"],
                            "error": f"{100 * (lm / res['drive'] - 1):+.0f} %"})  # fmt: skip
        print(rows[-3:], flush=True)
        _write(rows, args.out)


if __name__ == "__main__":
    main()
