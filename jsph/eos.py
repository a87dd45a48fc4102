"""Equations of state: pressure and sound speed as pure functions of the particle fields.

Each EOS is a frozen dataclass (static, hashable) whose numbers are fixed scene constants.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
from jax import Array

__all__ = ["IdealGas", "Cole", "Phases", "PhaseEOS"]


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

    def density(self, p: Array, e: Array) -> Array:
        """The density at pressure p and energy e: rho = p / ((gamma - 1) e)."""
        return p / ((self.gamma - 1.0) * jnp.maximum(e, 1e-300))


@dataclass(frozen=True)
class Cole:
    """Cole (Tait) equation for weakly compressible water, eq. (13).

    p = B ((rho / rho0)^gamma - 1) + p_b, B = rho0 c0^2 / gamma,
    c = c0 (rho/rho0)^((gamma-1)/2).  The background pressure ``p_b`` (0 in eq. 13) keeps
    the pressure positive at a gas-liquid interface, where a negative one would pull the
    phases into each other (the tensile instability).
    """

    rho0: float = 1000.0
    c0: float = 10.0
    gamma: float = 7.0
    p_b: float = 0.0

    def __post_init__(self):
        for name in ("rho0", "c0", "gamma"):
            if not getattr(self, name) > 0:
                raise ValueError(f"Cole EOS needs {name} > 0, got {getattr(self, name)}")

    @property
    def b(self) -> float:
        return self.rho0 * self.c0**2 / self.gamma

    def pressure(self, rho: Array, e: Array | None = None) -> Array:
        return self.b * ((rho / self.rho0) ** self.gamma - 1.0) + self.p_b  # eq. (13)

    def sound_speed(self, rho: Array, e: Array | None = None) -> Array:
        return self.c0 * (rho / self.rho0) ** (0.5 * (self.gamma - 1.0))

    def density(self, p: Array, e: Array | None = None) -> Array:
        """The inverse of eq. (13): rho = rho0 (1 + (p - p_b) / B)^(1/gamma)."""
        q = jnp.maximum(1.0 + (p - self.p_b) / self.b, 1e-12)
        return self.rho0 * q ** (1.0 / self.gamma)


@dataclass(frozen=True)
class Phases:
    """One EOS per phase (a scene of several fluids): particle a uses ``eoses[phase_a]``.

    Its methods take the per-particle phase index; ``bind(phase)`` gives an object with the
    single-fluid interface (``pressure(rho, e)``, ``sound_speed``, ``density``).
    """

    eoses: tuple

    def __post_init__(self):
        if len(self.eoses) < 2:
            raise ValueError(f"Phases needs at least two EOSes, got {len(self.eoses)}")

    def bind(self, phase: Array) -> PhaseEOS:
        return PhaseEOS(self, phase)


@dataclass(frozen=True)
class PhaseEOS:
    """``Phases`` with the particles' phase indices bound (built inside a traced step)."""

    phases: Phases
    phase: Array

    def _pick(self, f) -> Array:
        out = f(self.phases.eoses[0])
        for k, eos in enumerate(self.phases.eoses[1:], start=1):
            out = jnp.where(self.phase == k, f(eos), out)
        return out

    def pressure(self, rho: Array, e: Array | None = None) -> Array:
        return self._pick(lambda q: q.pressure(rho, e))

    def sound_speed(self, rho: Array, e: Array | None = None) -> Array:
        return self._pick(lambda q: q.sound_speed(rho, e))

    def density(self, p: Array, e: Array | None = None) -> Array:
        return self._pick(lambda q: q.density(p, e))
