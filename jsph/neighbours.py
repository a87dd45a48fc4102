"""Neighbour lists in a dense format: ``idx[a, k]`` is the k-th neighbour of particle a, and
the value ``N`` (one past the last particle) marks an empty slot.  Self-pairs are excluded.

* 1D: jax-md's cell lists refuse dimension 1, so the line is searched by sorting:
  ``argsort`` + two ``searchsorted`` give each particle's window of candidates in
  O(N log N), exactly (no candidate beyond the cutoff, none missed).  The cut-off is per
  pair, (c_a + c_b) / 2 (or max(c_a, c_b), ``pairs="max"``, for grad-h's own-h kernels),
  and the last order is reused while it still sorts the line.
* 2D/3D, ``GridNeighbours`` (the default): a cell search by sorting.  Particles are sorted by
  cell (z fastest), so each column of 3 (or 5) neighbouring cells along the last axis is one
  contiguous run of the sorted order; candidates are gathered run by run, tested against the
  search radius and compacted into K slots, in row blocks so memory stays bounded.  The list
  keeps the positions it was built at and rebuilds (inside the jitted step, ``lax.cond``)
  only when some point has moved more than half the skin.  ``native=True`` builds the same
  list in jsph's compiled C++ (``native.grid_build``; 15x faster in 3D).
* 2D/3D, ``CellNeighbours``: jax-md's cell lists (``partition.neighbor_list``, imported
  lazily: ``import jax_md`` costs seconds) behind the grid search's interface, so every
  2D/3D scene can take it (``choose``; ``--search jax-md`` on the commands).  The box is
  checked to be at least 3 cutoffs on every side, because jax-md silently falls back to an
  all-pairs search otherwise.  It lists every pair within the one cut-off r_cutoff + skin
  (the grid search: within each pair's mean radius + skin), so its rows are wider, and
  its dense candidate buffers hold 3^d cells of the fullest cell's capacity per point:
  measured on the pipe at a tenth of its size (11 500 points with the images), the same
  L1 as the grid search, 4.4x the grid's XLA step time and 10x its peak memory
  (``experiments/search.py``).  The grid search stays the default.

Every search exposes ``allocate(x, radius, extra_capacity, rows, live)`` (host, sizes the
buffers), ``stale``, ``rebuild``, ``update`` (pure, jit-able) and ``grow`` (host), and its
list carries ``did_buffer_overflow``: a list whose buffer was too small is truncated, so
callers must check that flag and reallocate (``integrate.run`` does).
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

__all__ = [
    "SortedList",
    "SortedNeighbours",
    "GridList",
    "GridNeighbours",
    "CellList",
    "CellNeighbours",
    "SEARCHES",
    "check_search",
    "describe",
    "choose",
    "brute_force",
    "make",
    "pairs_of",
]


class SortedList(NamedTuple):
    """A 1D neighbour list built by sorting."""

    idx: Array  # [N, K] int, N marks an empty slot
    did_buffer_overflow: Array  # bool scalar: some particle had more than K candidates
    max_count: Array  # int scalar: the largest candidate count seen (self included)
    order: Array  # [N] int: the sorted order of the last build, tried first at the next


@dataclass(frozen=True)
class SortedNeighbours:
    """1D neighbour search by sorting; the cut-off may change from call to call.

    ``cutoff`` is one radius for all, or one per particle, c_a: a and b are neighbours when
    |x_a - x_b| < (c_a + c_b) / 2, so with c_a = support x h_a the list holds exactly the
    pairs inside the pair-mean kernel's support.  Each row's candidates are the sorted run
    from its first partner to its last, found by a running max of x_b + c_b / 2 and a
    running min of x_b - c_b / 2, so only the rows near a wide neighbour get a long run; K
    slots hold a run, and a longer run is an overflow.  With ``pairs="max"`` they are
    neighbours when |x_a - x_b| < max(c_a, c_b), the pairs inside either one's own kernel
    (grad-h); the run is found alike, with x_b +- c_b and a's own reach c_a.
    The order of the last build is kept and reused while it still sorts the points (in 1D
    particles keep their order, so the sort is skipped on almost every step).

    Parameters
    ----------
    capacity_multiplier
        Headroom given to the buffer when allocating, on top of the largest candidate count.
    pairs
        "mean" or "max": the pair cut-off from the two radii, as above.
    """

    capacity_multiplier: float = 1.25
    pairs: str = "mean"

    def __post_init__(self):
        if self.pairs not in ("mean", "max"):
            raise ValueError(f"SortedNeighbours pairs must be 'mean' or 'max', got {self.pairs!r}")

    def _window(self, xs, cs, xp):
        """Each sorted point's run of candidates [lo, hi) (``xp``: numpy or jax.numpy)."""
        if self.pairs == "mean":
            # b < a is a partner iff x_b + c_b / 2 > x_a - c_a / 2; b > a, mirrored
            half = 0.5 * cs
            reach_in = xp.maximum.accumulate(xs + half)
            reach_out = xp.minimum.accumulate((xs - half)[::-1])[::-1]
            lo = xp.searchsorted(reach_in, xs - half, "left")
            return lo, xp.searchsorted(reach_out, xs + half, "right")
        # b < a is a partner iff x_b > x_a - c_a or x_b + c_b > x_a; b > a, mirrored
        reach_in = xp.maximum.accumulate(xs + cs)
        reach_out = xp.minimum.accumulate((xs - cs)[::-1])[::-1]
        lo = xp.minimum(
            xp.searchsorted(xs, xs - cs, "left"), xp.searchsorted(reach_in, xs, "right")
        )
        hi = xp.maximum(
            xp.searchsorted(xs, xs + cs, "right"), xp.searchsorted(reach_out, xs, "left")
        )
        return lo, hi

    def _within(self, d, ca, cb):
        return d < (jnp.maximum(ca, cb) if self.pairs == "max" else 0.5 * (ca + cb))

    def _build(self, x: Array, cutoff, capacity: int, order=None) -> SortedList:
        xs1 = x[:, 0]
        n = xs1.shape[0]
        c = jnp.broadcast_to(jnp.asarray(cutoff, xs1.dtype), (n,))
        if order is None:
            order = jnp.argsort(xs1)
        else:  # keep the last order while it sorts the points
            xp = xs1[order]
            order = jax.lax.cond(
                jnp.all(xp[1:] >= xp[:-1]), lambda: order, lambda: jnp.argsort(xs1)
            )
        xs, cs = xs1[order], c[order]
        lo, hi = self._window(xs, cs, jnp)
        rank = jnp.zeros(n, order.dtype).at[order].set(jnp.arange(n, dtype=order.dtype))
        pos = lo[rank][:, None] + jnp.arange(capacity)[None, :]  # [N, K] in sorted order
        valid = pos < hi[rank][:, None]
        at = jnp.clip(pos, 0, n - 1)
        cand = order[at]
        me = jnp.arange(n, dtype=order.dtype)[:, None]
        within = self._within(jnp.abs(xs[at] - xs1[:, None]), c[:, None], cs[at])
        valid = valid & (cand != me) & within
        count = jnp.max(hi - lo)
        return SortedList(
            idx=jnp.where(valid, cand, n),
            did_buffer_overflow=count > capacity,
            max_count=count,
            order=order,
        )

    def with_capacity(self, x: Array, cutoff, capacity: int) -> SortedList:
        """Build the list with exactly ``capacity`` slots per particle (host call, jitted:
        run op by op, the build compiled each primitive on its own, 5 s at start-up)."""
        x = jnp.asarray(x)
        return _sorted_build(self, x, jnp.asarray(cutoff, x.dtype), int(capacity))

    def allocate(self, x: Array, cutoff, extra_capacity: int = 0) -> SortedList:
        """Size the buffer for the current positions (host call) and build the list."""
        xs1 = np.asarray(x)[:, 0]
        order = np.argsort(xs1)
        xs = xs1[order]
        c = np.broadcast_to(np.asarray(cutoff, float), xs1.shape)[order]
        lo, hi = self._window(xs, c, np)
        count = hi - lo
        capacity = int(np.ceil(count.max() * self.capacity_multiplier)) + extra_capacity
        return self.with_capacity(x, cutoff, max(capacity, 1))

    def update(self, x: Array, nbrs: SortedList, cutoff) -> SortedList:
        """Rebuild the list at the same capacity (pure; cutoff may be traced)."""
        return self._build(x, cutoff, nbrs.idx.shape[1], nbrs.order)

    def grow(self, x: Array, nbrs: SortedList, cutoff) -> SortedList:
        """Reallocate after an overflow, with room for the largest count seen."""
        need = max(int(nbrs.max_count), nbrs.idx.shape[1] + 1)
        return self.with_capacity(x, cutoff, int(np.ceil(need * self.capacity_multiplier)))


