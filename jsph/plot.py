"""Figures: particles as dots, reference solutions as lines."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .boundaries import BUFFER, SPARE  # noqa: E402

# Scenes call these functions; the functions take what they need of a scene from its
# configuration (``cfg.exact_fields``, ``cfg.frame_fields``, ...), so plot imports none.
FIELDS = ("rho", "v", "p", "e")  # the panels, in order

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
    kind = fr.get("kind", np.zeros(len(x), int))
    live = kind != SPARE  # an open end's spare slots wait far away
    xs = np.linspace(x[live].min(), x[live].max(), 2000)
    ref = cfg.exact_fields(xs, fr["t"])
    got = cfg.frame_fields(fr)
    rest = [(~mob & (kind == BUFFER), "buffer particles"),
            (~mob & live & (kind != BUFFER), "fixed end particles")]  # fmt: skip
    for ax, k in zip(np.ravel(axes), FIELDS, strict=True):
        ax.axvspan(*cfg.window, color="0.93", zorder=0)
        ax.plot(xs, np.asarray(ref[k]), "k-", lw=1.2, label="exact")
        ax.plot(x[mob], got[k][mob], ".", ms=3, label=label)
        for sel, name in rest:
            if sel.any():
                ax.plot(x[sel], got[k][sel], "x", ms=3, color="0.5", label=name)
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


def loss_curve(out, history: list[dict], name: str = "calibration_loss") -> Path:
    """Loss and parameters against iteration."""
    out = Path(out)
    it = [h["iteration"] for h in history]
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    ax[0].semilogy(it, [h["loss"] for h in history], "o-", ms=3)
    ax[0].set(xlabel="iteration", ylabel="loss (dimensionless)", title="calibration loss")
    ax[1].plot(it, [h["alpha"] for h in history], "o-", ms=3, label="α")
    ax[1].plot(it, [h["beta"] for h in history], "s-", ms=3, label="β")
    ax[1].set(xlabel="iteration", ylabel="parameter value", title="artificial viscosity")
    ax[1].legend()
    path = out / f"{name}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def family_fit(out, summary: dict, name: str = "family_calibration") -> Path:
    """A family fit: the loss against iteration from each start, and each problem's error
    after the fit over its error before (the mean over rho, v, p, e; the Sedov radius's
    error), the training problems and the held-out ones."""
    out = Path(out)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    for f in summary["starts"]:
        hist = f["history"]
        start = ", ".join(f"{v:.3g}" for v in f["params_initial"].values())
        ax[0].plot([h["iteration"] for h in hist], [h["loss"] for h in hist], "o-", ms=3,
                   label=f"from ({start})")  # fmt: skip
    ax[0].set(xlabel="iteration", ylabel="family loss (1 at the scheme's parameters)",
              title="fit on " + ", ".join(summary["train"]))  # fmt: skip
    ax[0].legend()
    rows = [(n, r["ratio"], "train") for n, r in summary["train"].items()]
    rows += [(n, r["ratio"], "held out") for n, r in summary["heldout"].items()]
    y = np.arange(len(rows))[::-1]
    for yi, (_, ratio, kind) in zip(y, rows, strict=True):
        if ratio is None:
            ax[1].text(1.0, yi, "failed", va="center", ha="center", color="C3")
        else:
            ax[1].barh(yi, ratio - 1.0, left=1.0, color="C0" if kind == "train" else "C1")
    ax[1].axvline(1.0, color="k", lw=0.8)
    ax[1].axvline(1.02, color="0.5", ls="--", lw=0.8, label="2 % worse")
    ax[1].set_yticks(y, [f"{n} ({k})" for n, _, k in rows])
    fitted = ", ".join(f"{k} {v:.3g}" for k, v in summary["params_final"].items())
    ax[1].set(xlabel="error after / before (mean over fields)", title=f"fitted: {fitted}")
    ax[1].legend(loc="lower right")
    path = out / f"{name}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def wall_fit(
    out, cfg, histories: list[list[dict]], finals: list[dict], scan: dict | None = None,
    name: str = "wall_calibration", axis: int = 0,
) -> Path:  # fmt: skip
    """The wall fits from each start: loss and D against iteration, the loss along D (with
    ``scan``) with where each fit ended, and the density of the final runs against the
    exact solution: near the wall (the reflected state) in 1D, along ``axis`` over the
    window otherwise (the pipe's core)."""
    out = Path(out)
    fig, ax = plt.subplots(1, 4, figsize=(18, 3.8), constrained_layout=True)
    for hist, fin in zip(histories, finals, strict=True):
        it = [h["iteration"] for h in hist]
        label = f"from D={hist[0]['wall_d']:.3g}"
        ax[0].semilogy(it, [h["loss"] for h in hist], "o-", ms=3, label=label)
        ax[1].semilogy(it, [h["wall_d"] for h in hist], "o-", ms=3, label=label)
        ax[2].plot([h["wall_d"] for h in hist], [h["loss"] for h in hist], "o-", ms=3,
                   label=f"{label} to {hist[-1]['wall_d']:.3g}")  # fmt: skip
        x, mob = fin["x"][:, axis], fin["mobile"]
        ax[3].plot(x[mob], fin["rho"][mob], ".", ms=3, label=f"D={hist[-1]['wall_d']:.3g}")
    if scan is not None:
        ax[2].plot(scan["wall_d"], scan["loss"], "k.-", lw=0.8, ms=3, label="loss along D")
    ax[2].set(xscale="log", xlabel="D", ylabel="loss", title="loss along D, and the fits")
    lim = (cfg.window[0], 0.0) if axis == 0 else cfg.window
    xs = np.linspace(*lim, 400)
    ax[3].plot(xs, np.asarray(cfg.exact_fields(xs, cfg.t_end)["rho"]), "k-", lw=1, label="exact")
    title = "density at the wall" if axis == 0 else "density in the core"
    ax[3].set(xlim=lim, xlabel="xyz"[axis], ylabel="ρ", title=title)
    ax[0].set(xlabel="iteration", ylabel="loss", title="calibration loss")
    ax[1].set(xlabel="iteration", ylabel="D", title="wall strength D, eq. (12)")
    for a in ax:
        a.legend(fontsize=8)
    path = out / f"{name}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def before_after(out, cfg, before: dict, after: dict, name: str = "calibration_profiles") -> Path:
    """Profiles before and after calibration, against the exact solution."""
    out = Path(out)
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), constrained_layout=True)
    a0, b0 = before["config"]["alpha"], before["config"]["beta"]
    a1, b1 = after["config"]["alpha"], after["config"]["beta"]
    shock_tube_axes(axes, cfg, before["final"], None, label=f"before α={a0:.3g} β={b0:.3g}")
    x = after["final"]["x"][:, 0]
    mob = after["final"]["mobile"]
    got = cfg.frame_fields(after["final"])
    for ax, k in zip(np.ravel(axes), FIELDS, strict=True):
        ax.plot(x[mob], got[k][mob], ".", ms=3, label=f"after α={a1:.3g} β={b1:.3g}")
        ax.set_title(f"L1({k}): {before['l1'][k]:.4f} → {after['l1'][k]:.4f}", fontsize=9)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Calibrated artificial viscosity")
    path = out / f"{name}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def sweep_heatmap(out, sw: dict, name: str = "calibration_sweep") -> Path:
    """Heat maps of L1(rho) and L1(v) over an (alpha, beta) grid."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for ax, k in zip(axes, ("rho", "v"), strict=True):
        im = ax.pcolormesh(sw["alpha"], sw["beta"], sw[k], shading="nearest", cmap="viridis")
        i = np.unravel_index(np.nanargmin(sw[k]), sw[k].shape)
        ax.plot(sw["alpha"][i], sw["beta"][i], "r*", ms=12, label="grid minimum")
        ax.set(xlabel="α", ylabel="β", title=f"L1({k})")
        fig.colorbar(im, ax=ax)
        ax.legend(fontsize=8)
    fig.suptitle(
        f"{sw['alpha'].size} runs in one vmap call: {sw['t_batched']:.2f} s "
        f"(sequential loop {sw['t_loop']:.2f} s)"
    )
    path = out / f"{name}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def shock_tube_animation(out, cfg, frames: list[dict], name: str = "shock_tube") -> Path:
    """A GIF of the run: every saved frame's profiles against the exact solution."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    out = Path(out)
    fig, axes = plt.subplots(2, 2, figsize=(9, 6), constrained_layout=True)

    def draw(i):
        for ax in np.ravel(axes):
            ax.clear()
        fr = frames[i]
        if fr["t"] > 0:
            shock_tube_axes(axes, cfg, fr)
        fig.suptitle(f"t = {fr['t']:.4f}")

    anim = FuncAnimation(fig, draw, frames=range(1, len(frames)), interval=150)
    path = out / f"{name}.gif"
    anim.save(path, writer=PillowWriter(fps=8))
    plt.close(fig)
    return path


