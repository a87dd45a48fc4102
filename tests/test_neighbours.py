import jax.numpy as jnp
import numpy as np
import pytest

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
