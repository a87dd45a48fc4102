"""Neighbour lists in a dense format: ``idx[a, k]`` is the k-th neighbour of particle a, and
the value ``N`` (one past the last particle) marks an empty slot.  Self-pairs are excluded.

* 1D: jax-md's cell lists refuse dimension 1, so the line is searched by sorting:
  ``argsort`` + two ``searchsorted`` give each particle's window of candidates in
  O(N log N), exactly (no candidate beyond the cutoff, none missed).
* 2D/3D: jax-md cell lists (imported lazily, ``import jax_md`` costs seconds), with a box
  checked to be at least 3 cutoffs on every side, because jax-md silently falls back to an
  all-pairs search otherwise.

Both kinds expose ``allocate(x)`` (host, sizes the buffer) and ``update(x, nbrs)`` (pure,
jit-able) and carry ``did_buffer_overflow``: a list whose buffer was too small is truncated,
so callers must check that flag and reallocate (see ``integrate.rollout``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jax import Array

__all__ = ["SortedList", "SortedNeighbours", "CellNeighbours", "brute_force", "make", "pairs_of"]


class SortedList(NamedTuple):
    """A 1D neighbour list built by sorting."""

    idx: Array  # [N, K] int, N marks an empty slot
    did_buffer_overflow: Array  # bool scalar: some particle had more than K candidates
    max_count: Array  # int scalar: the largest candidate count seen (self included)


@dataclass(frozen=True)
class SortedNeighbours:
    """1D neighbour search by sorting; the cutoff may change from call to call.

    Parameters
    ----------
    capacity_multiplier
        Headroom given to the buffer when allocating, on top of the largest candidate count.
    """

    capacity_multiplier: float = 1.25

    def _build(self, x: Array, cutoff, capacity: int) -> SortedList:
        xs1 = x[:, 0]
        n = xs1.shape[0]
        order = jnp.argsort(xs1)
        xs = xs1[order]
        lo = jnp.searchsorted(xs, xs - cutoff, side="left")
        hi = jnp.searchsorted(xs, xs + cutoff, side="right")
        pos = lo[:, None] + jnp.arange(capacity)[None, :]  # [N, K] positions in sorted order
        valid = pos < hi[:, None]
        cand = order[jnp.clip(pos, 0, n - 1)]
        me = order[:, None]
        dist = jnp.abs(xs1[cand] - xs1[me])
        valid = valid & (cand != me) & (dist < cutoff)
        nb_sorted = jnp.where(valid, cand, n)
        idx = jnp.zeros((n, capacity), dtype=nb_sorted.dtype).at[order].set(nb_sorted)
        count = jnp.max(hi - lo)
        return SortedList(idx=idx, did_buffer_overflow=count > capacity, max_count=count)

    def with_capacity(self, x: Array, cutoff, capacity: int) -> SortedList:
        """Build the list with exactly ``capacity`` slots per particle."""
        return self._build(jnp.asarray(x), cutoff, int(capacity))

    def allocate(self, x: Array, cutoff: float, extra_capacity: int = 0) -> SortedList:
        """Size the buffer for the current positions (host call) and build the list."""
        xs = np.sort(np.asarray(x)[:, 0])
        count = np.searchsorted(xs, xs + cutoff, "right") - np.searchsorted(xs, xs - cutoff)
        capacity = int(np.ceil(count.max() * self.capacity_multiplier)) + extra_capacity
        return self._build(jnp.asarray(x), cutoff, max(capacity, 1))

    def update(self, x: Array, nbrs: SortedList, cutoff) -> SortedList:
        """Rebuild the list at the same capacity (pure; cutoff may be traced)."""
        return self._build(x, cutoff, nbrs.idx.shape[1])

    def grow(self, x: Array, nbrs: SortedList, cutoff) -> SortedList:
        """Reallocate after an overflow, with room for the largest count seen."""
        need = max(int(nbrs.max_count), nbrs.idx.shape[1] + 1)
        return self._build(jnp.asarray(x), cutoff, int(np.ceil(need * self.capacity_multiplier)))


@dataclass(frozen=True)
class CellNeighbours:
    """jax-md cell-list neighbour list in 2D or 3D, over a free (non-periodic) box.

    Positions are shifted by ``lo`` so the box is ``[0, hi - lo)``.  The cutoff is fixed
    (``r_cutoff``); ``skin`` is the extra radius that lets the list survive motion of up to
    half a skin between rebuilds (jax-md's ``dr_threshold``).
    """

    lo: tuple[float, ...]
    hi: tuple[float, ...]
    r_cutoff: float
    skin: float = 0.0
    capacity_multiplier: float = 1.25

    def __post_init__(self):
        side = np.asarray(self.hi) - np.asarray(self.lo)
        if len(side) not in (2, 3):
            raise ValueError(f"CellNeighbours needs a 2D or 3D box, got {len(side)} sides")
        reach = self.r_cutoff + self.skin
        if np.any(side < 3.0 * reach):
            raise ValueError(
                f"box sides {side.tolist()} must each be at least 3x the search radius "
                f"{reach:g}: jax-md would silently fall back to an all-pairs search"
            )

    def _fns(self):
        from jax_md import partition, space  # lazy: importing jax_md takes seconds

        disp, _ = space.free()
        box = jnp.asarray(np.asarray(self.hi) - np.asarray(self.lo))
        return partition.neighbor_list(
            disp,
            box,
            r_cutoff=self.r_cutoff + self.skin,
            dr_threshold=self.skin,
            capacity_multiplier=self.capacity_multiplier,
            format=partition.Dense,
        )

    def _shift(self, x):
        return x - jnp.asarray(self.lo, dtype=x.dtype)

    def allocate(self, x: Array, cutoff=None, extra_capacity: int = 0):
        return self._fns().allocate(self._shift(jnp.asarray(x)), extra_capacity=extra_capacity)

    def update(self, x: Array, nbrs, cutoff=None):
        return nbrs.update(self._shift(x))

    def grow(self, x: Array, nbrs, cutoff=None):
        return self.allocate(x, extra_capacity=int(0.5 * nbrs.idx.shape[1]) + 1)


def make(dim: int, *, lo=None, hi=None, r_cutoff=None, skin: float = 0.0):
    """The neighbour search for a dimension: sorting in 1D, jax-md cell lists in 2D/3D."""
    if dim == 1:
        return SortedNeighbours()
    return CellNeighbours(lo=tuple(lo), hi=tuple(hi), r_cutoff=float(r_cutoff), skin=skin)


def brute_force(x, cutoff: float) -> set[tuple[int, int]]:
    """All ordered pairs (a, b), a != b, with |x_a - x_b| < cutoff (a numpy reference)."""
    x = np.asarray(x, dtype=float)
    d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=-1)
    a, b = np.nonzero((d < cutoff) & ~np.eye(len(x), dtype=bool))
    return set(zip(a.tolist(), b.tolist(), strict=True))


def pairs_of(idx, cutoff: float | None = None, x=None) -> set[tuple[int, int]]:
    """The set of ordered pairs a dense list holds (optionally only those within cutoff)."""
    idx = np.asarray(idx)
    n = idx.shape[0]
    a, k = np.nonzero(idx < n)
    b = idx[a, k]
    if cutoff is not None:
        x = np.asarray(x, dtype=float)
        keep = np.linalg.norm(x[a] - x[b], axis=-1) < cutoff
        a, b = a[keep], b[keep]
    return set(zip(a.tolist(), b.tolist(), strict=True))
