import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from jsph import native
from jsph import neighbours as nb


def jump_1d(n=400):
    """The shock tube's layout: 4:1 spacing ratio across x = 0."""
    return np.concatenate(
        [
            -0.6 + 0.6 / (0.8 * n) * np.arange(int(0.8 * n)),
            0.6 / (0.2 * n) * np.arange(1, int(0.2 * n) + 1),
        ]
    )[:, None]


def jump_nd(dim, seed=0):
    """Random points, four times denser for x < 0, in [-1, 1] x [0, 1]^(dim-1)."""
    rng = np.random.default_rng(seed)
    dense = (
        rng.uniform(size=(1600, dim)) * np.r_[1.0, np.ones(dim - 1)] - np.r_[1.0, np.zeros(dim - 1)]
    )
    sparse = rng.uniform(size=(400, dim))
    return np.concatenate([dense, sparse])


@pytest.mark.parametrize("cutoff", [0.004, 0.03, 0.3])
def test_sorted_1d_matches_brute_force(cutoff):
    x = jump_1d()
    search = nb.SortedNeighbours()
    nbrs = search.allocate(jnp.asarray(x), cutoff)
    assert not bool(nbrs.did_buffer_overflow)
    assert nb.pairs_of(nbrs.idx) == nb.brute_force(x, cutoff)


def test_sorted_1d_unsorted_input_and_update():
    rng = np.random.default_rng(1)
    x = jump_1d()[rng.permutation(400)]
    search = nb.SortedNeighbours()
    nbrs = search.allocate(jnp.asarray(x), 0.03)
    y = x + rng.normal(scale=1e-3, size=x.shape)
    nbrs = search.update(jnp.asarray(y), nbrs, 0.03)
    assert not bool(nbrs.did_buffer_overflow)
    assert nb.pairs_of(nbrs.idx) == nb.brute_force(y, 0.03)


def _mean_cutoff_pairs(x, c):
    """Ordered pairs with |x_a - x_b| < (c_a + c_b) / 2 (numpy reference)."""
    d = np.abs(x[:, None, 0] - x[None, :, 0])
    a, b = np.nonzero((d < 0.5 * (c[:, None] + c[None, :])) & ~np.eye(len(x), dtype=bool))
    return set(zip(a.tolist(), b.tolist(), strict=True))


def test_sorted_1d_per_particle_cutoff_is_the_pair_mean():
    x = jump_1d()
    c = 3.0 * np.where(x[:, 0] < 0, 0.6 / 320, 0.6 / 80)  # support x h, h jumps 4x at 0
    search = nb.SortedNeighbours()
    nbrs = search.allocate(jnp.asarray(x), c)
    assert not bool(nbrs.did_buffer_overflow)
    want = _mean_cutoff_pairs(x, c)
    assert nb.pairs_of(nbrs.idx) == want
    # a row's run reaches from its first partner to its last (sorted), no further
    rank = np.argsort(np.argsort(x[:, 0]))
    span = {}
    for a, b in want:
        lo, hi = span.get(a, (rank[a], rank[a]))
        span[a] = (min(lo, rank[b]), max(hi, rank[b]))
    longest = max(hi - lo + 1 for lo, hi in span.values())
    assert nbrs.idx.shape[1] == int(np.ceil(longest * search.capacity_multiplier))
    # fewer slots than one radius (the largest) for all: the dense side lists its own few
    wide = search.allocate(jnp.asarray(x), float(c.max()))
    assert nbrs.idx.shape[1] < wide.idx.shape[1]
    assert want < nb.pairs_of(wide.idx)


def _max_cutoff_pairs(x, c):
    """Ordered pairs with |x_a - x_b| < max(c_a, c_b) (numpy reference)."""
    d = np.abs(x[:, None, 0] - x[None, :, 0])
    a, b = np.nonzero((d < np.maximum(c[:, None], c[None, :])) & ~np.eye(len(x), dtype=bool))
    return set(zip(a.tolist(), b.tolist(), strict=True))


def test_sorted_1d_max_rule_lists_the_pairs_inside_either_radius():
    """pairs="max": |x_ab| < max(c_a, c_b), as grad-h's own-h kernels need; the dense side's
    runs stay short away from the jump, so K is well under one (the largest) radius's."""
    rng = np.random.default_rng(3)
    x = jump_1d()[rng.permutation(400)]
    c = 3.6 * np.where(x[:, 0] < 0, 0.6 / 320, 0.6 / 80)
    search = nb.SortedNeighbours(pairs="max")
    nbrs = search.allocate(jnp.asarray(x), c)
    assert not bool(nbrs.did_buffer_overflow)
    want = _max_cutoff_pairs(x, c)
    assert nb.pairs_of(nbrs.idx) == want
    assert _mean_cutoff_pairs(x, c) < want  # more than the pair mean's
    wide = search.allocate(jnp.asarray(x), float(c.max()))
    assert 2 * nbrs.idx.shape[1] < wide.idx.shape[1]
    y = x + rng.normal(scale=2e-4, size=x.shape)  # the jitted update agrees
    new = search.update(jnp.asarray(y), nbrs, jnp.asarray(c))
    assert not bool(new.did_buffer_overflow)
    assert nb.pairs_of(new.idx) == _max_cutoff_pairs(y, c)
    with pytest.raises(ValueError, match="'mean' or 'max'"):
        nb.SortedNeighbours(pairs="min")


