"""Laminar stratified two-phase flow in a horizontal circular pipe: the exact two-layer
solution and the Taitel-Dukler momentum balance.

A liquid of depth h_L fills the bottom of a pipe of radius R under a gas, the interface flat
(gravity holds it), both fluids laminar and developed: the axial velocity u(x, y) solves

    div (mu grad u) = -G   in the pipe,   u = 0 on r = R,

with mu = mu_L below the interface and mu_G above, u and mu du/dn continuous across it, and
G = -dp/dz the axial pressure gradient, the same in both fluids.  The flow rates are linear in
G: Q_k = G q_k(h_L), so for given flow rates (Q_L, Q_G) the depth is the root of
q_L / q_G = Q_L / Q_G and then G = Q_L / q_L.  ``two_layer`` solves this problem by finite
differences (``cells`` across the diameter, rows laid so that the interface falls on a face,
the face viscosity the harmonic mean of its two halves, and Shortley & Weller's stencil at
the curved wall: second order, checked against Hagen-Poiseuille and against the semicircular
duct's Poiseuille number f Re = 15.767, Shah & London 1978).  The analytic solution is in
bipolar coordinates (Brauner, Rovinsky & Maron 1996, Int. J. Multiphase Flow 22, 1167).

``taitel_dukler`` is the one-dimensional model behind the Taitel-Dukler (1976) flow-regime
map: each layer's momentum balance with wall and interface shear from friction factors, here
the laminar f = 16 / Re on each layer's hydraulic diameter (D_L = 4 A_L / S_L,
D_G = 4 A_G / (S_G + S_i)), the interface's f_i = f_G:

    -A_L dp/dz - tau_WL S_L + tau_i S_i = 0,   -A_G dp/dz - tau_WG S_G - tau_i S_i = 0,

tau_WL = 8 mu_L u_L / D_L, tau_WG = 8 mu_G u_G / D_G, tau_i = 8 mu_G (u_G - u_L) / D_G, u_k =
Q_k / A_k.  It is what designers use; ``two_layer`` is what the equations give.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Segment", "segment", "depth_for_holdup", "TwoLayer", "two_layer", "for_flow_rates",
           "taitel_dukler"]  # fmt: skip


@dataclass(frozen=True)
class Segment:
    """The cross-section of a stratified pipe flow: areas A, wetted perimeters S of the
    liquid (L) and the gas (G), the interface's chord S_i, and the holdup A_L / (pi R^2)."""

    a_l: float
    a_g: float
    s_l: float
    s_g: float
    s_i: float

    @property
    def holdup(self) -> float:
        return self.a_l / (self.a_l + self.a_g)


def segment(radius: float, depth: float) -> Segment:
    """The liquid segment of ``depth`` (0 < depth < 2 R) in a pipe of ``radius``: with the
    liquid's central angle theta = 2 arccos(1 - depth / R), A_L = R^2 (theta - sin theta) / 2,
    S_L = R theta, S_i = 2 R sin(theta / 2)."""
    if not 0 < depth < 2 * radius:
        raise ValueError(f"the liquid depth must lie in (0, 2R = {2 * radius:g}), got {depth}")
    th = 2 * math.acos(1 - depth / radius)
    a_l = 0.5 * radius**2 * (th - math.sin(th))
    s_l = radius * th
    return Segment(a_l=a_l, a_g=math.pi * radius**2 - a_l, s_l=s_l,
                   s_g=2 * math.pi * radius - s_l, s_i=2 * radius * math.sin(th / 2))  # fmt: skip


