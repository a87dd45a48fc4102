"""Figures: particles as dots, reference solutions as lines."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from . import exact  # noqa: E402

__all__ = ["shock_tube_figure", "shock_tube_axes"]

_LABELS = {
    "rho": "density ρ (dimensionless)",
    "v": "velocity v (dimensionless)",
    "p": "pressure p (dimensionless)",
    "e": "internal energy e (dimensionless)",
}


def shock_tube_axes(axes, cfg, fr: dict, l1: dict | None = None, label: str = "SPH") -> None:
    """Draw rho, v, p, e against x on four axes: particles as dots, the exact solution as lines."""
    x = fr["x"][:, 0]
    mob = fr["mobile"]
    xs = np.linspace(x.min(), x.max(), 2000)
    ex = exact.sample(xs, fr["t"], exact.State(*cfg.left), exact.State(*cfg.right), cfg.gamma)
    ref = {"rho": ex["rho"], "v": ex["u"], "p": ex["p"], "e": ex["e"]}
    got = {"rho": fr["rho"], "v": fr["v"][:, 0], "p": fr["p"], "e": fr["e"]}
    for ax, k in zip(np.ravel(axes), ("rho", "v", "p", "e"), strict=True):
        ax.axvspan(*cfg.window, color="0.93", zorder=0)
        ax.plot(xs, np.asarray(ref[k]), "k-", lw=1.2, label="exact")
        ax.plot(x[mob], got[k][mob], ".", ms=3, label=label)
        if (~mob).any():
            ax.plot(x[~mob], got[k][~mob], "x", ms=3, color="0.5", label="fixed end particles")
        ax.set_xlabel("x (dimensionless)")
        ax.set_ylabel(_LABELS[k])
        if l1 is not None:
            ax.set_title(f"L1({k}) = {l1[k]:.4f}", fontsize=9)


def shock_tube_figure(out, cfg, fr: dict, l1: dict, name: str = "shock_tube") -> Path:
    """Write the four-panel figure (like the seed paper's figures 2-3) to ``out/name.png``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), constrained_layout=True)
    shock_tube_axes(axes, cfg, fr, l1)
    axes[0, 0].legend(fontsize=8)
    nmob = int(fr["mobile"].sum())
    fig.suptitle(f"Shock tube, {nmob} particles, t = {fr['t']:.3g}; shaded: L1 window {cfg.window}")
    path = out / f"{name}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