@functools.partial(jax.jit, static_argnums=(0, 3))
def _sorted_build(search: SortedNeighbours, x, cutoff, capacity: int) -> SortedList:
    return search._build(x, cutoff, capacity)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class GridList:
    """A 2D/3D neighbour list built by the sorted cell search (``GridNeighbours``).

    ``idx`` has one row per query point (the first ``rows`` points) and N_points marks an
    empty slot.  ``ref`` and ``ref_radius`` are the positions and the (inflated) radii it
    was built with.
    """

    idx: Array  # [R, K] int
    ref: Array  # [M, d] positions at the last build
    ref_radius: Array  # [M] radii the list covers (the build's radii times 1 + margin)
    did_buffer_overflow: Array  # sticky: a row or a cell run exceeded its buffer
    max_count: Array  # the largest neighbour count seen at a build
    max_run: Array  # the largest cell-run occupancy seen at a build
    rebuilds: Array  # builds since allocation
    run_cap: int = field(metadata=dict(static=True), default=1)
    # split lists (GridNeighbours(split=True)) also hold each pair once, b > a:
    half: Array | None = None  # [R, W] a row's first W entries b > a, left-packed
    spill: Array | None = None  # [S, 2] (a, b) of the entries past W; empty: (R, M)
    width: int = field(metadata=dict(static=True), default=0)  # W
    spill_cap: int = field(metadata=dict(static=True), default=0)  # S
    # GridNeighbours(native=True, mirror=True): for b = idx[a, k] < R with b > a, the slot
    # of a in row b (else -1), for the compiled sums' each-pair-once passes
    mirror: Array | None = None


