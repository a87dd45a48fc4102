"""Write the notebooks from the cell sources below (outputs empty), so they stay reviewable.

    python notebooks/make_notebooks.py

The test suite executes every notebook at its small size (tests/test_notebooks.py); set
JSPH_NB_FULL=1 for the full-size runs.
"""

from pathlib import Path

import nbformat as nbf

HERE = Path(__file__).parent

SETUP = """import os
import jax
jax.config.update("jax_enable_x64", True)
import numpy as np
import matplotlib.pyplot as plt
FULL = os.environ.get("JSPH_NB_FULL") == "1"   # small sizes by default, so CI can run this"""

SHOCK_TUBE = [
    (
        "md",
        "# 01 · The shock tube\n\nThe Liu & Liu (2003) shock tube, as in the seed paper: "
        "400 equal-mass particles, t = 0.2. First the book's options, then jsph's default "
        "scheme, both against the exact Riemann solution.",
    ),
    ("code", SETUP),
    (
        "code",
        """from jsph.scenes import shock_tube as st
from jsph import plot
book = st.run(st.BOOK)
default = st.run(st.DEFAULT)
for name, r in [("book", book), ("default", default)]:
    print(f"{name:8s}", {k: round(v, 5) for k, v in r["l1"].items()}, r["steps"], "steps")""",
    ),
    (
        "code",
        """fig, axes = plt.subplots(2, 2, figsize=(10, 7), constrained_layout=True)
plot.shock_tube_axes(axes, st.DEFAULT, book["final"], label="book")
for ax, k in zip(axes.ravel(), ("rho", "v", "p", "e")):
    f = default["final"]
    val = st.frame_fields(f)[k]
    ax.plot(f["x"][f["mobile"], 0], val[f["mobile"]], ".", ms=3, label="jsph default")
axes[0, 0].legend(fontsize=8);""",
    ),
    ("md", "## Kernels and density forms\n\nEach scheme's error against its cost."),
    (
        "code",
        """rows = []
kernels = [("cubic", 1.3), ("wendland", 1.3), ("quintic", 1.0), ("gaussian", 1.2)]
for kernel, eta in kernels if FULL else kernels[::2]:  # the small size: two of the four
    for density in ("summation", "continuity"):
        r = st.run(st.DEFAULT.replace(kernel=kernel, eta=eta, density=density, native=False))
        rows.append((kernel, density, r["l1"]["rho"], r["l1"]["v"], r["wall_s"]))
        print(f"{kernel:9s} {density:11s} L1(rho)={rows[-1][2]:.5f} L1(v)={rows[-1][3]:.5f} "
              f"wall={rows[-1][4]:.2f}s")
fig, ax = plt.subplots(figsize=(6, 4))
for kernel, density, l1r, l1v, wall in rows:
    ax.loglog(wall, l1r, "o" if density == "summation" else "s", label=f"{kernel}/{density}")
ax.set(xlabel="steady wall time (s)", ylabel="L1(ρ)", title="error against cost, 400 particles")
ax.legend(fontsize=7);""",
    ),
    ("md", "## Convergence"),
    (
        "code",
        """ks = [1, 2, 4, 8] if FULL else [1, 2]
l1 = [st.run(st.DEFAULT.replace(resolution=k))["l1"]["rho"] for k in ks]
n = [400 * k for k in ks]
for a, b, m in zip(l1, l1[1:], n[1:]):
    print(f"N={m}: L1(rho)={b:.5f}, observed order {np.log2(a / b):.2f}")
plt.loglog(n, l1, "o-"); plt.xlabel("particles"); plt.ylabel("L1(ρ)");""",
    ),
    (
        "md",
        "## Constant h and a fixed step: cheaper at equal error\n\nThe book keeps one h "
        "for the whole tube and a fixed step. With fixed end particles and the quintic "
        "spline, that family converges at first order and costs far fewer steps than the "
        "adaptive h, because its h (and so its step) is large where the particles are dense. "
        "h and dt shrink with the spacing.",
    ),
    (
        "code",
        """from jsph import bench, native
nat = native.available()  # the compiled pair sums where g++ builds them
# two of the benchmark's configurations (bench.CONFIGS), at 400 k particles
sweep = {"default scheme": "centred, CFL 0.5",
         "constant h, fixed dt": "quintic, h 0.0075, dt 0.0025, fixed ends, native"}
fig, ax = plt.subplots(figsize=(6, 4))
for name, config in sweep.items():
    runs = [st.run(bench.shock_tube_config(config, k).replace(native=nat), warmup=True)
            for k in ks]
    for k, r in zip(ks, runs):
        print(f"{name:22s} N={400 * k:5d} L1(rho)={r['l1']['rho']:.5f} "
              f"steps={r['steps']:5d} wall={r['wall_s']:.3f}s")
    ax.loglog([r["wall_s"] for r in runs], [r["l1"]["rho"] for r in runs], "o-", label=name)
ax.set(xlabel="steady wall time (s)", ylabel="L1(ρ)", title="error against cost")
ax.legend(fontsize=8);""",
    ),
    (
        "md",
        "## The benchmark's front\n\n`jsph bench` sweeps every configuration to 51 200 "
        "particles; the checkout ships its table. Its figure, with the peers' points:",
    ),
    (
        "code",
        """from pathlib import Path
import jsph
from jsph import bench
results = Path(jsph.__file__).resolve().parents[1] / "experiments" / "results" / "bench"
if (results / "accuracy.csv").exists():
    rows = [r for r in bench.read_accuracy(results) if r.get("wall_s")]
    from IPython.display import Image
    display(Image(filename=str(plot.accuracy_figure("nb_out", rows, bench.PEERS, bench.pareto))))
else:
    print("no accuracy.csv here (not a checkout): run `jsph bench --parts accuracy`")""",
    ),
]

