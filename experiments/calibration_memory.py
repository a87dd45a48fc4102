"""Memory and time of value-and-grad through long rollouts, with and without remat.

    python experiments/calibration_memory.py [--out results/experiments]
    python experiments/calibration_memory.py --out experiments/results   # the tracked results

The book's 400-particle tube with fixed steps dt = 0.2/n for n = 40, 400, 4000.  For each
remat policy ("none", "chunk", "step") and n, a fresh subprocess measures the forward loss
time, the value-and-grad time (both compiled first), XLA's temp-buffer size of the compiled
value-and-grad and the process's peak resident memory.  Writes calibration_memory.{md,csv}.
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
from pathlib import Path

CHILD = r"""
import json, resource, sys, time, dataclasses
import jax
jax.config.update("jax_enable_x64", True)
from jsph import calibrate as cal
from jsph.scenes import shock_tube as st
n, remat = int(sys.argv[1]), sys.argv[2]
r = cal.prepare(st.BOOK.replace(dt=0.2 / n, native=False))  # XLA's path, as measured
r = dataclasses.replace(r, remat=remat)
f = jax.jit(r.loss)
vg = jax.jit(jax.value_and_grad(r.loss))
f(r.base).block_until_ready()
jax.block_until_ready(vg(r.base))
t0 = time.perf_counter(); f(r.base).block_until_ready(); t_f = time.perf_counter() - t0
t0 = time.perf_counter(); jax.block_until_ready(vg(r.base)); t_vg = time.perf_counter() - t0
mem = jax.jit(jax.value_and_grad(r.loss)).lower(r.base).compile().memory_analysis()
temp = getattr(mem, "temp_size_in_bytes", -1) if mem is not None else -1
print(json.dumps({"steps": n, "remat": remat, "forward_s": t_f, "value_and_grad_s": t_vg,
                  "ratio": t_vg / t_f, "xla_temp_mb": temp / 2**20,
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/experiments")
    ap.add_argument("--steps", default="40,400,4000")
    args = ap.parse_args()
    rows = []
    for n in map(int, args.steps.split(",")):
        for remat in ("none", "chunk", "step"):
            if remat == "none" and n > 400:
                # every step's residuals kept: 2.3 GB of XLA temp buffers at 400 steps, so ~23 GB
                print(f"steps={n} remat=none skipped: it would not fit in 24 GB")
                continue
            r = subprocess.run(
                [sys.executable, "-c", CHILD, str(n), remat], capture_output=True, text=True
            )
            if r.returncode != 0:
                print(f"steps={n} remat={remat} failed: {r.stderr.strip().splitlines()[-1]}")
                continue
            rows.append(json.loads(r.stdout.strip().splitlines()[-1]))
            print(rows[-1], flush=True)
    lines = [
        "| steps | remat | forward (s) | value+grad (s) | ratio | XLA temp (MB) | peak RSS (MB) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['steps']} | {r['remat']} | {r['forward_s']:.3f} | "
            f"{r['value_and_grad_s']:.3f} | {r['ratio']:.1f} | {r['xla_temp_mb']:.1f} | "
            f"{r['peak_rss_mb']:.0f} |"
        )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "calibration_memory.md").write_text("\n".join(lines) + "\n")
    with open(out / "calibration_memory.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