@dataclass(frozen=True)
class GridNeighbours:
    """Cell search by sorting in 1D, 2D or 3D, with a skin (see the module docstring).

    A pair (a, b) is listed when |x_ab| < (R_a + R_b) / 2 + skin, with R the per-point
    interaction radius (kernel support times h) inflated by ``radius_margin``: exactly the
    support of a kernel evaluated at the pair mean h_ab.  So a dense region's particles list
    only their own few neighbours, not all those within the sparse region's radius.  The
    list stays valid while every point's displacement plus half its radius growth stays
    under ``skin / 2``; ``update`` rebuilds it inside the jitted step when that fails.

    Parameters
    ----------
    lo, hi : a box holding every point; points outside are clipped into the edge cells
        (still found, only less efficiently).
    r_cutoff : the largest interaction radius the search supports (sets the cell size).
    skin : extra search radius.
    radius_margin : radii are inflated by this factor at a build (extra reach, like skin).
    cells_per_reach : cells per search reach along each axis.
    block : query rows evaluated together (bounds the candidate buffer's memory).
    split : also keep each pair once (``split_pairs``): the entries b > a of each row, the
        first W of them in a dense [R, W] array and the rest in a flat spill list.  For
        the pair-once sums of ``integrate`` (symmetric schemes); rebuilt with the list.
    mirror : (with ``native``) also keep ``GridList.mirror``, so that the compiled pair sums
        evaluate each pair once (``native.density(once=True)``, ``native.momentum(mirror=)``).
    native : build with jsph's compiled search (``native.grid_build``): the same list (but
        for pairs at the search radius itself, to rounding), with no candidate buffer
        (``block`` and the run capacity unused).  At 97 336 points in 3D (188 000 with the
        ghost images), one core: 0.22 s a build, against 3.6 s.
    """

    lo: tuple[float, ...]
    hi: tuple[float, ...]
    r_cutoff: float
    skin: float = 0.0
    radius_margin: float = 0.0
    capacity_multiplier: float = 1.25
    cells_per_reach: int = 2
    block: int = 2048
    split: bool = False
    native: bool = False
    mirror: bool = False

    def __post_init__(self):
        if len(self.lo) not in (1, 2, 3) or len(self.hi) != len(self.lo):
            raise ValueError(
                f"GridNeighbours needs a 1D, 2D or 3D box, got lo={self.lo} hi={self.hi}"
            )
        if not self.r_cutoff > 0 or not self.skin >= 0:
            raise ValueError(f"need r_cutoff > 0 and skin >= 0, got {self.r_cutoff}, {self.skin}")
        if np.any(np.asarray(self.hi) <= np.asarray(self.lo)):
            raise ValueError(f"box hi={self.hi} must exceed lo={self.lo} on every axis")

    @property
    def reach(self) -> float:
        return self.r_cutoff + self.skin

    def _grid(self):
        cell = self.reach / self.cells_per_reach
        side = np.asarray(self.hi) - np.asarray(self.lo)
        shape = tuple(int(k) for k in np.maximum(np.ceil(side / cell), 1))
        return cell, shape

    def _runs(self, x):
        """Sorted order, and for each point the [start, stop) of its cell columns' runs."""
        cell, shape = self._grid()
        c = jnp.floor((x - jnp.asarray(self.lo, x.dtype)) / cell).astype(jnp.int32)
        c = jnp.clip(c, 0, jnp.asarray(shape, jnp.int32) - 1)
        lin = c[:, 0]
        for d in range(1, len(shape)):
            lin = lin * shape[d] + c[:, d]  # the last axis varies fastest
        # points far outside the box (empty image slots) sort last and join no cell
        lo = jnp.asarray(self.lo, x.dtype) - self.reach
        hi = jnp.asarray(self.hi, x.dtype) + self.reach
        absent = jnp.any((x < lo) | (x > hi), axis=-1)
        lin = jnp.where(absent, int(np.prod(shape)), lin)
        order = jnp.argsort(lin)
        slin = lin[order]
        k = self.cells_per_reach
        dim = len(shape)
        if dim == 1:  # one column: the whole line
            col = jnp.zeros((x.shape[0], 1), jnp.int32)
            ok = jnp.ones((x.shape[0], 1), bool)
        else:
            offs = np.stack(np.meshgrid(*[np.arange(-k, k + 1)] * (dim - 1), indexing="ij"), -1)
            offs = jnp.asarray(offs.reshape(-1, dim - 1), jnp.int32)  # [C, d-1]
            lead = c[:, None, :-1] + offs[None]  # [M, C, d-1] neighbour columns
            ok = jnp.all((lead >= 0) & (lead < jnp.asarray(shape[:-1], jnp.int32)), axis=-1)
            col = lead[..., 0]
            for d in range(1, dim - 1):
                col = col * shape[d] + lead[..., d]
        zl = jnp.clip(c[:, None, -1] - k, 0, shape[-1] - 1)
        zh = jnp.clip(c[:, None, -1] + k, 0, shape[-1] - 1)
        start = jnp.searchsorted(slin, col * shape[-1] + zl, side="left")
        stop = jnp.searchsorted(slin, col * shape[-1] + zh, side="right")
        stop = jnp.where(ok, stop, start)
        return order, start, stop

    def _radius(self, x, radius):
        r = jnp.full(x.shape[0], self.r_cutoff, x.dtype) if radius is None else radius
        return jnp.broadcast_to(jnp.asarray(r, x.dtype), x.shape[:1]) * (1 + self.radius_margin)

    def _build(self, x, rad, rows: int, capacity: int, run_cap: int, rebuilds, width: int = 0,
               spill_cap: int = 0) -> GridList:  # fmt: skip
        m = x.shape[0]
        if self.native:
            idx, max_count, max_run = self._native_build(x, rad, rows, capacity)
            return self._finish(x, rad, idx, max_count, max_count > capacity, max_run, rebuilds,
                                run_cap, width, spill_cap)  # fmt: skip
        order, start, stop = self._runs(x)
        xs, rs = x[order], rad[order]  # sorted copies: each run is a contiguous slice
        nb_ = self.block
        pad = (-rows) % nb_
        ids = jnp.concatenate([jnp.arange(rows), jnp.full(pad, rows)]).reshape(-1, nb_)
        slot = jnp.arange(run_cap)

        def one_block(a):
            a_safe = jnp.minimum(a, m - 1)
            pos = start[a_safe][..., None] + slot  # [B, C, run_cap] positions in sorted order
            valid = (pos < stop[a_safe][..., None]).reshape(a.shape[0], -1)
            pos = jnp.clip(pos, 0, m - 1).reshape(a.shape[0], -1)
            d = xs[pos] - x[a_safe][:, None, :]
            reach = 0.5 * (rs[pos] + rad[a_safe][:, None]) + self.skin
            cand = order[pos]
            valid = valid & (jnp.sum(d * d, axis=-1) < reach * reach) & (cand != a[:, None])
            valid = valid & (a < rows)[:, None]
            rank = jnp.cumsum(valid, axis=1) - 1
            count = rank[:, -1] + 1
            tgt = jnp.where(valid & (rank < capacity), rank, capacity)  # capacity = dropped
            out = jnp.full((a.shape[0], capacity + 1), m, dtype=jnp.int32)
            out = out.at[jnp.arange(a.shape[0])[:, None], tgt].set(cand.astype(jnp.int32))
            return out[:, :capacity], jnp.max(count)

        idx, counts = jax.lax.map(one_block, ids)
        idx = idx.reshape(-1, capacity)[:rows]
        max_count = jnp.max(counts)
        max_run = jnp.max(stop - start)
        over = (max_count > capacity) | (max_run > run_cap)
        return self._finish(x, rad, idx, max_count, over, max_run, rebuilds, run_cap, width,
                            spill_cap)  # fmt: skip

    def _native_build(self, x, rad, rows: int, capacity: int):
        from . import native

        cell, shape = self._grid()
        return native.grid_build(x, rad, rows=rows, capacity=capacity, lo=self.lo, hi=self.hi,
                                 shape=shape, cell=cell, k=self.cells_per_reach, skin=self.skin,
                                 reach=self.reach)  # fmt: skip

    def _finish(self, x, rad, idx, max_count, over, max_run, rebuilds, run_cap, width,
                spill_cap) -> GridList:  # fmt: skip
        m = x.shape[0]
        half = spill = mirror = None
        if width:
            half, spill, n_spill = split_pairs(idx, m, width, spill_cap)
            over = over | (n_spill > spill_cap)
        if self.native and self.mirror:
            from . import native

            mirror, missing = native.mirror(idx, m)
            over = over | (missing > 0)  # an asymmetric list: only a truncated row makes one
        return GridList(
            idx=idx,
            ref=x,
            ref_radius=rad,
            did_buffer_overflow=over,
            max_count=max_count,
            max_run=max_run,
            rebuilds=jnp.asarray(rebuilds, jnp.int32),
            run_cap=run_cap,
            half=half,
            spill=spill,
            width=width,
            spill_cap=spill_cap,
            mirror=mirror,
        )

    def _with_split(self, lst: GridList, factor: float | None = None) -> GridList:
        """Size the pair-once arrays for this list (host): W minimises the work R W + 2 x
        (entries past W), since a spilled pair costs about two in the dense rows; the spill
        gets ``capacity_multiplier`` times today's count, + 64; after an overflow (``grow``)
        twice it plus one per row, because compression adds pairs past W faster than pairs
        in all (a pipe shock overflowed 1.25x + 64 within 10 steps, and 1.25x again after;
        a spill of 1.25x + R held, but slowed the box's step by 15 %)."""
        if not self.split:
            return lst
        idx = np.asarray(lst.idx)
        m = lst.ref.shape[0]
        count = ((idx > np.arange(idx.shape[0])[:, None]) & (idx < m)).sum(axis=1)
        ws = np.arange(int(count.max(initial=0)) + 1)
        past_of = np.array([np.maximum(count - w, 0).sum() for w in ws])  # past W, per W
        w = int(ws[np.argmin(idx.shape[0] * ws + 2 * past_of)])
        w = max(w, 1)
        past = np.maximum(count - w, 0).sum()
        if factor is None:
            cap = int(np.ceil(past * self.capacity_multiplier)) + 64
        else:
            cap = int(np.ceil(past * factor)) + idx.shape[0]
        half, spill, _ = _split_jit(lst.idx, m, w, cap)
        return dataclasses.replace(lst, half=half, spill=spill, width=w, spill_cap=cap)

    def _too_far(self, radius) -> Array:
        return jnp.max(jnp.asarray(radius)) > self.r_cutoff

    def allocate(
        self, x: Array, radius=None, extra_capacity: int = 0, rows=None, live=None
    ) -> GridList:
        """Size the buffers for the current points (host call) and build the list.

        ``radius``: per-point interaction radii (or one for all; default ``r_cutoff``);
        ``rows``: the number of leading points that get a neighbour row (default all);
        ``live``: unused here (empty image slots, parked far away, fall in an edge cell
        and list nothing), taken for the interface ``CellNeighbours`` shares.
        """
        x = jnp.asarray(x)
        rows = x.shape[0] if rows is None else int(rows)
        _refuse_radius(self, radius, grown=False)
        rad = self._radius(x, radius)
        if self.native:
            from . import native

            if not native.available():  # before anything is traced
                raise RuntimeError(
                    f"GridNeighbours(native=True): the compiled search is unavailable: "
                    f"{native.why_unavailable()}"
                )
            run_cap = 1  # no candidate buffer
        else:
            run_cap = int(np.ceil(int(_grid_max_run(self, x)) * self.capacity_multiplier)) + 1
        probe = _grid_build(self, x, rad, rows, 1, run_cap)
        cap = int(np.ceil(int(probe.max_count) * self.capacity_multiplier)) + extra_capacity
        return self._with_split(_grid_build(self, x, rad, rows, max(cap, 1), run_cap))

    def stale(self, x: Array, nbrs: GridList, radius=None, live=None) -> Array:
        """True when a point moved more than half the skin, or a radius outgrew the list's."""
        # a pair not listed was at least (R_a + R_b)/2 + skin apart at the build; it may
        # interact once its separation has shrunk, plus its radii grown, by the skin:
        # so rebuild when some point's displacement plus half its radius growth passes
        # half the skin (radius growth spends the skin exactly like motion)
        use = jnp.sqrt(jnp.sum((x - nbrs.ref) ** 2, axis=-1))
        if radius is not None:
            grown = jnp.asarray(radius) * (1 + self.radius_margin) - nbrs.ref_radius
            use = use + 0.5 * jnp.maximum(grown, 0.0)
        return jnp.max(use) > 0.5 * self.skin

    def rebuild(self, x: Array, nbrs: GridList, radius=None, live=None) -> GridList:
        """Build at the same capacities (pure); the overflow flag is sticky."""
        rad = self._radius(x, radius)
        shape = nbrs.idx.shape
        new = self._build(x, rad, shape[0], shape[1], nbrs.run_cap, nbrs.rebuilds + 1,
                          nbrs.width, nbrs.spill_cap)  # fmt: skip
        return dataclasses.replace(
            new,
            did_buffer_overflow=new.did_buffer_overflow | nbrs.did_buffer_overflow,
            max_count=jnp.maximum(new.max_count, nbrs.max_count),
            max_run=jnp.maximum(new.max_run, nbrs.max_run),
        )

    def update(self, x: Array, nbrs: GridList, radius=None, live=None) -> GridList:
        """Rebuild if stale (pure, ``lax.cond``; ``live`` unused, as in ``allocate``).

        A radius beyond ``r_cutoff`` marks the list overflowed: never silently truncated.
        """
        new = jax.lax.cond(
            self.stale(x, nbrs, radius),
            lambda: self.rebuild(x, nbrs, radius),
            lambda: nbrs,
        )
        if radius is not None:
            flag = new.did_buffer_overflow | self._too_far(radius)
            new = dataclasses.replace(new, did_buffer_overflow=flag)
        return new

    def grow(self, x: Array, nbrs: GridList, radius=None, live=None) -> GridList:
        """Reallocate after an overflow, with room for the largest counts seen."""
        x = jnp.asarray(x)
        _refuse_radius(self, radius, grown=True)
        k = nbrs.idx.shape[1]
        cap = int(np.ceil(max(int(nbrs.max_count), k + 1) * self.capacity_multiplier))
        run = int(np.ceil(max(int(nbrs.max_run), nbrs.run_cap) * self.capacity_multiplier)) + 1
        run = 1 if self.native else run
        lst = _grid_build(self, x, self._radius(x, radius), nbrs.idx.shape[0], cap, run)
        return self._with_split(lst, factor=2.0)  # a spill that overflowed once: room to grow