def depth_for_holdup(radius: float, holdup: float) -> float:
    """The liquid depth whose segment holds ``holdup`` of the cross-section (bisection)."""
    if not 0 < holdup < 1:
        raise ValueError(f"the holdup must lie in (0, 1), got {holdup}")
    lo, hi = 0.0, 2 * radius
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if segment(radius, mid).holdup < holdup else (lo, mid)
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class TwoLayer:
    """The exact developed flow of ``two_layer`` at the gradient G: flow rates Q_L, Q_G, the
    grid's nodes x [I], y [J] and velocities u [I, J] (0 outside the pipe), the liquid depth
    and the holdup of its segment."""

    radius: float
    depth: float
    gradient: float
    q_l: float
    q_g: float
    x: np.ndarray
    y: np.ndarray
    u: np.ndarray

    @property
    def holdup(self) -> float:
        return segment(self.radius, self.depth).holdup

    def velocity(self, x, y) -> np.ndarray:
        """u at the points (x, y) (bilinear in the grid; 0 beyond the wall)."""
        x, y = np.asarray(x, float), np.asarray(y, float)
        d = self.x[1] - self.x[0]
        fi = np.clip((x - self.x[0]) / d, 0, len(self.x) - 1.000001)
        fj = np.clip((y - self.y[0]) / (self.y[1] - self.y[0]), 0, len(self.y) - 1.000001)
        i, j = fi.astype(int), fj.astype(int)
        a, b = fi - i, fj - j
        u = self.u
        out = ((1 - a) * (1 - b) * u[i, j] + a * (1 - b) * u[i + 1, j]
               + (1 - a) * b * u[i, j + 1] + a * b * u[i + 1, j + 1])  # fmt: skip
        return np.where(x * x + y * y < self.radius**2, out, 0.0)


def two_layer(radius: float, depth: float, mu_l: float, mu_g: float, gradient: float = 1.0,
              cells: int = 160) -> TwoLayer:  # fmt: skip
    """The exact developed laminar two-layer flow (see the module docstring) by finite
    differences with about ``cells`` nodes across the diameter.

    Args:
        radius: the pipe's R; the pipe's axis is x = y = 0, y up.
        depth: the liquid's depth h_L (its interface at y = h_L - R).
        mu_l, mu_g: the dynamic viscosities below and above the interface.
        gradient: G = -dp/dz.
        cells: nodes across the diameter (the error falls as cells^-2: the semicircular
            duct's f Re is 0.09 % low at 80, 0.02 % at 160).

    Returns:
        ``TwoLayer``: flow rates (the node sums u dx dy of each layer) and the velocity field.
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as spl

    segment(radius, depth)  # refuses a depth outside the pipe
    if not (mu_l > 0 and mu_g > 0):
        raise ValueError(f"the viscosities must be positive, got mu_l={mu_l}, mu_g={mu_g}")
    rows_l = max(2, round(cells * depth / (2 * radius)))
    d = depth / rows_l  # the interface y = depth - R lies on a face between two rows
    y = -radius + (np.arange(int(math.ceil(2 * radius / d))) + 0.5) * d
    y = y[y < radius]
    half = int(math.ceil(radius / d)) + 1
    x = (np.arange(-half, half) + 0.5) * d
    xx, yy = np.meshgrid(x, y, indexing="ij")
    inside = xx**2 + yy**2 < radius**2
    index = np.full(xx.shape, -1)
    index[inside] = np.arange(int(inside.sum()))
    mu = np.where(yy < depth - radius, mu_l, mu_g)
    ii, jj = np.nonzero(inside)
    me, n = index[ii, jj], len(ii)
    px, py, mu_p = xx[ii, jj], yy[ii, jj], mu[ii, jj]
    diag, ri, ci, val = np.zeros(n), [], [], []
    for axis in (0, 1):
        sides = []
        for step in (1, -1):
            i2 = np.clip(ii + (step if axis == 0 else 0), 0, len(x) - 1)
            j2 = np.clip(jj + (step if axis == 1 else 0), 0, len(y) - 1)
            near = inside[i2, j2] & ((i2 != ii) | (j2 != jj))
            # Shortley-Weller: a neighbour beyond the wall is the wall point on the line
            along, across = (px, py) if axis == 0 else (py, px)
            to_wall = np.sqrt(np.maximum(radius**2 - across**2, 0.0)) - step * along
            dist = np.where(near, d, np.maximum(to_wall, 1e-9 * d))
            mu_n = np.where(near, mu[i2, j2], mu_p)
            face = 2 * mu_p * mu_n / (mu_p + mu_n)  # harmonic: the interface on the face
            sides.append((dist, face, near, index[i2, j2]))
        span = 0.5 * (sides[0][0] + sides[1][0])
        for dist, face, near, nb in sides:
            c = face / (dist * span)
            diag -= c
            ri.append(me[near])
            ci.append(nb[near])
            val.append(c[near])
    ri.append(me)
    ci.append(me)
    val.append(diag)
    a = sp.csc_matrix((np.concatenate(val), (np.concatenate(ri), np.concatenate(ci))), (n, n))
    u = np.zeros(xx.shape)
    u[inside] = spl.spsolve(a, np.full(n, -float(gradient)))
    liquid = inside & (yy < depth - radius)
    q_l = float(np.sum(u[liquid]) * d * d)
    q_g = float(np.sum(u[inside & ~liquid]) * d * d)
    return TwoLayer(radius=radius, depth=depth, gradient=float(gradient), q_l=q_l, q_g=q_g,
                    x=x, y=y, u=u)  # fmt: skip


def for_flow_rates(radius: float, q_l: float, q_g: float, mu_l: float, mu_g: float,
                   cells: int = 120) -> TwoLayer:  # fmt: skip
    """The exact developed flow that carries the flow rates (Q_L, Q_G): the depth where the
    ratio of the layers' flow rates is Q_L / Q_G (Brent's root of ``two_layer``'s), then the
    gradient that carries Q_L."""
    if not (q_l > 0 and q_g > 0):
        raise ValueError(f"both flow rates must be positive, got Q_L={q_l}, Q_G={q_g}")
    target = math.log(q_l / q_g)
    lo, hi = 0.01 * 2 * radius, 0.99 * 2 * radius  # each layer a few rows of the grid

    def gap(h):
        f = two_layer(radius, h, mu_l, mu_g, 1.0, cells)
        return math.log(max(f.q_l, 1e-300) / max(f.q_g, 1e-300)) - target

    g_lo, g_hi = gap(lo), gap(hi)
    if not g_lo < 0 < g_hi:
        raise ValueError(f"no depth carries Q_L / Q_G = {q_l / q_g:g} (ratios {g_lo}, {g_hi})")
    from scipy.optimize import brentq

    depth = brentq(gap, lo, hi, xtol=1e-7 * radius)  # the log ratio rises with the depth
    unit = two_layer(radius, depth, mu_l, mu_g, 1.0, cells)
    return two_layer(radius, depth, mu_l, mu_g, q_l / unit.q_l, cells)


def _td_residual(radius: float, depth: float, q_l: float, q_g: float, mu_l: float,
                 mu_g: float) -> tuple[float, float]:  # fmt: skip
    """Taitel-Dukler's combined momentum balance at ``depth`` and its gradient -dp/dz (from
    the gas layer's balance)."""
    s = segment(radius, depth)
    u_l, u_g = q_l / s.a_l, q_g / s.a_g
    d_l, d_g = 4 * s.a_l / s.s_l, 4 * s.a_g / (s.s_g + s.s_i)
    tau_wl, tau_wg = 8 * mu_l * u_l / d_l, 8 * mu_g * u_g / d_g
    tau_i = 8 * mu_g * (u_g - u_l) / d_g
    shear_i = tau_i * s.s_i * (1 / s.a_l + 1 / s.a_g)
    residual = tau_wg * s.s_g / s.a_g - tau_wl * s.s_l / s.a_l + shear_i
    return residual, (tau_wg * s.s_g + tau_i * s.s_i) / s.a_g


