"""Smoothing kernels W(r, h) and their radial derivatives, in 1, 2 and 3 dimensions.

Every kernel is written as ``W(r, h) = sigma_d / h**d * f(q)`` with ``q = r / h``; ``f`` has
compact support ``q < support``.  The gradient with respect to particle a's position is
``grad_a W_ab = dW/dr * (x_a - x_b) / r``.  A kernel object is a frozen, field-free dataclass,
so it is hashable and can sit in the static scene description.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax.numpy as jnp
from jax import Array

__all__ = ["Kernel", "CubicSpline", "QuinticSpline", "WendlandC2", "Gaussian", "KERNELS", "get"]


@dataclass(frozen=True)
class Kernel:
    """Base class: subclasses give ``support``, ``sigma(dim)``, ``f(q)`` and ``df(q)``."""

    name = "kernel"
    support = 2.0

    def sigma(self, dim: int) -> float:  # pragma: no cover - abstract
        raise NotImplementedError

    def f(self, q: Array, dim: int) -> Array:  # pragma: no cover - abstract
        raise NotImplementedError

    def df(self, q: Array, dim: int) -> Array:  # pragma: no cover - abstract
        raise NotImplementedError

    def w(self, r: Array, h: Array, dim: int) -> Array:
        """W(r, h), normalised so that its integral over R^dim is 1 (eq. 2)."""
        q = r / h
        return self.sigma(dim) / h**dim * self.f(q, dim)

    def dw_dr(self, r: Array, h: Array, dim: int) -> Array:
        """dW/dr at fixed h."""
        q = r / h
        return self.sigma(dim) / h ** (dim + 1) * self.df(q, dim)

    def dw_dh(self, r: Array, h: Array, dim: int) -> Array:
        """dW/dh at fixed r (used by grad-h corrections)."""
        q = r / h
        return -self.sigma(dim) / h ** (dim + 1) * (dim * self.f(q, dim) + q * self.df(q, dim))


def _check_dim(dim: int) -> None:
    if dim not in (1, 2, 3):
        raise ValueError(f"kernel dimension must be 1, 2 or 3, got {dim}")


@dataclass(frozen=True)
class CubicSpline(Kernel):
    """Monaghan & Lattanzio (1985) cubic B-spline, support 2h (Liu & Liu's default).

    f(q) = 1 - 3/2 q^2 + 3/4 q^3 (q < 1), 1/4 (2 - q)^3 (1 <= q < 2);
    sigma_d = 2/3, 10/(7 pi), 1/pi.
    """

    name = "cubic"
    support = 2.0

    def sigma(self, dim: int) -> float:
        _check_dim(dim)
        return (2.0 / 3.0, 10.0 / (7.0 * math.pi), 1.0 / math.pi)[dim - 1]

    def f(self, q, dim):
        a = jnp.clip(2.0 - q, 0.0)
        b = jnp.clip(1.0 - q, 0.0)
        return 0.25 * a**3 - b**3

    def df(self, q, dim):
        a = jnp.clip(2.0 - q, 0.0)
        b = jnp.clip(1.0 - q, 0.0)
        return -0.75 * a**2 + 3.0 * b**2


@dataclass(frozen=True)
class QuinticSpline(Kernel):
    """Morris (1996) quintic spline, support 3h.

    f(q) = (3-q)_+^5 - 6 (2-q)_+^5 + 15 (1-q)_+^5; sigma_d = 1/120, 7/(478 pi), 1/(120 pi).
    """

    name = "quintic"
    support = 3.0

    def sigma(self, dim: int) -> float:
        _check_dim(dim)
        return (1.0 / 120.0, 7.0 / (478.0 * math.pi), 1.0 / (120.0 * math.pi))[dim - 1]

    def f(self, q, dim):
        a, b, c = (jnp.clip(k - q, 0.0) for k in (3.0, 2.0, 1.0))
        return a**5 - 6.0 * b**5 + 15.0 * c**5

    def df(self, q, dim):
        a, b, c = (jnp.clip(k - q, 0.0) for k in (3.0, 2.0, 1.0))
        return -5.0 * (a**4 - 6.0 * b**4 + 15.0 * c**4)


@dataclass(frozen=True)
class WendlandC2(Kernel):
    """Wendland (1995) C2 kernel, support 2h (u = q/2).

    1D: f = (1-u)^3 (1+3u), sigma = 5/8;  2D/3D: f = (1-u)^4 (1+4u),
    sigma = 7/(4 pi) (2D), 21/(16 pi) (3D).
    """

    name = "wendland"
    support = 2.0

    def sigma(self, dim: int) -> float:
        _check_dim(dim)
        return (5.0 / 8.0, 7.0 / (4.0 * math.pi), 21.0 / (16.0 * math.pi))[dim - 1]

    def f(self, q, dim):
        u = jnp.clip(1.0 - 0.5 * q, 0.0)  # (1 - q/2)_+
        if dim == 1:
            return u**3 * (1.0 + 1.5 * q)
        return u**4 * (1.0 + 2.0 * q)

    def df(self, q, dim):
        u = jnp.clip(1.0 - 0.5 * q, 0.0)
        if dim == 1:
            return -1.5 * u**2 * (1.0 + 1.5 * q) + 1.5 * u**3
        return -2.0 * u**3 * (1.0 + 2.0 * q) + 2.0 * u**4


@dataclass(frozen=True)
class Gaussian(Kernel):
    """Gaussian of Gingold & Monaghan (1977), the paper's kernel, truncated at q = 3.

    f(q) = exp(-q^2) / (1 - tail_d) for q < 3, where tail_d is the mass of the untruncated
    Gaussian beyond 3h, so the truncated kernel still integrates to 1;
    sigma_d = pi^(-d/2) (the paper's alpha_d).
    """

    name = "gaussian"
    support = 3.0

    @staticmethod
    def _tail(dim: int) -> float:
        e9 = math.exp(-9.0)
        return (math.erfc(3.0), e9, math.erfc(3.0) + 6.0 / math.sqrt(math.pi) * e9)[dim - 1]

    def sigma(self, dim: int) -> float:
        _check_dim(dim)
        return math.pi ** (-0.5 * dim) / (1.0 - self._tail(dim))

    def f(self, q, dim):
        return jnp.where(q < 3.0, jnp.exp(-(q**2)), 0.0)

    def df(self, q, dim):
        return jnp.where(q < 3.0, -2.0 * q * jnp.exp(-(q**2)), 0.0)


KERNELS: dict[str, Kernel] = {
    k.name: k for k in (CubicSpline(), QuinticSpline(), WendlandC2(), Gaussian())
}


def get(name: str) -> Kernel:
    """Look a kernel up by name (``cubic``, ``quintic``, ``wendland``, ``gaussian``)."""
    try:
        return KERNELS[name]
    except KeyError:
        raise ValueError(f"unknown kernel {name!r}; choose one of {sorted(KERNELS)}") from None