def _refuse_radius(search, radius, *, grown: bool) -> None:
    """Refuse (host) interaction radii beyond what ``search`` (grid or jax-md) covers."""
    if radius is None or not bool(search._too_far(radius)):
        return
    big = float(jnp.max(jnp.asarray(radius)))
    if grown:
        raise ValueError(
            f"an interaction radius grew to {big:g}, beyond the neighbour search's r_cutoff "
            f"{search.r_cutoff:g}: rebuild the scene with a larger r_cutoff"
        )
    raise ValueError(
        f"interaction radius {big:g} exceeds the search's r_cutoff {search.r_cutoff:g}"
    )


def split_pairs(idx: Array, m: int, width: int, spill_cap: int):
    """Each pair of a full list once: (half [R, W], spill [S, 2], entries past W).

    Row a keeps its entries b > a (every image, whose index exceeds every row's, is kept),
    the first ``width`` of them left-packed in ``half`` (empty: ``m``) and the rest as (a, b)
    rows of ``spill`` (empty: (R, m)); the count past ``width`` is returned so that a caller
    can flag a spill that did not fit.  Pure ``jnp``.
    """
    rows = idx.shape[0]
    a = jnp.arange(rows, dtype=idx.dtype)[:, None]
    keep = (idx > a) & (idx < m)
    rank = jnp.cumsum(keep, axis=1) - 1
    tgt = jnp.where(keep & (rank < width), rank, width)
    half = jnp.full((rows, width + 1), m, idx.dtype).at[a, tgt].set(idx)[:, :width]
    past = (keep & (rank >= width)).reshape(-1)
    pos = jnp.cumsum(past) - 1
    n_past = jnp.sum(past)
    slot = jnp.where(past & (pos < spill_cap), pos, spill_cap)
    pair = jnp.stack([jnp.broadcast_to(a, idx.shape).reshape(-1), idx.reshape(-1)], -1)
    empty = jnp.asarray([rows, m], idx.dtype)
    spill = jnp.broadcast_to(empty, (spill_cap + 1, 2)).at[slot].set(pair)[:spill_cap]
    return half, spill, n_past


