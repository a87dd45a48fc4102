"""The static scene description: hashable, fixed at trace time, decides what is computed."""

from __future__ import annotations

from dataclasses import dataclass, field

import jax.numpy as jnp
from jax import Array

from . import kernels
from .boundaries import Walls
from .eos import IdealGas, Phases
from .openings import Openings
from .physics import SENSOR_SIZE
from .state import learned_sensor

__all__ = [
    "Scene",
    "DENSITY_FORMS",
    "H_MODES",
    "SWITCHES",
    "normalise_switch",
    "check_switch",
    "sensor_weights",
]

DENSITY_FORMS = ("summation", "continuity")
H_MODES = ("constant", "adaptive", "gradh")
# the viscosity switches: Morris & Monaghan (1997), Cullen & Dehnen (2010), learned
SWITCHES = ("mm", "cd", "learned")


@dataclass(frozen=True)
class Scene:
    """Which equations a run integrates, and how.

    Parameters
    ----------
    dim : spatial dimension (1, 2 or 3).
    kernel : a ``jsph.kernels`` kernel.
    eos : equation of state (``jsph.eos``), or ``Phases``: one per phase, for a scene of
        several fluids (particles carry ``phase``).  Such a scene uses the interface forms of
        the pressure and continuity terms (``physics.interface_pressure_rate``,
        ``physics.interface_continuity_rate``), which stay bounded at large density ratios.
    density : ``"summation"`` (eq. 6) or ``"continuity"`` (eq. 7).
    h_mode : ``"constant"``, ``"adaptive"`` (h = eta (m / rho)^(1/dim), from the previous
        density, kernels at the pair mean h), or ``"gradh"``: h and rho solved together each
        evaluation, kernels at each particle's own h, with Springel & Hernquist's grad-h
        terms (``physics.grad_h_terms``; needs summation density and a search with one
        cut-off for all, such as the 1D sorted search).
    eta : smoothing-length factor for the adaptive mode.
    h_max : cap on the adaptive h (None: no cap).  A blast that empties a region would
        otherwise grow h there past the neighbour search's cut-off; the cap keeps it inside.
    energy : integrate the energy equation (eq. 8); off for barotropic fluids.
    viscosity : Monaghan artificial viscosity (eqs. 9-11).
    conductivity : Price (2008) artificial conductivity on the internal energy.
    switch : a viscosity switch, a per-particle alpha (``av``) in [alpha_min, alpha]
        ([alpha_min, 2 alpha] for the learned one, ``physics.learned_alpha``):
        ``"mm"`` (True means it), Morris & Monaghan's (1997) source-and-decay equation
        (``physics.switch_rate``); ``"cd"``, Cullen & Dehnen's (2010) alpha_loc from the
        rate of div v (``physics.cullen_dehnen_alpha``); ``"learned"``, a small network of
        local dimensionless quantities (``physics.learned_alpha``, weights
        ``Params.sensor``).  The last two jump to alpha_loc and decay towards it
        (``physics.relax_alpha``).  False or None: alpha is ``Params.alpha`` everywhere.
    energy_form : ``"symmetric"``, eq. (8) as written, or ``"own"``: the particle's own
        pressure only (``physics.own_pressure_term``), which keeps e positive at strong jumps.
    dt : a fixed time step, or None for the CFL rule.
    cfl : Courant number of the CFL rule.
    walls : wall surfaces and treatments (``jsph.boundaries.Walls``), or None.
    openings : inflow and outflow ends with their buffers (``jsph.openings.Openings``), or
        None: particles enter and leave through them, on a pool of spare slots.
    gravity : a constant body force per unit mass, one component per axis.
    damping : a relaxation time tau: every particle also accelerates by -v / tau.  For
        settling a scene into its discrete equilibrium before a measured run, never in one.
    drive : an imposed uniform pressure gradient G = -grad p (force per unit volume, one
        component per axis): particle a accelerates by G / rho_a, so a light phase is
        driven harder than a heavy one, as by a real pressure drop along a pipe.
    laminar : Morris's laminar viscosity with ``Params.nu`` (``physics.laminar_viscosity``;
        with phases ``nu`` holds one value per phase, ``physics.interface_viscosity``);
        barotropic scenes only (its heating is not in the energy equation).
    delta_sph : Molteni & Colagrossi's density diffusion with ``Params.delta``
        (``physics.density_diffusion``); needs continuity density.
    penalty : the interface penalty force between phases (``physics.penalty_acceleration``,
        strength ``Params.phase_d`` and range ``Params.phase_r0``; exponents ``penalty_n``).
    surface_tension : Brackbill's continuum surface force at the interface of two phases
        (``physics.surface_tension_acceleration``, coefficient ``Params.sigma``).
    block_rows : evaluate the pair sums in blocks of this many rows (``integrate.blocked``
        says which scenes can), or None for whole [R, K] arrays.
    native : evaluate the density and momentum pair sums with jsph's compiled C++ passes
        (``jsph.native``: one loop per pass, on all cores; gradients those of the JAX
        equations).  For the cubic, quintic or Wendland kernel, one phase, either density
        (with delta-SPH's diffusion), viscosity, energy, gravity, drive and damping; walls
        as ghosts, wall particles and LJ (``native_gaps`` names what it does not cover).
    """

    dim: int = 1
    kernel: kernels.Kernel = field(default_factory=kernels.CubicSpline)
    eos: IdealGas = field(default_factory=IdealGas)
    density: str = "summation"
    h_mode: str = "constant"
    eta: float = 1.3
    h_max: float | None = None
    energy: bool = True
    viscosity: bool = True
    conductivity: bool = False
    switch: bool | str | None = False  # a viscosity switch of SWITCHES (particles carry av)
    energy_form: str = "symmetric"  # eq. (8) as written, or "own" (P_a / rho_a^2 only)
    dt: float | None = None
    cfl: float = 0.3
    walls: Walls | None = None
    block_rows: int | None = None
    gravity: tuple[float, ...] | None = None  # body force per unit mass, one per axis
    laminar: bool = False  # Morris laminar viscosity (Params.nu)
    delta_sph: bool = False  # density diffusion in the continuity equation (Params.delta)
    penalty: bool = False  # the interface penalty force between phases (Params.phase_d)
    penalty_n: tuple[int, int] = (12, 4)  # its exponents n1 > n2, as in eq. (12)
    surface_tension: bool = False  # continuum surface force between two phases (Params.sigma)
    drive: tuple[float, ...] | None = None  # an imposed uniform -grad p (Pa/m), per axis
    damping: float | None = None  # relaxation time tau of a -v / tau damping (settling runs)
    native: bool = False  # compiled density and momentum passes (jsph.native)
    openings: Openings | None = None  # inflow and outflow ends (jsph.openings)

    def __post_init__(self):
        object.__setattr__(self, "switch", normalise_switch(self.switch))
        if self.dim not in (1, 2, 3):
            raise ValueError(f"dim must be 1, 2 or 3, got {self.dim}")
        if self.density not in DENSITY_FORMS:
            raise ValueError(f"density must be one of {DENSITY_FORMS}, got {self.density!r}")
        if self.h_mode not in H_MODES:
            raise ValueError(f"h_mode must be one of {H_MODES}, got {self.h_mode!r}")
        if self.h_mode == "gradh" and self.density != "summation":
            raise ValueError("h_mode='gradh' needs density='summation'")
        if self.dt is not None and not self.dt > 0:
            raise ValueError(f"dt must be positive, got dt={self.dt}")
        if not 0 < self.cfl <= 1:
            raise ValueError(f"cfl must be in (0, 1], got cfl={self.cfl}")
        if self.h_max is not None and not self.h_max > 0:
            raise ValueError(f"h_max must be positive, got h_max={self.h_max}")
        if self.gravity is not None and len(self.gravity) != self.dim:
            raise ValueError(f"gravity needs {self.dim} components, got {self.gravity}")
        if self.damping is not None and not self.damping > 0:
            raise ValueError(f"damping must be a positive time, got {self.damping}")
        if self.drive is not None and len(self.drive) != self.dim:
            raise ValueError(f"drive needs {self.dim} components, got {self.drive}")
        if self.block_rows is not None and not self.block_rows >= 1:
            raise ValueError(f"block_rows must be a positive count, got {self.block_rows}")
        if self.laminar and self.energy:
            raise ValueError(
                "laminar=True needs energy=False: the laminar term's heating is not in the "
                "energy equation, so the total energy would not be conserved"
            )
        if isinstance(self.eos, Phases):
            if self.density != "continuity" or self.energy or self.h_mode != "constant":
                raise ValueError(
                    "a scene of several phases needs density='continuity', energy=False and "
                    "h_mode='constant' (barotropic phases, the volume forms)"
                )
        if self.surface_tension and not (isinstance(self.eos, Phases) and len(self.eos.eoses) == 2):
            raise ValueError("surface_tension=True needs eos=Phases(...) of two phases")
        if self.penalty and not isinstance(self.eos, Phases):
            raise ValueError("penalty=True is a force between phases: it needs eos=Phases(...)")
        if not self.penalty_n[0] > self.penalty_n[1]:
            raise ValueError(f"penalty_n needs n1 > n2, got {self.penalty_n}")
        if self.delta_sph and self.density != "continuity":
            raise ValueError("delta_sph=True needs density='continuity' (it diffuses eq. 7)")
        if not self.eta > 0:
            raise ValueError(f"eta must be positive, got eta={self.eta}")
        if self.openings is not None:
            for e in self.openings.ends:
                if not 0 <= e.axis < self.dim:
                    raise ValueError(f"an open end's axis must be in [0, {self.dim}), got {e.axis}")
                if e.velocity is not None and len(e.velocity) != self.dim:
                    raise ValueError(f"an open end's velocity needs {self.dim} components")
                if e.far is not None and not isinstance(self.eos, IdealGas):
                    raise ValueError("an open end's far state (characteristic) needs an ideal gas")
            if self.walls is not None and self.walls.ghost:
                raise ValueError("open ends take wall particles, not ghost walls")
            if self.h_mode == "gradh" or isinstance(self.eos, Phases) or self.switch:
                raise ValueError(
                    "open ends cover one fluid with a constant or adaptive h and no viscosity "
                    "switch"
                )
        if self.native:
            self._check_native()

    def _check_native(self):
        """native=True covers the plain gas or water scheme: name what it does not cover."""
        bad = self.native_gaps()
        if bad:
            raise ValueError(
                f"native=True does not cover {', '.join(bad)}: set native=False for this scene"
            )

    def native_gaps(self) -> list[str]:
        """The terms of this scene that the compiled pair sums do not cover (none: they
        can run it)."""
        from .native import KERNELS

        unsupported = {
            f"kernel {self.kernel.name!r} (native: {', '.join(KERNELS)})": self.kernel.name
            not in KERNELS,
            "several phases": isinstance(self.eos, Phases),
            "switch": self.switch,
            "conductivity": self.conductivity,
            "laminar": self.laminar,
            "penalty": self.penalty,
            "surface_tension": self.surface_tension,
        }
        return [name for name, on in unsupported.items() if on]


