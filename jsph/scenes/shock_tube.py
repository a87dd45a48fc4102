"""The 1D shock tube of Liu & Liu (2003) and the seed paper, and any other Riemann problem.

``ShockTube`` holds the user's options (initial states, resolution, scheme); ``build`` turns
it into the three kinds of data (Scene, Particles, Params); ``run`` integrates it and
measures L1 errors against the exact Riemann solution.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from .. import exact, integrate, kernels, native
from ..boundaries import BUFFER, FLUID, SPARE, WALL, Plane, Walls
from ..eos import IdealGas
from ..openings import OpenEnd, Openings
from ..scene import DENSITY_FORMS, Scene, check_switch, sensor_weights
from ..state import FIELDS, Params, Particles

__all__ = [
    "ShockTube",
    "BOOK",
    "ADAPTIVE",
    "DEFAULT",
    "PRESETS",
    "build",
    "run",
    "PROBLEMS",
    "problem",
    "from_dict",
    "l1_errors",
    "window_l1",
    "exact_fields",
    "frame_fields",
    "FIELDS",
]

ENDS = ("free", "fixed", "open")
OPEN_CONDITIONS = ("characteristic", "zero-gradient")
LAYOUTS = ("book", "centred")
ENERGY_FORMS = ("symmetric", "own")
WALLS = ("none", "lj", "dynamic", "adami")


@dataclass(frozen=True)
class ShockTube:
    """A shock-tube problem and the scheme that solves it.

    Parameters
    ----------
    left, right : (rho, u, p) on x < 0 and x > 0.
    n_left, n_right : particle counts on each side; by default the book's spacing (320
        particles per 0.6) x ``resolution`` on the left and as many on the right as keep the
        particle masses equal.
    length : the length of each side (the tube is [-length, length]).
    kernel, h, density, alpha, beta, dt, ends, eta, cfl, conductivity : the scheme.
        ``switch`` turns on a viscosity switch (``Scene.switch``): ``"mm"`` (or True),
        Morris-Monaghan's; ``"cd"``, Cullen-Dehnen's; ``"learned"``, the learned one with
        the weights ``sensor`` (None: the shipped preset, ``state.learned_sensor``).  Each
        particle's alpha lives in [alpha_min, alpha] ([alpha_min, 2 alpha] for the
        learned one), starting at alpha (beta scales with it).  ``h`` is
        a constant smoothing length, or None for the adaptive h = eta m / rho; ``grad_h``
        (with h None) solves h and rho together and adds the grad-h terms (the energy
        equation then takes the own-pressure form).  ``dt`` is a
        fixed step or None for the CFL rule.  ``ends`` is ``"free"`` (the book's),
        ``"fixed"``: a layer of frozen particles in the initial state beyond each end,
        wide enough to fill the kernel support, so the ends do not expand (and reflect
        what reaches them), or ``"open"``: a buffer as deep beyond each end through which
        the gas flows in and out and the waves leave (``jsph.openings``; the buffer takes
        the gas's state beside the end), on a pool of ``spare`` slots (None: 1.25 x what the
        exact solution brings in through the ends by ``t_end``, and 16 more).  The buffer
        holds the characteristic state against the initial state beyond each end
        (``open_condition="characteristic"``: a rarefaction leaves exactly, a shock nearly)
        or the gas's beside the end (``"zero-gradient"``).
    layout : ``"book"`` (the book's: left particles from -L, right ones ending at L, which
        leaves a gap of dxl + dxr at the diaphragm) or ``"centred"`` (each particle at the
        centre of its cell: the gap is (dxl + dxr) / 2, no density hole at the diaphragm).
    t_end, window : the end time and the x-range over which L1 errors are measured.
    native : the density and momentum pair sums in jsph's compiled passes (``jsph.native``;
        not with the switch, continuity density or conductivity): True asks for them (and
        refuses a scheme they do not cover), False keeps XLA's path, None (the default)
        takes them wherever they cover the scheme and build here (a C++ compiler present),
        XLA's path otherwise; the two give the same results (to round-off) and the result's
        ``backend`` says which ran.
    wall, wall_d, wall_r0 : ``"none"`` (the default: the two states meet at x = 0) or a
        reflecting wall at x = 0 in place of the right side, onto which the left state
        streams (the reflected-shock problem; ``right`` is then not used): ``"lj"``, two
        layers of wall particles continuing the lattice beyond x = 0 that repel the gas by
        eq. (12) with strength ``wall_d`` and range ``wall_r0`` (None: the spacing), or
        ``"dynamic"``, layers as deep as the kernel support whose density and pressure
        evolve like the gas's, or ``"adami"``, such layers whose pressure and energy are
        the gas's extrapolated (the generalised wall, ``Walls.extrapolate``).  The exact
        solution is that of the Riemann problem of the left state against its mirror image
        (rho, -u, p), whose star state (u* = 0) is the gas brought to rest behind the
        reflected shock.
    """

    left: tuple[float, float, float] = (1.0, 0.0, 1.0)
    right: tuple[float, float, float] = (0.25, 0.0, 0.1795)
    n_left: int | None = None
    n_right: int | None = None
    resolution: int = 1
    length: float = 0.6
    gamma: float = 1.4
    t_end: float = 0.2
    kernel: str = "cubic"
    h: float | None = 0.015
    eta: float = 1.3
    density: str = "summation"
    alpha: float = 1.0
    beta: float = 1.0
    eps: float = 0.1
    conductivity: bool = False
    alpha_u: float = 1.0
    grad_h: bool = False
    switch: bool | str = False
    sensor: tuple[float, ...] | None = None
    alpha_min: float = Params._field_defaults["alpha_min"]  # see Params
    dt: float | None = 0.005
    cfl: float = 0.3
    ends: str = "free"
    layout: str = "book"
    energy_form: str = "symmetric"
    window: tuple[float, float] = (-0.4, 0.4)
    dtype: str = "float64"
    native: bool | None = None
    wall: str = "none"
    wall_d: float = 1.0
    wall_r0: float | None = None
    spare: int | None = None
    open_condition: str = "characteristic"

    def riemann(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """The left and right states of the exact solution (a wall: the left's mirror)."""
        if self.wall == "none":
            return self.left, self.right
        rho, u, p = self.left
        return self.left, (rho, -u, p)

    def exact_fields(self, x, t: float) -> dict:
        """rho, v, p, e of the exact solution at positions x, time t (``exact_fields``)."""
        return exact_fields(self, x, t)

    def frame_fields(self, fr: dict) -> dict:
        """rho, v, p, e of a frame of this scene (``frame_fields``)."""
        return frame_fields(fr)

    def replace(self, **changes) -> ShockTube:
        return dataclasses.replace(self, **changes)

    def spacing(self) -> float:
        """The left side's particle spacing."""
        return self.length / self.counts()[0]

    def wall_range(self) -> float:
        """r0 of an LJ wall: ``wall_r0``, or the left spacing."""
        return self.wall_r0 if self.wall_r0 is not None else self.spacing()

    def counts(self) -> tuple[int, int]:
        """Gas particles on the left and on the right (none there with a wall)."""
        default = max(1, round(320 * self.resolution * self.length / 0.6))  # the book's dx
        nl = self.n_left if self.n_left is not None else default
        if self.wall != "none":
            return nl, 0
        if self.n_right is not None:
            nr = self.n_right
        else:
            nr = max(1, round(nl * self.right[0] / self.left[0])) if self.left[0] > 0 else 0
        return nl, nr

    def validate(self) -> None:
        """Reject bad input with a message naming the field and value (before compiling)."""
        for side, s in (("left", self.left), ("right", self.riemann()[1])):
            if len(s) != 3:
                raise ValueError(f"--{side} needs three values RHO,U,P, got {s!r}")
            rho, u, p = s
            if not (math.isfinite(rho) and rho > 0):
                raise ValueError(f"{side} density must be positive, got rho={rho}")
            if not (math.isfinite(p) and p > 0):
                raise ValueError(f"{side} pressure must be positive, got p={p}")
            if not math.isfinite(u):
                raise ValueError(f"{side} velocity must be finite, got u={u}")
        if not self.gamma > 1:
            raise ValueError(f"gamma must be > 1, got gamma={self.gamma}")
        if self.resolution < 1:
            raise ValueError(f"resolution must be >= 1, got {self.resolution}")
        nl, nr = self.counts()
        for side, n in (("left", nl), ("right", nr)):
            if n < 1 and not (side == "right" and self.wall != "none"):
                raise ValueError(f"the {side} side is empty: n_{side}={n}")
        if not self.length > 0:
            raise ValueError(f"length must be positive, got {self.length}")
        if not self.t_end > 0:
            raise ValueError(f"t_end must be positive, got t_end={self.t_end}")
        kernels.get(self.kernel)
        if self.h is not None and not self.h > 0:
            raise ValueError(f"smoothing length h must be positive, got h={self.h}")
        if self.density not in DENSITY_FORMS:
            raise ValueError(f"density must be one of {DENSITY_FORMS}, got {self.density!r}")
        if self.grad_h and (self.h is not None or self.density != "summation"):
            raise ValueError(
                "grad_h needs the adaptive h (h=None) and summation density, got "
                f"h={self.h}, density={self.density!r}"
            )
        if self.ends not in ENDS:
            raise ValueError(f"ends must be one of {ENDS}, got {self.ends!r}")
        if self.open_condition not in OPEN_CONDITIONS:
            raise ValueError(
                f"open_condition must be one of {OPEN_CONDITIONS}, got {self.open_condition!r}"
            )
        if self.spare is not None and not self.spare >= 0:
            raise ValueError(f"spare must be a count >= 0, got spare={self.spare}")
        if self.ends == "open" and (self.grad_h or self.switch):
            raise ValueError("ends='open' covers neither grad_h nor a viscosity switch")
        if self.energy_form not in ENERGY_FORMS:
            raise ValueError(f"energy_form must be one of {ENERGY_FORMS}, got {self.energy_form!r}")
        if self.layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {LAYOUTS}, got {self.layout!r}")
        if self.dt is not None and not self.dt > 0:
            raise ValueError(f"dt must be positive, got dt={self.dt}")
        for name in ("alpha", "beta", "eps", "alpha_min"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {name}={getattr(self, name)}")
        switch = check_switch(self.switch, self.sensor)
        if switch and not 0 <= self.alpha_min <= self.alpha:
            raise ValueError(
                f"the switch needs 0 <= alpha_min <= alpha, got alpha_min={self.alpha_min}, "
                f"alpha={self.alpha}"
            )
        a, b = self.window
        if not a < b:
            raise ValueError(f"window must be A,B with A < B, got {self.window}")
        if self.dtype not in ("float32", "float64"):
            raise ValueError(f"dtype must be float32 or float64, got {self.dtype!r}")
        if self.wall not in WALLS:
            raise ValueError(f"wall must be one of {WALLS}, got {self.wall!r}")
        if self.wall != "none":
            if self.layout != "centred":
                raise ValueError(
                    f"a wall needs layout='centred' (the last particle half a spacing from "
                    f"the wall at x = 0), got layout={self.layout!r}"
                )
            if self.ends == "fixed":
                raise ValueError(
                    f"a wall needs ends='free' or 'open' (the gas streams away from the left "
                    f"end, a frozen layer there would tear from it), got ends={self.ends!r}"
                )
            if not (math.isfinite(self.wall_d) and self.wall_d >= 0):
                raise ValueError(f"wall_d must be >= 0, got wall_d={self.wall_d}")
            if self.wall_r0 is not None and not self.wall_r0 > 0:
                raise ValueError(f"wall_r0 must be positive, got wall_r0={self.wall_r0}")
            if self.window[1] > 0:
                raise ValueError(
                    f"with a wall at x = 0 the window must end at or before 0, got {self.window}"
                )


# Standard Riemann problems, to combine with any scheme.  Toro (2009), Riemann Solvers and
# Numerical Methods for Fluid Dynamics, table 4.1 (domain [0, 1], diaphragm at 0.5: here at
# 0, the window shifted by -0.5): 1 Sod, 2 the "123" double rarefaction, 3 the left blast
# wave (pressure ratio 1e5), 4 the right blast wave, 5 the collision of the two strong
# shocks that tests 3 and 4 launch.  Noh's planar implosion.  LeBlanc's tube: domain
# [0, 9], diaphragm at 3, gamma = 5/3, rho 1 | 1e-3, e 0.1 | 1e-7, t = 6.
PROBLEMS: dict[str, dict] = {
    "liu": dict(left=(1.0, 0.0, 1.0), right=(0.25, 0.0, 0.1795), t_end=0.2),
    "toro1": dict(left=(1.0, 0.0, 1.0), right=(0.125, 0.0, 0.1), t_end=0.25, window=(-0.5, 0.5)),
    "toro2": dict(left=(1.0, -2.0, 0.4), right=(1.0, 2.0, 0.4), t_end=0.15, window=(-0.5, 0.5)),
    "toro3": dict(left=(1.0, 0.0, 1000.0), right=(1.0, 0.0, 0.01), t_end=0.012, window=(-0.5, 0.5)),
    "toro4": dict(left=(1.0, 0.0, 0.01), right=(1.0, 0.0, 100.0), t_end=0.035, window=(-0.5, 0.5)),
    "toro5": dict(
        left=(5.99924, 19.5975, 460.894),
        right=(5.99242, -6.19633, 46.0950),
        t_end=0.035,
        window=(-0.5, 0.5),
        length=1.2,
    ),
    # planar Noh: gas at rest pressure ~0 streaming at speed 1 onto a reflecting wall at 0;
    # by symmetry, two streams colliding at 0 (shocks at +-t/3, rho 4 and e 1/2 behind them)
    "noh": dict(
        left=(1.0, 1.0, 1.0e-6),
        right=(1.0, -1.0, 1.0e-6),
        gamma=5.0 / 3.0,
        t_end=0.6,
        window=(-0.4, 0.4),
        length=1.2,  # the inflow ends move in by 0.6
    ),
    # the reflected shock: gas streaming at speed 1 onto a wall at x = 0 comes to rest
    # behind a shock running back at 0.927 (rho 2.079, p 2.927; at x = -0.093 at t = 0.1);
    # the window is that reflected state, where only the wall makes an error; the free left
    # end's rarefaction (head at u + c = 2.18) is still 0.19 away at t = 0.1
    "wall": dict(
        left=(1.0, 1.0, 1.0),
        wall="lj",
        ends="free",
        t_end=0.1,
        window=(-0.07, 0.0),
        length=0.5,
    ),
    # Toro's stationary contact (his chapter 10, test 6): the pressure and velocity equal on
    # both sides, only the density jumps; the exact solution is the initial state
    "contact": dict(left=(1.4, 0.0, 1.0), right=(1.0, 0.0, 1.0), t_end=2.0, window=(-0.5, 0.5)),
    "leblanc": dict(
        left=(1.0, 0.0, 2.0 / 3.0 * 0.1),
        right=(1.0e-3, 0.0, 2.0 / 3.0 * 1.0e-10),
        gamma=5.0 / 3.0,
        t_end=6.0,
        window=(-3.0, 6.0),
        length=7.0,
        n_left=1000,  # equal masses would leave 1 particle per 1000 on the right: 100
        n_right=100,  # right particles instead, each 1/100 of a left one's mass
    ),
}


def problem(name: str, scheme: ShockTube | None = None, **changes) -> ShockTube:
    """The named problem of ``PROBLEMS`` solved with ``scheme`` (default DEFAULT).

    Every problem but ``liu`` (the book's case, in the scheme's own layout: the book's for
    BOOK and ADAPTIVE, centred for DEFAULT) uses the centred layout: the book's leaves a
    gap of two spacings at the diaphragm, and on Toro 3 the density hole it makes dipped to
    0.47 where the exact minimum is 0.575.
    """
    if name not in PROBLEMS:
        raise ValueError(f"unknown problem {name!r}; choose from {', '.join(PROBLEMS)}")
    layout = {} if name == "liu" else {"layout": "centred"}
    return (scheme or DEFAULT).replace(**{**layout, **PROBLEMS[name], **changes})


def from_dict(config: dict, cls: type = ShockTube):
    """The configuration (``ShockTube``, or another scene's ``cls``) of a stored one
    (``dataclasses.asdict``, via JSON: lists back to tuples)."""
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(config) - names
    if unknown:
        raise ValueError(f"unknown {cls.__name__} options in the stored config: {sorted(unknown)}")
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in config.items()})