CALIBRATE = [
    (
        "md",
        "# 02 · Calibrating artificial viscosity by autodiff\n\n`jax.grad` through the whole "
        "leap-frog rollout (neighbour search included) gives d loss / d(α, β); optax fits "
        "them. The small size uses the book's case (400 particles, 40 fixed steps; the loss "
        "landscape with the CFL step); `JSPH_NB_FULL=1` uses jsph's default scheme.",
    ),
    ("code", SETUP),
    (
        "code",
        """from jsph import calibrate as cal, plot
from jsph.scenes import shock_tube as st
cfg = st.DEFAULT if FULL else st.BOOK  # the small size: the book's 40 fixed steps
rollout = cal.prepare(cfg)
print(rollout.n_steps, "scan steps,", rollout.particles.n, "particles")""",
    ),
    ("md", "## The loss landscape: one vmap call over a grid"),
    (
        "code",
        """n = 7 if FULL else 4
# CFL steps (at the book's fixed dt, small alpha and beta blow up), and the rollout at the
# largest alpha, beta: it takes the most steps
grid = cal.prepare(cfg.replace(dt=None, alpha=2.0, beta=3.0))
sw = cal.sweep(grid, np.linspace(0.1, 2.0, n), np.linspace(0.1, 3.0, n))
print(f"batched {sw['t_batched']:.2f} s, sequential {sw['t_loop']:.2f} s")
from IPython.display import Image
Image(filename=str(plot.sweep_heatmap("nb_out", sw)))""",
    ),
    ("md", "## Gradient check: autodiff against central differences"),
    (
        "code",
        """g = cal.grad_check(rollout, [(1.0, 1.0), (0.6, 1.4), (0.8, 0.6)], eps=1e-6)
print("max relative error", g["max_rel_err"])
steps = [1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8] if FULL else [1e-2, 1e-4, 1e-6, 1e-8]
curve = cal.fd_error_curve(rollout, (1.0, 1.0), steps)
plt.loglog([c["eps"] for c in curve], [c["rel_err"] for c in curve], "o-")
plt.xlabel("FD step ε"); plt.ylabel("|FD − AD| / |AD|");""",
    ),
    ("md", "## A fit, and what it does on problems it never saw"),
    (
        "code",
        """fit = cal.fit(rollout, alpha=1.0, beta=1.0, iterations=15 if FULL else 6)
print(fit["params"], fit["history"][0]["loss"], "->", fit["loss"])
Image(filename=str(plot.loss_curve("nb_out", fit["history"])))""",
    ),
    (
        "code",
        """problems = cal.heldout_problems(cfg)
if not FULL:
    problems = dict(list(problems.items())[:1])
for name, prob in problems.items():
    d = st.run(prob.replace(alpha=cfg.alpha, beta=cfg.beta))["l1"]
    c = st.run(prob.replace(**fit["params"]))["l1"]
    print(f"{name:24s} L1(rho) {d['rho']:.5f} -> {c['rho']:.5f}   L1(v) {d['v']:.5f} -> {c['v']:.5f}")""",
    ),
]

