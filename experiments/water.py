"""Water scenes: the hydrostatic tank (2D, 3D) and the dam break, with and without the
density diffusion (delta-SPH) and the laminar viscosity, against their references.

Tank: the largest over frames after t = 0 of the interior mean |p - rho0 g (H - y)| / (rho0 g H),
the largest kinetic energy, leaked.  Dam break: mean and max |Z_SPH - Z_exp| against
Martin & Moyce (a = 1.125 in) and Koshizuka & Oka up to T = 3.  Each row also records the
steps, the wall time and particle-steps per second.  Outputs, under ``--out`` (default
``results/experiments``): ``water.{csv,md}`` (rewritten after every row) and the figures
under ``water/``.

    python experiments/water.py            # about 15 min on 2 cores
    python experiments/water.py --quick    # the small rows only
    python experiments/water.py --out experiments/results   # the tracked results
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

from jsph import plot  # noqa: E402
from jsph.scenes import dam_break as db  # noqa: E402
from jsph.scenes import tank  # noqa: E402

SCHEMES = {
    "alpha 0.1": {},
    "alpha 0.1 + delta 0.1": {"delta": 0.1},
    "alpha 0.02 + delta 0.1 + nu 1e-6": {"alpha": 0.02, "delta": 0.1, "nu": 1e-6},
}
TANKS = ((2, 20, 0.5), (3, 16, 0.5))  # (dim, particles across, t_end in s), settled 0.2 s
DAMS = (20, 40)
COLUMNS = (
    "scene", "n", "n_particles", "scheme", "error", "error_2", "kinetic_max", "leaked",
    "steps", "wall_s", "particle_steps_per_s",
)  # fmt: skip
LABELS = {
    "tank": ("max interior mean abs(p - rho0 g (H-y)) / (rho0 g H)", "-"),
    "dam_break": ("mean (max) abs(Z - Z_MM), Martin & Moyce a = 1.125 in",
                  "mean (max) abs(Z - Z_KO), Koshizuka & Oka"),
}  # fmt: skip


def _write(rows: list[dict], out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "water.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
    lines = [
        "| scene | particles across | N | scheme | error | error 2 | max KE (J) | leaked | steps "
        "| wall (s) | particle-steps/s |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['scene']} | {r['n']} | {r['n_particles']} | {r['scheme']} | {r['error']} | "
            f"{r['error_2']} | {r['kinetic_max']} | {r['leaked']} | {r['steps']} | "
            f"{r['wall_s']:.1f} | {r['particle_steps_per_s']:.3g} |"
        )
    notes = "\n".join(f"- {k}: error = {a}; error 2 = {b}" for k, (a, b) in LABELS.items())
    (out / "water.md").write_text("\n".join(lines) + "\n\n" + notes + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", type=Path, default=Path("results/experiments"))
    args = ap.parse_args()
    rows: list[dict] = []
    figs = args.out / "water"
    for label, opts in SCHEMES.items():
        for dim, n, t_end in TANKS[:1] if args.quick else TANKS:
            cfg = tank.Tank(dim=dim, n=n, t_end=t_end, **opts)
            res = tank.run(cfg, out=figs / f"tank{dim}d_{len(rows)}")
            rows.append({
                "scene": f"tank {dim}D", "n": n, "n_particles": res["n_particles"],
                "scheme": label, "error": f"{100 * res['pressure_error']:.2f} %", "error_2": "-",
                "kinetic_max": f"{max(r['kinetic'] for r in res['rows']):.3g}",
                "leaked": res["leaked"], "steps": res["steps"], "wall_s": res["wall_s"],
                "particle_steps_per_s": res["particle_steps_per_s"],
            })  # fmt: skip
            print(rows[-1], flush=True)
            _write(rows, args.out)
        runs = []
        for n in DAMS[:1] if args.quick else DAMS:
            t0 = time.perf_counter()
            r = db.run(dataclasses.replace(db.DamBreak(n=n, boundary="ghost"), **opts))
            runs.append(r)
            mm = r["front_error"]["Martin & Moyce 1952, a = 1.125 in"]
            ko = r["front_error"]["Koshizuka & Oka 1996"]
            rows.append({
                "scene": "dam break 2D", "n": n, "n_particles": r["n_particles"], "scheme": label,
                "error": f"{mm['mean_abs']:.3f} ({mm['max_abs']:.3f})",
                "error_2": f"{ko['mean_abs']:.3f} ({ko['max_abs']:.3f})", "kinetic_max": "-",
                "leaked": r["leaked"], "steps": r["steps"], "wall_s": r["wall_s"],
                "particle_steps_per_s": r["particle_steps_per_s"],
            })  # fmt: skip
            print(rows[-1], f"({time.perf_counter() - t0:.0f} s)", flush=True)
            _write(rows, args.out)
        refs = {k: db.read_reference(k) for k in db.REFERENCES}
        tag = label.replace(" ", "_").replace("+", "").replace(".", "p")
        plot.dam_break_figure(figs, runs, refs, name=f"dam_break_{tag}")


if __name__ == "__main__":
    main()