_split_jit = jax.jit(split_pairs, static_argnums=(1, 2, 3))


# host-side builds, jitted (op by op, every primitive of a build compiled on its own)
@functools.partial(jax.jit, static_argnums=(0,))
def _grid_max_run(search: GridNeighbours, x):
    _, start, stop = search._runs(x)
    return jnp.max(stop - start)


@functools.partial(jax.jit, static_argnums=(0, 3, 4, 5))
def _grid_build(search: GridNeighbours, x, rad, rows: int, capacity: int, run_cap: int):
    return search._build(x, rad, rows, capacity, run_cap, 0)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class CellList:
    """A jax-md neighbour list (``CellNeighbours``) behind ``GridList``'s interface.

    ``idx`` is jax-md's dense list cut to the first ``rows`` points (jax-md gives every
    point a row; images need none), with N_points marking an empty slot as in jax-md.
    """

    nl: object  # jax_md.partition.NeighborList over the search positions
    did_buffer_overflow: Array  # sticky: jax-md's cell or neighbour buffer, or a point
    # outside the box (jax-md's cells wrap, so it would lose pairs)
    rebuilds: Array  # builds since allocation
    rows: int = field(metadata=dict(static=True), default=0)

    @property
    def idx(self) -> Array:
        return self.nl.idx[: self.rows]


