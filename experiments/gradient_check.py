"""Autodiff against central differences through whole shock-tube rollouts (float64).

    python experiments/gradient_check.py [--out results/experiments]
    python experiments/gradient_check.py --out experiments/results   # the tracked results

At three (alpha, beta) points, over the book's 40-step case and a 400-step run of the same
case (dt = 0.0005), and the FD error curve against the step eps at (1, 1), to show where
central differences settle; then the default and adaptive schemes' CFL rollouts, with the
derivative holding the forward run's time steps fixed (``dt_grad="frozen"``, the default;
differences replay those steps) and through the CFL rule (``"through"``), and an L-BFGS fit
of (alpha, beta) on the default scheme with each.  Writes gradient_check.md,
gradient_check_fits.md and gradient_check.png.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from jsph import calibrate as cal  # noqa: E402
from jsph.scenes import shock_tube as st  # noqa: E402

POINTS = [(1.0, 1.0), (0.6, 1.4), (0.8, 0.6)]
EPS = 1e-6
EPS_CURVE = [1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/experiments")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    lines = [
        "| rollout | alpha | beta | dL/dalpha (AD) | dL/dbeta (AD) | rel. error vs FD |",
        "|---|---|---|---|---|---|",
    ]
    fig, ax = plt.subplots(figsize=(6, 4), constrained_layout=True)
    book = st.BOOK.replace(native=False)  # XLA's path, as measured
    for name, cfg in (("40 steps (book)", book), ("400 steps", book.replace(dt=0.0005))):
        r = cal.prepare(cfg)
        g = cal.grad_check(r, POINTS, eps=EPS)
        for row in g["points"]:
            lines.append(
                f"| {name} | {row['alpha']} | {row['beta']} | {row['grad'][0]:.6e} | "
                f"{row['grad'][1]:.6e} | {row['rel_err']:.2e} |"
            )
            print(lines[-1], flush=True)
        curve = cal.fd_error_curve(r, (1.0, 1.0), EPS_CURVE)
        ax.loglog([c["eps"] for c in curve], [c["rel_err"] for c in curve], "o-", label=name)
    for preset in ("default", "adaptive"):
        base = cal.prepare(st.PRESETS[preset])
        for mode in ("frozen", "through"):
            r = base.replace(dt_grad=mode)
            g = cal.grad_check(r, POINTS, eps=EPS)
            name = f"{preset}, CFL ({r.n_steps}-step scan), dt {mode}"
            for row in g["points"]:
                lines.append(
                    f"| {name} | {row['alpha']} | {row['beta']} | {row['grad'][0]:.6e} | "
                    f"{row['grad'][1]:.6e} | {row['rel_err']:.2e} |"
                )
                print(lines[-1], flush=True)
    fits = [
        "| time-step derivative | alpha | beta | loss | iterations | L1 rho | L1 v | fit s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    base = cal.prepare(st.DEFAULT, headroom=1.6)
    for mode in ("frozen", "through"):
        t0 = time.perf_counter()
        res = cal.fit(base.replace(dt_grad=mode), alpha=1.0, beta=1.0, iterations=15)
        wall = time.perf_counter() - t0
        p = res["params"]
        l1 = st.run(st.DEFAULT.replace(**p))["l1"]
        fits.append(
            f"| {mode} | {p['alpha']:.4f} | {p['beta']:.4f} | {res['loss']:.7f} | "
            f"{res['iterations']} | {l1['rho']:.5f} | {l1['v']:.5f} | {wall:.0f} |"
        )
        print(fits[-1], flush=True)
    (out / "gradient_check_fits.md").write_text("\n".join(fits) + "\n")
    ax.axvline(EPS, color="0.5", ls="--", lw=0.8, label=f"eps used = {EPS:g}")
    ax.set(
        xlabel="relative FD step eps",
        ylabel="max |FD - AD| / |AD|",
        title="central differences against autodiff, (α, β) = (1, 1)",
    )
    ax.legend()
    fig.savefig(out / "gradient_check.png", dpi=120)
    (out / "gradient_check.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
