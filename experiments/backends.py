"""The compiled pair sums against XLA's path on the scenes beyond the 1D gas: the same runs,
one after the other in one process, so that the ratio compares like with like.

Each case runs with ``native=False`` (XLA's path) and ``native=None`` (auto: jsph's compiled
search and sums where they build and cover the scene) and records the steady seconds per
step, the result the scene is judged by, and the largest difference between the two
backends' results (float64: they must agree to round-off).  Writes ``backends.csv``.

    python experiments/backends.py [--out results/experiments] [--only tank dam-break ...]
    python experiments/backends.py --out experiments/results   # the tracked results
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

from jsph.scenes import dam_break as db  # noqa: E402
from jsph.scenes import pipe_shock_tube as pst  # noqa: E402
from jsph.scenes import tank  # noqa: E402


def _tank(boundary: str, native, n: int = 20):
    r = tank.run(tank.Tank(n=n, boundary=boundary, t_end=0.5, native=native))
    return r, {"pressure error": r["pressure_error"]}


def _dam_break(boundary: str, native, n: int = 20):
    r = db.run(db.DamBreak(n=n, boundary=boundary, native=native))
    front = r["front_error"]
    return r, {f"front error {k}": v["mean_abs"] for k, v in front.items()}


def _pipe(boundary: str, native):
    cfg = pst.PipeShockTube(boundary=boundary, scale=0.1, t_end=0.02, native=native)
    r = pst.run(cfg, with_1d=False)
    return r, {"core L1 rho": r["l1_core"]["rho"], "core L1 p": r["l1_core"]["p"]}


CASES = {  # name -> (run, boundary[, particles across])
    "tank": (_tank, "ghost"),
    "tank-adami": (_tank, "adami"),
    "tank-80": (_tank, "ghost", 80),
    "dam-break": (_dam_break, "adami"),
    "dam-break-ghost": (_dam_break, "ghost"),
    "dam-break-40": (_dam_break, "adami", 40),
    "pipe-dynamic": (_pipe, "dynamic"),
    "pipe-adami": (_pipe, "adami"),
    "pipe-lj+dynamic": (_pipe, "lj+dynamic"),
}


def measure(name: str) -> list[dict]:
    fn, *args = CASES[name]
    rows = []
    for native in (False, None):
        r, judged = fn(args[0], native, *args[1:])
        rows.append({
            "case": name,
            "backend": r["backend"],
            "n_particles": r["n_particles"],
            "steps": r["steps"],
            "s_per_step": r["s_per_step"],
            "leaked": r["leaked"],
            **{"result": "; ".join(f"{k} {v:.6g}" for k, v in judged.items())},
            "_judged": judged,
        })  # fmt: skip
    xla, auto = rows
    diff = max(abs(auto["_judged"][k] - v) for k, v in xla["_judged"].items())
    for row in rows:
        row["speedup"] = xla["s_per_step"] / row["s_per_step"]
        row["result_diff"] = diff
        del row["_judged"]
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="results/experiments", help="folder for backends.csv")
    ap.add_argument("--only", nargs="+", choices=tuple(CASES), help="these cases only")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name in args.only or CASES:
        rows += measure(name)
        last = rows[-2:]
        print(f"{name}: xla {last[0]['s_per_step'] * 1e3:.1f} ms/step, {last[1]['backend']} "
              f"{last[1]['s_per_step'] * 1e3:.1f} ms/step (x{last[1]['speedup']:.2f}); "
              f"results differ by {last[1]['result_diff']:.2g}", flush=True)  # fmt: skip
    keys = list(rows[0])
    with open(out / "backends.csv", "w", newline="") as f:
        w = csv.DictWriter(f, keys)
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {out / 'backends.csv'}")


if __name__ == "__main__":
    main()