@dataclass(frozen=True)
class CellNeighbours:
    """jax-md's cell-list neighbour list (``partition.neighbor_list``) in 2D or 3D, behind
    the same interface as ``GridNeighbours``, so that any 2D/3D scene can take it.

    A pair is listed when |x_ab| < ``r_cutoff`` + ``skin`` (one radius for all: a superset
    of the grid search's pair-mean radii, whose extra pairs lie beyond every kernel's
    support and add exact zeros).  The list is rebuilt when a point moved more than half
    the skin (``stale``), by jax-md inside the jitted step.  Positions are shifted by
    ``lo``; every point that matters must lie in the box [lo, hi] (jax-md's cells wrap
    around, so a point outside would lose its pairs: such a point marks the list
    overflowed, and ``allocate`` refuses it).  Empty image slots (``live`` False) are
    searched at sites of their own, a lattice of spacing just over the search radius in a
    slab beyond the box's far end on the first axis (``_sites``): they list nothing and do
    not crowd a cell (parked on one point, their pairs and jax-md's cell capacity, which is
    the fullest cell's, would grow with their number).

    Parameters
    ----------
    lo, hi : the box; every side at least 3 search radii (jax-md silently searches all
        pairs otherwise, so a smaller box is refused).
    r_cutoff : the largest interaction radius; skin : extra search radius.
    capacity_multiplier : jax-md's room above the counts at allocation.
    park_rows : points with rows may be empty too (an open end's spare slots, waiting
        outside the box): every point, not only the image slots, has a site for when
        ``live`` marks it empty.
    """

    lo: tuple[float, ...]
    hi: tuple[float, ...]
    r_cutoff: float
    skin: float = 0.0
    capacity_multiplier: float = 1.25
    park_rows: bool = False

    def __post_init__(self):
        side = np.asarray(self.hi) - np.asarray(self.lo)
        if len(side) not in (2, 3):
            raise ValueError(f"CellNeighbours needs a 2D or 3D box, got {len(side)} sides")
        if not self.r_cutoff > 0 or not self.skin >= 0:
            raise ValueError(f"need r_cutoff > 0 and skin >= 0, got {self.r_cutoff}, {self.skin}")
        if np.any(side < 3.0 * self.reach):
            raise ValueError(
                f"box sides {side.tolist()} must each be at least 3x the search radius "
                f"{self.reach:g}: jax-md would silently fall back to an all-pairs search"
            )

    @property
    def reach(self) -> float:
        return self.r_cutoff + self.skin

    def _sites(self, g: int) -> tuple[np.ndarray, np.ndarray]:
        """Sites for ``g`` image slots when empty, and the box side that holds them (host).

        Site k lies on a lattice of spacing 1.01 x the search radius in layers beyond
        ``hi`` on the first axis, the first layer one spacing past it: no two sites, and no
        site and point of the box, are within the search radius.
        """
        lo, hi = np.asarray(self.lo, float), np.asarray(self.hi, float)
        step = 1.01 * self.reach
        across = np.maximum(np.floor((hi[1:] - lo[1:]) / step).astype(int), 1)
        k = np.arange(g)
        layer, rest = np.divmod(k, int(np.prod(across)))
        sites = np.empty((g, len(lo)))
        sites[:, 0] = hi[0] + step * (1 + layer)
        for i, j in enumerate(np.unravel_index(rest, tuple(across))):
            sites[:, i + 1] = lo[i + 1] + step * (0.5 + j)
        side = hi - lo
        side[0] += step * (2 + (int(layer.max()) if g else 0))
        return sites, side

    def _fns(self, g: int):
        from jax_md import partition, space  # lazy: importing jax_md takes seconds

        disp, _ = space.free()
        return partition.neighbor_list(
            disp,
            jnp.asarray(self._sites(g)[1]),
            r_cutoff=self.r_cutoff,
            dr_threshold=self.skin,  # jax-md lists within r_cutoff + dr_threshold
            capacity_multiplier=self.capacity_multiplier,
            format=partition.Dense,
        )

    def _positions(self, x: Array, rows: int, live) -> tuple[Array, Array]:
        """Search positions (shifted by ``lo``) and whether a live point is outside the box."""
        lo = jnp.asarray(self.lo, x.dtype)
        hi = jnp.asarray(self.hi, x.dtype)
        live = jnp.ones(x.shape[0], bool) if live is None else jnp.asarray(live)
        outside = jnp.any(live & jnp.any((x < lo) | (x >= hi), axis=-1))
        start = self._first_site(x.shape[0], rows)
        g = x.shape[0] - start
        if g:
            sites = jnp.asarray(self._sites(g)[0], x.dtype)
            x = x.at[start:].set(jnp.where(live[start:, None], x[start:], sites))
        return x - lo, outside

    def _first_site(self, n: int, rows: int) -> int:
        """The first point with a site: 0 with ``park_rows``, else the first image slot."""
        return 0 if self.park_rows else rows

    def _too_far(self, radius) -> Array:
        return jnp.max(jnp.asarray(radius)) > self.r_cutoff

    def allocate(
        self, x: Array, radius=None, extra_capacity: int = 0, rows=None, live=None
    ) -> CellList:
        """Size jax-md's buffers for the current points and build the list (host call).

        ``radius``: per-point interaction radii (checked against ``r_cutoff``); ``rows``:
        the leading points that get a row (default all); ``live``: False marks an empty
        slot (see the class docstring).
        """
        x = jnp.asarray(x)
        rows = x.shape[0] if rows is None else int(rows)
        _refuse_radius(self, radius, grown=False)
        y, outside = self._positions(x, rows, live)
        if bool(outside):
            live_ = np.ones(x.shape[0], bool) if live is None else np.asarray(live)
            xs = np.asarray(x)
            bad = live_ & np.any((xs < self.lo) | (xs >= self.hi), axis=-1)
            i = int(np.argmax(bad))
            raise ValueError(
                f"point {i} at {xs[i].tolist()} is outside the jax-md search box "
                f"lo={self.lo} hi={self.hi}"
            )
        g = x.shape[0] - self._first_site(x.shape[0], rows)
        nl = self._fns(g).allocate(y, extra_capacity=extra_capacity)
        return CellList(nl, nl.did_buffer_overflow != 0, jnp.asarray(0, jnp.int32), rows)

    def stale(self, x: Array, nbrs: CellList, radius=None, live=None) -> Array:
        """True when a point moved more than half the skin since the last build."""
        y, _ = self._positions(x, nbrs.rows, live)
        moved = jnp.sum((y - nbrs.nl.reference_position) ** 2, axis=-1)
        return jnp.max(moved) > (0.5 * self.skin) ** 2

    def rebuild(self, x: Array, nbrs: CellList, radius=None, live=None) -> CellList:
        """Build at the same capacities (pure); the overflow flag is sticky."""
        y, outside = self._positions(x, nbrs.rows, live)
        # jax-md rebuilds inside update() when a point moved dr_threshold / 2 from its
        # reference position: an unreachable reference makes it rebuild now
        far = nbrs.nl.set(reference_position=jnp.full_like(y, jnp.inf))
        nl = far.update(y)
        over = nbrs.did_buffer_overflow | (nl.did_buffer_overflow != 0) | outside
        return CellList(nl, over, nbrs.rebuilds + 1, nbrs.rows)

    def update(self, x: Array, nbrs: CellList, radius=None, live=None) -> CellList:
        """Rebuild if stale (pure, ``lax.cond``); a radius beyond ``r_cutoff`` or a point
        outside the box marks the list overflowed: never silently truncated."""
        new = jax.lax.cond(
            self.stale(x, nbrs, radius, live),
            lambda: self.rebuild(x, nbrs, radius, live),
            lambda: nbrs,
        )
        flag = new.did_buffer_overflow | self._positions(x, nbrs.rows, live)[1]
        if radius is not None:
            flag = flag | self._too_far(radius)
        return dataclasses.replace(new, did_buffer_overflow=flag)

    def grow(self, x: Array, nbrs: CellList, radius=None, live=None) -> CellList:
        """Reallocate after an overflow (host call), with room to grow."""
        _refuse_radius(self, radius, grown=True)
        extra = int(0.5 * nbrs.nl.idx.shape[1]) + 1
        new = self.allocate(x, extra_capacity=extra, rows=nbrs.rows, live=live)
        return dataclasses.replace(new, rebuilds=nbrs.rebuilds + 1)


