"""jsph's grid search against jax-md's cell list, on the commands a user runs: step time,
peak memory and the result, each pair in the same sitting.

    python experiments/search.py [--out results/experiments]
    python experiments/search.py --out experiments/results   # the tracked results

Each command runs in a fresh process (its peak resident memory is that process's alone),
once with ``--search grid`` and once with ``--search jax-md``.  The pipe runs at a tenth of
its size on both backends (XLA's sums, and auto: the compiled sums, with the compiled grid
search where the grid is asked for).  Writes ``search.csv``.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
from pathlib import Path

PIPE = ["pipe-shock-tube", "--boundary", "ghost", "--scale", "0.1", "--t-end", "0.01", "--no-1d"]
RUNS = [  # (scene label, arguments, backend, the result's key and label)
    ("pipe, scale 0.1", PIPE + ["--backend", "xla"], "xla", ("l1_all", "rho"), "L1 rho"),
    ("pipe, scale 0.1", PIPE, "auto", ("l1_all", "rho"), "L1 rho"),
    ("hydrostatic 2D, n 20", ["hydrostatic", "--t-end", "0.1"], "auto", ("pressure_error",),
     "pressure error"),
    ("dam break, n 20", ["dam-break", "--t-end-T", "1"], "auto",
     ("front_error", "Koshizuka & Oka 1996", "mean_abs"), "front error (Koshizuka & Oka)"),
]  # fmt: skip
KEYS = ["scene", "backend", "search", "particles", "steps", "s_per_step", "peak_mb",
        "result", "value"]  # fmt: skip


def _value(out: dict, key: tuple):
    for part in key:
        out = out[part]
    return out


def _run(args: list[str]) -> tuple[dict, float]:
    """The command's JSON summary and its peak resident memory in MB."""
    cmd = [sys.executable, "-m", "jsph", *args, "--json", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _, status, usage = os.wait4(proc.pid, 0)
    out, err = proc.stdout.read(), proc.stderr.read()
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{err}")
    return json.loads(out.strip().splitlines()[-1]), usage.ru_maxrss / 1024


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/experiments")
    args = ap.parse_args()
    rows = []
    for scene, argv, backend, key, label in RUNS:
        results = {}
        for search in ("grid", "jax-md"):
            out, peak = _run([*argv, "--search", search])
            results[search] = _value(out, key)
            n = out.get("n_particles", out.get("n_mobile"))
            rows.append(
                {"scene": scene, "backend": out.get("backend", backend), "search": out["search"],
                 "particles": n, "steps": out.get("steps", ""),
                 "s_per_step": f"{out['s_per_step']:.4g}", "peak_mb": f"{peak:.0f}",
                 "result": label, "value": f"{results[search]:.10g}"}
            )  # fmt: skip
            print(rows[-1], flush=True)
        assert abs(results["jax-md"] - results["grid"]) < 1e-8, (scene, results)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "search.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=KEYS)
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {out / 'search.csv'}")


if __name__ == "__main__":
    main()
