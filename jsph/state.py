"""The two pytrees that flow through a step: particle state and differentiable parameters."""

from __future__ import annotations

import json
from pathlib import Path
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jax import Array

__all__ = ["Particles", "Params", "FIELDS", "learned_sensor", "LEARNED_SENSOR"]

# the fields a 1D gas profile is measured by, against an exact solution or a reference:
# density, velocity, pressure, specific internal energy
FIELDS = ("rho", "v", "p", "e")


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
    kind: Array  # [N] int: 0 fluid, 1 wall particle, 2 buffer, 3 spare (``jsph.boundaries``)
    av: Array | None = None  # [N] viscosity coefficient alpha_a, when a switch is on
    phase: Array | None = None  # [N] int: which fluid (index into the scene's Phases)

    @property
    def n(self) -> int:
        return self.x.shape[0]

    @property
    def dim(self) -> int:
        return self.x.shape[1]

    def validate(self) -> None:
        """Reject unphysical or inconsistent state on the host, before anything compiles.

        Raises ``ValueError`` naming the field, the first bad particle and its value.
        """
        n = self.x.shape[0]
        if n == 0:
            raise ValueError("no particles")
        for name in ("v", "rho", "e", "m", "h", "mobile", "kind"):
            a = getattr(self, name)
            if a.shape[0] != n:
                raise ValueError(f"{name} has {a.shape[0]} entries but x has {n} particles")
        for name in ("x", "v", "rho", "e", "m", "h"):
            a = np.asarray(getattr(self, name))
            bad = ~np.isfinite(a.reshape(n, -1)).all(axis=1)
            if bad.any():
                i = int(np.argmax(bad))
                raise ValueError(f"{name} is not finite at particle {i}: {a[i]}")
        for name in ("rho", "m", "h"):
            a = np.asarray(getattr(self, name))
            if (a <= 0).any():
                i = int(np.argmax(a <= 0))
                raise ValueError(f"{name} must be positive, got {name}={a[i]} at particle {i}")
        e = np.asarray(self.e)
        if (e < 0).any():
            i = int(np.argmax(e < 0))
            raise ValueError(f"e must be non-negative, got e={e[i]} at particle {i}")
        kind = np.asarray(self.kind)
        if not np.isin(kind, (0, 1, 2, 3)).all():
            i = int(np.argmax(~np.isin(kind, (0, 1, 2, 3))))
            raise ValueError(
                f"kind must be 0 (fluid), 1 (wall), 2 (buffer) or 3 (spare), got "
                f"kind={kind[i]} at particle {i}"
            )
        wall = kind == 1
        if (np.diff(wall.astype(int)) < 0).any():
            i = int(np.argmax(np.diff(wall.astype(int)) < 0)) + 1
            raise ValueError(f"wall particles must come after all others: kind {kind[i]} at {i}")
        if not (kind == 0).any():
            raise ValueError("no fluid particles: every particle is a wall, buffer or spare one")
        if (np.asarray(self.mobile) & (kind == 1)).any():
            i = int(np.argmax(np.asarray(self.mobile) & (kind == 1)))
            raise ValueError(f"wall particle {i} is marked mobile; walls are fixed")
        if self.phase is not None:
            ph = np.asarray(self.phase)
            if ph.shape != (n,) or not np.issubdtype(ph.dtype, np.integer) or (ph < 0).any():
                raise ValueError(f"phase must be {n} non-negative integers, got {ph!r}")
        x = np.asarray(self.x)
        _, first, counts = np.unique(x, axis=0, return_index=True, return_counts=True)
        if (counts > 1).any():
            i = int(first[np.argmax(counts > 1)])
            raise ValueError(f"overlapping particles: two or more particles at x={x[i]}")

    @classmethod
    def create(
        cls, *, x, v, rho, e, m, h, mobile=None, kind=None, t=0.0, av=None, phase=None
    ) -> Particles:
        """Particles with zero rates; ``x`` of shape [N] is taken as 1D."""
        x = jnp.asarray(x)
        if x.ndim == 1:
            x = x[:, None]
        v = jnp.asarray(v, dtype=x.dtype).reshape(x.shape)
        z = jnp.zeros(x.shape[0], dtype=x.dtype)
        mobile = jnp.ones(x.shape[0], bool) if mobile is None else jnp.asarray(mobile, bool)
        kind = jnp.zeros(x.shape[0], jnp.int32) if kind is None else jnp.asarray(kind, jnp.int32)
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
            kind=kind,
            av=None if av is None else jnp.asarray(av, x.dtype) + z,
            phase=None if phase is None else jnp.asarray(phase, jnp.int32) + z.astype(jnp.int32),
        )


class Params(NamedTuple):
    """Differentiable parameters (a pytree; ``jax.grad`` is taken with respect to it).

    alpha, beta : Monaghan artificial viscosity coefficients, eq. (9).
    eps : the factor in varphi = eps * h_ab of eq. (10) (0.1 in the paper).
    alpha_u : artificial conductivity coefficient (used only when the scene turns it on).
    wall_d, wall_r0 : strength D and range r0 of the wall force, eq. (12) (used only by
        scenes with Lennard-Jones walls).
    alpha_min, av_decay : floor and decay constant of the viscosity switch (used only by
        scenes that turn it on; ``alpha`` is then its ceiling).
    nu : kinematic viscosity of the laminar term (scenes with ``laminar``), e.g. 1e-6 m^2/s
        for water; in a scene of phases, one value per phase.
    sigma : surface tension coefficient (scenes with ``surface_tension``).
    delta : coefficient of the density diffusion (scenes with ``delta_sph``; 0.1 is usual).
    phase_d, phase_r0 : strength and range of the interface penalty force (scenes with
        ``penalty``), as D and r0 of eq. (12).
    sensor : the learned viscosity switch's weights (``physics.learned_alpha``, scenes with
        ``switch="learned"``): ``physics.SENSOR_SIZE`` numbers; ``learned_sensor()`` gives
        the shipped preset.
    """

    alpha: Array | float = 1.0
    beta: Array | float = 1.0
    eps: Array | float = 0.1
    alpha_u: Array | float = 1.0
    wall_d: Array | float = 1.0
    wall_r0: Array | float = 0.0
    alpha_min: Array | float = 0.25  # measured: 0.1 rang behind the shock (L1 v x1.9, Liu & Liu)
    av_decay: Array | float = 0.1
    nu: Array | float = 0.0
    delta: Array | float = 0.1
    phase_d: Array | float = 0.0
    sigma: Array | float = 0.0
    phase_r0: Array | float = 0.0
    sensor: Array | None = None


# the learned switch's preset, written by experiments/sensor.py (shipped in jsph/data)
LEARNED_SENSOR = Path(__file__).resolve().parent / "data" / "sensor_learned.json"


def learned_sensor() -> tuple[float, ...]:
    """The shipped weights of the learned viscosity switch (``Params.sensor``), trained by
    ``experiments/sensor.py`` on the training family of ``jsph.family``."""
    with open(LEARNED_SENSOR) as f:
        return tuple(float(v) for v in json.load(f)["theta"])
