import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jsph import kernels

ALL = sorted(kernels.KERNELS)


def radial_integral(k, dim, h=0.7, n=200_001):
    """Integral of W over R^dim by radial quadrature (trapezoid), support included."""
    r = np.linspace(0.0, k.support * h, n)
    w = np.asarray(k.w(jnp.asarray(r), h, dim))
    shell = {1: 2.0, 2: 2 * math.pi * r, 3: 4 * math.pi * r**2}[dim]
    return np.trapezoid(w * shell, r)


@pytest.mark.parametrize("name", ALL)
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_normalised(name, dim):
    # the Gaussian is truncated at 3h, so its integral has a step error of order 1e-5
    tol = 1e-4 if name == "gaussian" else 1e-6
    assert radial_integral(kernels.get(name), dim) == pytest.approx(1.0, abs=tol)


@pytest.mark.parametrize("name", ALL)
def test_normalised_on_a_2d_grid(name):
    """Cartesian quadrature in 2D, independent of the radial formula."""
    k, h = kernels.get(name), 0.3
    s = k.support * h
    g = np.linspace(-s, s, 1201)
    dx = g[1] - g[0]
    X, Y = np.meshgrid(g, g)
    w = np.asarray(k.w(jnp.asarray(np.hypot(X, Y)), h, 2))
    assert w.sum() * dx * dx == pytest.approx(1.0, abs=2e-4)


@pytest.mark.parametrize("name", ALL)
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_gradient_matches_autodiff(name, dim):
    k = kernels.get(name)
    h = 0.4
    r = jnp.linspace(0.01, k.support * h * 0.999, 257)
    auto = jax.vmap(jax.grad(lambda rr: k.w(rr, h, dim)))(r)
    np.testing.assert_allclose(k.dw_dr(r, h, dim), auto, rtol=1e-10, atol=1e-12)
    auto_h = jax.vmap(jax.grad(lambda hh, rr: k.w(rr, hh, dim)), in_axes=(None, 0))(h, r)
    np.testing.assert_allclose(k.dw_dh(r, h, dim), auto_h, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("name", ALL)
def test_compact_support_and_positive(name):
    k = kernels.get(name)
    r = jnp.linspace(0, 2 * k.support, 1001)
    w = k.w(r, 1.0, 3)
    assert jnp.all(w >= 0)
    assert jnp.all(w[r >= k.support] == 0)
    assert jnp.all(k.dw_dr(r, 1.0, 3) <= 1e-15)  # monotone decreasing


def test_unknown_kernel_is_named():
    with pytest.raises(ValueError, match="unknown kernel 'box'"):
        kernels.get("box")
