"""Hagen-Poiseuille flow in a 3D pipe: water from a velocity inlet to a pressure outlet.

The default pipe (Re 10, 3 diameters long) from a plug at 8 and 12 particles across, and at
8 across from the exact developed flow with the developed profile at the inlet (whether the
scheme holds the exact solution), each to t = 2 R^2 / nu, the last half averaged.  Reports
the profile's L2 error and the pressure gradient's against the exact ones for the measured
mass flux.  Writes ``poiseuille.{csv,md,json}`` and ``poiseuille.png``.

    python experiments/poiseuille.py [--out results/experiments]
    python experiments/poiseuille.py --out experiments/results   # the tracked results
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

from jsph import plot  # noqa: E402
from jsph.scenes import poiseuille as ps  # noqa: E402

KEYS = ("profile_l2", "gradient_error", "gradient_error_sem", "gradient_error_inlet", "scatter",
        "u_window",
        "spawned", "removed", "crossed", "n_particles", "steps", "s_per_step")  # fmt: skip


def cases() -> dict[str, ps.Poiseuille]:
    return {
        "plug, n = 8": ps.Poiseuille(n=8),
        "plug, n = 12": ps.Poiseuille(n=12),
        "developed, n = 8": ps.Poiseuille(n=8, inlet="parabolic"),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/experiments"))
    out = ap.parse_args().out
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows, runs = [], []
    for name, cfg in cases().items():
        s = ps.run(cfg)
        s.pop("final")
        runs.append((name, cfg, s))
        rows.append({"case": name, "window": "{:.2f} to {:.2f}".format(*s["window"]),
                     "samples": s["samples_averaged"], **{k: s[k] for k in KEYS}})  # fmt: skip
        print(name, rows[-1], flush=True)
    total = time.perf_counter() - t0
    with open(out / "poiseuille.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    (out / "poiseuille.json").write_text(
        json.dumps({"rows": rows, "total_s": total, "runs": [r[2] for r in runs]}, indent=1)
    )
    lines = [
        "| start, particles across | window z | states averaged | profile L2 | -dp/dz error "
        "(measured G) | (inlet's rho0 U) | velocity noise | came in | went out | crossed the "
        "wall | particles | steps | s/step |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['window']} | {r['samples']} | {100 * r['profile_l2']:.1f} % | "
            f"{100 * r['gradient_error']:+.1f} ± {100 * r['gradient_error_sem']:.1f} % | "
            f"{100 * r['gradient_error_inlet']:+.1f} % | "
            f"{100 * r['scatter']:.1f} % | {r['spawned']} | {r['removed']} | {r['crossed']} | "
            f"{r['n_particles']} | {r['steps']} | {r['s_per_step']:.3f} |"
        )
    day = datetime.date.today().isoformat()
    lines += [
        "",
        f"Measured {day}, float64, XLA backend, one run after another ({total:.0f} s in all); "
        "`python experiments/poiseuille.py --out experiments/results`.  Velocity noise: the "
        "particles' rms deviation from their ring's mean, over the centre-line speed 2 U.  "
        "± : the standard error of the mean gradient, from 5 blocks of consecutive samples.",
    ]
    (out / "poiseuille.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    plot.poiseuille_figure(out, runs)


if __name__ == "__main__":
    main()
