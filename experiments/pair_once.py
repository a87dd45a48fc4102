"""Each pair once: is a half neighbour list with a scatter faster than the full list?  (#5)

jsph's step evaluates every pair from both sides: row a lists b and row b lists a, so the
kernel, its gradient and the pair terms are computed twice.  The SPH sums are symmetric
(W_ab = W_ba, grad_a W_ab = -grad_b W_ba, the bracket t_ab = P_a/rho_a^2 + P_b/rho_b^2 +
Pi_ab = t_ba), so half the pairs suffice if each pair's term is also added to its other end.

This experiment takes the 3D benchmark box of ``jsph bench`` (ghost walls, a pressure pulse)
and its neighbour list, and times one evaluation of the same physics three ways:

* ``jsph``: ``integrate.forces`` + ``integrate.heating`` (the list held fixed), over whole
  arrays, in row blocks of 1024 (``Scene.block_rows``), and with each pair once (the split
  list of ``GridNeighbours(split=True)``, ``integrate.pair_once``: what the box now runs);
* ``full``: this file's compact version over the full list (each row sums its own pairs);
* ``half``: the list cut to b > a (ghost images, which have no rows, all kept) and compacted
  to the widest row's count; row sums for a, plus the mirrored terms onto b, either by
  ``jax.ops.segment_sum`` (a scatter) or gathered through a transpose map (for each b, the
  half-list slots that name it; built once per list):

    rho_a = m_a W(0) + sum_b m_b W_ab                                  # eq. (6)
    dv_a/dt = -sum_b m_b t_ab grad_a W_ab,  dv_b/dt += m_a t_ab grad_a W_ab      # eq. (5)
    de_a/dt = 1/2 sum_b m_b t_ab v_ab . grad_a W_ab  (the same term, x m_a, onto b)  # eq. (8)

Particles are on a lattice numbered lexicographically (as the box builds them), so about half
of each row's neighbours have the larger index.  The three results are checked against each
other (max relative difference).  Density, pressure (ideal gas), Monaghan viscosity,
momentum and the symmetric energy equation are in all three; the dt limit is in ``jsph`` only.

    python experiments/pair_once.py              # 46^3 = 97 336 particles, float32
    python experiments/pair_once.py --n-side 24  # quick
    python experiments/pair_once.py --out experiments/results   # the tracked results

Writes ``pair_once.{md,csv}`` under ``--out`` (default ``results/experiments``).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import functools
import sys
import time
from pathlib import Path


def _time(fn, args, reps: int):
    import jax

    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    t1 = time.perf_counter()
    for _ in range(reps):
        out = jax.block_until_ready(fn(*args))
    wall = (time.perf_counter() - t1) / reps
    return first - wall, wall, out


def half_list(idx, rows: int, n_pts: int):
    """The entries b > a of each row (images included: their index exceeds every row's),
    compacted to the left; width = the widest row's count; empty slots hold n_pts."""
    import jax.numpy as jnp
    import numpy as np

    a = np.arange(rows)[:, None]
    keep = (idx > a) & (idx < n_pts)
    # a stable sort on "not kept" moves the kept entries left, in their order
    order = np.argsort(~keep, axis=1, kind="stable")
    packed = np.where(np.take_along_axis(keep, order, axis=1),
                      np.take_along_axis(idx, order, axis=1), n_pts)  # fmt: skip
    width = int(keep.sum(axis=1).max())
    return jnp.asarray(packed[:, :width]), width


def two_widths(idx_half, n_pts: int):
    """Rows split in two by their count (the threshold that minimises the slots), each group
    with its own width: the wall rows, which keep all their images, no longer set the width
    of the interior ones."""
    import jax.numpy as jnp
    import numpy as np

    idx = np.asarray(idx_half)
    count = (idx < n_pts).sum(axis=1)
    best = None
    for w in np.unique(count):
        small = count <= w
        slots = small.sum() * w + (~small).sum() * count.max()
        if best is None or slots < best[0]:
            best = (slots, int(w))
    w = best[1]
    groups = []
    for sel, width in ((count <= w, w), (count > w, int(count.max()))):
        r = np.nonzero(sel)[0]
        if r.size:
            groups.append((jnp.asarray(r.astype(np.int32)), jnp.asarray(idx[r, :width])))
    return tuple(groups)


def transpose_map(idx_half, n: int):
    """For each particle b, the flat slots (a * K + k) of the half list that name b: so the
    mirrored terms are gathered instead of scattered.  Empty entries point one past the end
    (a zero appended there)."""
    import jax.numpy as jnp
    import numpy as np

    idx = np.asarray(idx_half)
    flat = idx.reshape(-1)
    pos = np.nonzero(flat < n)[0]
    b = flat[pos]
    order = np.argsort(b, kind="stable")
    b, pos = b[order], pos[order]
    counts = np.bincount(b, minlength=n)
    width = int(counts.max()) if counts.size else 0
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    rank = np.arange(b.size) - start[b]
    out = np.full((n, width), flat.size, np.int64)
    out[b, rank] = pos
    return jnp.asarray(out.astype(np.int32))


def make_rates(scene, n: int, half: bool, tmap=None):
    """Density, then dv/dt and de/dt (the symmetric eq. 8) from the list's pairs; with
    ``half``, the mirrored terms go onto b by ``segment_sum``, or by gathering through
    ``tmap`` (``transpose_map``) when given."""
    import jax
    import jax.numpy as jnp

    from jsph import physics

    kern, dim = scene.kernel, scene.dim
    eos = scene.eos

    def scatter(vals, j):  # onto b < n; images and empty slots to a dump row n
        jj = jnp.where(j < n, j, n).reshape(-1)
        flat = vals.reshape((jj.shape[0],) + vals.shape[2:])
        if tmap is not None:
            flat = jnp.concatenate([flat, jnp.zeros((1,) + flat.shape[1:], flat.dtype)])
            return jnp.sum(flat[tmap], axis=1)
        return jax.ops.segment_sum(flat, jj, num_segments=n + 1)[:n]

    def rates(xa, va, m_cols, h_cols, e, src_cols, groups, params):
        """``groups``: (rows, idx) pairs, each a set of rows with its own list width."""
        geo = [physics.geometry(xa, h_cols, j, kern, dim, row_ids=r) for r, j in groups]
        mj = [physics.gather(m_cols, j) for _, j in groups]
        mi = [m_cols[r][:, None] for r, _ in groups]
        rho = m_cols[:n] * kern.w(jnp.zeros(n, xa.dtype), h_cols[:n], dim)
        for (r, j), pg, mjg, mig in zip(groups, geo, mj, mi, strict=True):
            rho = rho.at[r].add(jnp.sum(mjg * pg.w, axis=1))  # eq. (6)
            if half:
                rho = rho + scatter(mig * pg.w, j)
        pres = eos.pressure(rho, e)
        c = eos.sound_speed(rho, e)
        rho_c, p_c, c_c = (src_cols(a) for a in (rho, pres, c))  # images: their sources'
        acc = jnp.zeros((n, dim), xa.dtype)
        de = jnp.zeros(n, xa.dtype)
        for (r, j), pg, mjg, mig in zip(groups, geo, mj, mi, strict=True):
            t_ab = physics.pressure_term(pg, p_c, rho_c)
            pi, _ = physics.viscosity(pg, va, rho_c, c_c, params)
            t_ab = jnp.where(pg.mask, t_ab + pi, 0.0)
            f = t_ab[..., None] * pg.dw  # t_ab grad_a W_ab
            acc = acc.at[r].add(-jnp.sum(mjg[..., None] * f, axis=1))  # eq. (5)
            vab = va[r][:, None, :] - physics.gather(va, j)
            g = 0.5 * jnp.sum(f * vab, axis=-1)  # 1/2 t_ab v_ab . grad_a W_ab
            de = de.at[r].add(jnp.sum(mjg * g, axis=1))  # eq. (8)
            if half:
                acc = acc + scatter(mig[..., None] * f, j)
                de = de + scatter(mig * g, j)
        return rho, acc, de

    return rates


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-side", type=int, default=46)
    ap.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--out", type=Path, default=Path("results/experiments"))
    a = ap.parse_args(argv)
    if a.n_side < 8 or a.reps < 1:
        ap.error(f"need --n-side >= 8 and --reps >= 1, got {a.n_side}, {a.reps}")
    import jax

    jax.config.update("jax_enable_x64", a.dtype == "float64")
    import jax.numpy as jnp
    import numpy as np

    from jsph import integrate
    from jsph.bench import _Frozen, _pulse_box

    scene, p, params, search = _pulse_box(3, a.n_side, a.dtype)
    scene = dataclasses.replace(scene, energy_form="symmetric", block_rows=None)
    split = integrate.initial_carry(scene, search, p, params, 10.0).nbrs
    search = dataclasses.replace(search, split=False)
    carry = integrate.initial_carry(scene, search, p, params, 10.0)
    p, nbrs = carry.particles, carry.nbrs
    n = p.n
    frozen = _Frozen(search)

    def jsph_physics(p, nbrs, prm, scene=scene):
        f, _ = integrate.forces(scene, frozen, p, nbrs, prm)
        de, _ = integrate.heating(scene, f, p, p.v, prm)
        return f.rho, f.dv, de

    blocked = dataclasses.replace(scene, block_rows=1024)  # as the benchmark box runs

    h = integrate.smoothing_length(scene, p)
    _, xa, va, cols, _, m_cols = integrate._columns(scene, frozen, p, nbrs, h)
    idx_full = np.asarray(nbrs.idx)
    n_pts = xa.shape[0]
    idx_half, width = half_list(idx_full, idx_full.shape[0], n_pts)
    pairs_full = int(np.sum(idx_full < n_pts))
    pairs_half = int(np.sum(np.asarray(idx_half) < n_pts))
    rows = []
    print(f"{n} particles, {n_pts - n} image slots; full list {idx_full.shape} "
          f"({pairs_full} pairs), half {tuple(idx_half.shape)} ({pairs_half} pairs)")  # fmt: skip
    ref = None
    tmap = transpose_map(idx_half, n)
    groups2 = {"half, two widths": two_widths(idx_half, n_pts),
               "full, two widths": two_widths(idx_full, n_pts)}  # fmt: skip
    ways = ("jsph", "jsph, row blocks", "jsph, each pair once", "full", "full, two widths",
            "half", "half, gathered", "half, two widths")  # fmt: skip
    for name in ways:
        if name.startswith("jsph"):
            sc = scene if name == "jsph" else blocked
            fn = jax.jit(functools.partial(jsph_physics, scene=sc))
            call = (p, split if "once" in name else nbrs, params)
        else:
            rates = make_rates(
                scene, n, half=name.startswith("half"), tmap=tmap if "gathered" in name else None
            )
            fn = jax.jit(lambda *z, _r=rates, _c=cols: _r(*z[:4], z[4], _c, z[5], z[6]))
            idx = nbrs.idx if name.startswith("full") else idx_half
            whole = ((jnp.arange(idx.shape[0], dtype=jnp.int32), idx),)
            groups = groups2.get(name, whole)
            call = (xa, va, m_cols, cols(h), p.e, groups, params)
        compile_s, wall, out = _time(fn, call, a.reps)
        rho, acc, de = (np.asarray(o)[:n] for o in out)
        acc = acc.reshape(n, -1)
        if ref is None:
            ref = (rho, acc, de)
        diff = max(
            float(np.max(np.abs(x - y)) / np.max(np.abs(y)))
            for x, y in zip((rho, acc, de), ref, strict=True)
        )
        whole = not (name.startswith("half") or "once" in name)
        slots = idx_full.shape[1] if whole else idx_half.shape[1]
        if name in groups2:
            slots = "/".join(str(j.shape[1]) for _, j in groups2[name])
        if "once" in name:  # the split list: dense width + spill
            g = integrate.grid_list(split)
            slots = f"{g.width} + spill {g.spill_cap}"
        pairs = pairs_full if whole else pairs_half
        rows.append({"way": name, "n": n, "dtype": a.dtype, "slots": slots, "pairs": pairs,
                     "compile_s": compile_s, "s": wall, "pairs_per_s": pairs / wall,
                     "max_rel_diff_vs_jsph": diff})  # fmt: skip
        print(f"{name}: {wall:.3f} s (compile {compile_s:.1f} s), diff {diff:.1e}", flush=True)
    write(rows, a.out, width)
    return 0


def write(rows: list[dict], out: Path, width: int) -> None:
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "pair_once.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    base = rows[0]["s"]
    lines = [
        "| way | N | dtype | slots/row | pairs evaluated | s per evaluation | × jsph | pairs/s "
        "| max rel. diff vs jsph |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['way']} | {r['n']} | {r['dtype']} | {r['slots']} | {r['pairs']} | "
            f"{r['s']:.3f} | {base / r['s']:.2f} | {r['pairs_per_s']:.3g} | "
            f"{r['max_rel_diff_vs_jsph']:.1e} |"
        )
    (out / "pair_once.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"wrote {out / 'pair_once.md'}, .csv (half list width {width})")


if __name__ == "__main__":
    sys.exit(main())