# The book's (and the seed paper's) numerical options, exactly.
BOOK = ShockTube()

# Adaptive h with the quintic spline, fixed ends, the book's particle layout and a CFL step
# at 0.3: each choice measured in the ablation (docs/shock-tube.md); the sweep's
# "default (quintic, adaptive h, CFL 0.3)" and the base of its configurations.
ADAPTIVE = ShockTube(
    kernel="quintic",
    h=None,
    eta=1.0,
    dt=None,
    cfl=0.3,
    ends="fixed",
)

# The default: the point of the accuracy sweep with the lowest L1 at or below ADAPTIVE's
# cost (docs/benchmarks.md): ADAPTIVE with each particle at the centre of its cell and
# CFL 0.5, on the compiled pair sums where they build ("centred, CFL 0.5, native": at 400
# particles L1 rho 0.00206 against 0.00346, 0.055 s against 0.20 s steady).
DEFAULT = ADAPTIVE.replace(layout="centred", cfl=0.5)

# named schemes (``--preset NAME``, ``base = NAME`` in a scene file)
PRESETS: dict[str, ShockTube] = {"default": DEFAULT, "book": BOOK, "adaptive": ADAPTIVE}


def spare_for(cfg: ShockTube) -> int:
    """Spare slots for open ends: 1.25 x the particles that the exact solution carries in
    through the ends by t_end (its mass flux at each end, max(+-rho u, 0), integrated over
    200 times), at the lighter particle's mass; and 16 more."""
    left, right = cfg.riemann()
    ts = (np.arange(200) + 0.5) * cfg.t_end / 200
    ends = [(-cfg.length, 1.0)] + ([] if cfg.wall != "none" else [(cfg.length, -1.0)])
    mass_in = 0.0
    for x_end, inward in ends:  # self-similar: the state at (x, t) is the one at (x / t, 1)
        ex = exact.sample(x_end / ts, 1.0, exact.State(*left), exact.State(*right), cfg.gamma)
        flux = np.asarray(ex["rho"]) * np.asarray(ex["u"]) * inward
        mass_in += float(np.sum(np.maximum(flux, 0.0))) * cfg.t_end / len(ts)
    nl, nr = cfg.counts()
    m = min(left[0] * cfg.length / nl, right[0] * cfg.length / nr if nr else math.inf)
    return math.ceil(1.25 * mass_in / m) + 16


