"""Walls against an exact solution: the 1D reflected shock, and D of the LJ wall fitted there.

Gas at speed 1 streams onto a wall at x = 0 (``shock_tube.problem("wall")``); behind the
reflected shock it is at rest, in the exact state of the Riemann problem of the inflow
against its mirror.  Each wall (the mirror image, i.e. the symmetric tube; Lennard-Jones
at D = 1 and at the fitted D; dynamic; the generalised wall of Adami et al.) is run at the
book's spacing and at twice it, and ``calibrate.calibrate_wall`` fits D from two starts at
twice it.  Writes
``walls_1d.{csv,md,json}`` and ``wall_calibration.png``.

    python experiments/walls_1d.py [--out results/experiments]
    python experiments/walls_1d.py --out experiments/results   # the tracked results
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

from jsph import calibrate as cal  # noqa: E402
from jsph.scenes import shock_tube as st  # noqa: E402

FIELDS = ("rho", "v", "p", "e")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/experiments"))
    out = ap.parse_args().out
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    fit = cal.calibrate_wall(out=out, progress=lambda i, n, loss: print(i, n, loss, flush=True))
    fitted = fit["params_final"]["wall_d"]
    rows = []
    for n in (None, cal.WALL_PROBLEM.n_left):
        cfg = st.problem("wall", n_left=n)
        cases = {
            "mirror image (symmetric tube)": cfg.replace(wall="none", right=(1.0, -1.0, 1.0)),
            "lj, D = 1": cfg,
            f"lj, D = {fitted:.3g} (fitted)": cfg.replace(wall_d=fitted),
            "dynamic": cfg.replace(wall="dynamic"),
            "adami (generalised)": cfg.replace(wall="adami"),
        }
        for name, c in cases.items():
            try:
                r = st.run(c)
            except Exception as err:  # a failure is a result: report it
                rows.append({"wall": name, "n": c.counts()[0], "error": str(err)[:200]})
                continue
            rows.append(
                {
                    "wall": name,
                    "n": c.counts()[0],  # the particles on the wall side
                    **{f"l1_{k}": r["l1"][k] for k in FIELDS},
                    "crossed": r.get("crossed", 0),
                    "steps": r["steps"],
                    "wall_s": r["wall_s"],
                }
            )
            print(rows[-1], flush=True)
    keys = ["wall", "n", *(f"l1_{k}" for k in FIELDS), "crossed", "steps", "wall_s", "error"]
    with open(out / "walls_1d.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    (out / "walls_1d.json").write_text(json.dumps(fit, indent=1))
    lines = [
        "| wall | particles | L1 ρ | L1 v | L1 p | L1 e | through the wall | steps |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['wall']} | {r['n']} | failed: {r['error']} | | | | | |")
            continue
        lines.append(
            f"| {r['wall']} | {r['n']} | "
            + " | ".join(f"{r[f'l1_{k}']:.4g}" for k in FIELDS)
            + f" | {r['crossed']} | {r['steps']} |"
        )
    lines += [
        "",
        "| start D | final D | loss before | loss after | L1 ρ before | L1 ρ after | iterations |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in fit["starts"]:
        lines.append(
            f"| {s['params_initial']['wall_d']:.3g} | {s['params_final']['wall_d']:.4g} | "
            f"{s['loss_initial']:.6g} | {s['loss_final']:.6g} | {s['l1_initial']['rho']:.5f} | "
            f"{s['l1_final']['rho']:.5f} | {s['iterations']} |"
        )
    minima = ", ".join(f"{d:.3g}" for d in fit.get("scan_minima", []))
    lines += [
        "",
        f"Fitted at {fit['problem']['n_particles']} particles, fixed dt "
        f"{fit['problem']['dt']:.4g} ({fit['problem']['scan_steps']} steps); the starts end "
        f"{'at the same D' if fit['same_minimum'] else 'at different D'} (spread "
        f"{100 * fit['d_spread']:.0f} % of their mean); local minima of the loss along D "
        f"(16 points): {minima or 'none'}; gradient check (central differences, eps 1e-6): "
        f"max relative error {fit['grad_check']['max_rel_err']:.1e}. Total "
        f"{time.perf_counter() - t0:.0f} s.",
    ]
    (out / "walls_1d.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