PIPE = [
    (
        "md",
        "# 03 · The shock tube in a 3D pipe\n\nThe seed paper's 3D case: the Liu & Liu states "
        "along a pipe of length 1.2 (z from -0.6 to 0.6), the gas on rings about the axis "
        "with the 4:1 number density across the diaphragm, and a wall. The paper's wall particles smeared the "
        "shock; here the default is the generalised wall of Adami et al. (wall particles "
        "that take the gas's pressure, energy and velocity from beside them), with nothing "
        "putting particles back: `crossed` counts any that got beyond a wall. The small size (scale 0.1, about "
        "3 000 moving particles, to t = 0.1) runs in about a minute; `JSPH_NB_FULL=1` runs "
        "scale 0.2 to t = 0.2.",
    ),
    ("code", SETUP),
    (
        "code",
        """from jsph.scenes import pipe_shock_tube as pst
from jsph import plot
# native: jsph's compiled neighbour search and pair sums (the same equations as XLA's)
cfg = pst.PipeShockTube(scale=0.2 if FULL else 0.1, t_end=0.2 if FULL else 0.1, native=True)
res = pst.run(cfg)
print(f"{cfg.boundary} walls: {res['n_mobile']} moving fluid particles, {res['n_boundary']} wall "
      f"particles, {res['steps']} steps, {res['s_per_step']:.3f} s/step, crossed {res['crossed']}, "
      f"compiled sums {res['native_sums']}")
print("field  L1 core  L1 all  L1 1D (same axial resolution)")
for k in ("rho", "v", "p", "e"):
    print(f"{k:5s}  {res['l1_core'][k]:.4f}  {res['l1_all'][k]:.4f}  {res['l1_1d'][k]:.4f}")
print("velocity plateau", res["plateau"])""",
    ),
    ("md", "## Against z, like the paper's figures 4-5 (all fluid above, core r < R/2 below)"),
    (
        "code",
        """from IPython.display import Image
Image(filename=str(plot.pipe_figure("nb_out", cfg, res["final"], res)))""",
    ),
    ("md", "## A slice across the pipe near the shock: density, and where the walls are"),
    (
        "code",
        """f = res["final"]
x, kind = f["x"], f["kind"]
fluid = kind == 0
zs = res["plateau"]["z_range"][1]
sl = fluid & (np.abs(x[:, 2] - zs) < 0.01)
fig, ax = plt.subplots(1, 2, figsize=(10, 4.2), constrained_layout=True)
sc = ax[0].scatter(x[sl, 0], x[sl, 1], c=f["rho"][sl], s=8, cmap="viridis")
theta = np.linspace(0, 2 * np.pi, 200)
ax[0].plot(cfg.radius * np.cos(theta), cfg.radius * np.sin(theta), "k-", lw=1)
ax[0].set(aspect="equal", xlabel="x", ylabel="y", title=f"slice |z - {zs:.3f}| < 0.01")
fig.colorbar(sc, ax=ax[0], label="ρ")
r = np.hypot(x[:, 0], x[:, 1])
band = fluid & f["mobile"] & (np.abs(x[:, 2] - zs) < 0.03)
ax[1].plot(r[band] / cfg.radius, f["rho"][band], ".", ms=2)
ax[1].set(xlabel="r / R", ylabel="ρ", title="density against radius near the shock");""",
    ),
    (
        "md",
        "## Which wall? Gas at rest\n\nEach treatment in a 2D box, a short run of a uniform "
        "gas: the largest velocity that appears, and the particles that got beyond a wall "
        "(`crossed`, before the ghost wall's backstop put them back).",
    ),
    (
        "code",
        """from jsph import integrate
from jsph.scenes import box
for boundary in ("adami", "ghost", "dynamic"):
    scene, p, params, search = box.build(dim=2, n=12, boundary=boundary)
    r = integrate.run(scene, p, params, t_end=0.2 if FULL else 0.1, search=search)
    vmax = float(np.abs(np.asarray(r.particles.v)).max())
    print(f"{boundary:8s} max |v| {vmax:.2e}  crossed {r.crossed}  steps {r.steps}")""",
    ),
]


WALLS = [
    (
        "md",
        "# 04 · Walls, and the wall strength D calibrated against an exact solution\n\n"
        "Gas streaming at speed 1 onto a wall at x = 0 comes to rest behind a reflected shock; "
        "the state there is exact (the Riemann problem of the inflow against its mirror "
        "image), so a wall's error is measurable. First the walls side by side, then D of the "
        "Lennard-Jones wall (eq. 12) fitted by autodiff through the whole rollout, from two "
        "starts. The small size uses 67 particles to t = 0.05; `JSPH_NB_FULL=1` the "
        "calibration's default (134 particles to t = 0.1).",
    ),
    ("code", SETUP),
    (
        "code",
        """from jsph import calibrate as cal
from jsph.scenes import shock_tube as st
cfg = cal.WALL_PROBLEM if FULL else st.problem("wall", n_left=67, t_end=0.05, window=(-0.03, 0.0))
runs = {
    "lj (D = 1)": st.run(cfg),
    "dynamic": st.run(cfg.replace(wall="dynamic")),
    # a mirror-image wall is the symmetric tube: the inflow against its mirror
    "mirror": st.run(cfg.replace(wall="none", right=(1.0, -1.0, 1.0))),
}
for name, r in runs.items():
    print(f"{name:11s} L1 rho {r['l1']['rho']:.5f}  v {r['l1']['v']:.2e}  "
          f"through the wall: {r['crossed']}")""",
    ),
    (
        "code",
        """xs = np.linspace(cfg.window[0], 0.0, 300)
plt.plot(xs, cfg.exact_fields(xs, cfg.t_end)["rho"], "k-", label="exact")
for name, r in runs.items():
    f = r["final"]
    m = f["mobile"] & (f["x"][:, 0] <= 0.0)
    plt.plot(f["x"][m, 0], f["rho"][m], ".", ms=4, label=name)
plt.xlim(cfg.window[0], 0.005); plt.xlabel("x"); plt.ylabel("ρ"); plt.legend(fontsize=8);""",
    ),
    ("md", "## D by autodiff, from two starts"),
    (
        "code",
        """# the small size leaves out the gradient check (the tests check it: jsph calibrate --wall)
res = cal.calibrate_wall(cfg, iterations=12 if FULL else 2, scan=16 if FULL else 4,
                         check=FULL, out="nb_out")
for row in res["starts"]:
    print(f"D {row['params_initial']['wall_d']:.3g} -> {row['params_final']['wall_d']:.4g}: "
          f"loss {row['loss_initial']:.5g} -> {row['loss_final']:.5g}")
print("same minimum:", res["same_minimum"], " local minima along D:", res["scan_minima"])
if "grad_check" in res:
    print("gradient check, max relative error:", res["grad_check"]["max_rel_err"])
from IPython.display import Image
Image(filename=res["files"]["figure"])""",
    ),
]

