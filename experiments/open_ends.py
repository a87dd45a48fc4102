"""Open tube ends: the waves leave, the gas flows in and out, the exact solution holds.

Liu & Liu's tube (the default scheme) run to t = 0.6, after the rarefaction has reached the
left end (t = 0.51) and the shock has left through the right one (t = 0.35), with L1 over
the whole tube [-0.6, 0.6]: open ends (the characteristic buffer state, the default; the
zero-gradient one), fixed end layers, free ends, and a tube 2.5x as long with fixed ends,
whose ends nothing reaches by then (the reference a boundary cannot beat).  And the
reflected shock (gas at speed 1 onto a wall) to t = 0.3 with an inlet at the left end
against the free end, whose rarefaction reaches the window at t = 0.1.  Writes
``open_ends.{csv,md,json}`` and ``open_ends.png``.

    python experiments/open_ends.py [--out results/experiments]
    python experiments/open_ends.py --out experiments/results   # the tracked results
"""

from __future__ import annotations

import argparse
import csv
import datetime
import json
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from jsph import plot  # noqa: E402
from jsph.scenes import shock_tube as st  # noqa: E402

FIELDS = ("rho", "v", "p", "e")


def cases() -> dict[str, tuple[str, st.ShockTube]]:
    tube = st.DEFAULT.replace(t_end=0.6, window=(-0.6, 0.6))
    wall = st.problem("wall", wall="adami", t_end=0.3, window=(-0.25, 0.0))
    return {
        "open (characteristic)": ("liu", tube.replace(ends="open")),
        "open (zero-gradient)": ("liu", tube.replace(ends="open", open_condition="zero-gradient")),
        "fixed": ("liu", tube.replace(ends="fixed")),
        "free": ("liu", tube.replace(ends="free")),
        "fixed, 2.5x longer (reference)": ("liu", tube.replace(ends="fixed", length=1.5)),
        "wall, open inlet": ("wall", wall.replace(ends="open")),
        "wall, free end": ("wall", wall.replace(ends="free")),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/experiments"))
    out = ap.parse_args().out
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows, finals = [], {}
    for name, (problem, cfg) in cases().items():
        r = st.run(cfg)
        finals[name] = (cfg, r["final"], r["l1"])
        rows.append(
            {
                "problem": problem,
                "ends": name,
                "t_end": cfg.t_end,
                "window": f"{cfg.window[0]:g} to {cfg.window[1]:g}",
                **{f"l1_{k}": r["l1"][k] for k in FIELDS},
                "n_fluid_end": r["n_particles"],
                "spawned": r["spawned"],
                "removed": r["removed"],
                "steps": r["steps"],
                "s_per_step": r["wall_s"] / max(r["steps"], 1),
                "backend": r["backend"],
            }
        )
        print(name, rows[-1], flush=True)
    with open(out / "open_ends.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    total = time.perf_counter() - t0
    (out / "open_ends.json").write_text(json.dumps({"rows": rows, "total_s": total}, indent=1))
    lines = [
        "| problem | ends | t | L1 window | L1 ρ | L1 v | L1 p | L1 e | fluid at the end | "
        "came in | went out | steps | ms/step |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['problem']} | {r['ends']} | {r['t_end']:g} | {r['window']} | "
            + " | ".join(f"{r[f'l1_{k}']:.2g}" for k in FIELDS)
            + f" | {r['n_fluid_end']} | {r['spawned']} | {r['removed']} | {r['steps']} | "
            f"{1e3 * r['s_per_step']:.2f} |"
        )
    day = datetime.date.today().isoformat()
    lines += [
        "",
        f"Measured {day}, float64, {rows[0]['backend']} backend, one run after another "
        f"({total:.0f} s in all); `python experiments/open_ends.py --out experiments/results`.",
    ]
    (out / "open_ends.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    figure(out, finals)


def figure(out: Path, finals: dict) -> None:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7), constrained_layout=True)
    cfg, fr, _ = finals["open (characteristic)"]
    plot.shock_tube_axes(axes, cfg, fr, label="open ends")
    cfg_f, fr_f, _ = finals["fixed"]
    got = cfg_f.frame_fields(fr_f)
    x, mob = fr_f["x"][:, 0], fr_f["mobile"]
    for ax, k in zip(np.ravel(axes), FIELDS, strict=True):
        ax.plot(x[mob], got[k][mob], ".", ms=2, color="C3", label="fixed ends", zorder=1)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Liu & Liu's tube at t = 0.6, after its waves reached the ends")
    fig.savefig(out / "open_ends.png", dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