SEARCHES = ("grid", "jax-md")


def describe(search) -> str:
    """A search's name in results: "sorted" (1D), "grid", "grid (compiled)" or "jax-md"."""
    if isinstance(search, CellNeighbours):
        return "jax-md"
    if isinstance(search, GridNeighbours):
        return "grid (compiled)" if search.native else "grid"
    return "sorted"


def check_search(kind: str) -> None:
    """Refuse a search name other than ``SEARCHES``' (a scene configuration's ``search``)."""
    if kind not in SEARCHES:
        raise ValueError(f"search must be one of {', '.join(SEARCHES)}, got {kind!r}")


def choose(search, kind: str = "grid", park_rows: bool = False):
    """The search of a 2D/3D scene as ``kind`` names it: ``"grid"`` keeps jsph's grid search
    (``GridNeighbours``), ``"jax-md"`` gives jax-md's cell list over the same box, cut-off
    and skin (``CellNeighbours``; ``park_rows`` for a scene with open ends, whose spare
    slots wait outside the box).  A 1D search (sorting) has no jax-md counterpart."""
    check_search(kind)
    if kind == "grid":
        return search
    if not isinstance(search, GridNeighbours) or len(search.lo) == 1:
        raise ValueError("search='jax-md' needs a 2D or 3D scene (jax-md has no 1D cell lists)")
    return CellNeighbours(
        lo=search.lo, hi=search.hi, r_cutoff=search.r_cutoff, skin=search.skin,
        capacity_multiplier=search.capacity_multiplier, park_rows=park_rows,
    )  # fmt: skip


