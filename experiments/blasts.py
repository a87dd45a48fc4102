"""Blast problems: Sedov-Taylor (2D, 3D) against R(t), Woodward-Colella against a reference.

Sedov: the mean |R_SPH / R - 1| over the frames in the second half of the run, R_SPH the
density peak of the angle-averaged profile.  Woodward-Colella: L1 of rho, v, p, e at
t = 0.038 against the stored 3200-particle reference
(``jsph/data/woodward_colella_ref.csv``, made by ``--reference``).  Each run
records completed?, min rho, min e, leaked, steps and wall time; the table goes to
``blasts.{csv,md}`` under ``--out`` (default ``results/experiments``; rewritten after
every row) and the figures to ``blasts/`` there.

    python experiments/blasts.py                  # the table (about 15 min on 2 cores)
    python experiments/blasts.py --reference      # remake the reference first (~20 min)
    python experiments/blasts.py --out experiments/results   # the tracked results
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

from jsph import plot  # noqa: E402
from jsph.integrate import SimulationError  # noqa: E402
from jsph.scenes import blast_waves as bw  # noqa: E402
from jsph.scenes import sedov  # noqa: E402

SEDOV = ((2, 32), (2, 64), (3, 16), (3, 24))
WC = (400, 800, 1600)
COLUMNS = (
    "problem", "n", "scheme", "completed", "min_rho", "min_e", "leaked",
    "error_rho", "error_v", "error_p", "error_e", "steps", "wall_s", "note",
)  # fmt: skip


def _write(rows: list[dict], out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    with (out / "blasts.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, COLUMNS)
        w.writeheader()
        w.writerows(rows)
    lines = [
        "| problem | N | scheme | completes | min ρ | min e | leaked | error ρ (Sedov: R) "
        "| L1 v | L1 p | L1 e | steps | wall s | note |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        cells = [r.get(k) for k in COLUMNS]
        lines.append("| " + " | ".join(_fmt(c) for c in cells) + " |")
    (out / "blasts.md").write_text("\n".join(lines) + "\n")


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return "" if v is None else str(v)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reference", action="store_true", help="remake the WC reference first")
    ap.add_argument("--skip-sedov", action="store_true")
    ap.add_argument("--skip-wc", action="store_true")
    ap.add_argument("--out", type=Path, default=Path("results/experiments"))
    args = ap.parse_args()
    figs = args.out / "blasts"
    if args.reference:
        t0 = time.perf_counter()
        res = bw.make_reference()
        print(f"reference: {res['steps']} steps, {time.perf_counter() - t0:.0f} s, {res['files']}")
    rows: list[dict] = []
    if not args.skip_sedov:
        for dim, n in SEDOV:
            cfg = sedov.Sedov(dim=dim, n=n)
            row = {"problem": f"sedov {dim}D", "n": n**dim, "scheme": "own energy, h cap 2"}
            try:
                res = sedov.run(cfg)
                plot.sedov_figure(figs, cfg, res["final"], res["radius"], f"sedov{dim}d_n{n}")
                row.update(
                    completed=True,
                    error_rho=res["radius_err_late"],
                    note="error = mean abs(R_SPH / R - 1) over t >= t_end / 2",
                )
            except SimulationError as err:
                row.update(completed=False, note=str(err).split(";")[0])
                res = None
            if res is not None:
                row.update({k: res[k] for k in ("min_rho", "min_e", "leaked", "steps")})
                row["wall_s"] = res["wall_s"]
            rows.append(row)
            _write(rows, args.out)
            print(row, flush=True)
    if not args.skip_wc:
        ref = bw.read_reference()
        for n in WC:
            for scheme, changes in (
                ("own energy", {}),
                ("symmetric eq. (8)", {"energy_form": "symmetric"}),
            ):
                cfg = bw.BlastWaves(n=n, **changes)
                row = {"problem": "woodward-colella", "n": n, "scheme": scheme}
                try:
                    res = bw.run(cfg, reference=ref)
                    plot.blast_waves_figure(
                        figs,
                        res["final"],
                        ref,
                        res["l1"],
                        f"wc_n{n}" + ("" if not changes else "_sym"),
                    )
                    row.update(completed=True, **{f"error_{k}": v for k, v in res["l1"].items()})
                    row.update({k: res[k] for k in ("min_rho", "min_e", "leaked", "steps")})
                    row["wall_s"] = res["wall_s"]
                except SimulationError as err:
                    row.update(completed=False, note=str(err).split(";")[0])
                rows.append(row)
                _write(rows, args.out)
                print(row, flush=True)


if __name__ == "__main__":
    main()
