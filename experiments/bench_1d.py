"""Compile time and steady time per step of the 1D shock-tube step, N = 400 ... 51 200.

    python experiments/bench_1d.py [--max-n 51200] [--steps 50] [--out results/experiments]
    python experiments/bench_1d.py --out experiments/results   # the tracked results

Writes ``bench_1d.csv``, ``bench_1d.md`` and ``bench_1d.png``.  The adaptive preset (quintic,
adaptive h, fixed ends, CFL step; XLA's path) is timed over ``--steps`` steps after a warm-up chunk;
compile time is that of the AOT-compiled chunk, measured separately.
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from jsph import integrate  # noqa: E402
from jsph.neighbours import SortedNeighbours  # noqa: E402
from jsph.scenes import shock_tube as st  # noqa: E402


def measure(resolution: int, steps: int, dtype: str) -> dict:
    cfg = st.ADAPTIVE.replace(resolution=resolution, t_end=100.0, dtype=dtype, native=False)
    scene, p, params = st.build(cfg)
    search = SortedNeighbours()
    carry = integrate.initial_carry(scene, search, p, params, cfg.t_end)
    fn, compile_s = integrate.compile_chunk(scene, search, steps, carry, params)
    carry = jax.block_until_ready(fn(carry, params))  # warm-up
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(carry, params))
    wall = time.perf_counter() - t0
    assert not bool(out.overflow) and int(out.bad_step) < 0
    pairs = int(jnp.sum(out.nbrs.idx < p.n))
    return {
        "n": p.n,
        "dtype": dtype,
        "compile_s": compile_s,
        "s_per_step": wall / steps,
        "pairs_per_step": pairs,
        "neighbour_slots": int(out.nbrs.idx.shape[1]),
        "pair_interactions_per_s": pairs * steps / wall,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-n", type=int, default=51_200)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--out", default="results/experiments")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    k = 1
    while 400 * k <= args.max_n:
        for dtype in ("float64", "float32"):
            r = measure(k, args.steps, dtype)
            rows.append(r)
            print(
                f"N={r['n']:6d} {dtype}  compile {r['compile_s']:.2f} s  "
                f"{1e3 * r['s_per_step']:.3f} ms/step  {r['pair_interactions_per_s']:.3g} pairs/s",
                flush=True,
            )
        k *= 2
    with open(out / "bench_1d.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = [
        "| N (fluid + fixed) | dtype | compile (s) | time per step (ms) | pairs per step "
        "| pairs/s |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['n']} | {r['dtype']} | {r['compile_s']:.2f} | {1e3 * r['s_per_step']:.3f} | "
            f"{r['pairs_per_step']} | {r['pair_interactions_per_s']:.3g} |"
        )
    (out / "bench_1d.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    fig, ax = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for dtype in ("float64", "float32"):
        sel = [r for r in rows if r["dtype"] == dtype]
        n = [r["n"] for r in sel]
        ax[0].loglog(n, [r["s_per_step"] for r in sel], "o-", label=dtype)
        ax[1].semilogx(n, [r["compile_s"] for r in sel], "o-", label=dtype)
    n = [r["n"] for r in rows if r["dtype"] == "float64"]
    t0 = rows[0]["s_per_step"]
    ax[0].loglog(n, [t0 * m / n[0] for m in n], "k--", lw=0.8, label="O(N)")
    ax[0].set(xlabel="particles N", ylabel="steady time per step (s)", title="1D step")
    ax[1].set(xlabel="particles N", ylabel="compile time (s)", title="compile")
    for a in ax:
        a.legend()
    fig.savefig(out / "bench_1d.png", dpi=120)
    print(f"wrote {out / 'bench_1d.csv'}, {out / 'bench_1d.md'}, {out / 'bench_1d.png'}")


if __name__ == "__main__":
    main()
