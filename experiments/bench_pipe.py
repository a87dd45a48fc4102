"""Speed of the 3D pipe shock tube at the default size (about 77 000 particles in all).

For each dtype, in a fresh process (so peak memory is the run's own): build the default
pipe (``--boundary``), compile one chunk, then time ``--chunks`` chunks of 10 steps from
t = 0.  Prints a table and writes ``bench_pipe_<boundary>.{md,json}`` to ``--out``.

    python experiments/bench_pipe.py --boundary ghost --chunks 2 [--out results/experiments]
    python experiments/bench_pipe.py --boundary ghost --chunks 3 --native   # compiled search
    python experiments/bench_pipe.py ... --out experiments/results   # the tracked results

``--native``: ``PipeShockTube(native=True)`` (the compiled neighbour search; with ghost
walls the compiled pair sums too); its results go to ``bench_pipe_<boundary>_native.*``.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path


def one(boundary: str, dtype: str, chunks: int, scale: float, native: bool = False) -> dict:
    import jax

    jax.config.update("jax_enable_x64", dtype == "float64")
    from jsph import integrate
    from jsph.scenes import pipe_shock_tube as pst

    cfg = pst.PipeShockTube(boundary=boundary, dtype=dtype, scale=scale, native=native)
    t0 = time.perf_counter()
    scene, p, params, search = pst.build(cfg)
    carry = integrate.initial_carry(scene, search, p, params, cfg.t_end)
    jax.block_until_ready(carry)
    setup = time.perf_counter() - t0
    fn, compile_s = integrate.compile_chunk(scene, search, 10, carry, params)
    inner = integrate.grid_list(carry.nbrs)
    r0 = int(inner.rebuilds)
    t1 = time.perf_counter()
    for _ in range(chunks):
        carry = fn(carry, params)
        jax.block_until_ready(carry)
    wall = time.perf_counter() - t1
    inner = integrate.grid_list(carry.nbrs)
    steps = 10 * chunks
    n_mob = int(p.mobile.sum())
    k = carry.nbrs.idx.shape
    return {
        "boundary": boundary,
        "dtype": dtype,
        "native_search": search.native,
        "native_sums": scene.native,
        "n_fluid": int((p.kind == 0).sum()),
        "n_mobile": n_mob,
        "n_wall": int((p.kind == 1).sum()),
        "ghost_slots": scene.walls.n_ghost,
        "list_rows": k[0],
        "list_slots": k[1],
        "setup_s": setup,
        "compile_s": compile_s,
        "steps": steps,
        "s_per_step": wall / steps,
        "particle_steps_per_s": n_mob * steps / wall,
        "rebuilds": int(inner.rebuilds) - r0,
        "overflow": bool(carry.overflow),
        "peak_rss_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6,
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--boundary", default="ghost")
    ap.add_argument("--chunks", type=int, default=2)
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--native", action="store_true", help="compiled search (and sums)")
    ap.add_argument("--dtype", action="append", help="float64 and/or float32 (default both)")
    ap.add_argument("--one", metavar="DTYPE", help=argparse.SUPPRESS)
    ap.add_argument("--out", type=Path, default=Path("results/experiments"))
    a = ap.parse_args()
    if a.one:
        print(json.dumps(one(a.boundary, a.one, a.chunks, a.scale, a.native)))
        return
    rows = []
    for dtype in a.dtype or ("float64", "float32"):
        cmd = [sys.executable, __file__, "--boundary", a.boundary, "--chunks", str(a.chunks)]
        cmd += ["--scale", str(a.scale), "--one", dtype] + (["--native"] if a.native else [])
        out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
        rows.append(json.loads(out.strip().splitlines()[-1]))
        print(rows[-1], flush=True)
    a.out.mkdir(parents=True, exist_ok=True)
    tag = f"bench_pipe_{a.boundary.replace('+', '_')}" + ("_native" if a.native else "")
    (a.out / f"{tag}.json").write_text(json.dumps(rows, indent=1))
    head = (
        "| dtype | fluid (moving) | wall | ghost slots | list K | compile (s) | s/step "
        "| particle-steps/s | rebuilds/steps | peak RSS (GB) |"
    )
    title = f"# Pipe shock tube speed, boundary {a.boundary}, scale {a.scale}"
    title += (
        ", compiled search" + (" and pair sums" if rows[0]["native_sums"] else "")
        if a.native
        else ""
    )
    lines = [title, "", head]
    lines.append("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        lines.append(
            f"| {r['dtype']} | {r['n_fluid']} ({r['n_mobile']}) | {r['n_wall']} | "
            f"{r['ghost_slots']} | {r['list_slots']} | {r['compile_s']:.1f} | "
            f"{r['s_per_step']:.3f} | {r['particle_steps_per_s']:.3g} | "
            f"{r['rebuilds']}/{r['steps']} | {r['peak_rss_gb']:.2f} |"
        )
    (a.out / f"{tag}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
