"""The two pytrees that flow through a step: particle state and differentiable parameters."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

__all__ = ["Particles", "Params"]


class Particles(NamedTuple):
    """Per-particle state (a pytree carried through ``lax.scan``).

    ``x, v`` are [N, dim]; the rest [N].  ``mobile`` is False for boundary particles, which
    keep their position, density and energy.  ``dv, de, drho`` are the rates at the current
    state (the leap-frog needs them at the start of each step).
    """

    x: Array
    v: Array
    rho: Array
    e: Array
    m: Array
    h: Array
    mobile: Array
    dv: Array
    de: Array
    drho: Array
    t: Array  # scalar time

    @property
    def n(self) -> int:
        return self.x.shape[0]

    @property
    def dim(self) -> int:
        return self.x.shape[1]

    @classmethod
    def create(cls, *, x, v, rho, e, m, h, mobile=None, t=0.0) -> Particles:
        """Particles with zero rates; ``x`` of shape [N] is taken as 1D."""
        x = jnp.asarray(x)
        if x.ndim == 1:
            x = x[:, None]
        v = jnp.asarray(v, dtype=x.dtype).reshape(x.shape)
        z = jnp.zeros(x.shape[0], dtype=x.dtype)
        mobile = jnp.ones(x.shape[0], bool) if mobile is None else jnp.asarray(mobile, bool)
        return cls(
            x=x,
            v=v,
            rho=jnp.asarray(rho, x.dtype) + z,
            e=jnp.asarray(e, x.dtype) + z,
            m=jnp.asarray(m, x.dtype) + z,
            h=jnp.asarray(h, x.dtype) + z,
            mobile=mobile,
            dv=jnp.zeros_like(x),
            de=z,
            drho=z,
            t=jnp.asarray(t, x.dtype),
        )


class Params(NamedTuple):
    """Differentiable parameters (a pytree; ``jax.grad`` is taken with respect to it).

    alpha, beta : Monaghan artificial viscosity coefficients, eq. (9).
    eps : the factor in varphi = eps * h_ab of eq. (10) (0.1 in the paper).
    alpha_u : artificial conductivity coefficient (used only when the scene turns it on).
    """

    alpha: Array | float = 1.0
    beta: Array | float = 1.0
    eps: Array | float = 0.1
    alpha_u: Array | float = 1.0
