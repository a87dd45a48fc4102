"""From the book's scheme to jsph's default, one choice at a time, on the 400-particle tube.

    python experiments/ablation_shock_tube.py [--out results/experiments]
    python experiments/ablation_shock_tube.py --out experiments/results   # the tracked results

Prints a markdown table (L1 of rho, v, p, e on -0.4..0.4 at t = 0.2, steps, steady wall
time: compile and the first call of each compiled chunk excluded, as in ``jsph bench``) and
writes it to ``ablation_shock_tube.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

from jsph.scenes import shock_tube as st  # noqa: E402

# XLA's path throughout, as measured; D is the adaptive-h preset (the default before the
# centred layout and CFL 0.5, the last row)
B, D = st.BOOK.replace(native=False), st.ADAPTIVE.replace(native=False)
CASES = [
    ("book (cubic, h = 0.015, dt = 0.005, free ends)", B),
    ("book + CFL time step", B.replace(dt=None)),
    ("book + fixed end particles", B.replace(ends="fixed")),
    ("+ adaptive h (eta = 1.3) + CFL", B.replace(ends="fixed", h=None, eta=1.3, dt=None)),
    (
        "  ... with continuity density",
        B.replace(ends="fixed", h=None, eta=1.3, dt=None, density="continuity"),
    ),
    (
        "  ... with Wendland C2, eta = 1.3",
        B.replace(ends="fixed", h=None, eta=1.3, dt=None, kernel="wendland"),
    ),
    ("  ... with quintic, eta = 1.0 (--preset adaptive)", D),
    ("default + artificial conductivity", D.replace(conductivity=True)),
    ("default, alpha = 0.5", D.replace(alpha=0.5)),
    (
        "adaptive, centred layout, CFL 0.5 = jsph default (XLA's path)",
        st.DEFAULT.replace(native=False),
    ),
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/experiments")
    args = ap.parse_args()
    lines = [
        "| scheme | L1 rho | L1 v | L1 p | L1 e | steps | wall (s) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, cfg in CASES:
        r = st.run(cfg, warmup=True)
        l1 = r["l1"]
        lines.append(
            f"| {name} | {l1['rho']:.5f} | {l1['v']:.5f} | {l1['p']:.5f} | {l1['e']:.5f} | "
            f"{r['steps']} | {r['wall_s']:.3f} |"
        )
        print(lines[-1], flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "ablation_shock_tube.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
