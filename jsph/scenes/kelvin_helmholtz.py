"""The Kelvin-Helmholtz instability of a stratified shear layer in 2D, against linear theory.

A periodic section [0, L] of a channel [0, H] with free-slip plates: a heavy fluid of depth
h1 under a light one of depth h2 = H - h1, the velocity rising by dU across a layer of
thickness d about the interface, U(y) = U0 + (dU / 2) tanh((y - h1) / d), under gravity g
and with surface tension sigma.  A small wave eta = A0 cos(k x) (k = 2 pi mode / L) is
seeded on the interface.

Two linear theories.  The vortex sheet (d -> 0; Chandrasekhar 1961, ch. XI), with the
plates and a_j = rho_j coth(k h_j), in the frame where a1 U1 + a2 U2 = 0:

    (a1 + a2) s^2 = k^2 a1 a2 dU^2 / (a1 + a2) - g k (rho1 - rho2) - sigma k^3,     (KH)

growing as exp(s t) where s^2 > 0: the Kelvin-Helmholtz criterion that sets the
stratified -> wavy transition in Taitel & Dukler's flow-regime map (their long-wave form).
A sheet is ill-posed for a method that smooths over a kernel (its growth rises without
bound with k), so the scene's reference is the layer's own profile: the Taylor-Goldstein
problem, solved numerically (``linear_mode``; checked against Michalke's tanh layer and
against eq. (KH) as d -> 0).

The run starts on that linear mode (``eigenmode``: the particles displaced by the mode's
incompressible displacement, the velocities and pressures of the growing wave), so the
amplitude follows one exponential from the start.  Measured per frame: the interface's
Fourier amplitude eta_k = (2 / L) sum over heavy particles of V_j exp(-i k x_j) (the heavy
fluid's volume projected on the mode, the integral of eta exp(-i k x)); the growth rate is
the slope of log |eta_k| (``growth_rate``).

Both fluids are weakly compressible (Cole EOS with a common background pressure), with
the interface forms of the pressure, continuity and viscous terms (Hu & Adams 2006), a
laminar viscosity small enough not to matter (Re = dU L / nu = 1e5) and no artificial
viscosity or density diffusion.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from .. import integrate, io, kernels, plot
from .. import neighbours as nb
from ..eos import Cole, Phases
from ..scene import Scene
from ..state import Params, Particles
from .common import interpenetrated, periodic_channel

__all__ = [
    "KelvinHelmholtz",
    "build",
    "eigenmode",
    "growth_rate",
    "interface_mode",
    "linear_mode",
    "vortex_sheet",
    "run",
]

HEAVY, LIGHT = 0, 1


@dataclass(frozen=True)
class KelvinHelmholtz:
    """The shear layer: densities (heavy below), the velocity jump ``shear`` = dU, gravity,
    surface tension, the seeded ``mode`` (k = 2 pi mode / length) and its amplitude k A0,
    section length and channel height, the heavy layer's depth, the shear layer's
    ``thickness`` d, particles across the height, the Reynolds number dU length / nu, the
    sound speed (``c_factor`` times the larger of dU and sqrt(g H); the light fluid's with
    the same stiffness), background pressure (in units of rho1 (dU^2 + g H)), the end time
    (None: ``efolds`` e-foldings of the theory's growth)."""

    rho_heavy: float = 2.0
    rho_light: float = 1.0
    shear: float = 1.0
    g: float = 0.0
    sigma: float = 0.0
    mode: int = 1
    amplitude: float = 0.05  # k A0; at 0.01 (a tenth of a spacing at 64 across) the local
    # growth rates wandered from 0.55 to 1.6 over a run, at 0.05 from 0.99 to 1.24
    length: float = 1.0
    height: float = 1.0
    depth: float = 0.5
    thickness: float = 0.0625  # d of U(y) = U0 + (dU / 2) tanh((y - depth) / d)
    n: int = 64
    reynolds: float = 1e5
    c_factor: float = 10.0
    p_b_factor: float = 1.0
    t_end: float | None = None
    efolds: float = 2.0
    frames: int = 61
    eta: float = 1.3
    dtype: str = "float64"
    search: str = "grid"  # 2D/3D neighbour search: "grid" (jsph's) or "jax-md"

    def validate(self) -> None:
        nb.check_search(self.search)
        if self.n < 16:
            raise ValueError(f"need at least 16 particles across the height, got n={self.n}")
        for name in ("rho_heavy", "rho_light", "shear", "amplitude", "length", "height",
                     "thickness", "reynolds", "c_factor", "efolds", "eta"):  # fmt: skip
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {name}={getattr(self, name)}")
        for name in ("g", "sigma", "p_b_factor"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {name}={getattr(self, name)}")
        if self.rho_light > self.rho_heavy:
            raise ValueError(
                f"the lower fluid must be the heavier: rho_heavy={self.rho_heavy} < "
                f"rho_light={self.rho_light}"
            )
        if not 0 < self.depth < self.height:
            raise ValueError(f"depth must lie in (0, height={self.height}), got {self.depth}")
        if not (isinstance(self.mode, int) and self.mode >= 1):
            raise ValueError(f"mode must be a positive integer, got {self.mode!r}")
        if not self.amplitude < 0.3:
            raise ValueError(f"amplitude k A0 must be small (< 0.3), got {self.amplitude}")
        nx = self.length / self.spacing
        if abs(nx - round(nx)) > 1e-9 * nx:
            raise ValueError(
                f"length={self.length} must be a whole number of spacings height/n = "
                f"{self.spacing:g} (periodic lattice)"
            )
        for name, d in (("depth", self.depth), ("height - depth", self.height - self.depth)):
            rows = d / self.spacing
            if abs(rows - round(rows)) > 1e-9 * rows or round(rows) < 4:
                raise ValueError(
                    f"{name}={d:g} must be a whole number (>= 4) of spacings {self.spacing:g}"
                )
        if self.t_end is not None and not self.t_end > 0:
            raise ValueError(f"t_end must be positive, got {self.t_end}")
        if self.frames < 8:
            raise ValueError(f"frames must be >= 8, got {self.frames}")

    @property
    def spacing(self) -> float:
        return self.height / self.n

    @property
    def k(self) -> float:
        return 2 * np.pi * self.mode / self.length

    @property
    def nu(self) -> float:
        return self.shear * self.length / self.reynolds

    def end_time(self, growth: float) -> float:
        """``t_end``, or ``efolds`` e-foldings at the theory's ``growth`` (refused when the
        theory says the layer is stable: give t_end)."""
        if self.t_end is not None:
            return self.t_end
        if not growth > 0:
            raise ValueError(
                "linear theory finds no growing mode for this layer: give t_end to run it"
            )
        return self.efolds / growth

    def eoses(self) -> Phases:
        c1 = self.c_factor * max(self.shear, float(np.sqrt(self.g * self.height)))
        p_b = self.p_b_factor * self.rho_heavy * (self.shear**2 + self.g * self.height)
        c2 = c1 * float(np.sqrt(self.rho_heavy / self.rho_light))  # the same stiffness
        return Phases((
            Cole(rho0=self.rho_heavy, c0=c1, gamma=7.0, p_b=p_b),
            Cole(rho0=self.rho_light, c0=c2, gamma=7.0, p_b=p_b),
        ))  # fmt: skip


def vortex_sheet(cfg: KelvinHelmholtz) -> dict:
    """Eq. (KH) of the module docstring (a vortex sheet: the velocity jumps at the
    interface) for the seeded wavenumber: s^2, the growth rate (sqrt(s^2), 0 when stable),
    a stable wave's frequency (0 when unstable), and the critical jump dU (s^2 = 0)."""
    k, du = cfg.k, cfg.shear
    r1, r2 = cfg.rho_heavy, cfg.rho_light
    a1 = r1 / np.tanh(k * cfg.depth)
    a2 = r2 / np.tanh(k * (cfg.height - cfg.depth))
    restoring = cfg.g * k * (r1 - r2) + cfg.sigma * k**3
    s2 = (k * k * a1 * a2 * du * du / (a1 + a2) - restoring) / (a1 + a2)
    return {
        "k": k,
        "s2": float(s2),
        "growth": float(np.sqrt(max(s2, 0.0))),
        "omega": float(np.sqrt(max(-s2, 0.0))),
        "shear_critical": float(np.sqrt(restoring * (a1 + a2) / (k * k * a1 * a2))),
    }


def _taylor_goldstein(cfg: KelvinHelmholtz, nodes: int):
    """The discretised eigenproblem of ``linear_mode``: its most unstable c, F on the nodes
    y, and the half nodes yh, cell sizes dy and the profile U on the nodes."""
    k, h, h1 = cfg.k, cfg.height, cfg.depth
    m1 = int(round(nodes * h1 / h))
    y = np.concatenate([np.linspace(0.0, h1, m1 + 1), np.linspace(h1, h, nodes - m1 + 1)[1:]])
    dy = np.diff(y)
    yh = 0.5 * (y[1:] + y[:-1])
    prof = lambda q: 0.5 * cfg.shear * np.tanh((q - h1) / cfg.thickness)  # noqa: E731
    uh, un = prof(yh), prof(y)
    rh = np.where(yh < h1, cfg.rho_heavy, cfg.rho_light)
    width = np.zeros_like(y)
    width[1:-1] = 0.5 * (dy[1:] + dy[:-1])
    rn = np.zeros_like(y)
    rn[1:-1] = 0.5 * (rh[1:] * dy[1:] + rh[:-1] * dy[:-1]) / width[1:-1]
    jump = np.zeros_like(y)
    jump[m1] = cfg.g * (cfg.rho_heavy - cfg.rho_light) + cfg.sigma * k * k
    n = nodes - 1  # interior nodes 1 .. nodes-1
    mats = []
    for wh, wn in ((uh**2, un**2), (-2 * uh, -2 * un), (np.ones_like(uh), np.ones_like(un))):
        flux = rh * wh / dy  # half node j+1/2 couples nodes j and j+1
        diag = -flux[1:] - flux[:-1] - k * k * (rn * wn * width)[1:-1]
        mats.append(np.diag(diag) + np.diag(flux[1:-1], 1) + np.diag(flux[1:-1], -1))
    mats[0] = mats[0] + np.diag(jump[1:-1])
    a = np.linalg.solve(mats[2], np.hstack([mats[0], mats[1]]))
    comp = np.block([[np.zeros((n, n)), np.eye(n)], [-a[:, :n], -a[:, n:]]])
    c, vec = np.linalg.eig(comp)
    i = int(np.argmax(c.imag))
    f = np.concatenate([[0.0], vec[:n, i], [0.0]])
    return c[i], f / f[m1], y, yh, dy, un


def linear_mode(cfg: KelvinHelmholtz, nodes: int = 400) -> dict:
    """The fastest-growing linear mode of the layer's own profile, U(y) = U0 + (dU / 2)
    tanh((y - h1) / d), with the density jump at y = h1, between the plates.

    The inviscid, non-Boussinesq Taylor-Goldstein equation for the vertical displacement
    eta = F(y) exp(i k (x - c t)) (Drazin & Reid 2004, sec. 44),

        (rho W^2 F')' - k^2 rho W^2 F - g rho' F = 0,   W = U - c,   F = 0 at the plates,

    whose density jump gives [rho W^2 F'] = -(g (rho1 - rho2) + sigma k^2) F at the
    interface, is discretised in flux form on ``nodes`` cells (the interface on a node) and
    solved as the quadratic eigenproblem (M0 + c M1 + c^2 M2) F = 0, linearised; the mode
    is the c of largest imaginary part, growth k Im(c), kept only if a solve on half the
    cells agrees to 2 % (the discretised continuous spectrum holds spurious modes whose
    growth is of the order of the cell size and halves with it; where the layer is stable
    they are the largest, and growth is then reported as 0 with ``converged`` False).
    U0 is chosen so that Re(c) = 0 (plates are free-slip, so a uniform shift only moves the
    wave).  As d -> 0 it tends to
    ``vortex_sheet``; for one fluid and far plates, to Michalke's (1964) 0.1897 dU / (2 d)
    at k d = 0.4446 (tested).

    Returns a dict: k, c (complex, in the standing frame), growth, converged, u0, and for
    ``eigenmode``: y (nodes), F (complex, F(h1) = 1), and on the half nodes yh the
    derivatives dF (= F') and dWF (= (W F)')."""
    c0, f, y, yh, dy, un = _taylor_goldstein(cfg, nodes)
    coarse = _taylor_goldstein(cfg, nodes // 2)[0]
    k = cfg.k
    growth = k * max(c0.imag, 0.0)
    converged = abs(k * coarse.imag - growth) <= 0.02 * growth
    w = un - c0  # W in the frame of U0 = 0
    return {
        "k": k,
        "c": complex(1j * c0.imag),
        "growth": float(growth) if converged else 0.0,
        "converged": bool(converged),
        "u0": float(-c0.real) if converged else 0.0,
        "y": y,
        "F": f,
        "yh": yh,
        "dF": np.diff(f) / dy,
        "dWF": np.diff(w * f) / dy,
    }


def _resting_wave(cfg: KelvinHelmholtz, mode: dict) -> dict:
    """For a layer with no growing mode: the interface displaced by the potential shape
    (F = sinh(k y) / sinh(k h1) below, sinh(k (H - y)) / sinh(k h2) above) with no
    perturbation velocity or pressure (W F' and (W F)' set to 0): a wave let go at rest."""
    k, h1, h = cfg.k, cfg.depth, cfg.height
    y, yh = mode["y"], mode["yh"]
    f = np.where(y < h1, np.sinh(k * y) / np.sinh(k * h1),
                 np.sinh(k * (h - y)) / np.sinh(k * (h - h1)))  # fmt: skip
    df = np.diff(f) / np.diff(y)
    return mode | {"c": 0.0, "u0": 0.0, "F": f.astype(complex), "dF": df.astype(complex),
                   "dWF": np.zeros_like(yh, complex), "rest": True}  # fmt: skip


def eigenmode(cfg: KelvinHelmholtz, x: np.ndarray, heavy: np.ndarray, mode: dict | None = None):
    """The seeded linear mode (``linear_mode``) at lattice points ``x`` (y from the floor):
    displaced positions, velocities and pressures, for eta = A0 cos(k x) at the interface.

    With eta = Re(A0 F(y) exp(i k x)): the particles move by the incompressible
    displacement (Re(i A0 F' / k e^{ikx}), eta); the velocity is U at the displaced point plus
    (-Re(A0 (W F)' e^{ikx}), Re(i k A0 W F e^{ikx})), W = U - c in the standing frame; the
    pressure is hydrostatic at the displaced point plus Re(rho A0 W^2 F' e^{ikx}), the
    linearised x-momentum balance.  Each phase reads F' and (W F)' from its own side of
    the interface (they jump there)."""
    mode = linear_mode(cfg) if mode is None else mode
    if not mode["converged"]:  # no growing mode: the top eigenvector is a grid-scale artefact
        mode = _resting_wave(cfg, mode)
    k, a0, c = mode["k"], cfg.amplitude / mode["k"], mode["c"]
    h1, h2 = cfg.depth, cfg.height - cfg.depth
    y = x[:, 1]
    u = mode["u0"] + 0.5 * cfg.shear * np.tanh((y - h1) / cfg.thickness)
    w = u - c  # the perturbation's factors, at the lattice point (first order)
    side = mode["yh"] < h1

    def on_side(q):  # a half-node quantity read from each particle's own phase's side
        lo = np.interp(y, mode["yh"][side], q.real[side]) + 1j * np.interp(
            y, mode["yh"][side], q.imag[side])  # fmt: skip
        hi = np.interp(y, mode["yh"][~side], q.real[~side]) + 1j * np.interp(
            y, mode["yh"][~side], q.imag[~side])  # fmt: skip
        return np.where(heavy, lo, hi)

    f = np.interp(y, mode["y"], mode["F"].real) + 1j * np.interp(y, mode["y"], mode["F"].imag)
    df, dwf = on_side(mode["dF"]), on_side(mode["dWF"])
    e = a0 * np.exp(1j * k * x[:, 0])
    xd = np.stack([x[:, 0] + np.real(1j * e * df / k), y + np.real(e * f)], axis=1)
    # the particle carries the base flow where it now is, U(y + eta), plus the Eulerian
    # perturbation: U(y) alone would leave out U' eta, as large as the perturbation itself
    # in the layer (U' = dU / (2 d) there)
    base = mode["u0"] + 0.5 * cfg.shear * np.tanh((xd[:, 1] - h1) / cfg.thickness)
    if mode.get("rest"):
        w = np.zeros_like(w)  # let go at rest: no perturbation velocity or pressure
    v = np.stack([base - np.real(e * dwf), np.real(1j * k * e * w * f)], axis=1)
    rho = np.where(heavy, cfg.rho_heavy, cfg.rho_light)
    yd = xd[:, 1] - h1
    p_b = cfg.eoses().eoses[0].p_b
    p_top = p_b + cfg.rho_light * cfg.g * h2  # at the undisturbed interface
    hydro = np.where(heavy, p_top - cfg.rho_heavy * cfg.g * yd,
                     p_b + cfg.rho_light * cfg.g * (h2 - yd))  # fmt: skip
    return xd, v, hydro + np.real(rho * e * w * w * df)


def build(cfg: KelvinHelmholtz, mode: dict | None = None):
    """Scene, particles, params and search of the shear layer, seeded with its linear
    ``mode`` (None: ``linear_mode(cfg)``)."""
    cfg.validate()
    dtype = jnp.dtype(cfg.dtype)
    s = cfg.spacing
    kern = kernels.CubicSpline()
    h = cfg.eta * s
    x, walls, search = periodic_channel(cfg.length, cfg.height, s, h, kern, cfg.search,
                                        no_slip=False)  # fmt: skip
    heavy = x[:, 1] < cfg.depth
    phase = np.where(heavy, HEAVY, LIGHT)
    x, v, p0 = eigenmode(cfg, x, heavy, mode)
    phases = cfg.eoses()
    rho = np.where(heavy, phases.eoses[0].density(p0), phases.eoses[1].density(p0))
    particles = Particles.create(
        x=jnp.asarray(x, dtype), v=jnp.asarray(v, dtype), rho=jnp.asarray(rho, dtype),
        e=0.0, m=jnp.asarray(rho * s * s, dtype), h=h, phase=phase,
    )  # fmt: skip
    scene = Scene(
        dim=2, kernel=kern, eos=phases, density="continuity", h_mode="constant",
        energy=False, viscosity=False, laminar=True, surface_tension=cfg.sigma > 0,
        cfl=0.3, walls=walls, gravity=(0.0, -cfg.g),
    )  # fmt: skip
    params = Params(
        alpha=jnp.asarray(0.0, dtype),
        beta=jnp.asarray(0.0, dtype),
        nu=jnp.asarray([cfg.nu, cfg.nu], dtype),
        sigma=jnp.asarray(cfg.sigma, dtype),
    )
    return scene, particles, params, search


def interface_mode(cfg: KelvinHelmholtz, fr: dict) -> complex:
    """eta_k = (2 / L) sum over heavy particles of V_j exp(-i k x_j): the seeded mode's
    complex amplitude (A0 for eta = A0 cos(k x)); V_j = m_j / rho_j."""
    heavy = fr["phase"] == HEAVY
    vol = fr["m"][heavy] / fr["rho"][heavy]
    return complex(2.0 / cfg.length * np.sum(vol * np.exp(-1j * cfg.k * fr["x"][heavy, 0])))


def growth_rate(t, amp, *, k: float, t_min: float = 0.0, ka_max: float = 0.3) -> dict:
    """The least-squares slope of log |eta_k| over the frames with t >= t_min and
    k |eta_k| <= ka_max (the linear range).

    Returns {"growth", "intercept", "stderr", "halves", "frames", "t_range"}: ``stderr``
    the fit's standard error (the residuals, sound waves mostly, are correlated in time, so
    it is a lower bound), ``halves`` the slopes fitted to each half of the frames (their
    spread is the fairer uncertainty); None where fewer than 6 frames qualify."""
    t, amp = np.asarray(t, float), np.abs(np.asarray(amp))
    use = (t >= t_min) & (k * amp <= ka_max) & (amp > 0)
    n = int(use.sum())
    if n < 6:
        return {"growth": None, "intercept": None, "stderr": None, "halves": None,
                "frames": n, "t_range": None}  # fmt: skip
    tu, la = t[use], np.log(amp[use])
    (slope, icpt), cov = np.polyfit(tu, la, 1, cov=True)
    half = n // 2
    halves = [float(np.polyfit(tu[sl], la[sl], 1)[0]) for sl in (slice(0, half), slice(half, n))]
    return {
        "growth": float(slope), "intercept": float(icpt), "stderr": float(np.sqrt(cov[0, 0])),
        "halves": halves, "frames": n, "t_range": [float(tu.min()), float(tu.max())],
    }  # fmt: skip


def run(cfg: KelvinHelmholtz = KelvinHelmholtz(), *, out=None, progress=None) -> dict:
    """Run the shear layer from its linear mode; the mode's amplitude per frame and its
    growth rate against the layer's linear theory (``linear_mode``) and the vortex sheet's."""
    t0 = time.perf_counter()
    mode = linear_mode(cfg)
    t_end = cfg.end_time(mode["growth"])
    scene, p, params, search = build(cfg, mode)
    res = integrate.run(
        scene, p, params, t_end=t_end, search=search, progress=progress,
        frame_dt=t_end / (cfg.frames - 1),
    )  # fmt: skip
    radius = 2 * cfg.eta * cfg.spacing
    rows = []
    for fr in res.frames:
        a = interface_mode(cfg, fr)
        rows.append({
            "t": fr["t"], "amplitude": abs(a), "phase": float(np.angle(a)),
            "re": a.real, "im": a.imag,
            "interpenetrated": interpenetrated(fr["x"], fr["phase"], radius),
        })  # fmt: skip
    t = np.array([r["t"] for r in rows])
    amp = np.array([r["re"] + 1j * r["im"] for r in rows])
    fit = growth_rate(t, amp, k=mode["k"], t_min=0.1 * t_end)
    # the wave's drift: the phase of exp(-i k x) falls by k c_r t
    drift = np.unwrap(np.angle(amp))
    summary = {
        "n_particles": p.n,
        **res.speed(p.n),
        "theory": {"growth": mode["growth"], "k": mode["k"], "u0": mode["u0"],
                   "kd": mode["k"] * cfg.thickness, "kh": mode["k"] * cfg.eta * cfg.spacing},
        "vortex_sheet": vortex_sheet(cfg),
        "t_end": t_end,
        "amplitude_0": float(abs(amp[0])),
        "amplitude_0_seeded": cfg.amplitude / mode["k"],
        "fit": fit,
        "growth": fit["growth"],
        "growth_error": (
            fit["growth"] / mode["growth"] - 1
            if fit["growth"] is not None and mode["growth"] > 0 else None
        ),
        "phase_speed": float(-(drift[-1] - drift[0]) / (mode["k"] * (t[-1] - t[0]))),
        "interpenetrated": max(r["interpenetrated"] for r in rows),
        "rows": rows,
        "config": dataclasses.asdict(cfg),
    }  # fmt: skip
    summary["total_s"] = time.perf_counter() - t0
    if out is not None:
        summary["files"] = {
            "hdf5": str(io.write_frames(out, "kelvin_helmholtz", res.frames, meta=summary)),
            "figure": str(plot.kelvin_helmholtz_figure(out, cfg, res.frames, summary)),
        }
    return summary | {"final": res.frames[-1]}