FAMILY = [
    (
        "md",
        "# 06 · One artificial viscosity for a family of problems\n\n"
        "A fit on one Riemann problem tunes α, β to that problem. Here each problem of a "
        "training family has its loss taken relative to its own at the scheme's "
        "(α, β) = (1, 1), and the family's loss is a smooth maximum of those (no problem "
        "worse), differentiated through every rollout; the fit is then judged on problems "
        "it never saw. The small size (one iteration on Liu & Liu at a tenth of the "
        "book's particles, the stationary contact held out) only shows the calls; "
        "`JSPH_NB_FULL=1` runs `jsph calibrate --family`'s default (four training problems, "
        "seven held out, about 11 minutes here).",
    ),
    ("code", SETUP),
    (
        "code",
        """from jsph import family
small = dict(train=("liu",), heldout=("contact",), size=0.1, iterations=1,
             starts=((1.0, 1.0), (0.6, 1.6)))
res = family.calibrate_family(out="nb_out", **({} if FULL else small))
print("fitted", res["params_final"],
      f"family loss {res['loss_initial']:.4f} -> {res['loss_final']:.4f}")
for kind in ("train", "heldout"):
    for name, row in res[kind].items():
        print(f"{kind:8s} {name:18s} error after / before {row['ratio']}")
print("starts end at the same minimum:", res["same_minimum"], "  held-out success:", res["success"])
print("gradient check (time steps held fixed):", res["grad_check"]["max_rel_err"])""",
    ),
    (
        "code",
        """from IPython.display import Image
Image(filename=res["files"]["figure"])""",
    ),
    (
        "md",
        "## A per-particle viscosity\n\n"
        "Instead of one α for all, a switch sets each particle's: Morris & Monaghan's "
        "(`\"mm\"`), Cullen & Dehnen's (`\"cd\"`), or the small network trained through "
        "the same family's rollouts (`\"learned\"`, by `experiments/sensor.py`). Judged "
        "on the held-out problems like the fit (small: the stationary contact alone).",
    ),
    (
        "code",
        """held = family.HELDOUT if FULL else ("contact",)
for switch in (False, "cd", "learned"):
    errs = family.heldout_errors(family.SCHEME.replace(switch=switch), {}, held,
                                 size=family.SIZE if FULL else 0.1)
    print(f"{str(switch):8s}", {name: e.get("rho", e.get("radius", e.get("error")))
                                for name, e in errs.items()})""",
    ),
]


def write(name: str, cells) -> None:
    nb = nbf.v4.new_notebook()
    # ids numbered, not random, so that regenerating leaves an unchanged notebook unchanged
    nb.cells = [
        (nbf.v4.new_markdown_cell if kind == "md" else nbf.v4.new_code_cell)(src, id=f"c{i:02d}")
        for i, (kind, src) in enumerate(cells)
    ]
    nb.metadata["kernelspec"] = {
        "name": "python3",
        "display_name": "Python 3",
        "language": "python",
    }
    nbf.write(nb, HERE / name)


if __name__ == "__main__":
    write("01_shock_tube.ipynb", SHOCK_TUBE)
    write("02_calibrate_viscosity.ipynb", CALIBRATE)
    write("03_pipe_shock_tube.ipynb", PIPE)
    write("04_calibrate_walls.ipynb", WALLS)
    write("06_calibrate_family.ipynb", FAMILY)
    print("wrote", *(p.name for p in sorted(HERE.glob("*.ipynb"))))
