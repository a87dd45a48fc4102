"""Equations of state: pressure and sound speed as pure functions of the particle fields.

Each EOS is a frozen dataclass (static, hashable) whose numbers are fixed scene constants.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
from jax import Array

__all__ = ["IdealGas", "Cole"]


@dataclass(frozen=True)
class IdealGas:
    """Ideal gas: p = (gamma - 1) rho e, c = sqrt(gamma (gamma - 1) e)."""

    gamma: float = 1.4

    def __post_init__(self):
        if not self.gamma > 1.0:
            raise ValueError(f"gamma must be > 1 for an ideal gas, got gamma={self.gamma}")

    def pressure(self, rho: Array, e: Array) -> Array:
        return (self.gamma - 1.0) * rho * e

    def sound_speed(self, rho: Array, e: Array) -> Array:
        return jnp.sqrt(self.gamma * (self.gamma - 1.0) * jnp.clip(e, 0.0))

    def energy(self, rho, p):
        """Specific internal energy e = p / ((gamma - 1) rho)."""
        return p / ((self.gamma - 1.0) * rho)


@dataclass(frozen=True)
class Cole:
    """Cole (Tait) equation for weakly compressible water, eq. (13).

    p = B ((rho / rho0)^gamma - 1), B = rho0 c0^2 / gamma, c = c0 (rho/rho0)^((gamma-1)/2).
    """

    rho0: float = 1000.0
    c0: float = 10.0
    gamma: float = 7.0

    def __post_init__(self):
        for name in ("rho0", "c0", "gamma"):
            if not getattr(self, name) > 0:
                raise ValueError(f"Cole EOS needs {name} > 0, got {getattr(self, name)}")

    @property
    def b(self) -> float:
        return self.rho0 * self.c0**2 / self.gamma

    def pressure(self, rho: Array, e: Array | None = None) -> Array:
        return self.b * ((rho / self.rho0) ** self.gamma - 1.0)  # eq. (13)

    def sound_speed(self, rho: Array, e: Array | None = None) -> Array:
        return self.c0 * (rho / self.rho0) ** (0.5 * (self.gamma - 1.0))