def test_sorted_1d_update_after_particles_swap_places():
    """The kept order no longer sorts the line: the update sorts again, and the list is right."""
    x = jump_1d()
    c = np.full(len(x), 0.01)
    search = nb.SortedNeighbours()
    nbrs = search.allocate(jnp.asarray(x), c)
    y = x.copy()
    y[[10, 11]] = y[[11, 10]]
    y[200, 0] += 0.004  # past several neighbours
    new = search.update(jnp.asarray(y), nbrs, jnp.asarray(c))
    assert not bool(new.did_buffer_overflow)
    assert nb.pairs_of(new.idx) == _mean_cutoff_pairs(y, c)
    assert not np.array_equal(np.asarray(new.order), np.asarray(nbrs.order))
    again = search.update(jnp.asarray(y), new, jnp.asarray(c))  # order kept: same list
    np.testing.assert_array_equal(np.asarray(again.idx), np.asarray(new.idx))


def test_sorted_1d_overflow_detected_and_grown():
    x = jump_1d()
    search = nb.SortedNeighbours()
    nbrs = search.allocate(jnp.asarray(x), 0.01)
    squeezed = jnp.asarray(x * 0.5)  # twice as many candidates per particle
    over = search.update(squeezed, nbrs, 0.01)
    assert bool(over.did_buffer_overflow)
    assert nb.pairs_of(over.idx) != nb.brute_force(np.asarray(squeezed), 0.01)  # truncated
    grown = search.grow(squeezed, over, 0.01)
    assert not bool(grown.did_buffer_overflow)
    assert nb.pairs_of(grown.idx) == nb.brute_force(np.asarray(squeezed), 0.01)


@pytest.mark.parametrize("dim", [2, 3])
def test_cell_list_matches_brute_force(dim):
    x = jump_nd(dim)
    cutoff = 0.15 if dim == 2 else 0.3
    lo = (-1.0,) + (0.0,) * (dim - 1)
    hi = (1.0,) + (1.0,) * (dim - 1)
    # jax-md needs every side >= 3 cutoffs: pad the thin directions
    pad = 3 * cutoff
    lo = tuple(min(a, -pad / 2) if i else a for i, a in enumerate(lo))
    hi = tuple(max(b, pad) if i else b for i, b in enumerate(hi))
    search = nb.CellNeighbours(lo=lo, hi=hi, r_cutoff=cutoff)
    nbrs = search.allocate(jnp.asarray(x))
    assert not bool(nbrs.did_buffer_overflow)
    assert nb.pairs_of(nbrs.idx, cutoff, x) == nb.brute_force(x, cutoff)


def test_cell_list_overflow_detected():
    x = jump_nd(2)
    search = nb.CellNeighbours(lo=(-1.0, -0.5), hi=(1.0, 1.0), r_cutoff=0.1)
    nbrs = search.allocate(jnp.asarray(x))
    over = search.update(jnp.asarray(x * np.r_[0.3, 1.0]), nbrs)  # compress along x
    assert bool(over.did_buffer_overflow)


def test_cell_list_refuses_small_box():
    with pytest.raises(ValueError, match="at least 3x the search radius"):
        nb.CellNeighbours(lo=(0.0, 0.0), hi=(1.0, 0.2), r_cutoff=0.1)


def _grid(dim, r_cutoff, skin=0.0, **kw):
    lo = (-1.0,) + (0.0,) * (dim - 1)
    return nb.GridNeighbours(
        lo=lo, hi=(1.0,) * dim, r_cutoff=r_cutoff, skin=skin, radius_margin=0.0, **kw
    )


def _pairs_within(x, radius, skin=0.0):
    """Brute-force pairs with |x_ab| < (R_a + R_b)/2 + skin."""
    x = np.asarray(x)
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    reach = 0.5 * (radius[:, None] + radius[None]) + skin
    a, b = np.nonzero((d < reach) & ~np.eye(len(x), dtype=bool))
    return set(zip(a.tolist(), b.tolist(), strict=True))


