"""The wall-force strength D of eq. (12) by autodiff: gradient check and an optax fit.

The case: a uniform gas at rest in a 2D box with Lennard-Jones walls (``scenes.box``, 12 x 12
fluid particles, t = 0.2), loss = near-wall density error against the core + kinetic energy
+ leakage penalty (``calibrate.WallRollout``).  Writes ``wall_strength.{md,json,png}``.

    python experiments/wall_strength.py [--out results/experiments]
    python experiments/wall_strength.py --out experiments/results   # the tracked results
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from jsph import calibrate as cal  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/experiments"))
    out = ap.parse_args().out
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    wr = cal.prepare_walls(n=12, t_end=0.2, wall_d=1.0)
    checks = [cal.wall_grad_check(wr, d, eps=1e-6) for d in (0.3, 1.0, 3.0)]
    for c in checks:
        print(f"D = {c['D']}: AD {c['grad']:.6e}  FD {c['fd']:.6e}  rel err {c['rel_err']:.2e}")
    scan = [(d, float(jax.jit(wr.loss)(jnp.log(d)))) for d in (0.1, 0.2, 0.3, 0.5, 1, 2, 3, 5, 10)]
    fit = cal.fit_wall_strength(wr, 0.3, iterations=15, lr=0.3, progress=lambda h: print(h))
    res = {
        "grad_checks": checks,
        "loss_scan": scan,
        "fit": fit,
        "total_s": time.perf_counter() - t0,
    }
    (out / "wall_strength.json").write_text(json.dumps(res, indent=1))
    b, a = fit["before"], fit["best"]
    lines = [
        "# Wall strength D by autodiff (2D box, LJ walls, 12 x 12 fluid, t = 0.2, float64)",
        "",
        "| D | d loss / d log D (AD) | central difference | relative error |",
        "|---|---|---|---|",
    ]
    lines += [
        f"| {c['D']} | {c['grad']:.6e} | {c['fd']:.6e} | {c['rel_err']:.1e} |" for c in checks
    ]
    lines += [
        "",
        f"Adam on log D from D = {b['D']}: loss {b['loss']:.5f} -> {a['loss']:.5f} at D = "
        f"{a['D']:.3f} (iteration {a['iter']}); {len(fit['history']) - 1} iterations.",
    ]
    (out / "wall_strength.md").write_text("\n".join(lines) + "\n")
    fig, ax = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    ax[0].semilogx([d for d, _ in scan], [v for _, v in scan], "o-")
    ax[0].set_xlabel("D")
    ax[0].set_ylabel("loss")
    ax[0].set_title("loss against D")
    h = fit["history"]
    ax[1].plot([x["iter"] for x in h], [x["loss"] for x in h], "o-")
    ax[1].set_xlabel("Adam iteration")
    ax[1].set_ylabel("loss")
    ax[1].set_title(f"fit: D {b['D']} -> {a['D']:.3f}")
    fig.savefig(out / "wall_strength.png", dpi=110)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
