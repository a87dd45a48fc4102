"""Does sharding the particles over two host devices use both cores?  (issue #5)

The 3D benchmark box of ``jsph bench`` (ghost walls, a pressure pulse, float32 by default) is
timed in fresh processes, each variant alone on the machine:

* ``one core``   one host device, the process pinned to CPU 0 (``os.sched_setaffinity``);
* ``one device`` one host device, both cores (XLA's own intra-op threads);
* ``two devices`` ``--xla_force_host_platform_device_count=2``: every array whose leading
  axis is the particle axis is split in halves over a ``jax.sharding.Mesh`` of the two
  devices (``NamedSharding(mesh, P("p"))``), the rest replicated; XLA's SPMD partitioner
  inserts the all-gathers that the neighbour columns need;
* the last two again with ``Scene.block_rows=None``: the box sums its pairs in row blocks
  under ``lax.map``, which the partitioner does not split across devices.

Two things are timed per variant, compile excluded (each is compiled once, run once to
warm, then timed over ``--reps`` calls): the physics alone (one force evaluation plus the
energy rate, the list held fixed), and a chunk of 10 full steps (leap-frog, the list kept
with its skin inside the scan).  Each sharded result is checked against the one-device
result of the same process's inputs (max relative difference printed).

    python experiments/sharding.py             # 46^3 = 97 336 particles
    python experiments/sharding.py --n-side 24 # quick
    python experiments/sharding.py --out experiments/results   # the tracked results

Writes ``sharding.{md,csv,png}`` under ``--out`` (default ``results/experiments``).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import subprocess
import sys
import time
from pathlib import Path

VARIANTS = ("one core", "one device", "two devices", "one device, whole arrays",
            "two devices, whole arrays")  # fmt: skip


def _shard_like(tree, n: int, sharding, replicated):
    """Place every leaf of ``tree``: split along axis 0 when that axis has length n."""
    import jax

    def put(a):
        if hasattr(a, "shape") and a.ndim >= 1 and a.shape[0] == n:
            return jax.device_put(a, sharding)
        return jax.device_put(a, replicated) if hasattr(a, "shape") else a

    return jax.tree.map(put, tree)


def _time(fn, args, reps: int) -> tuple[float, float, object]:
    import jax

    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))  # compile + first call
    first = time.perf_counter() - t0
    t1 = time.perf_counter()
    for _ in range(reps):
        out = jax.block_until_ready(fn(*args))
    return first, (time.perf_counter() - t1) / reps, out


def point(variant: str, n_side: int, dtype: str, reps: int) -> dict:
    """One variant, in this process (the XLA flags and affinity are set by the caller)."""
    import jax

    jax.config.update("jax_enable_x64", dtype == "float64")
    import numpy as np
    from jax.sharding import Mesh, NamedSharding
    from jax.sharding import PartitionSpec as P

    from jsph import integrate
    from jsph.bench import _Frozen, _pulse_box

    scene, p, params, search = _pulse_box(3, n_side, dtype)
    if variant.endswith("whole arrays"):  # no row blocks (a lax.map the partitioner keeps whole)
        scene = dataclasses.replace(scene, block_rows=None)
    carry = integrate.initial_carry(scene, search, p, params, 10.0)
    jax.block_until_ready(carry)
    n = carry.particles.n
    frozen = _Frozen(search)

    def physics(c, prm):
        f, _ = integrate.forces(scene, frozen, c.particles, c.nbrs, prm)
        de, _ = integrate.heating(scene, f, c.particles, c.particles.v, prm)
        return f.dv, de

    step = integrate.make_step(scene, search)
    chunk = jax.jit(lambda c, prm: integrate.scan_steps(step, c, prm, 10))
    phys = jax.jit(physics)
    ref = None
    if variant.startswith("two devices"):
        devs = jax.devices()
        if len(devs) < 2:
            raise SystemExit(f"two devices asked for, {len(devs)} found")
        mesh = Mesh(np.array(devs[:2]), ("p",))
        ref = jax.block_until_ready(phys(carry, params))  # unsharded, for the check
        carry = _shard_like(carry, n, NamedSharding(mesh, P("p")), NamedSharding(mesh, P()))
    split = sum(
        len(a.sharding.device_set) > 1 and not a.sharding.is_fully_replicated
        for a in jax.tree.leaves(carry)
        if hasattr(a, "sharding")
    )
    f_first, f_s, f_out = _time(phys, (carry, params), reps)
    c_first, c_s, c_out = _time(chunk, (carry, params), max(1, reps // 3))
    diff = None
    if ref is not None:
        diff = max(
            float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / (np.max(np.abs(b)) + 1e-30))
            for a, b in zip(f_out, ref, strict=True)
        )
    return {
        "variant": variant,
        "n": n,
        "dtype": dtype,
        "devices": len(jax.devices()),
        "physics_compile_s": f_first - f_s,
        "physics_s": f_s,
        "step_compile_s": c_first - c_s,
        "s_per_step": c_s / 10,
        "particle_steps_per_s": n / (c_s / 10),
        "max_rel_diff_vs_one_device": diff,
        "overflow": bool(c_out.overflow),
        "split_leaves": split,
    }


def _spawn(variant: str, n_side: int, dtype: str, reps: int) -> dict:
    env = dict(os.environ)
    flags = env.get("XLA_FLAGS", "")
    if variant.startswith("two devices"):
        flags += " --xla_force_host_platform_device_count=2"
    env["XLA_FLAGS"] = flags.strip()
    cmd = [sys.executable, __file__, "--point", variant, "--n-side", str(n_side),
           "--dtype", dtype, "--reps", str(reps)]  # fmt: skip
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=3600)
    if r.returncode != 0:
        tail = (r.stderr.strip().splitlines() or ["no output"])[-1]
        return {"variant": variant, "note": f"failed: {tail[:200]}"}
    return json.loads(r.stdout.strip().splitlines()[-1])


def write(rows: list[dict], out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    keys = ["variant", "n", "dtype", "devices", "physics_s", "physics_compile_s",
            "s_per_step", "step_compile_s", "particle_steps_per_s",
            "max_rel_diff_vs_one_device", "note"]  # fmt: skip
    with open(out / "sharding.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, keys, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    base = next((r for r in rows if r.get("variant") == "one core" and "physics_s" in r), None)

    def speedup(r, k):
        return f"{base[k] / r[k]:.2f}" if base and k in r else ""

    lines = ["| variant | N | physics s | × one core | s/step (10-step chunk) | × one core | "
             "particle-steps/s | max rel. diff |", "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        if "physics_s" not in r:
            lines.append(f"| {r['variant']} | | {r.get('note', '')} | | | | | |")
            continue
        d = r["max_rel_diff_vs_one_device"]
        lines.append(
            f"| {r['variant']} | {r['n']} | {r['physics_s']:.3f} | {speedup(r, 'physics_s')} | "
            f"{r['s_per_step']:.3f} | {speedup(r, 's_per_step')} | "
            f"{r['particle_steps_per_s']:.3g} | {'' if d is None else f'{d:.1e}'} |"
        )
    (out / "sharding.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if "physics_s" in r]
    fig, ax = plt.subplots(figsize=(6, 3.5))
    xs = range(len(ok))
    ax.bar([x - 0.2 for x in xs], [r["physics_s"] for r in ok], 0.4, label="physics alone")
    ax.bar([x + 0.2 for x in xs], [r["s_per_step"] for r in ok], 0.4, label="full step")
    ax.set_xticks(list(xs), [r["variant"] for r in ok])
    ax.set_ylabel("seconds")
    if ok:
        ax.set_title(f"3D box, {ok[0]['n']} particles, {ok[0]['dtype']}, 2-core CPU")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "sharding.png", dpi=120)
    print(f"wrote {out / 'sharding.md'}, .csv, .png")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-side", type=int, default=46)
    ap.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    ap.add_argument("--reps", type=int, default=6)
    ap.add_argument("--point", choices=VARIANTS, help=argparse.SUPPRESS)
    ap.add_argument("--out", type=Path, default=Path("results/experiments"))
    a = ap.parse_args(argv)
    if a.n_side < 8 or a.reps < 1:
        ap.error(f"need --n-side >= 8 and --reps >= 1, got {a.n_side}, {a.reps}")
    if a.point:
        if a.point == "one core":
            os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
        print(json.dumps(point(a.point, a.n_side, a.dtype, a.reps)))
        return 0
    rows = []
    for v in VARIANTS:
        print(f"{v} ...", flush=True)
        rows.append(_spawn(v, a.n_side, a.dtype, a.reps))
    write(rows, a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
