"""Stratified water-steam flow in a periodic section of a 3D pipe (``jsph pipe-flow``).

The default section (R = 0.5 m, water 1000 kg/m^3 and 100 Pa s under steam 20 kg/m^3 and
10 Pa s, -dp/dz = 800 Pa/m, density diffusion 0.1) at 8, 12 and 16 particles across with
half the cross-section water, at 12 across with a quarter and three quarters, and at 12 and
16 across without the density diffusion, each to t = 3 s, the last fifth averaged.  Reports
the flow rates against the exact two-layer solution at the fill's holdup, and for the
measured flow rates the holdup and gradient of the exact solution and of Taitel & Dukler's
laminar balance.  Writes ``pipe_flow.{csv,md,json}`` and a figure per case.

    python experiments/pipe_flow.py [--out results/experiments]
    python experiments/pipe_flow.py --out experiments/results   # the tracked results
    python experiments/pipe_flow.py --out experiments/results --remeasure   # from the HDF5

``--remeasure`` takes each case's frames from its HDF5 file where one is there (the runs
are deterministic, the measures cheap) and runs the others.
"""

from __future__ import annotations

import argparse
import csv
import datetime
import json
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

from jsph import io, plot  # noqa: E402
from jsph.scenes import pipe_flow as pf  # noqa: E402


def cases() -> dict[str, pf.PipeFlow]:
    return {
        "n = 8, holdup 0.5": pf.PipeFlow(n=8),
        "n = 12, holdup 0.5 (default)": pf.PipeFlow(),
        "n = 16, holdup 0.5": pf.PipeFlow(n=16),
        "n = 12, holdup 0.25": pf.PipeFlow(n=12, holdup=0.25),
        "n = 12, holdup 0.75": pf.PipeFlow(n=12, holdup=0.75),
        "n = 12, holdup 0.5, no density diffusion": pf.PipeFlow(delta=None),
        "n = 16, holdup 0.5, no density diffusion": pf.PipeFlow(n=16, delta=None),
    }


def remeasured(cfg: pf.PipeFlow, path: Path) -> dict:
    """The summary of a stored run, its measures taken again from its frames."""
    data = io.read_frames(path)
    static = {k: data[k] for k in ("m", "phase") if data[k].ndim == 1}
    frames = [
        {"t": float(t), "x": data["x"][i], "v": data["v"][i], "rho": data["rho"][i],
         "m": static.get("m", data["m"][i] if "m" in data else None),
         "phase": static.get("phase", data["phase"][i] if "phase" in data else None)}
        for i, t in enumerate(data["t"])
    ]  # fmt: skip
    s = {**data["summary"], **pf.summarise(cfg, frames)}
    plot.pipe_flow_figure(path.parent, cfg, frames[-1], s)
    return s


def row(name: str, s: dict) -> dict:
    ex, td = s["exact_for_flow_rates"], s["taitel_dukler"]
    return {
        "case": name, "holdup": s["holdup"],
        "q_water_error": s["q_water_error"], "q_steam_error": s["q_steam_error"],
        "field_l2": s["field_l2"],
        "exact_holdup_error": ex["holdup_error"], "exact_gradient_error": ex["gradient_error"],
        "td_holdup_error": td["holdup_error"], "td_gradient_error": td["gradient_error"],
        "td_holdup_error_exact_rates": td["holdup_error_exact_rates"],
        "td_gradient_error_exact_rates": td["gradient_error_exact_rates"],
        "reynolds_water": s["reynolds_water"], "reynolds_steam": s["reynolds_steam"],
        "density_drift_water": s["density_drift_water"],
        "density_drift_steam": s["density_drift_steam"],
        "crossed": s["crossed"], "interpenetrated": s["interpenetrated"],
        "n_particles": s["n_particles"], "steps": s["steps"], "s_per_step": s["s_per_step"],
    }  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/experiments"))
    ap.add_argument("--remeasure", action="store_true", help="measure stored runs again")
    args = ap.parse_args()
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows, runs = [], []
    for name, cfg in cases().items():
        tag = name.split(" (")[0].replace(" = ", "").replace(", ", "_").replace(" ", "")
        stored = out / "pipe_flow" / tag / "pipe_flow.h5"
        if args.remeasure and stored.exists():
            s = remeasured(cfg, stored)
        else:
            s = pf.run(cfg, out=out / "pipe_flow" / tag)
            s.pop("final")
        runs.append(s)
        rows.append(row(name, s))
        print(name, rows[-1], flush=True)
    total = sum(s["total_s"] for s in runs)  # each run's own time (a stored one's when it ran)
    with open(out / "pipe_flow.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    (out / "pipe_flow.json").write_text(
        json.dumps({"rows": rows, "total_s": total, "runs": runs}, indent=1, default=str)
    )

    def pc(v):
        return f"{100 * v:+.1f} %"

    lines = [
        "| case | holdup (fill) | Q water | Q steam | u_z field L2 | exact: holdup | exact: "
        "-dp/dz | Taitel-Dukler: holdup | Taitel-Dukler: -dp/dz | steam density drift | "
        "crossed | particles | steps | s/step |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['holdup']:.4f} | {pc(r['q_water_error'])} | "
            f"{pc(r['q_steam_error'])} | {100 * r['field_l2']:.1f} % | "
            f"{pc(r['exact_holdup_error'])} | {pc(r['exact_gradient_error'])} | "
            f"{pc(r['td_holdup_error'])} | {pc(r['td_gradient_error'])} | "
            f"{pc(r['density_drift_steam'])} | {r['crossed']} | "
            f"{r['n_particles']} | {r['steps']} | {r['s_per_step']:.3f} |"
        )
    lines += ["", "| holdup (fill) | Taitel-Dukler fed the exact flow rates: holdup | -dp/dz "
              "| Re water | Re steam |", "|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        if r["case"].startswith("n = 12") and "no density" not in r["case"]:
            lines.append(
                f"| {r['holdup']:.4f} | {pc(r['td_holdup_error_exact_rates'])} | "
                f"{pc(r['td_gradient_error_exact_rates'])} | {r['reynolds_water']:.2f} | "
                f"{r['reynolds_steam']:.2f} |"
            )
    day = datetime.date.today().isoformat()
    lines += [
        "",
        f"Measured {day}, float64, XLA backend, one run after another ({total:.0f} s of runs; "
        f"{time.perf_counter() - t0:.0f} s this call); "
        "`python experiments/pipe_flow.py --out experiments/results`.  Q: the SPH flow rate "
        "(each particle its volume at the start: the mass flux over the density at rest) "
        "against the exact two-layer flow at the fill's holdup and the imposed gradient.  "
        "exact / Taitel-Dukler: the holdup and -dp/dz that each gives for the flow rates SPH "
        "measured, against the fill's and the imposed ones.  Re = rho U D / mu on each "
        "phase's superficial velocity.  Steam density drift: its mean density at the end "
        "over the start's, less 1 (the continuity density's drift in a section of fixed "
        "volume).",
    ]
    (out / "pipe_flow.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