def _side_positions(n: int, lo: float, dx: float) -> np.ndarray:
    return lo + dx * np.arange(n)


def build(cfg: ShockTube) -> tuple[Scene, Particles, Params]:
    """Scene, initial particles and parameters for the problem."""
    cfg.validate()
    nl, nr = cfg.counts()
    L = cfg.length
    dxl = cfg.spacing()
    dxr = L / nr if nr else dxl
    kern = kernels.get(cfg.kernel)
    # kernel support plus margin, for layers of fixed particles beyond an end or a wall
    h_max = cfg.h if cfg.h is not None else cfg.eta * max(dxl, dxr)
    width = 1.5 * kern.support * h_max
    rl, ul, pl = cfg.left
    rr, ur, pr = cfg.right
    eos = IdealGas(cfg.gamma)
    if cfg.layout == "book":  # left particles from -L, right ones ending at +L: a gap of
        x = [_side_positions(nl, -L, dxl), _side_positions(nr, dxr, dxr)]  # dxl + dxr at 0
    else:  # "centred": each particle at the centre of its cell, the gap (dxl + dxr) / 2
        x = [_side_positions(nl, -L + 0.5 * dxl, dxl), _side_positions(nr, 0.5 * dxr, dxr)]
    state = [np.array([rl, ul, pl]), np.array([rr, ur, pr])]
    count = [nl, nr]
    mass = [rl * dxl, rr * dxr]
    mobile = [np.ones(nl, bool), np.ones(nr, bool)]
    kind = [np.full(nl, FLUID), np.full(nr, FLUID)]
    walls = None
    if cfg.wall != "none":  # wall particles at rest continue the left lattice beyond x = 0
        layers = math.ceil(width / dxl) if cfg.wall in ("dynamic", "adami") else 2
        x[1] = (np.arange(layers) + 0.5) * dxl
        state[1] = np.array([rl, 0.0, pl])
        count[1], mass[1] = layers, mass[0]
        mobile[1] = np.zeros(layers, bool)
        kind[1] = np.full(layers, WALL)
        walls = Walls(
            surfaces=(Plane(axis=0, position=0.0, side=-1),),
            lj=cfg.wall == "lj",
            dynamic=cfg.wall in ("dynamic", "adami"),
            extrapolate=cfg.wall == "adami",
        )
    if cfg.ends == "fixed":
        kl, kr = math.ceil(width / dxl), math.ceil(width / dxr)
        lo, hi = x[0][0], x[1][-1]  # the layers continue the lattices outwards
        x = [lo - dxl * np.arange(kl, 0, -1)] + x + [hi + dxr * np.arange(1, kr + 1)]
        state = [state[0]] + state + [state[1]]
        count = [kl] + count + [kr]
        mass = [mass[0]] + mass + [mass[1]]
        mobile = [np.zeros(kl, bool)] + mobile + [np.zeros(kr, bool)]
        kind = [np.full(kl, FLUID)] + kind + [np.full(kr, FLUID)]
    openings = None
    if cfg.ends == "open":  # buffers continue the lattices outwards (none beside a wall),
        # each 1.5 supports of its side's h deep
        def layers(dx):
            return math.ceil(1.5 * kern.support * (cfg.h or cfg.eta * dx) / dx)

        kl, kr = layers(dxl), 0 if walls is not None else layers(dxr)
        lo, hi = x[0][0] - 0.5 * dxl, x[1][-1] + 0.5 * dxr  # the planes: the cells' ends
        far = cfg.open_condition == "characteristic"
        ends = [OpenEnd(axis=0, position=lo, side=1, depth=kl * dxl, far=cfg.left if far else None)]
        if kr:
            ends.append(OpenEnd(axis=0, position=hi, side=-1, depth=kr * dxr,
                                far=cfg.right if far else None))  # fmt: skip
        n_spare = cfg.spare if cfg.spare is not None else spare_for(cfg)
        reach = 2.0 * kern.support * h_max
        openings = Openings(ends=tuple(ends), park=L + 10.0 * width + reach, gap=4.0 * reach)
        x = [x[0][0] - dxl * np.arange(kl, 0, -1)] + x + [x[1][-1] + dxr * np.arange(1, kr + 1)]
        x.append(openings.parked_np(n_spare, 1)[:, 0])
        state = [state[0]] + state + [state[1], state[0]]
        count = [kl] + count + [kr, n_spare]
        mass = [mass[0]] + mass + [mass[1], mass[0]]
        mobile = [np.zeros(kl, bool)] + mobile + [np.zeros(kr, bool), np.zeros(n_spare, bool)]
        kind = [np.full(kl, BUFFER)] + kind + [np.full(kr, BUFFER), np.full(n_spare, SPARE)]
        if walls is not None:  # the wall particles last (Particles.validate)
            order = [0, 1, 3, 4, 2]  # left buffer, gas, (empty) right buffer, spare, wall
            x, state, count, mass, mobile, kind = (
                [a[i] for i in order] for a in (x, state, count, mass, mobile, kind)
            )
    xs = np.concatenate(x)
    rho = np.concatenate([np.full(n, s[0]) for n, s in zip(count, state, strict=True)])
    u = np.concatenate([np.full(n, s[1]) for n, s in zip(count, state, strict=True)])
    p = np.concatenate([np.full(n, s[2]) for n, s in zip(count, state, strict=True)])
    m = np.concatenate([np.full(n, mk) for n, mk in zip(count, mass, strict=True)])
    dtype = jnp.dtype(cfg.dtype)
    if cfg.h is not None:
        h = np.full(len(xs), cfg.h)
    else:
        h = cfg.eta * m / rho
    particles = Particles.create(
        x=jnp.asarray(xs, dtype),
        v=jnp.asarray(u, dtype),
        rho=jnp.asarray(rho, dtype),
        e=jnp.asarray(np.asarray(eos.energy(rho, p)), dtype),
        m=jnp.asarray(m, dtype),
        h=jnp.asarray(h, dtype),
        mobile=np.concatenate(mobile),
        kind=np.concatenate(kind),
        av=cfg.alpha if cfg.switch else None,
    )
    scene = Scene(
        dim=1,
        kernel=kern,
        eos=eos,
        density=cfg.density,
        h_mode="constant" if cfg.h is not None else ("gradh" if cfg.grad_h else "adaptive"),
        eta=cfg.eta,
        energy=True,
        viscosity=True,
        conductivity=cfg.conductivity,
        switch=cfg.switch,
        energy_form=cfg.energy_form,
        dt=cfg.dt,
        cfl=cfg.cfl,
        walls=walls,
        openings=openings,
        # row blocks keep a block's pair arrays in cache (integrate.blocked): at 51 200
        # particles (default scheme, one core) 29.1 against 36-40 ms per step
        block_rows=1024,
    )
    scene = dataclasses.replace(scene, native=native.covers(cfg.native, scene))
    c = lambda v: jnp.asarray(v, dtype)  # noqa: E731
    params = Params(
        alpha=c(cfg.alpha),
        beta=c(cfg.beta),
        eps=c(cfg.eps),
        alpha_u=c(cfg.alpha_u),
        alpha_min=c(cfg.alpha_min),
        wall_d=c(cfg.wall_d),
        wall_r0=c(cfg.wall_range()),
        sensor=sensor_weights(cfg.switch, cfg.sensor, dtype),
    )
    return scene, particles, params


