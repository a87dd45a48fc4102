"""The Kelvin-Helmholtz instability of a 2D shear layer against linear theory.

A heavy fluid under a light one (2:1, and 1:1 for the classic layer) in a periodic section
between free-slip plates, the velocity jump dU = 1 spread over a tanh layer of d = 0.0625,
seeded with the layer's own linear mode at k A0 = 0.05 (``scenes.kelvin_helmholtz``),
to two e-foldings of the theory (or t = 2 where it has none).  Per case: the
fitted growth rate of the interface's Fourier amplitude against the Taylor-Goldstein
theory of the same profile, and the vortex sheet's (eq. KH); two wavenumbers, two
resolutions, and gravity across the layer's stability threshold (where the sheet would
still grow).  Writes ``kelvin_helmholtz.{csv,md,json}`` and ``kelvin_helmholtz.png``,
and each case's figure under ``kelvin_helmholtz/``.

    python experiments/kelvin_helmholtz.py [--out results/experiments]
    python experiments/kelvin_helmholtz.py --out experiments/results   # the tracked results
    python experiments/kelvin_helmholtz.py --resume ...   # keep the cases already run
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import datetime
import json
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import h5py  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from jsph.scenes import kelvin_helmholtz as kh  # noqa: E402

BASE = kh.KelvinHelmholtz()


def cases() -> dict[str, kh.KelvinHelmholtz]:
    return {
        "2:1, mode 1, 64 across": BASE,
        "2:1, mode 1, 128 across": kh.KelvinHelmholtz(n=128),
        "2:1, mode 1, 64 across, d = 0.125": kh.KelvinHelmholtz(thickness=0.125),
        "2:1, mode 2, 64 across": kh.KelvinHelmholtz(mode=2),
        "1:1, mode 1, 64 across": kh.KelvinHelmholtz(rho_heavy=1.0),
        "2:1, mode 1, g = 2": kh.KelvinHelmholtz(g=2.0),
        "2:1, mode 1, g = 3.5": kh.KelvinHelmholtz(g=3.5, t_end=2.0),
    }


def _summary(cfg: kh.KelvinHelmholtz, path: Path, resume: bool) -> dict:
    """The case's run summary: with ``resume``, the one stored in its HDF5 file when that
    run had this configuration; otherwise (or without one) a new run."""
    h5 = path / "kelvin_helmholtz.h5"
    if resume and h5.exists():
        with h5py.File(h5, "r") as f:
            s = json.loads(f.attrs["summary"]) if "summary" in f.attrs else None
        want = json.loads(json.dumps(dataclasses.asdict(cfg)))
        want.pop("frames")  # the stored summary leaves out keys named "frames"
        if s is not None and s["config"] == want:
            return s
    s = kh.run(cfg, out=path)
    s.pop("final")
    return s


def _row(name: str, cfg: kh.KelvinHelmholtz, s: dict) -> dict:
    fit = s["fit"]
    return {
        "case": name, "mode": cfg.mode, "g": cfg.g, "n": cfg.n,
        "kd": s["theory"]["kd"], "kh": s["theory"]["kh"],
        "theory": s["theory"]["growth"], "sheet": s["vortex_sheet"]["growth"],
        "growth": fit["growth"], "error": s["growth_error"],
        "half_1": None if fit["halves"] is None else fit["halves"][0],
        "half_2": None if fit["halves"] is None else fit["halves"][1],
        "amplitude_ratio": max(r["amplitude"] for r in s["rows"]) / s["amplitude_0"],
        "phase_speed": s["phase_speed"], "t_end": s["t_end"],
        "interpenetrated": s["interpenetrated"], "n_particles": s["n_particles"],
        "steps": s["steps"], "s_per_step": s["s_per_step"], "total_s": s["total_s"],
    }  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/experiments"))
    keep = "keep each case whose HDF5 file holds a run of its configuration"
    ap.add_argument("--resume", action="store_true", help=keep)
    args = ap.parse_args()
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    rows, runs = [], []
    for name, cfg in cases().items():
        tag = name.replace(":", "_").replace(", ", "_").replace(" = ", "").replace(" ", "_")
        s = _summary(cfg, out / "kelvin_helmholtz" / tag, args.resume)
        runs.append(s)
        rows.append(_row(name, cfg, s))
        print(name, rows[-1], flush=True)
        _write(out, rows, runs)
    _figure(out, rows, runs)


def _write(out: Path, rows: list[dict], runs: list[dict]) -> None:
    total = sum(r["total_s"] for r in rows)
    with open(out / "kelvin_helmholtz.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    (out / "kelvin_helmholtz.json").write_text(
        json.dumps({"rows": rows, "total_s": total, "runs": runs}, indent=1)
    )

    def pct(v):
        return "-" if v is None else f"{100 * v:+.1f} %"

    def num(v):
        return "-" if v is None else f"{v:.3f}"

    lines = [
        "| case | k d | k h | theory (this layer) | vortex sheet | SPH growth | error | "
        "first / second half | max amplitude / A0 | wave drift | interpenetrated | "
        "particles | steps | s/step |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['kd']:.2f} | {r['kh']:.3f} | {r['theory']:.3f} | "
            f"{r['sheet']:.3f} | {num(r['growth'])} | {pct(r['error'])}"
            f" | {num(r['half_1'])} / {num(r['half_2'])} | {r['amplitude_ratio']:.2f} | "
            f"{r['phase_speed']:+.3f} | {r['interpenetrated']} | {r['n_particles']} | "
            f"{r['steps']} | {r['s_per_step']:.3f} |"
        )
    day = datetime.date.today().isoformat()
    lines += [
        "",
        f"Measured {day}, float64, XLA backend ({total:.0f} s of runs); "
        "`python experiments/kelvin_helmholtz.py --out experiments/results`.  Growth: the "
        "least-squares slope of log |eta_k| over the frames after the first tenth of the run "
        "with k |eta_k| <= 0.3; the halves are the slopes over each half of those frames.  "
        "Theory 0: the layer's Taylor-Goldstein problem has no converged growing mode; the "
        "wave is then let go at rest and the run shows whether it stays bounded (max "
        "amplitude / A0).  Wave drift: the wave's phase speed in the frame where theory has "
        "it standing, in units of dU.",
    ]
    (out / "kelvin_helmholtz.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def _figure(out: Path, rows: list[dict], runs: list[dict]) -> None:
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    for r, s in zip(rows, runs, strict=True):
        t = np.array([q["t"] for q in s["rows"]])
        a = np.array([q["amplitude"] for q in s["rows"]])
        if r["mode"] == 1 and r["n"] == 64 and "d =" not in r["case"]:
            ax[0].semilogy(t, a / a[0], "-", label=r["case"])
    ax[0].set(xlabel="t", ylabel="|eta_k| / A0", title="mode 1, 64 across")
    ax[0].legend(fontsize=7)
    gs = np.linspace(0.0, 4.0, 17)
    theory = [kh.linear_mode(kh.KelvinHelmholtz(g=g))["growth"] for g in gs]
    sheet = [kh.vortex_sheet(kh.KelvinHelmholtz(g=g))["growth"] for g in gs]
    ax[1].plot(gs, theory, "k-", label="linear theory, this layer (d = 0.0625)")
    ax[1].plot(gs, sheet, "k:", label="vortex sheet")
    pts = [(r["g"], r["growth"]) for r in rows if r["mode"] == 1 and r["n"] == 64
           and r["case"].startswith("2:1") and "d =" not in r["case"]]  # fmt: skip
    ax[1].plot(*zip(*pts, strict=True), "o", label="SPH, 64 across (fitted slope)")
    ax[1].set(xlabel="g", ylabel="growth rate", title="2:1, mode 1: gravity stabilises")
    ax[1].legend(fontsize=7)
    fig.savefig(out / "kelvin_helmholtz.png", dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