def normalise_switch(switch: bool | str | None) -> str | bool:
    """A scene's or configuration's ``switch``: False (none), or a name of SWITCHES (True is
    "mm", Morris & Monaghan's)."""
    if switch is None or switch is False:
        return False
    if switch is True:
        return "mm"
    if switch not in SWITCHES:
        raise ValueError(f"switch must be one of {SWITCHES} (or True, False), got {switch!r}")
    return switch


def sensor_weights(switch: bool | str | None, sensor, dtype) -> Array | None:
    """``Params.sensor`` of a configuration's ``switch`` and ``sensor``: None unless the
    switch is the learned one; then ``sensor``, or the shipped preset when it is None."""
    if normalise_switch(switch) != "learned":
        return None
    return jnp.asarray(learned_sensor() if sensor is None else sensor, dtype)


def check_switch(switch: bool | str | None, sensor) -> str | bool:
    """A configuration's ``switch`` (``normalise_switch``), refusing ``sensor`` weights of
    the wrong length or given to another switch than the learned one."""
    name = normalise_switch(switch)
    if sensor is not None and name != "learned":
        raise ValueError(f"sensor weights are for switch='learned', got switch={switch!r}")
    if sensor is not None and len(sensor) != SENSOR_SIZE:
        raise ValueError(
            f"sensor needs {SENSOR_SIZE} weights (physics.learned_alpha), got {len(sensor)}"
        )
    return name
