"""Forces evaluated in row blocks (``Scene.block_rows``) equal the whole-array evaluation."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from jsph import integrate
from jsph.scenes import box, layers


@pytest.mark.parametrize("boundary, energy_form", [("ghost", "own"), ("lj+dynamic", "symmetric")])
def test_blocked_forces_match_whole_arrays(boundary, energy_form):
    scene, p, params, search = box.build(dim=2, n=12, boundary=boundary)
    x = np.asarray(p.x)
    pulse = 1 + 0.5 * np.exp(-np.sum((x - 0.5) ** 2, axis=1) / 0.02)
    p = p._replace(e=jnp.asarray(pulse / 0.4))
    whole = dataclasses.replace(scene, energy_form=energy_form, block_rows=None)
    parts = dataclasses.replace(whole, block_rows=37)  # not a divisor of the row count
    assert integrate.blocked(parts) and not integrate.blocked(whole)
    a = integrate.run(whole, p, params, t_end=0.03, search=search)
    b = integrate.run(parts, p, params, t_end=0.03, search=search)
    assert a.steps == b.steps > 3
    for k in ("x", "v", "e", "rho"):
        np.testing.assert_allclose(
            getattr(b.particles, k), getattr(a.particles, k), rtol=1e-12, atol=1e-14
        )


def test_blocked_falls_back_where_it_does_not_apply():
    scene, *_ = box.build(dim=2, n=8)
    assert not integrate.blocked(dataclasses.replace(scene, block_rows=16, switch=True))
    two = layers.build(layers.Layers(n=8))[0]  # two phases: the interface pressure form
    assert not integrate.blocked(dataclasses.replace(two, block_rows=16))
    with pytest.raises(ValueError, match="block_rows must be a positive count"):
        dataclasses.replace(scene, block_rows=0)