def exact_fields(cfg: ShockTube, x, t: float) -> dict:
    """rho, v, p, e of the exact solution of ``cfg``'s Riemann problem at positions x, time t."""
    left, right = cfg.riemann()
    ex = exact.sample(x, t, exact.State(*left), exact.State(*right), cfg.gamma)
    return {"rho": ex["rho"], "v": ex["u"], "p": ex["p"], "e": ex["e"]}


def window_l1(cfg: ShockTube, x, mobile, got: dict, t: float) -> dict:
    """Mean |got - exact| of rho, v, p, e over the mobile particles with A <= x <= B.

    Pure ``jnp`` (jit-able, differentiable); NaN when no particle is inside the window.
    """
    a, b = cfg.window
    sel = mobile & (x >= a) & (x <= b)
    ref = exact_fields(cfg, x, t)
    n = jnp.sum(sel)
    return {k: jnp.sum(jnp.where(sel, jnp.abs(got[k] - ref[k]), 0.0)) / n for k in FIELDS}


def frame_fields(fr: dict) -> dict:
    """rho, v (the x component), p, e of a frame."""
    return {"rho": fr["rho"], "v": fr["v"][:, 0], "p": fr["p"], "e": fr["e"]}


def l1_errors(cfg: ShockTube, fr: dict) -> dict[str, float]:
    """Mean |SPH - exact| of rho, v, p, e over the mobile particles inside the window."""
    x = fr["x"][:, 0]
    if not (fr["mobile"] & (x >= cfg.window[0]) & (x <= cfg.window[1])).any():
        raise ValueError(f"no particles inside the window {cfg.window}")
    l1 = window_l1(cfg, x, fr["mobile"], frame_fields(fr), fr["t"])
    return {k: float(v) for k, v in l1.items()}