def taitel_dukler(radius: float, q_l: float, q_g: float, mu_l: float, mu_g: float) -> dict:
    """Taitel & Dukler's (1976) stratified momentum balance with laminar friction factors
    (module docstring) for the flow rates (Q_L, Q_G): the liquid depth where the combined
    balance holds (bisection), its holdup and the gradient G = -dp/dz.

    Returns a dict with ``depth``, ``holdup`` and ``gradient``.  Reference: Taitel, Y. &
    Dukler, A. E. (1976), AIChE J. 22, 47.
    """
    if not (q_l > 0 and q_g > 0):
        raise ValueError(f"both flow rates must be positive, got Q_L={q_l}, Q_G={q_g}")
    lo, hi = 1e-4 * 2 * radius, (1 - 1e-4) * 2 * radius
    f_lo = _td_residual(radius, lo, q_l, q_g, mu_l, mu_g)[0]
    if f_lo * _td_residual(radius, hi, q_l, q_g, mu_l, mu_g)[0] > 0:
        raise ValueError("the Taitel-Dukler balance has no root for these flow rates")
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        f = _td_residual(radius, mid, q_l, q_g, mu_l, mu_g)[0]
        lo, hi, f_lo = (mid, hi, f) if f * f_lo > 0 else (lo, mid, f_lo)
    depth = 0.5 * (lo + hi)
    return {"depth": depth, "holdup": segment(radius, depth).holdup,
            "gradient": _td_residual(radius, depth, q_l, q_g, mu_l, mu_g)[1]}  # fmt: skip