NATIVE = pytest.param(True, id="native", marks=pytest.mark.skipif(
    not native.available(), reason=f"no compiled search: {native.why_unavailable()}"))  # fmt: skip


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("cells_per_reach", [1, 2])
@pytest.mark.parametrize("compiled", [False, NATIVE])
@pytest.mark.slow
def test_grid_matches_brute_force_with_per_point_radii(dim, cells_per_reach, compiled):
    x = jump_nd(dim)
    rng = np.random.default_rng(3)
    radius = rng.uniform(0.05, 0.12, size=len(x))
    search = _grid(dim, 0.12, skin=0.02, cells_per_reach=cells_per_reach, block=256,
                   native=compiled)  # fmt: skip
    nbrs = search.allocate(jnp.asarray(x), jnp.asarray(radius))
    assert not bool(nbrs.did_buffer_overflow)
    assert nb.pairs_of(nbrs.idx) == _pairs_within(x, radius, 0.02)


@pytest.mark.skipif(not native.available(), reason="no compiled search")
@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
@pytest.mark.slow
def test_native_grid_lists_what_the_jax_build_lists_in_its_order(dim, dtype):
    """Rows (fewer than the points), far-away image slots, per-point radii: the same
    [R, K] array, slot by slot, and the same counts."""
    rng = np.random.default_rng(dim)
    x = np.concatenate([jump_nd(dim), np.full((20, dim), 1e6)])
    radius = rng.uniform(0.03, 0.1, size=len(x))
    search = _grid(dim, 0.1, skin=0.01)
    xs, rs = jnp.asarray(x, dtype), jnp.asarray(radius, dtype)
    want = search.allocate(xs, rs, rows=len(x) - 30)
    got = dataclasses.replace(search, native=True).allocate(xs, rs, rows=len(x) - 30)
    assert got.idx.shape == want.idx.shape
    np.testing.assert_array_equal(got.idx, want.idx)
    assert int(got.max_count) == int(want.max_count)


@pytest.mark.parametrize("compiled", [False, NATIVE])
def test_grid_rebuilds_only_past_half_the_skin(compiled):
    x = jnp.asarray(jump_nd(3))
    search = _grid(3, 0.1, skin=0.04, native=compiled)
    nbrs = search.allocate(x)
    step = np.random.default_rng(5).normal(size=x.shape)
    step *= 0.019 / np.linalg.norm(step, axis=1, keepdims=True)  # each moved 0.019 < skin / 2
    jiggled = np.asarray(x) + step
    kept = search.update(jnp.asarray(jiggled), nbrs)
    assert int(kept.rebuilds) == 0
    moved = x + 0.021 / np.sqrt(3)
    rebuilt = search.update(moved, nbrs)
    assert int(rebuilt.rebuilds) == 1
    assert nb.pairs_of(rebuilt.idx) == nb.brute_force(np.asarray(moved), 0.14)
    # the list that was kept still holds every pair now within the cutoff
    assert nb.brute_force(jiggled, 0.1) <= nb.pairs_of(kept.idx)


@pytest.mark.parametrize("compiled", [False, NATIVE])
def test_grid_rows_and_absent_points(compiled):
    x = jump_nd(2)
    far = np.full((50, 2), 1e6)  # empty image slots: far outside the box
    pts = jnp.asarray(np.concatenate([x, far]))
    search = _grid(2, 0.1, native=compiled)
    nbrs = search.allocate(pts, rows=1000)
    assert nbrs.idx.shape[0] == 1000
    want = {(a, b) for a, b in nb.brute_force(x, 0.1) if a < 1000}
    assert nb.pairs_of(nbrs.idx, n_points=len(pts)) == want
    assert int(nbrs.max_run) < 200  # the far points did not pile into one cell


@pytest.mark.parametrize("compiled", [False, NATIVE])
def test_grid_overflow_detected_and_grown(compiled):
    x = jump_nd(2)
    search = _grid(2, 0.1, native=compiled)
    nbrs = search.allocate(jnp.asarray(x))
    squeezed = jnp.asarray(x * np.r_[0.3, 1.0])  # compress along x
    over = search.update(squeezed, nbrs)
    assert bool(over.did_buffer_overflow)
    grown = search.grow(squeezed, over)
    while bool(grown.did_buffer_overflow):
        grown = search.grow(squeezed, grown)
    assert nb.pairs_of(grown.idx) == nb.brute_force(np.asarray(squeezed), 0.1)


@pytest.mark.parametrize("compiled", [False, NATIVE])
def test_grid_flags_a_radius_beyond_its_cutoff(compiled):
    x = jnp.asarray(jump_nd(2))
    search = _grid(2, 0.1, native=compiled)
    nbrs = search.allocate(x, 0.08)
    assert not bool(search.update(x, nbrs, jnp.full(len(x), 0.09)).did_buffer_overflow)
    assert bool(search.update(x, nbrs, jnp.full(len(x), 0.11)).did_buffer_overflow)
    with pytest.raises(ValueError, match="exceeds the search's r_cutoff"):
        search.allocate(x, 0.2)