def make(dim: int, *, lo=None, hi=None, r_cutoff=None, skin: float = 0.0):
    """The neighbour search for a dimension: sorting in 1D, the sorted cell grid in 2D/3D."""
    if dim == 1:
        return SortedNeighbours()
    return GridNeighbours(lo=tuple(lo), hi=tuple(hi), r_cutoff=float(r_cutoff), skin=skin)


def brute_force(x, cutoff: float) -> set[tuple[int, int]]:
    """All ordered pairs (a, b), a != b, with |x_a - x_b| < cutoff (a numpy reference)."""
    x = np.asarray(x, dtype=float)
    d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=-1)
    a, b = np.nonzero((d < cutoff) & ~np.eye(len(x), dtype=bool))
    return set(zip(a.tolist(), b.tolist(), strict=True))


def pairs_of(idx, cutoff: float | None = None, x=None, n_points=None) -> set[tuple[int, int]]:
    """The set of ordered pairs a dense list holds (optionally only those within cutoff).

    ``n_points``: the empty-slot marker, when the list has fewer rows than points.
    """
    idx = np.asarray(idx)
    n = idx.shape[0] if n_points is None else n_points
    a, k = np.nonzero(idx < n)
    b = idx[a, k]
    if cutoff is not None:
        x = np.asarray(x, dtype=float)
        keep = np.linalg.norm(x[a] - x[b], axis=-1) < cutoff
        a, b = a[keep], b[keep]
    return set(zip(a.tolist(), b.tolist(), strict=True))
