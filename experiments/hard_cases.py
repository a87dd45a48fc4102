"""Hard 1D Riemann problems: does each run complete, stay positive, and how far is it off?

For each problem of ``jsph.scenes.shock_tube.PROBLEMS`` (Toro's five tests of table 4.1 and
LeBlanc's tube), at two resolutions and with each scheme variant, run to the problem's end
time and record: completed?, min rho and min e over all frames, L1 of rho, v, p, e against
the exact solution on the problem's window, steps, the largest Courant number, wall time.
Writes ``hard_cases.{csv,md}`` under ``--out`` (default ``results/experiments``) and one
figure per problem and resolution (the base scheme) under ``hard_cases/`` there.  The base
scheme is the adaptive preset on XLA's path, in the centred layout, as measured.

    python experiments/hard_cases.py            # everything (about 15 min on 2 cores)
    python experiments/hard_cases.py --only toro3 --resolutions 1
    python experiments/hard_cases.py --out experiments/results   # the tracked results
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
from jsph.scenes import shock_tube as st  # noqa: E402

SCHEMES = {
    "default": {},
    "default+conductivity": {"conductivity": True},
    "cubic, eta=1.3": {"kernel": "cubic", "eta": 1.3},
    "default+switch": {"switch": True},
    "default+own-energy": {"energy_form": "own"},
}
FIGURES = {"default": "", "default+own-energy": "_own"}  # the schemes drawn, file suffixes
PROBLEMS = ("toro1", "toro2", "toro3", "toro4", "toro5", "noh", "leblanc")


def case(name: str, res: int, scheme: dict) -> st.ShockTube:
    cfg = st.problem(name, st.ADAPTIVE.replace(native=False), **scheme)  # as measured
    if cfg.n_left is not None:  # explicit counts (LeBlanc): scale them
        cfg = cfg.replace(n_left=cfg.n_left * res, n_right=cfg.n_right * res)
    else:
        cfg = cfg.replace(resolution=res)
    return cfg


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", default=PROBLEMS)
    ap.add_argument("--resolutions", type=int, nargs="*", default=(1, 2))
    ap.add_argument("--schemes", nargs="*", default=tuple(SCHEMES))
    ap.add_argument("--name", default="hard_cases", help="output file name stem")
    ap.add_argument("--keep", action="store_true", help="keep the rows already in the CSV")
    ap.add_argument("--out", type=Path, default=Path("results/experiments"))
    args = ap.parse_args()
    rows = _load(args.out / f"{args.name}.csv") if args.keep else []
    done = {(r["problem"], r["n"], r["scheme"]) for r in rows}
    figs = args.out / "hard_cases"
    for name in args.only:
        for res in args.resolutions:
            for label in args.schemes:
                cfg = case(name, res, SCHEMES[label])
                nl, nr = cfg.counts()
                row = {"problem": name, "n": nl + nr, "scheme": label}
                if (name, nl + nr, label) in done:
                    continue
                t0 = time.perf_counter()
                try:
                    r = st.run(cfg, max_steps=200_000)
                except SimulationError as err:
                    row.update(completed=False, error=str(err)[:160])
                else:
                    row.update(
                        completed=True,
                        min_rho=r["min_rho"],
                        min_e=r["min_e"],
                        **{f"l1_{k}": v for k, v in r["l1"].items()},
                        steps=r["steps"],
                        courant_max=r["courant_max"],
                        wall_s=r["wall_s"],
                    )
                    if label in FIGURES:
                        stem = f"{name}_n{nl + nr}" + FIGURES[label]
                        plot.shock_tube_figure(figs, cfg, r["final"], r["l1"], stem)
                row["total_s"] = time.perf_counter() - t0
                rows.append(row)
                print(row, flush=True)
                write(rows, args.out, args.name)  # after every row: a crash keeps what ran


KEYS = ["problem", "n", "scheme", "completed", "min_rho", "min_e", "l1_rho", "l1_v", "l1_p"]
KEYS += ["l1_e", "steps", "courant_max", "wall_s", "total_s", "error"]


def _load(path: Path) -> list[dict]:
    if not path.exists():
        return []
    rows = []
    with open(path) as f:
        for r in csv.DictReader(f):
            row = {k: v for k, v in r.items() if v != ""}
            row["n"], row["completed"] = int(row["n"]), row["completed"] == "True"
            for k in KEYS[4:-1]:
                if k in row:
                    row[k] = float(row[k]) if k != "steps" else int(row[k])
            rows.append(row)
    return rows


def write(rows: list[dict], out: Path, name: str) -> None:
    order = {p: i for i, p in enumerate(PROBLEMS)}
    schemes = {s: i for i, s in enumerate(SCHEMES)}
    rows = sorted(rows, key=lambda r: (order[r["problem"]], r["n"], schemes[r["scheme"]]))
    out.mkdir(parents=True, exist_ok=True)
    with open(out / f"{name}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=KEYS)
        w.writeheader()
        w.writerows(rows)
    lines = ["| problem | N | scheme | completes | min rho | min e | L1 rho | L1 v | L1 p | L1 e "]
    lines[0] += "| steps | wall s |"
    lines.append("|---" * 12 + "|")
    for r in rows:
        if r["completed"]:
            vals = [f"{r[k]:.3g}" for k in ("min_rho", "min_e")]
            vals += [f"{r[f'l1_{k}']:.4g}" for k in ("rho", "v", "p", "e")]
            vals += [str(r["steps"]), f"{r['wall_s']:.1f}"]
        else:
            vals = ["-"] * 7 + [f"failed: {r['error'].split(';')[0]}"]
        lines.append(f"| {r['problem']} | {r['n']} | {r['scheme']} | {r['completed']} | ")
        lines[-1] += " | ".join(vals) + " |"
    (out / f"{name}.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