def pipe_figure(out, cfg, fr: dict, summary: dict, name: str = "pipe_shock_tube") -> Path:
    """rho, v_z, p, e against z (like the seed paper's figures 4-5): all fluid particles on
    the top row, the core r < R/2 on the bottom row, the exact 1D solution as lines."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    z = fr["x"][:, 2]
    mob = fr["mobile"] & (fr["kind"] == 0)
    core = mob & cfg.core_mask(fr["x"])
    zs = np.linspace(-cfg.length, cfg.length, 2000)
    ref = cfg.reference().exact_fields(zs, fr["t"])
    got = cfg.frame_fields(fr)
    fig, axes = plt.subplots(2, 4, figsize=(16, 7), constrained_layout=True, sharex=True)
    for row, (sel, what, key) in enumerate(
        ((mob, "all fluid", "l1_all"), (core, "core r < R/2", "l1_core"))
    ):
        for ax, k in zip(axes[row], FIELDS, strict=True):
            ax.axvspan(*cfg.window, color="0.93", zorder=0)
            ax.plot(
                z[sel], got[k][sel], ".", ms=1, alpha=0.4, rasterized=True, label=f"SPH, {what}"
            )
            ax.plot(zs, np.asarray(ref[k]), "k-", lw=1.0, label="exact 1D")
            ax.set_title(f"{what}: L1({k}) = {summary[key][k]:.4f}", fontsize=9)
            ax.set_ylabel(_LABELS[k].replace("velocity v", "velocity v_z"))
            if row == 1:
                ax.set_xlabel("z (dimensionless)")
        axes[row, 0].legend(fontsize=8, markerscale=6)
    fig.suptitle(
        f"3D pipe shock tube, boundary '{cfg.boundary}', {int(mob.sum())} fluid particles, "
        f"R = {cfg.radius}, t = {fr['t']:.3g}, leaked {summary['leaked']}"
    )
    path = out / f"{name}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def sedov_figure(out, cfg, fr: dict, rows: list[dict], name: str = "sedov") -> Path:
    """Shock radius against time (SPH and self-similar), and the final density against r."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    t = np.array([row["t"] for row in rows])
    ts = np.linspace(0, cfg.t_end, 200)
    ax[0].plot(ts, cfg.exact_radius(ts), "k-", lw=1, label="self-similar R(t)")
    ax[0].plot(t, [row["r_sph"] for row in rows], "o", label="SPH (density peak)")
    ax[0].set(xlabel="t", ylabel="shock radius", title=f"Sedov-Taylor blast, {cfg.dim}D")
    ax[0].legend(fontsize=8)
    fluid = fr["kind"] == 0
    r = np.linalg.norm(fr["x"][fluid] - 0.5, axis=1)
    ax[1].plot(r, fr["rho"][fluid], ".", ms=1, alpha=0.4, rasterized=True)
    ax[1].axvline(cfg.exact_radius(fr["t"]), color="k", lw=1, label="exact shock radius")
    ax[1].axhline(
        (cfg.gamma + 1) / (cfg.gamma - 1),
        color="0.5",
        ls="--",
        lw=1,
        label="strong-shock density jump",
    )
    ax[1].set(xlabel="r", ylabel="ρ", title=f"density at t = {fr['t']:.3g}, N = {int(fluid.sum())}")
    ax[1].legend(fontsize=8)
    path = out / f"{name}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def blast_waves_figure(
    out, fr: dict, ref: dict | None, l1: dict | None, name="blast_waves"
) -> Path:
    """rho, v, p, e against x of the Woodward-Colella problem, with the reference run."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), constrained_layout=True)
    x = fr["x"][:, 0]
    got = {"rho": fr["rho"], "v": fr["v"][:, 0], "p": fr["p"], "e": fr["e"]}
    for ax, (k, label) in zip(
        axes.flat, (("rho", "ρ"), ("v", "v"), ("p", "p"), ("e", "e")), strict=True
    ):
        if ref is not None:
            ax.plot(ref["x"], ref[k], "k-", lw=1, label=f"reference ({len(ref['x'])} particles)")
        ax.plot(x, got[k], ".", ms=2, label="SPH")
        title = label if l1 is None else f"{label}   L1 = {l1[k]:.4g}"
        ax.set(xlabel="x", ylabel=label, title=title)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"Woodward-Colella blast waves, {len(x)} particles, t = {fr['t']:.3g}")
    path = out / f"{name}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def accuracy_figure(out, rows: list[dict], peers=(), pareto=None, name="accuracy") -> Path:
    """L1(rho) and L1(v) against steady wall time, one line per configuration; the Pareto
    front of jsph's points (lower-left is better) drawn as a step line, peers as markers."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    configs = list(dict.fromkeys(r["config"] for r in rows))
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.2 + 0.12 * len(configs)),
                             constrained_layout=True)  # fmt: skip
    # one colour per configuration (the default cycle has 10); native lines dashed, float32 dotted
    colours = dict(
        zip(
            configs,
            plt.get_cmap("tab20").colors[::2] + plt.get_cmap("tab20").colors[1::2],
            strict=False,
        )
    )
    for ax, field in zip(axes, ("rho", "v"), strict=True):
        for cfg in configs:
            pts = sorted(
                (r["wall_s"], r[f"l1_{field}"], r["n"]) for r in rows if r["config"] == cfg
            )
            style = "o:" if "float32" in cfg else "o--" if "native" in cfg else "o-"
            ax.plot([p[0] for p in pts], [p[1] for p in pts], style, ms=3, lw=1, label=cfg,
                    color=colours[cfg])  # fmt: skip
        if pareto is not None:
            pts = [(r["wall_s"], r[f"l1_{field}"]) for r in rows]
            front = sorted(pts[i] for i in pareto(pts))
            ax.step([p[0] for p in front], [p[1] for p in front], "k-", where="post", lw=2.2,
                    alpha=0.35, label="jsph Pareto front")  # fmt: skip
        col = {"rho": 2, "v": 3}[field]
        for label, n, *vals in peers:
            val, wall = vals[col - 2], vals[-1]
            if val is not None:
                ax.plot(wall, val, "s", mfc="none", mec="crimson", ms=7)
                ax.annotate(f"{label} {n}", (wall, val), fontsize=7, color="crimson",
                            xytext=(4, 2), textcoords="offset points")  # fmt: skip
        ax.set(xscale="log", yscale="log", xlabel="steady wall time, s (compile excluded)",
               ylabel=f"L1 {field} on [-0.4, 0.4], t = 0.2",
               title=f"Liu & Liu shock tube: L1 {field} against cost")  # fmt: skip
        ax.grid(True, which="both", alpha=0.2)
    # below the panels, where it hides no point
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=3, fontsize=7.5)
    path = out / f"{name}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def scaling_figure(out, rows: list[dict], name="scaling") -> Path:
    """Seconds per step against N (log-log), per dimension and dtype, with an O(N) line."""
    out = Path(out)
    fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
    for dim in sorted({r["dim"] for r in rows}):
        for dtype, ls in (("float64", "-"), ("float32", "--")):
            pts = sorted(
                (r["n"], r["s_per_step"]) for r in rows if r["dim"] == dim and r["dtype"] == dtype
            )
            if pts:
                ax.plot(*zip(*pts, strict=True), "o" + ls, label=f"{dim}D {dtype}")
    ns = np.array([r["n"] for r in rows], float)
    ref = max(rows, key=lambda r: r["n"])
    xs = np.array([ns.min(), ns.max()])
    ax.plot(xs, ref["s_per_step"] * xs / ref["n"], "k:", label="O(N)")
    ax.set(xscale="log", yscale="log", xlabel="particles N", ylabel="seconds per step",
           title="jsph step time against N (2-core CPU)")  # fmt: skip
    ax.grid(True, which="both", alpha=0.2)
    ax.legend(fontsize=8)
    path = out / f"{name}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def tank_figure(out, cfg, fr: dict, rows: list[dict], name: str | None = None) -> Path:
    """Pressure against depth at the last frame (with rho0 g (H - y)), and the interior
    pressure error and kinetic energy against time."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    depth = cfg.height - fr["x"][:, -1]
    ax[0].plot(depth, fr["p"], ".", ms=2, alpha=0.5, rasterized=True, label="SPH particles")
    d = np.linspace(0, cfg.height, 50)
    ax[0].plot(d, cfg.rho0 * cfg.g * d, "k-", lw=1, label="ρ0 g (H - y)")
    ax[0].set(
        xlabel="depth H - y (m)",
        ylabel="pressure (Pa)",
        title=f"hydrostatic tank {cfg.dim}D, t = {fr['t']:.3g} s, N = {len(depth)}",
    )
    ax[0].legend(fontsize=8)
    t = [r["t"] for r in rows]
    ax[1].plot(t, [100 * r["p_err"] for r in rows], "o-", label="interior pressure error (%)")
    ax[1].set(xlabel="t (s)", ylabel="mean |p - ρ0 g (H - y)| / (ρ0 g H) (%)")
    tw = ax[1].twinx()
    tw.semilogy(t[1:], [max(r["kinetic"], 1e-30) for r in rows[1:]], "s--", color="C1")
    tw.set_ylabel("kinetic energy (J)", color="C1")
    ax[1].legend(fontsize=8, loc="upper left")
    path = out / f"{name or f'tank{cfg.dim}d'}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def dam_break_figure(out, runs: list[dict], refs: dict, *, t_max: float | None = None,
                     name: str = "dam_break") -> Path:  # fmt: skip
    """Surge front Z = x/a against T = t sqrt(2 g / a), one line per run, the experiments as
    markers; and the particles of the finest run at its last frame, coloured by pressure."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.4), constrained_layout=True)
    marks = "osD^v<>"
    for k, (label, ref) in enumerate(refs.items()):
        ax[0].plot(ref["T"], ref["Z"], marks[k % len(marks)], mfc="none", color="k", ms=5,
                   label=label)  # fmt: skip
    for r in runs:
        ax[0].plot(r["T"], r["Z"], "-", label=f"SPH, {r['n']} across a ({r['n_particles']})")
    t_max = t_max if t_max is not None else max(r["T"][-1] for r in runs)
    z_max = max(max(r["Z"]) for r in runs)
    ax[0].set(xlabel="T = t sqrt(2g/a)", ylabel="Z = x_front / a", title="dam-break surge front",
              xlim=(0, 1.05 * t_max), ylim=(0.8, 1.1 * z_max))  # fmt: skip
    ax[0].legend(fontsize=7)
    fin = runs[-1]["final"]
    a = runs[-1]["a"]
    p_ref = float(np.percentile(fin["p"], 99))  # wall-impact spikes would hide the field
    sc = ax[1].scatter(fin["x"][:, 0] / a, fin["x"][:, 1] / a, c=fin["p"], s=2, cmap="viridis",
                       vmin=0, vmax=max(p_ref, 1e-12), rasterized=True)  # fmt: skip
    fig.colorbar(sc, ax=ax[1], label="pressure (Pa)")
    ax[1].set(xlabel="x / a", ylabel="y / a", aspect="equal",
              title=f"T = {runs[-1]['T'][-1]:.2f}, {runs[-1]['n']} across a")  # fmt: skip
    path = out / f"{name}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def layers_figure(out, cfg, fr: dict, rows: list[dict], name: str = "layers") -> Path:
    """The particles of two phases coloured by phase and by pressure at the last frame, and
    the interpenetrated count and interface height against time."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.2), constrained_layout=True)
    x, ph = fr["x"], fr["phase"]
    for k, (label, colour) in enumerate((("water", "C0"), ("gas", "C1"))):
        sel = ph == k
        ax[0].plot(x[sel, 0], x[sel, 1], ".", ms=2, color=colour, label=label)
    ax[0].set(aspect="equal", xlabel="x (m)", ylabel="y (m)", title=f"phases, t = {fr['t']:.3g} s")
    ax[0].legend(fontsize=8, loc="upper right")
    sc = ax[1].scatter(x[:, 0], x[:, 1], c=fr["p"], s=3, cmap="viridis", rasterized=True)
    fig.colorbar(sc, ax=ax[1], label="pressure (Pa)")
    ax[1].set(aspect="equal", xlabel="x (m)", title="pressure")
    t = [r["t"] for r in rows]
    ax[2].plot(t, [r["interpenetrated"] for r in rows], "o-", label="interpenetrated particles")
    ax[2].set(xlabel="t (s)", ylabel="count")
    tw = ax[2].twinx()
    tw.plot(t, [r["interface"] for r in rows], "s--", color="C1")
    tw.set_ylabel("interface height (m)", color="C1")
    ax[2].legend(fontsize=8, loc="upper left")
    path = out / f"{name}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def bubble_figure(out, cfg, frames: list[dict], rows: list[dict], name: str | None = None) -> Path:
    """The bubble's particles at a few times, and its centroid, rise velocity and
    circularity against time with the benchmark's reference values marked."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(1, 4, figsize=(16, 4.4), constrained_layout=True)
    picks = np.unique(np.linspace(0, len(frames) - 1, 4).astype(int))
    for k in picks:
        fr = frames[k]
        light = fr["phase"] == 1
        ax[0].plot(fr["x"][light, 0], fr["x"][light, 1], ".", ms=1.5, label=f"t = {fr['t']:.2f}")
    ax[0].set(aspect="equal", xlim=(0, 1), ylim=(0, 2), xlabel="x", ylabel="y",
              title=f"Hysing case {cfg.case}, {cfg.n} across")  # fmt: skip
    ax[0].legend(fontsize=7, markerscale=4)
    t = [r["t"] for r in rows]
    refs = cfg.references()
    key_v = "V_c_max" if cfg.case == 1 else "V_c_max1"
    for i, (q, label) in enumerate((("y_c", "centroid y_c"), ("V_c", "rise velocity V_c"),
                                    ("circularity", "circularity")), start=1):  # fmt: skip
        ax[i].plot(t, [r[q] for r in rows], "-", label="SPH")
        for j, (group, ref) in enumerate(refs.items()):
            mark = "xo+"[j % 3]
            if q == "y_c":
                ax[i].plot(3.0, ref["y_c_t3"], mark, color="k", label=group.split(" (")[0])
            elif q == "V_c":
                ax[i].plot(ref["t_" + key_v], ref[key_v], mark, color="k",
                           label=group.split(" (")[0])  # fmt: skip
            elif cfg.case == 1:
                ax[i].plot(ref["t_c_min"], ref["c_min"], mark, color="k",
                           label=group.split(" (")[0])  # fmt: skip
        ax[i].set(xlabel="t", ylabel=label)
        ax[i].legend(fontsize=7)
    path = out / f"{name or f'bubble_case{cfg.case}'}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def channel_figure(out, cfg, fr: dict, summary: dict, name: str = "channel") -> Path:
    """The channel's particles by phase, and the velocity profile against the exact one."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.4), constrained_layout=True)
    x, ph = fr["x"], fr["phase"]
    sc = ax[0].scatter(x[:, 0], x[:, 1], c=fr["v"][:, 0], s=8, cmap="viridis",
                       marker="o", rasterized=True)  # fmt: skip
    ax[0].plot(x[ph == 1, 0], x[ph == 1, 1], "k.", ms=1, label="steam")
    fig.colorbar(sc, ax=ax[0], label="u (m/s)")
    ax[0].set(aspect="equal", xlabel="x (m)", ylabel="y (m)", title=f"t = {fr['t']:.2f} s")
    ax[0].legend(fontsize=7, loc="upper right")
    pr = summary["profile"]
    yy = np.linspace(0, cfg.height, 200)
    ax[1].plot(cfg.exact_profile(yy), yy, "k-", lw=1, label="exact (two-layer Poiseuille)")
    ax[1].plot(pr["u"], pr["y"], "o", ms=4, label="SPH, row means")
    ax[1].axhline(cfg.depth, color="0.6", ls="--", lw=1, label="interface")
    lm = summary["lockhart_martinelli"]
    title = f"G = {cfg.drive:g} Pa/m; Lockhart-Martinelli: {lm['G_LM']:.3g} Pa/m"
    ax[1].set(xlabel="u (m/s)", ylabel="y (m)", title=title)
    ax[1].legend(fontsize=7)
    path = out / f"{name}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def pipe_flow_figure(out, cfg, fr: dict, summary: dict, name: str = "pipe_flow") -> Path:
    """The stratified pipe: the cross-section's particles coloured by the axial velocity over
    the exact field's contours, the vertical profile through the axis against the exact one,
    and each phase's flow rate over the exact one against time."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.4), constrained_layout=True)
    ex = cfg.exact(summary["holdup"])
    x, u, ph = fr["x"], fr["v"][:, 2], fr["phase"]
    sc = ax[0].scatter(x[:, 0], x[:, 1], c=u, s=6, cmap="viridis", rasterized=True)
    top = max(float(ex.u.max()), 1e-12)
    ax[0].contour(ex.x, ex.y, ex.u.T, levels=np.linspace(0.1, 0.9, 5) * top, colors="0.4",
                  linewidths=0.7, linestyles="dashed")  # fmt: skip
    ring = np.linspace(0, 2 * np.pi, 200)
    ax[0].plot(cfg.radius * np.cos(ring), cfg.radius * np.sin(ring), "k-", lw=0.8)
    ax[0].axhline(ex.depth - cfg.radius, color="0.6", ls="--", lw=1)
    fig.colorbar(sc, ax=ax[0], label="u_z (m/s)")
    ax[0].set(aspect="equal", xlabel="x (m)", ylabel="y (m)",
              title=f"t = {fr['t']:.2f} s (dashed: the exact field's contours)")  # fmt: skip
    near = np.abs(x[:, 0]) < 0.5 * cfg.spacing
    yy = np.linspace(-cfg.radius, cfg.radius, 300)
    ax[1].plot(ex.velocity(np.zeros_like(yy), yy), yy, "k-", lw=1, label="exact (two layers)")
    for k, label in ((0, "water"), (1, "steam")):
        sel = near & (ph == k)
        ax[1].plot(u[sel], x[sel, 1], "o", ms=3, label=f"SPH {label}, |x| < s/2")
    ax[1].axhline(ex.depth - cfg.radius, color="0.6", ls="--", lw=1, label="interface")
    ax[1].set(xlabel="u_z (m/s)", ylabel="y (m)", title=f"G = {cfg.drive:g} Pa/m")
    ax[1].legend(fontsize=7)
    hist = summary["history"]
    t = [r["t"] for r in hist]
    ax[2].plot(t, [r["q_water"] / summary["q_water_exact"] for r in hist], label="water")
    ax[2].plot(t, [r["q_steam"] / summary["q_steam_exact"] for r in hist], label="steam")
    ax[2].axhline(1.0, color="k", lw=0.8)
    ax[2].set(xlabel="t (s)", ylabel="Q / Q_exact", title="flow rates against the exact ones")
    ax[2].legend(fontsize=7)
    path = out / f"{name}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def kelvin_helmholtz_figure(out, cfg, frames: list[dict], summary: dict,
                            name: str = "kelvin_helmholtz") -> Path:  # fmt: skip
    """The shear layer's particles by phase at the start and the end (coloured by u), and
    the seeded mode's amplitude |eta_k| against time on a log axis, with the slopes of the
    layer's linear theory and of the vortex sheet drawn from the fit's first frame."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.4), constrained_layout=True)
    for a, fr in zip(ax[:2], (frames[0], frames[-1]), strict=True):
        x = fr["x"]
        sc = a.scatter(x[:, 0], x[:, 1], c=fr["v"][:, 0], s=2, cmap="coolwarm", rasterized=True)
        light = fr["phase"] == 1
        edge = np.abs(x[:, 1] - cfg.depth) < 0.25 * cfg.height
        a.plot(x[light & edge, 0], x[light & edge, 1], "k.", ms=0.6)
        a.set(aspect="equal", xlim=(0, cfg.length), ylim=(0, cfg.height), xlabel="x",
              ylabel="y", title=f"t = {fr['t']:.2f} (light phase dotted)")  # fmt: skip
    fig.colorbar(sc, ax=ax[1], label="u")
    rows = summary["rows"]
    t = np.array([r["t"] for r in rows])
    amp = np.array([r["amplitude"] for r in rows])
    ax[2].semilogy(t, amp, "o", ms=3, label="SPH |eta_k|")
    fit = summary["fit"]
    if fit["growth"] is not None:
        t0, t1 = fit["t_range"]
        tt = np.linspace(t0, t1, 50)
        a0 = np.exp(fit["intercept"] + fit["growth"] * t0)
        ax[2].semilogy(tt, a0 * np.exp(fit["growth"] * (tt - t0)), "-", color="C0",
                       label=f"fit: {fit['growth']:.3f}")  # fmt: skip
        th, vs = summary["theory"]["growth"], summary["vortex_sheet"]["growth"]
        ax[2].semilogy(tt, a0 * np.exp(th * (tt - t0)), "k--",
                       label=f"linear theory, this profile: {th:.3f}")  # fmt: skip
        ax[2].semilogy(tt, a0 * np.exp(vs * (tt - t0)), "k:", label=f"vortex sheet: {vs:.3f}")
    ax[2].set(
        xlabel="t",
        ylabel="|eta_k|",
        title=f"mode {cfg.mode}, k d = {summary['theory']['kd']:.2f}, {cfg.n} across",
    )
    ax[2].legend(fontsize=7)
    path = out / f"{name}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def poiseuille_figure(out, runs: list[tuple], name: str = "poiseuille") -> Path:
    """Pipe flow: each run's ring-mean velocity profile in the window over its mean velocity
    U_w, against the exact 2 (1 - r^2 / R^2), and the window's pressure gradient over time
    against the exact 8 nu G / R^2.  ``runs``: (label, config, summary) of
    ``scenes.poiseuille.run``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.4), constrained_layout=True)
    rr = np.linspace(0, 1, 100)
    ax[0].plot(rr, 2 * (1 - rr**2), "k-", lw=1, label="exact, 2 (1 - r²/R²)")
    for k, (label, cfg, s) in enumerate(runs):
        pr, col = s["profile"], f"C{k}"
        rb = np.asarray(pr["r"]) / cfg.radius
        ax[0].plot(rb, np.asarray(pr["u"]) / s["u_window"], "o", ms=4, color=col,
                   label=f"{label}: L2 {100 * s['profile_l2']:.1f} %")  # fmt: skip
        # the exact profile's mean over the same particles, as the L2 compares them (a ring
        # on a band's edge puts its particles' mean radius away from the band's centre)
        same = "  exact, same particles" if k == 0 else None
        ax[0].plot(rb, np.asarray(pr["u_exact"]) / s["u_window"], "o", ms=7, mfc="none",
                   color=col, lw=0, label=same)  # fmt: skip
        h = s["history"]
        t = np.asarray([r["t"] for r in h]) / cfg.time_scale
        g = np.asarray([r["gradient"] for r in h]) / s["gradient_exact"]
        ax[1].plot(t, g, "-", lw=0.8, color=col,
                   label=f"{label}: mean {1 + s['gradient_error']:.3f}")  # fmt: skip
    ax[0].set(xlabel="r / R", ylabel="u / U_w  (U_w = G / rho, measured)",
              title="axial velocity in the window")  # fmt: skip
    ax[0].legend(fontsize=7)
    ax[1].axhline(1.0, color="k", lw=1)
    ax[1].set(xlabel="t nu / R²", ylabel="-dp/dz over 8 nu G / R²", ylim=(-1, 3),
              title="pressure gradient in the window")  # fmt: skip
    ax[1].legend(fontsize=7)
    path = out / f"{name}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