FRAMES = 50  # frames a run keeps (and writes): one every t_end / FRAMES, and the last


def run(
    cfg: ShockTube = DEFAULT,
    *,
    out=None,
    progress=None,
    animate: bool = False,
    max_steps: int = 1_000_000,
    restart: dict | None = None,
    warmup: bool = False,
) -> dict:
    """Run the shock tube and measure it.

    With ``out``, frames go to ``out/shock_tube.h5`` as they are taken (with the restart
    state), so a failed or killed run keeps every completed frame.  ``restart`` (from
    ``io.read_state``) continues that state to ``cfg.t_end``; its frames are appended to the
    same file when ``out`` is that file's folder.  ``warmup`` (for benchmarks) discards
    the first call of each new executable, so ``wall_s`` is the steady time (``warmup_s``
    the discarded calls; see ``integrate.run``).

    Returns a dict with ``n_particles`` (mobile), ``n_boundary`` (fixed, wall and buffer
    particles), ``steps``, ``t_end``, ``compile_s``, ``wall_s``, ``l1`` ({rho, v, p, e}),
    the energy drift (None with open ends), what came in and went out through open ends
    (``spawned``, ``removed``; ``n_spare`` slots left) and, with
    ``out``, the paths written (``animate`` adds a GIF of the frames).  The final frame is
    under the key ``"final"`` (numpy arrays).
    """
    t0 = time.perf_counter()
    # exact star state first: a vacuum-generating problem fails before anything compiles
    cfg.validate()
    exact.star_state(*cfg.riemann(), cfg.gamma)
    scene, particles, params = build(cfg)
    writer = None
    if out is not None:
        from .. import io

        path = Path(out) / "shock_tube.h5"
        writer = io.FrameWriter.for_run(path, config=dataclasses.asdict(cfg), restart=restart)
    res = integrate.run(
        scene,
        particles,
        params,
        t_end=cfg.t_end,
        progress=progress,
        max_steps=max_steps,
        on_frame=writer.append if writer is not None else None,
        resume=restart,
        warmup=warmup,
        # a frame every t_end / 50 (and the last): one per chunk, as before, kept 6 000
        # frames of 51 200 particles in memory at 51 200 and the process grew to 22.7 GB
        frame_dt=cfg.t_end / FRAMES,
    )
    first, final = res.frames[0], res.frames[-1]
    mob = final["mobile"]
    kind = final["kind"]

    e0, e1 = (integrate.total_energy(f["m"], f["v"], f["e"], f["mobile"]) for f in (first, final))
    summary = {
        "n_particles": int(mob.sum()),
        "n_boundary": int(np.sum(~mob & (kind != SPARE))),
        "backend": res.backend,
        "steps": res.steps,
        "t_end": final["t"],
        "dt_min": res.dt_min,
        "compile_s": res.compile_s,
        "warmup_s": res.warmup_s,
        "wall_s": res.wall_s,
        "total_s": time.perf_counter() - t0,
        "l1": l1_errors(cfg, final),
        # through open ends energy flows in and out: no drift to measure
        "energy_drift": None if cfg.ends == "open" else abs(e1 - e0) / abs(e0),
        "reallocations": res.reallocations,
        "crossed": res.crossed,
        "leaked": res.leaked,
        "spawned": res.spawned,
        "removed": res.removed,
        "n_spare": int(np.sum(kind == SPARE)),
        "courant_max": res.courant_max,
        "min_rho": float(min(f["rho"][f["mobile"]].min() for f in res.frames)),
        "min_e": float(min(f["e"][f["mobile"]].min() for f in res.frames)),
        "config": dataclasses.asdict(cfg),
        "final": final,
        "frames": res.frames,
    }
    if out is not None:
        from .. import plot

        summary["files"] = {
            "hdf5": str(writer.finish(summary)),
            "figure": str(plot.shock_tube_figure(out, cfg, final, summary["l1"])),
        }
        if animate:
            summary["files"]["animation"] = str(plot.shock_tube_animation(out, cfg, res.frames))
    return summary
