"""One dissipation for a family of Riemann problems: the fit, and the held-out table (float64).

    python experiments/family.py [--out results/experiments]
    python experiments/family.py --out experiments/results   # the tracked results

Runs ``jsph calibrate --family``'s default fit (``family.calibrate_family``; its summary
and figure under OUT/family/), a fit of the same scheme on the Liu & Liu tube alone, and
evaluates each held-out problem at two sizes (0.5 and 1 times the book's particles) with
four choices: the scheme's own (alpha, beta) = (1, 1), the Liu & Liu fit, the family fit,
and the Morris-Monaghan switch at (1, 1).  Writes family_heldout.csv (one row per problem,
size and choice: L1 of rho, v, p, e, or the Sedov radius error, and the mean ratio to the
scheme's own) and family_heldout.md.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

from jsph import family  # noqa: E402

SIZES = (0.5, 1.0)
FIELDS = ("rho", "v", "p", "e", "radius")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/experiments")
    ap.add_argument("--sizes", type=float, nargs="+", default=SIZES)
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    res = family.calibrate_family(out=out / "family")
    print(f"family fit: {res['params_final']} in {res['wall_s']:.0f} s", flush=True)
    liu = family.calibrate_family(train=("liu",), heldout=(), starts=((1.0, 1.0),), check=False)
    print(f"Liu & Liu fit: {liu['params_final']} in {liu['wall_s']:.0f} s", flush=True)
    scheme = family.SCHEME
    own = res["params_initial"]
    choices = {
        "own (1, 1)": (scheme, own),
        "Liu & Liu fit": (scheme, liu["params_final"]),
        "family fit": (scheme, res["params_final"]),
        "switch (1, 1)": (scheme.replace(switch=True), own),
    }
    rows = []
    for size in args.sizes:
        errors = {}
        for label, (sch, values) in choices.items():
            t1 = time.perf_counter()
            errors[label] = family.heldout_errors(sch, values, family.HELDOUT, size=size)
            print(f"size {size}, {label}: {time.perf_counter() - t1:.0f} s", flush=True)
        for name in family.HELDOUT:
            ref = errors["own (1, 1)"][name]
            for label in choices:
                err = errors[label][name]
                row = {"problem": name, "size": size, "choice": label}
                row.update({k: err.get(k, "") for k in FIELDS})
                ratio = family._ratio(ref, err)
                row["ratio"] = "" if ratio is None else ratio
                row["error"] = err.get("error", "")
                rows.append(row)
    with open(out / "family_heldout.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    fitted = ", ".join(f"{k} = {v:.4g}" for k, v in res["params_final"].items())
    lf = ", ".join(f"{k} = {v:.4g}" for k, v in liu["params_final"].items())
    lines = [
        f"Family fit ({', '.join(res['train'])}; size {res['size']:g}): {fitted}, family loss "
        f"{res['loss_initial']:.4f} -> {res['loss_final']:.4f}; Liu & Liu alone: {lf}. "
        f"Cells: L1 rho / L1 v (Sedov: |R/R_exact - 1|), then the mean over fields of the "
        f"error over the scheme's own.",
        "",
        "| problem | size | " + " | ".join(choices) + " |",
        "|---|---|" + "---|" * len(choices),
    ]
    for size in args.sizes:
        for name in family.HELDOUT:
            cells = []
            for label in choices:
                (r,) = [
                    x
                    for x in rows
                    if x["problem"] == name and x["size"] == size and x["choice"] == label
                ]
                if r["error"]:
                    cells.append("failed")
                    continue
                val = (
                    f"{r['radius']:.3g}" if r["radius"] != "" else f"{r['rho']:.3g} / {r['v']:.3g}"
                )
                cells.append(val + ("" if r["ratio"] == "" else f" ({r['ratio']:.3f})"))
            lines.append(f"| {name} | {size:g} | " + " | ".join(cells) + " |")
    (out / "family_heldout.md").write_text("\n".join(lines) + "\n")
    (out / "family_liu_fit.json").write_text(
        json.dumps({k: liu[k] for k in ("params_final", "loss_final", "train", "times")})
    )
    print("\n".join(lines))
    print(f"total {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
