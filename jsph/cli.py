"""The ``jsph`` command line."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import sys
import time
from pathlib import Path

__all__ = ["main"]

# L1 of the book's own Fortran code on the 400-particle case, -0.4 <= x <= 0.4, t = 0.2
BOOK_CODE_L1 = {"rho": 0.0160, "v": 0.0223, "p": 0.0188, "e": 0.0262}
BOOK_CODE_L1_CONSISTENT = {"rho": 0.0145, "v": 0.0214, "p": 0.0171, "e": 0.0255}


class CliError(Exception):
    """A bad command-line value."""


def _floats(n: int | None = None):
    def parse(text: str) -> tuple[float, ...]:
        try:
            vals = tuple(float(t) for t in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected comma-separated numbers, got {text!r}"
            ) from None
        if n is not None and len(vals) != n:
            raise argparse.ArgumentTypeError(
                f"expected {n} comma-separated numbers, got {text!r}"
            ) from None
        return vals

    return parse


def _ints(text: str) -> tuple[int, ...]:
    """Comma-separated integers, e.g. ``20,40``."""
    try:
        return tuple(int(t) for t in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated integers, got {text!r}"
        ) from None


def _h(text: str):
    if text == "adaptive":
        return "adaptive"
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--h takes a number or 'adaptive', got {text!r}"
        ) from None


def _dt(text: str):
    if text == "cfl":
        return "cfl"
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--dt takes a number or 'cfl', got {text!r}") from None


def _add_run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", metavar="DIR", help="write HDF5 frames and figures here")
    p.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--float32", action="store_true", help="single precision (default float64)")


BACKENDS = {"auto": None, "xla": False, "native": True}  # --backend -> the configs' native
WATER_NATIVE_GAPS = "the laminar viscosity"  # what the water scenes may need beyond it


def _add_search_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--search",
        choices=("grid", "jax-md"),
        help="neighbour search: jsph's grid (default, faster here) or jax-md's cell list",
    )


def _search(args: argparse.Namespace) -> dict:
    """{"search": ...} from --search, {} when it is not given (the configuration's default)."""
    return {} if args.search is None else {"search": args.search}


def _add_restart_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--restart",
        metavar="FILE",
        help="continue from the last frame of FILE (its configuration; options given "
        "override it, e.g. --t-end); frames are appended to FILE unless --out names "
        "another folder",
    )


def _add_backend_option(p: argparse.ArgumentParser, limits: str) -> None:
    p.add_argument(
        "--backend",
        choices=tuple(BACKENDS),
        help="auto (the default): jsph's compiled C++ pair sums where they cover the scheme "
        "and g++ builds them (on first use), XLA's path otherwise; xla; native (refuses "
        f"what it does not cover: {limits})",
    )
    p.add_argument(
        "--native",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="--native is --backend native, --no-native is --backend xla",
    )


def _backend(args: argparse.Namespace) -> dict:
    """{"native": True/False/None} from --backend or --native, {} when neither is given."""
    backend, flag = getattr(args, "backend", None), getattr(args, "native", None)
    if backend is not None and flag is not None:
        raise CliError("give --backend or --[no-]native, not both")
    if backend is not None:
        return {"native": BACKENDS[backend]}
    return {} if flag is None else {"native": flag}


def _add_shock_tube_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--book", action="store_true", help="the book's numerical options exactly")
    p.add_argument(
        "--preset",
        choices=("default", "book", "adaptive"),
        help="a named scheme: default (centred layout, CFL 0.5), book (= --book), adaptive "
        "(the book's layout, CFL 0.3)",
    )
    p.add_argument(
        "--problem",
        metavar="NAME",
        help="a standard problem: liu (default), toro1..toro5, noh, leblanc, contact (a "
        "stationary contact), wall (a shock reflecting off a wall)",
    )
    p.add_argument("--gamma", type=float, help="ratio of specific heats (default 1.4)")
    p.add_argument("--length", type=float, help="length of each side of the tube (0.6)")
    p.add_argument("--left", type=_floats(3), metavar="RHO,U,P", help="left state")
    p.add_argument("--right", type=_floats(3), metavar="RHO,U,P", help="right state")
    p.add_argument("--n-left", type=int, help="particles on the left (default 320)")
    p.add_argument("--n-right", type=int, help="particles on the right (default: equal masses)")
    p.add_argument("--resolution", type=int, help="multiply the default particle counts by K")
    p.add_argument("--t-end", type=float, help="end time (default 0.2)")
    p.add_argument("--dt", type=_dt, help="fixed time step, or 'cfl'")
    p.add_argument("--cfl", type=float, help="Courant number of the CFL rule")
    p.add_argument("--kernel", choices=("cubic", "quintic", "wendland", "gaussian"))
    p.add_argument("--h", type=_h, help="constant smoothing length, or 'adaptive'")
    p.add_argument("--eta", type=float, help="h = eta m / rho for adaptive h")
    p.add_argument("--density", choices=("summation", "continuity"))
    p.add_argument("--alpha", type=float, help="artificial viscosity alpha")
    p.add_argument("--beta", type=float, help="artificial viscosity beta")
    p.add_argument(
        "--ends",
        choices=("free", "fixed", "open"),  # shock_tube.ENDS (imported lazily)
        help="tube ends: free, fixed layers, or open (the gas flows in and out, the waves leave)",
    )
    p.add_argument("--spare", type=int, help="spare slots for open ends (default: 1.25 x what "
                   "the exact solution brings in, and 16)")  # fmt: skip
    p.add_argument(
        "--open-condition",
        choices=("characteristic", "zero-gradient"),  # shock_tube.OPEN_CONDITIONS
        help="open ends' buffer state: characteristic (default) or zero-gradient",
    )
    p.add_argument("--conductivity", action=argparse.BooleanOptionalAction, default=None)
    _add_switch_options(p)
    p.add_argument("--alpha-min", type=float, help="floor of the switch (0.25)")
    p.add_argument(
        "--grad-h",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="solve h and rho together, with the grad-h terms (adaptive h only)",
    )
    p.add_argument(
        "--energy-form",
        choices=("symmetric", "own"),
        help="eq. (8) as written, or with the particle's own pressure only",
    )
    p.add_argument("--layout", choices=("book", "centred"), help="initial particle layout")
    _add_backend_option(p, "not with the switch or conductivity")
    p.add_argument("--window", type=_floats(2), metavar="A,B", help="L1 window (-0.4,0.4)")
    p.add_argument("--wall", nargs="?", const="lj", choices=("none", "lj", "dynamic", "adami"),
                   help="a reflecting wall at x = 0 in place of the right side (with --problem "
                   "wall: lj, the default there; dynamic; adami, the generalised wall of Adami "
                   "et al. 2012; none); for calibrate, --wall alone "
                   "fits the LJ wall's D")  # fmt: skip
    p.add_argument("--wall-d", type=float, help="eq. (12) strength D of an lj wall (1)")
    p.add_argument("--wall-r0", type=float, help="eq. (12) range r0 of an lj wall (spacing)")
    _add_run_options(p)


def _add_switch_options(p: argparse.ArgumentParser) -> None:
    """--sensor NAME and its older spelling --switch (Morris-Monaghan's)."""
    p.add_argument(
        "--sensor",
        choices=("none", "mm", "cd", "learned"),
        help="the viscosity switch that sets each particle's alpha in [alpha-min, alpha]: "
        "mm (Morris-Monaghan), cd (Cullen-Dehnen), learned (the shipped trained preset); "
        "none: alpha everywhere",
    )
    p.add_argument(
        "--switch",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="--sensor mm (--no-switch: --sensor none)",
    )


def _switch(args: argparse.Namespace) -> dict:
    """{"switch": ...} from --sensor or --switch, {} when neither is given."""
    sensor, flag = getattr(args, "sensor", None), getattr(args, "switch", None)
    if sensor is not None and flag is not None:
        raise CliError("give --sensor or --[no-]switch, not both")
    if sensor is not None:
        return {"switch": False if sensor == "none" else sensor}
    return {} if flag is None else {"switch": "mm" if flag else False}


def _on_off(text: str) -> bool:
    if text not in ("on", "off"):
        raise argparse.ArgumentTypeError(f"expected on or off, got {text!r}")
    return text == "on"


def shock_tube_config(args: argparse.Namespace, base=None):
    """The ``ShockTube`` the options describe: ``base``, or ``--book`` or the default (with
    ``--problem``'s states), then the options given."""
    from .scenes import shock_tube as st

    if base is not None:
        cfg = base
    else:
        preset = getattr(args, "preset", None)
        if preset is not None and args.book and preset != "book":
            raise CliError(f"--book and --preset {preset} name two schemes: give one")
        cfg = st.BOOK if args.book else st.PRESETS[preset or "default"]
        if getattr(args, "problem", None):
            cfg = st.problem(args.problem, cfg)
    changes = {}
    for name in (
        "gamma",
        "length",
        "left",
        "right",
        "n_left",
        "n_right",
        "resolution",
        "t_end",
        "cfl",
        "kernel",
        "eta",
        "density",
        "alpha",
        "beta",
        "ends",
        "conductivity",
        "alpha_min",
        "grad_h",
        "energy_form",
        "layout",
        "window",
        "wall",
        "wall_d",
        "wall_r0",
        "spare",
        "open_condition",
    ):
        val = getattr(args, name, None)
        if val is not None:
            changes[name] = val
    changes.update(_backend(args))
    changes.update(_switch(args))
    if args.dt is not None:
        changes["dt"] = None if args.dt == "cfl" else args.dt
    if args.h is not None:
        changes["h"] = None if args.h == "adaptive" else args.h
    if base is None or args.float32:
        changes["dtype"] = "float32" if args.float32 else "float64"
    return cfg.replace(**changes)


class Progress:
    """A one-line progress bar on stderr, shown only on a terminal."""

    def __init__(self, enabled: bool, label: str):
        self.enabled = enabled and sys.stderr.isatty()
        self.label = label
        self.t0 = time.perf_counter()

    def __call__(self, t: float, t_end: float, steps: int) -> None:
        if not self.enabled:
            return
        frac = min(t / t_end, 1.0)
        bar = "#" * int(30 * frac)
        sys.stderr.write(
            f"\r{self.label} [{bar:<30}] {100 * frac:5.1f}%  t={t:.4g}  steps={steps}  "
            f"{time.perf_counter() - self.t0:.1f}s"
        )
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


def _restart_state(path: str) -> dict:
    """The last frame's state of an output file, with a clear error for a wrong file."""
    from . import io

    if not Path(path).is_file():
        raise CliError(f"--restart: no such file {path!r}")
    try:
        state = io.read_state(path)
    except OSError as err:
        raise CliError(f"--restart: {path!r} is not a readable HDF5 frames file ({err})") from None
    if state["config"] is None:
        raise CliError(f"--restart: {path!r} holds no run configuration")
    return state


def _error_table(l1: dict, ref: dict | None) -> str:
    rows = ["| field | L1 (this run) | L1 (book's code) | ratio |", "|---|---|---|---|"]
    for k, v in l1.items():
        if ref:
            rows.append(f"| {k} | {v:.5f} | {ref[k]:.4f} | {v / ref[k]:.2f} |")
        else:
            rows.append(f"| {k} | {v:.5f} | - | - |")
    return "\n".join(rows)


def cmd_shock_tube(args: argparse.Namespace, cfg=None) -> int:
    import jax

    jax.config.update("jax_enable_x64", not args.float32)
    from .scenes import shock_tube as st

    restart = None
    if getattr(args, "restart", None):
        restart = _restart_state(args.restart)
        cfg = shock_tube_config(args, base=st.from_dict(restart["config"]))
        jax.config.update("jax_enable_x64", cfg.dtype == "float64")
        args.out = args.out or str(Path(args.restart).parent)
    cfg = shock_tube_config(args) if cfg is None else cfg
    cfg.validate()
    bar = Progress(not args.quiet, "shock-tube")
    try:
        res = st.run(cfg, out=args.out, progress=bar, animate=args.animate, restart=restart)
    finally:
        bar.close()
    book_problem = (
        cfg.left == st.BOOK.left
        and cfg.right == st.BOOK.right
        and cfg.counts() == (320, 80)
        and cfg.t_end == 0.2
        and tuple(cfg.window) == (-0.4, 0.4)
    )
    out = sys.stdout
    names = {v: k for k, v in st.PRESETS.items()}
    scheme = names.get(cfg, "custom")
    print(
        f"shock tube ({scheme} scheme, {res['backend']} backend): {res['n_particles']} particles"
        f" (+{res['n_boundary']} {'in buffers' if cfg.ends == 'open' else 'fixed'}),"
        f" {res['steps']} steps to t = {res['t_end']:.4g};"
        f" compile {res['compile_s']:.2f} s, run {res['wall_s']:.3f} s",
        file=out,
    )
    print(f"L1 errors on {tuple(cfg.window)} at t = {res['t_end']:.4g}:", file=out)
    print(_error_table(res["l1"], BOOK_CODE_L1 if book_problem else None), file=out)
    if res["energy_drift"] is None:
        print(
            f"open ends: {res['spawned']} particles came in, {res['removed']} went out "
            f"({res['n_spare']} spare slots left)",
            file=out,
        )
    else:
        print(f"relative change of total energy over the run: {res['energy_drift']:.2e}", file=out)
    for kind, path in res.get("files", {}).items():
        print(f"wrote {kind}: {path}", file=out)
    if args.json:
        keys = (
            "n_particles",
            "n_boundary",
            "backend",
            "steps",
            "t_end",
            "dt_min",
            "compile_s",
            "wall_s",
            "total_s",
            "l1",
            "energy_drift",
            "reallocations",
            "crossed",
            "leaked",
            "spawned",
            "removed",
            "n_spare",
            "courant_max",
            "min_rho",
            "min_e",
            "config",
            "files",
        )
        print(json.dumps({k: res[k] for k in keys if k in res}), file=out)
    return 0


def _calibration_progress(enabled: bool):
    bar = Progress(enabled, "calibrate")

    def report(it: int, n: int, loss: float) -> None:
        bar(it, n, it)
        if bar.enabled:
            sys.stderr.write(f"  loss={loss:.4g}")

    report.close = bar.close
    return report


def cmd_calibrate(args: argparse.Namespace) -> int:
    import jax

    jax.config.update("jax_enable_x64", not args.float32)
    from . import calibrate as cal

    if args.iterations is None:  # each fit's own default
        from . import family

        args.iterations = family.ITERATIONS if args.family else 20
    if args.iterations < 1:
        raise CliError(f"--iterations must be >= 1, got {args.iterations}")
    if args.family:
        return _calibrate_family(args)
    if args.wall not in (None, "none"):
        return _calibrate_wall(args, cal)
    cfg = shock_tube_config(args)
    cfg.validate()
    bar = _calibration_progress(not args.quiet)
    try:
        res = cal.calibrate(
            cfg,
            iterations=args.iterations,
            optimizer=args.optimizer or "lbfgs",
            learning_rate=args.lr,
            heldout=not args.no_heldout,
            check_points=() if args.no_grad_check else ((1.0, 1.0), (0.6, 1.4), (0.8, 0.6)),
            eps=args.eps,
            out=args.out,
            progress=bar,
        )
    finally:
        bar.close()
    p0, p1 = res["params_initial"], res["params_final"]
    print(
        f"calibrated alpha, beta: ({p0['alpha']:.4g}, {p0['beta']:.4g}) -> "
        f"({p1['alpha']:.4g}, {p1['beta']:.4g}) in {res['iterations']} iterations, "
        f"loss {res['loss_initial']:.4g} -> {res['loss_final']:.4g}"
    )
    print("| field | L1 before | L1 after | change |")
    print("|---|---|---|---|")
    for k, v in res["l1_initial"].items():
        w = res["l1_final"][k]
        print(f"| {k} | {v:.5f} | {w:.5f} | {100 * (w / v - 1):+.1f} % |")
    if "grad_check" in res:
        g = res["grad_check"]
        print(
            f"gradient check: max relative error {g['max_rel_err']:.2e} at "
            f"{len(g['points'])} points (central differences, eps={g['eps']:g})"
        )
    for row in res.get("heldout", []):
        d, c = row["l1_default"], row["l1_calibrated"]

        def fmt(l1, k):
            return f"{l1[k]:.5f}" if l1 is not None else "failed"

        print(
            f"held out {row['problem']}: L1 rho {fmt(d, 'rho')} -> {fmt(c, 'rho')}, "
            f"v {fmt(d, 'v')} -> {fmt(c, 'v')}"
        )
        for key in ("default", "calibrated"):
            if f"error_{key}" in row:
                print(f"  with the {key} parameters the run failed: {row[f'error_{key}']}")
    for kind, path in res.get("files", {}).items():
        print(f"wrote {kind}: {path}")
    print(
        f"reproduce: jsph shock-tube --alpha {p1['alpha']:.6g} --beta {p1['beta']:.6g}"
        + (" --book" if args.book else "")
        + (f" --preset {args.preset}" if getattr(args, "preset", None) else "")
    )
    if args.json:
        print(json.dumps(res))
    return 0


FAMILY_FIXED = ("problem", "left", "right", "t_end", "n_left", "n_right", "window", "length",
                "gamma", "wall")  # fmt: skip


def _names(text: str) -> tuple[str, ...]:
    return tuple(t.strip() for t in text.split(",") if t.strip())


def _calibrate_family(args: argparse.Namespace) -> int:
    """``jsph calibrate --family``: one set of dissipation parameters for a family."""
    from . import family

    given = [n for n in FAMILY_FIXED if getattr(args, n, None) not in (None, False)]
    if given:
        raise CliError(f"--family sets each problem itself: drop --{given[0].replace('_', '-')}")
    preset = args.book or getattr(args, "preset", None)
    scheme = shock_tube_config(args, base=None if preset else family.SCHEME)
    scheme.validate()
    starts = family.STARTS
    if args.starts:
        if len(args.starts) % 2:
            raise CliError(f"--starts with --family: alpha,beta pairs, got {args.starts}")
        starts = tuple(zip(args.starts[::2], args.starts[1::2], strict=True))
    train = _names(args.train) if args.train else family.TRAIN
    heldout = _names(args.heldout) if args.heldout is not None else family.HELDOUT
    for name in heldout:
        if name not in family.HELDOUT:
            raise CliError(
                f"unknown held-out problem {name!r}: choose from {', '.join(family.HELDOUT)}"
            )
    if not args.size > 0:
        raise CliError(f"--size must be > 0, got {args.size}")
    bar = Progress(not args.quiet, "calibrate --family")

    def report(start: int, it: int, n: int, loss: float) -> None:
        bar(start * n + it, len(starts) * n, it)
        if bar.enabled:
            sys.stderr.write(f"  start {start + 1}, loss={loss:.4g}")

    try:
        res = family.calibrate_family(
            scheme,
            train=train,
            heldout=heldout,
            starts=starts,
            size=args.size,
            iterations=args.iterations,
            aggregate=args.aggregate,
            eps=args.eps,
            check=not args.no_grad_check,
            out=args.out,
            progress=report,
        )
    except ValueError as err:
        raise CliError(str(err)) from None
    finally:
        bar.close()
    p0, p1 = res["params_initial"], res["params_final"]
    fmt = ", ".join
    print(
        f"family of {len(res['train'])} ({fmt(res['train'])}), size {res['size']:g}: "
        f"({fmt(f'{v:.4g}' for v in p0.values())}) -> ({fmt(f'{v:.4g}' for v in p1.values())}) "
        f"[{fmt(res['fitted'])}], loss {res['loss_initial']:.4g} -> {res['loss_final']:.4g}"
    )
    print("| problem | set | L1 rho before | after | mean after/before (rho, v, p, e) |")
    print("|---|---|---|---|---|")
    for kind in ("train", "heldout"):
        for name, row in res[kind].items():
            b, a = row["before"], row["after"]
            key = "rho" if "rho" in b else next(iter(b))
            ratio = "failed" if row["ratio"] is None else f"{row['ratio']:.4f}"
            print(
                f"| {name} | {kind} | {b.get(key, 'failed')!s:.8} | {a.get(key, 'failed')!s:.8} "
                f"| {ratio} |"
            )
    ends = [f"({fmt(f'{v:.4g}' for v in f['params_final'].values())})" for f in res["starts"]]
    print(
        f"the starts end at {' and '.join(ends)}: "
        + {None: "one start", True: "the same minimum"}.get(
            res["same_minimum"], f"apart (spread {res['spread']:.2g})"
        )
    )
    print(
        "held out: "
        + (
            "no problem worse by over 2 %, at least half better"
            if res["success"]
            else "worse by over 2 % somewhere, or fewer than half better"
        )
    )
    if "grad_check" in res:
        print(
            f"gradient check (time steps held fixed): max relative error "
            f"{res['grad_check']['max_rel_err']:.2e}"
        )
    _print_files_and_json(args, res)
    return 0


def _fit_walls(args: argparse.Namespace, fit, problem, starts: tuple, optimizer: str) -> dict:
    """Run a wall calibration (``calibrate.calibrate_wall`` or ``calibrate_pipe_wall``)
    with the command's options, its progress on stderr."""
    if not all(d > 0 for d in starts):
        raise CliError(f"--starts: each D must be > 0, got {starts}")
    bar = _calibration_progress(not args.quiet)
    try:
        return fit(
            problem,
            starts=starts,
            fit_r0=args.fit_r0,
            fit_ab=args.fit_ab,
            iterations=args.iterations,
            optimizer=args.optimizer or optimizer,
            learning_rate=args.lr,
            eps=args.eps,
            check=not args.no_grad_check,
            scan=args.scan,
            out=args.out,
            progress=bar,
        )
    finally:
        bar.close()


def _print_wall_fit_end(args: argparse.Namespace, res: dict) -> int:
    """Whether the starts met, the loss's local minima, the gradient check; files, JSON."""
    print(
        f"the starts end {'at the same D' if res['same_minimum'] else 'at different D'} "
        f"(spread {100 * res['d_spread']:.1f} % of their mean)"
        + (
            f"; the loss along D has local minima near "
            f"{', '.join(f'{d:.3g}' for d in res['scan_minima'])}"
            if res.get("scan_minima")
            else ""
        )
    )
    if "grad_check" in res:
        g = res["grad_check"]
        print(
            f"gradient check: max relative error {g['max_rel_err']:.2e} at "
            f"{len(g['points'])} points (central differences, eps={g['eps']:g})"
        )
    _print_files_and_json(args, res)
    return 0


def _calibrate_pipe_wall(args: argparse.Namespace, cal) -> int:
    """``jsph calibrate --wall --pipe``: D of eq. (12) in the pipe, against the exact core."""
    if args.wall != "lj":
        raise CliError(f"--wall --pipe calibrates the LJ wall's D: got --wall {args.wall}")
    changes = {k: getattr(args, k) for k in ("t_end", "alpha", "beta")}
    changes = {k: v for k, v in changes.items() if v is not None}
    if args.pipe_scale is not None:
        changes["scale"] = args.pipe_scale
    pipe = cal.pipe_wall_problem(**changes)
    pipe.validate()
    starts = tuple(args.starts) if args.starts else cal.PIPE_WALL_STARTS
    res = _fit_walls(args, cal.calibrate_pipe_wall, pipe, starts, "lbfgs-backtracking")
    pr = res["problem"]
    print(
        f"pipe shock tube with LJ walls: scale {pr['scale']:g}, {pr['n_mobile']} moving and "
        f"{pr['n_wall']} wall particles, t = {pr['t_end']:g} ({pr['scan_steps']} CFL steps "
        f"at most); the core r < R/2 on {tuple(pr['window'])} against the "
        f"exact 1D solution; fitting {', '.join(res['fitted'])}"
    )
    print("| start D | final D | loss before | loss after | core L1 ρ, v, p, e before | after |")
    print("|---|---|---|---|---|---|")
    for row in res["starts"]:
        a, b = row["params_initial"], row["params_final"]
        l1a = ", ".join(f"{row['l1_initial'][k]:.4f}" for k in ("rho", "v", "p", "e"))
        l1b = ", ".join(f"{row['l1_final'][k]:.4f}" for k in ("rho", "v", "p", "e"))
        print(
            f"| {a['wall_d']:.4g} | {b['wall_d']:.4g} | {row['loss_initial']:.4g} | "
            f"{row['loss_final']:.4g} | {l1a} | {l1b} |"
        )
    ref = ", ".join(f"{pr['l1_1d'][k]:.4f}" for k in ("rho", "v", "p", "e"))
    print(f"the 1D run at the same axial resolution: L1 {ref}")
    return _print_wall_fit_end(args, res)


def _calibrate_wall(args: argparse.Namespace, cal) -> int:
    """``jsph calibrate --wall``: D of eq. (12) on the reflected shock, from two starts."""
    if args.pipe:
        return _calibrate_pipe_wall(args, cal)
    cfg = shock_tube_config(args, base=None if args.problem else cal.WALL_PROBLEM)
    if cfg.wall != "lj":
        raise CliError(f"--wall calibrates the LJ wall's D: got --wall {cfg.wall}")
    cfg.validate()
    starts = tuple(args.starts) if args.starts else cal.WALL_STARTS
    res = _fit_walls(args, cal.calibrate_wall, cfg, starts, "lbfgs")
    pr = res["problem"]
    print(
        f"reflected shock: {pr['left']} onto an LJ wall at x = 0, {pr['n_particles']} particles, "
        f"t = {pr['t_end']:g}, window {tuple(pr['window'])}; fitting {', '.join(res['fitted'])}"
    )
    print("| start D | final D | final r0 | loss before | loss after | L1 rho before | after |")
    print("|---|---|---|---|---|---|---|")
    for row in res["starts"]:
        a, b = row["params_initial"], row["params_final"]
        r0 = b.get("wall_r0", a.get("wall_r0", cfg.wall_r0))
        print(
            f"| {a['wall_d']:.4g} | {b['wall_d']:.4g} | {r0 if r0 is None else f'{r0:.4g}'} | "
            f"{row['loss_initial']:.4g} | {row['loss_final']:.4g} | "
            f"{row['l1_initial']['rho']:.5f} | {row['l1_final']['rho']:.5f} |"
        )
    return _print_wall_fit_end(args, res)


def cmd_sweep(args: argparse.Namespace) -> int:
    import jax

    jax.config.update("jax_enable_x64", not args.float32)
    import numpy as np

    from . import calibrate as cal
    from . import plot

    cfg = shock_tube_config(args)
    if not _backend(args):  # the sweep measures XLA's batching (vmap) unless told otherwise
        cfg = cfg.replace(native=False)
    cfg.validate()
    a0, a1, na = args.alphas
    b0, b1, nb = args.betas
    if not (0 <= a0 < a1 and 0 <= b0 < b1 and na >= 2 and nb >= 2):
        raise CliError("--alphas/--betas take LO,HI,N with 0 <= LO < HI and N >= 2")
    # the largest alpha, beta give the smallest CFL steps: size the scan there
    rollout = cal.prepare(cfg.replace(alpha=a1, beta=b1))
    sw = cal.sweep(rollout, np.linspace(a0, a1, int(na)), np.linspace(b0, b1, int(nb)))
    n_bad = int(sw["diverged"].sum())
    if n_bad == sw["rho"].size:
        raise CliError("every grid point diverged (non-finite fields)")
    i = np.unravel_index(np.nanargmin(sw["rho"]), sw["rho"].shape)
    print(
        f"{sw['alpha'].size} runs: batched (vmap) {sw['t_batched']:.2f} s, sequential loop "
        f"{sw['t_loop']:.2f} s, ratio {sw['speedup']:.2f}"
    )
    if n_bad:
        print(f"{n_bad} grid points diverged (non-finite fields; blank in the heat map)")
    print(
        f"lowest L1(rho) {sw['rho'][i]:.5f} at alpha={sw['alpha'][i]:.3g}, beta={sw['beta'][i]:.3g}"
    )
    summary = {
        "n": int(sw["alpha"].size),
        "diverged": n_bad,
        "t_batched": sw["t_batched"],
        "t_loop": sw["t_loop"],
        "best": {
            "alpha": float(sw["alpha"][i]),
            "beta": float(sw["beta"][i]),
            "l1_rho": float(sw["rho"][i]),
        },
    }
    if args.out:
        summary["figure"] = str(plot.sweep_heatmap(args.out, sw))
        print(f"wrote figure: {summary['figure']}")
    if args.json:
        print(json.dumps(summary))
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from .scenefile import load

    scene, cfg, output = load(args.file)
    if args.float32:  # the flag overrides the file's dtype
        cfg = dataclasses.replace(cfg, dtype="float32")
    # the scene's own command, with its defaults for what the file does not set
    ns = build_parser().parse_args([scene])
    ns.out = args.out or output.get("out")
    ns.json, ns.quiet, ns.float32 = args.json, args.quiet, cfg.dtype == "float32"
    if scene == "shock-tube":
        ns.animate = args.animate
    elif args.animate:
        raise CliError(f"--animate is for shock-tube scene files, not {scene}")
    return ns.func(ns, cfg=cfg)


# pipe-shock-tube options that set a PipeShockTube field of the same name
PIPE_OPTIONS = ("boundary", "scale", "radius", "kernel", "eta", "cfl", "alpha", "beta", "wall_d",
                "t_end", "search", "backstop", "layout")  # fmt: skip


def cmd_pipe_shock_tube(args: argparse.Namespace, cfg=None) -> int:
    import jax

    jax.config.update("jax_enable_x64", not args.float32)
    from .scenes import pipe_shock_tube as pst

    restart, base = None, pst.PipeShockTube() if cfg is None else cfg
    if args.restart:
        restart = _restart_state(args.restart)
        base = pst.from_dict(restart["config"])
        args.out = args.out or str(Path(args.restart).parent)
    changes = {k: getattr(args, k) for k in PIPE_OPTIONS if getattr(args, k) is not None}
    changes.update(_backend(args))
    if args.float32 or restart is None:
        changes["dtype"] = "float32" if args.float32 else "float64"
    cfg = base.replace(**changes)
    jax.config.update("jax_enable_x64", cfg.dtype == "float64")
    cfg.validate()
    if args.frames < 2:
        raise CliError(f"--frames must be >= 2, got {args.frames}")
    bar = Progress(not args.quiet, f"pipe-shock-tube ({cfg.boundary})")
    try:
        res = pst.run(cfg, out=args.out, progress=bar, with_1d=not args.no_1d, frames=args.frames,
                      restart=restart)  # fmt: skip
    finally:
        bar.close()
    print(
        f"3D pipe shock tube, boundary {cfg.boundary}, {res['backend']} backend: "
        f"{res['n_particles']} fluid particles "
        f"({res['n_mobile']} moving), {res['n_boundary']} wall particles, "
        f"{res['n_ghost_slots']} ghost slots; {res['steps']} steps to t = {res['t_end']:.4g}; "
        f"compile {res['compile_s']:.1f} s, run {res['wall_s']:.1f} s "
        f"({res['s_per_step']:.3f} s/step, {res['rebuilds']} list rebuilds"
        + (", compiled search" if res["native_search"] else "")
        + (" and pair sums" if res["native_sums"] else "")
        + ")"
    )
    print(
        f"through a wall in a step, before any backstop: {res['crossed']} particles; "
        f"outside at a step's end (leaked): {res['leaked']}"
        + (f"; {res['reflections']} crossings put back by the backstop" if cfg.backstop_on else
           "; backstop off")
    )  # fmt: skip
    rows = ["| field | L1 core (r < R/2) | L1 all | L1 1D, same resolution | core / 1D |"]
    rows.append("|---|---|---|---|---|")
    for k in ("rho", "v", "p", "e"):
        one = res.get("l1_1d", {}).get(k)
        rows.append(
            f"| {k} | {res['l1_core'][k]:.5f} | {res['l1_all'][k]:.5f} | "
            + (f"{one:.5f} | {res['l1_core'][k] / one:.2f} |" if one else "- | - |")
        )
    print("\n".join(rows))
    pl = res["plateau"]
    if pl["u_core_mean"] is not None:
        print(
            f"velocity plateau (core, z in [{pl['z_range'][0]:.3f}, {pl['z_range'][1]:.3f}]): "
            f"{pl['u_core_mean']:.4f} against u* = {pl['u_star']:.4f} "
            f"({100 * pl['rel_error']:.2f} %)"
        )
    for kind, path in res.get("files", {}).items():
        print(f"wrote {kind}: {path}")
    if args.json:
        drop = ("final",)
        print(json.dumps({k: v for k, v in res.items() if k not in drop}))
    return 0


def _precision(source) -> str:
    """Set JAX's precision from ``--float32`` of parsed arguments (float64 by default), or
    from a configuration's ``dtype``; returns the dtype's name."""
    import jax

    if isinstance(source, argparse.Namespace):
        dtype = "float32" if source.float32 else "float64"
    else:
        dtype = source.dtype
    jax.config.update("jax_enable_x64", dtype == "float64")
    return dtype


def _with_progress(args: argparse.Namespace, label: str, fn):
    """``fn(progress)`` with a progress bar (unless ``--quiet``), closed however it ends."""
    bar = Progress(not args.quiet, label)
    try:
        return fn(bar)
    finally:
        bar.close()


def _print_files_and_json(args: argparse.Namespace, res: dict) -> None:
    for kind, path in res.get("files", {}).items():
        print(f"wrote {kind}: {path}")
    if args.json:
        print(json.dumps({k: v for k, v in res.items() if k != "final"}))


def cmd_sedov(args: argparse.Namespace, cfg=None) -> int:
    dtype = _precision(args) if cfg is None else _precision(cfg)
    from .scenes import sedov

    if cfg is None:
        cfg = sedov.Sedov(
            dim=args.dim,
            n=args.n,
            gamma=args.gamma,
            t_end=args.t_end,
            h_cap=args.h_cap,
            alpha=args.alpha,
            beta=args.beta,
            dtype=dtype,
            **_switch(args),
            **_search(args),
            **_backend(args),
        )
    cfg.validate()
    res = _with_progress(
        args, f"sedov {cfg.dim}D", lambda bar: sedov.run(cfg, out=args.out, progress=bar)
    )
    print(
        f"Sedov-Taylor blast, {cfg.dim}D ({res['backend']} backend): {res['n_particles']} "
        f"particles, {res['steps']} steps; "
        f"compile {res['compile_s']:.1f} s, run {res['wall_s']:.1f} s; leaked {res['leaked']}; "
        f"min rho {res['min_rho']:.3g}, min e {res['min_e']:.3g}"
    )
    print("| t | R (SPH, density peak) | R (self-similar) | error |\n|---|---|---|---|")
    for row in res["radius"]:
        print(
            f"| {row['t']:.4f} | {row['r_sph']:.4f} | {row['r_exact']:.4f} | "
            f"{100 * row['rel_err']:+.1f} % |"
        )
    print(f"mean |error| over t >= t_end / 2: {100 * res['radius_err_late']:.1f} %")
    _print_files_and_json(args, res)
    return 0


def cmd_blast_waves(args: argparse.Namespace, cfg=None) -> int:
    dtype = _precision(args) if cfg is None else _precision(cfg)
    from .scenes import blast_waves as bw

    if cfg is None:
        cfg = bw.BlastWaves(
            n=args.n,
            t_end=args.t_end,
            energy_form=args.energy_form,
            **_switch(args),
            dtype=dtype,
            **_backend(args),
        )
    cfg.validate()
    if not args.no_reference and args.reference is None and abs(cfg.t_end - 0.038) > 1e-12:
        raise CliError("the stored reference is at t = 0.038; use --no-reference at other times")
    ref = None if args.no_reference else bw.read_reference(args.reference or bw.REFERENCE)
    res = _with_progress(
        args, "blast-waves", lambda bar: bw.run(cfg, out=args.out, progress=bar, reference=ref)
    )
    print(
        f"Woodward-Colella blast waves ({res['backend']} backend): {cfg.n} particles, "
        f"{res['steps']} steps to "
        f"t = {res['t_end']:.4g}; compile {res['compile_s']:.1f} s, run {res['wall_s']:.1f} s; "
        f"leaked {res['leaked']}; min rho {res['min_rho']:.3g}, min e {res['min_e']:.3g}, "
        f"peak rho {res['max_rho']:.3g}"
    )
    if res["l1"] is not None:
        print(
            "L1 against the reference: " + ", ".join(f"{k} {v:.4g}" for k, v in res["l1"].items())
        )
    _print_files_and_json(args, res)
    return 0


def cmd_hydrostatic(args: argparse.Namespace, cfg=None) -> int:
    dtype = _precision(args) if cfg is None else _precision(cfg)
    from .scenes import tank

    if cfg is None:
        cfg = tank.Tank(
            n=args.n, t_end=args.t_end, alpha=args.alpha, dim=args.dim, settle=args.settle,
            dtype=dtype, **_boundary(args), **_search(args), **_backend(args),
        )  # fmt: skip
    cfg.validate()
    res = _with_progress(args, "hydrostatic", lambda bar: tank.run(cfg, out=args.out, progress=bar))
    print(
        f"hydrostatic tank, {cfg.dim}D: {res['n_particles']} particles, settled {cfg.settle:g} s, "
        f"then {res['steps']} steps to t = {cfg.t_end:g} s ({res['sound_crossings']:.0f} sound "
        "crossings); "
        f"{res['s_per_step'] * 1e3:.2f} ms/step ({res['backend']} backend, "
        f"{res['particle_steps_per_s']:.3g} particle-steps/s); leaked {res['leaked']}"
    )
    print("| t (s) | mean abs(p - rho0 g (H - y)) / (rho0 g H), interior | kinetic energy (J) |")
    print("|---|---|---|")
    for row in res["rows"]:
        print(f"| {row['t']:.3f} | {100 * row['p_err']:.2f} % | {row['kinetic']:.3g} |")
    print(
        f"largest after t = 0: {100 * res['pressure_error']:.2f} %; of the state averaged over "
        f"the second half (the column rings at period 4 H / c0): "
        f"{100 * res['pressure_error_time_mean']:.2f} %"
    )
    _print_files_and_json(args, res)
    return 0


def cmd_dam_break(args: argparse.Namespace, cfg=None) -> int:
    from .scenes import dam_break as db

    if cfg is None:
        ns = tuple(args.n) if args.n else (20,)
        cfg = db.DamBreak(
            n=ns[0],
            t_end_T=args.t_end_T,
            tank_length=args.tank_length,
            alpha=args.alpha,
            dtype=_precision(args),
            **_boundary(args),
            **_search(args),
            **_backend(args),
        )
    else:
        _precision(cfg)
        ns = (cfg.n,)
    if any(n < 4 for n in ns):
        raise CliError(f"--n: need at least 4 particles across the column, got {list(ns)}")
    cfg.validate()
    res = _with_progress(
        args, "dam-break", lambda bar: db.study(cfg, ns, out=args.out, progress=bar)
    )
    for r in res["runs"]:
        print(
            f"dam break, {r['n']} particles across a ({r['n_fluid']} water, "
            f"{r['n_particles'] - r['n_fluid']} wall particles): {r['steps']} steps to "
            f"T = {cfg.t_end_T:g}; {r['s_per_step'] * 1e3:.2f} ms/step ({r['backend']} backend, "
            f"{r['particle_steps_per_s']:.3g} particle-steps/s); leaked {r['leaked']}, "
            f"crossed {r['crossed']}"
        )
    print("mean (max) |Z_SPH - Z_experiment| at the experiments' times:")
    print(res["table"])
    for kind, path in res.get("files", {}).items():
        print(f"wrote {kind}: {path}")
    if args.json:
        last = res["runs"][-1]
        summary = {
            "n_particles": last["n_particles"],
            "n_fluid": last["n_fluid"],
            "leaked": sum(r["leaked"] for r in res["runs"]),
            "crossed": sum(r["crossed"] for r in res["runs"]),
            "s_per_step": last["s_per_step"],
            "front_error": last["front_error"],
            "search": last["search"],
            "backend": last["backend"],
            "runs": [{k: v for k, v in r.items() if k != "final"} for r in res["runs"]],
            "files": res.get("files", {}),
        }
        print(json.dumps(summary))
    return 0


def cmd_layers(args: argparse.Namespace, cfg=None) -> int:
    dtype = _precision(args) if cfg is None else _precision(cfg)
    from .scenes import layers

    if cfg is None:
        cfg = layers.Layers(
            n=args.n, rho_gas=args.rho_gas, t_end=args.t_end, alpha=args.alpha, dtype=dtype,
            penalty=args.penalty, **_search(args),
        )  # fmt: skip
    cfg.validate()
    res = _with_progress(args, "layers", lambda bar: layers.run(cfg, out=args.out, progress=bar))
    print(
        f"water under gas ({cfg.rho_water:g} : {cfg.rho_gas:g}) at rest: {res['n_water']} + "
        f"{res['n_gas']} particles, {res['steps']} steps to t = {cfg.t_end:g} s; "
        f"{res['s_per_step'] * 1e3:.2f} ms/step ({res['particle_steps_per_s']:.3g} "
        f"particle-steps/s); leaked {res['leaked']}, interpenetrated {res['interpenetrated']}"
    )
    print("| t (s) | interpenetrated | interface height (m) | water pressure error | KE (J) |")
    print("|---|---|---|---|---|")
    for r in res["rows"]:
        print(
            f"| {r['t']:.3f} | {r['interpenetrated']} | {r['interface']:.4f} | "
            f"{100 * r['p_err']:.2f} % | {r['kinetic']:.3g} |"
        )
    _print_files_and_json(args, res)
    return 0


def cmd_bubble(args: argparse.Namespace, cfg=None) -> int:
    dtype = _precision(args) if cfg is None else _precision(cfg)
    from .scenes import bubble

    if cfg is None:
        cfg = bubble.Bubble(
            case=args.case,
            n=args.n,
            t_end=args.t_end,
            alpha=args.alpha,
            dtype=dtype,
            **_search(args),
        )
    cfg.validate()
    res = _with_progress(
        args, f"bubble case {cfg.case}", lambda bar: bubble.run(cfg, out=args.out, progress=bar)
    )
    print(
        f"rising bubble, Hysing case {cfg.case}: {res['n_particles']} particles "
        f"({res['n_light']} in the bubble), {res['steps']} steps to t = {cfg.t_end:g}; "
        f"{res['s_per_step'] * 1e3:.2f} ms/step ({res['particle_steps_per_s']:.3g} "
        f"particle-steps/s); leaked {res['leaked']}, interpenetrated {res['interpenetrated']}, "
        f"bubble area changed by at most {100 * res['area_change']:.2f} %"
    )
    sph = res["comparison"]["sph"]
    print(
        f"SPH: V_c max {sph['V_c_max']:.4f} at t = {sph['t_V_c_max']:.3f}; circularity min "
        f"{sph['c_min']:.4f} at t = {sph['t_c_min']:.3f}"
        + (f"; y_c(3) {sph['y_c_t3']:.4f}" if sph["y_c_t3"] is not None else "")
    )
    print("| reference | " + " | ".join(next(iter(res["comparison"]["errors"].values()))) + " |")
    for group, err in res["comparison"]["errors"].items():
        print(f"| {group} | " + " | ".join(f"{100 * e:+.1f} %" for e in err.values()) + " |")
    _print_files_and_json(args, res)
    return 0


def cmd_channel(args: argparse.Namespace, cfg=None) -> int:
    dtype = _precision(args) if cfg is None else _precision(cfg)
    from .scenes import channel

    if cfg is None:
        cfg = channel.Channel(
            n=args.n, t_end=args.t_end, drive=args.drive, dtype=dtype, **_search(args)
        )
    cfg.validate()
    res = _with_progress(args, "channel", lambda bar: channel.run(cfg, out=args.out, progress=bar))
    print(
        f"stratified water-steam channel: {res['n_particles']} particles, {res['steps']} steps "
        f"to t = {cfg.t_end:g} s; {res['s_per_step'] * 1e3:.2f} ms/step "
        f"({res['particle_steps_per_s']:.3g} particle-steps/s); leaked {res['leaked']}, "
        f"interpenetrated {res['interpenetrated']}"
    )
    print(
        f"flow rate per unit width: water {res['q_water']:.4g} (exact {res['q_water_exact']:.4g}), "
        f"steam {res['q_steam']:.4g} (exact {res['q_steam_exact']:.4g}) m^2/s; "
        f"largest |u - u_exact| / max u_exact: {100 * res['profile_error']:.1f} %"
    )
    lm = res["lockhart_martinelli"]
    print(
        f"imposed -dp/dx = {cfg.drive:g} Pa/m; Lockhart-Martinelli (laminar-laminar, C = 5) for "
        f"these flow rates: {lm['G_LM']:.4g} Pa/m (X = {lm['X']:.3g}), "
        f"{res['lm_over_drive']:.2f} x the imposed gradient"
    )
    _print_files_and_json(args, res)
    return 0


def cmd_kelvin_helmholtz(args: argparse.Namespace, cfg=None) -> int:
    dtype = _precision(args) if cfg is None else _precision(cfg)
    from .scenes import kelvin_helmholtz as kh

    if cfg is None:
        names = ("mode", "n", "shear", "g", "sigma", "thickness", "reynolds", "t_end")
        given = {k: getattr(args, k) for k in names if getattr(args, k) is not None}
        if args.density_ratio is not None:
            given["rho_heavy"] = args.density_ratio
            given["rho_light"] = 1.0
        cfg = kh.KelvinHelmholtz(**given, dtype=dtype, **_search(args))
    cfg.validate()
    res = _with_progress(
        args, "kelvin-helmholtz", lambda bar: kh.run(cfg, out=args.out, progress=bar)
    )
    th, vs, fit = res["theory"], res["vortex_sheet"], res["fit"]
    print(
        f"shear layer {cfg.rho_heavy:g}:{cfg.rho_light:g}, dU = {cfg.shear:g}, g = {cfg.g:g}, "
        f"mode {cfg.mode} (k d = {th['kd']:.3f}, k h = {th['kh']:.3f}): {res['n_particles']} "
        f"particles, {res['steps']} steps to t = {res['t_end']:.3g}; "
        f"{res['s_per_step'] * 1e3:.2f} ms/step; interpenetrated {res['interpenetrated']}"
    )
    if fit["growth"] is None:
        print(f"growth rate: too few frames in the linear range ({fit['frames']})")
    else:
        print(
            f"growth rate {fit['growth']:.4f} (halves {fit['halves'][0]:.3f}, "
            f"{fit['halves'][1]:.3f}) against linear theory {th['growth']:.4f} for this "
            f"profile: {100 * res['growth_error']:+.1f} %; the vortex sheet's "
            f"{vs['growth']:.4f} (critical dU {vs['shear_critical']:.3g}); the wave drifted "
            f"at {res['phase_speed']:+.3g} (0 in theory)"
        )
    _print_files_and_json(args, res)
    return 0


def cmd_poiseuille(args: argparse.Namespace, cfg=None) -> int:
    dtype = _precision(args) if cfg is None else _precision(cfg)
    from .scenes import poiseuille

    if cfg is None:
        given = {k: getattr(args, k) for k in ("n", "re", "length", "t_end", "inlet")}
        cfg = poiseuille.Poiseuille(
            **{k: v for k, v in given.items() if v is not None}, dtype=dtype, **_search(args)
        )
    cfg.validate()
    res = _with_progress(
        args, "poiseuille", lambda bar: poiseuille.run(cfg, out=args.out, progress=bar)
    )
    lo, hi = res["window"]
    print(
        f"Hagen-Poiseuille pipe flow, Re {cfg.re:g}, {cfg.n} particles across: "
        f"{res['n_particles']} particles, {res['steps']} steps to t = {cfg.t_end:g} R^2/nu; "
        f"{res['s_per_step'] * 1e3:.1f} ms/step; {res['spawned']} came in, {res['removed']} "
        f"went out, {res['crossed']} crossed the wall"
    )
    print(
        f"developed flow on z in [{lo:.3g}, {hi:.3g}], {res['samples_averaged']} states "
        f"averaged: profile L2 {100 * res['profile_l2']:.2f} %; -dp/dz {res['gradient']:.4g} "
        f"against 8 nu G / R^2 = {res['gradient_exact']:.4g} "
        f"({100 * res['gradient_error']:+.2f} %)"
    )
    _print_files_and_json(args, res)
    return 0


def cmd_pipe_flow(args: argparse.Namespace, cfg=None) -> int:
    dtype = _precision(args) if cfg is None else _precision(cfg)
    from .scenes import pipe_flow

    if cfg is None:
        names = ("n", "holdup", "drive", "length", "t_end")
        given = {k: getattr(args, k) for k in names if getattr(args, k) is not None}
        cfg = pipe_flow.PipeFlow(**given, dtype=dtype, **_search(args))
    cfg.validate()
    res = _with_progress(
        args, "pipe-flow", lambda bar: pipe_flow.run(cfg, out=args.out, progress=bar)
    )
    print(
        f"stratified water-steam pipe (periodic section), {cfg.n} particles across: "
        f"{res['n_particles']} particles, {res['steps']} steps to t = {cfg.t_end:g} s; "
        f"{res['s_per_step'] * 1e3:.1f} ms/step; crossed {res['crossed']}, interpenetrated "
        f"{res['interpenetrated']}"
    )
    print(
        f"holdup {res['holdup']:.4f} (the fill), -dp/dz {cfg.drive:g} Pa/m imposed; flow rates "
        f"water {res['q_water']:.4g} m^3/s ({100 * res['q_water_error']:+.1f} % against the "
        f"exact two-layer flow), steam {res['q_steam']:.4g} ({100 * res['q_steam_error']:+.1f} "
        f"%); velocity field L2 {100 * res['field_l2']:.1f} %"
    )
    back, td = res["exact_for_flow_rates"], res["taitel_dukler"]
    print("| for the measured flow rates | holdup | -dp/dz (Pa/m) |")
    print(f"| SPH (fill, imposed) | {res['holdup']:.4f} | {cfg.drive:.4g} |")
    for name, m in (("exact two-layer solution", back), ("Taitel-Dukler, laminar", td)):
        print(
            f"| {name} | {m['holdup']:.4f} ({100 * m['holdup_error']:+.1f} %) | "
            f"{m['gradient']:.4g} ({100 * m['gradient_error']:+.1f} %) |"
        )
    _print_files_and_json(args, res)
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from . import bench

    out = args.out or bench.DEFAULT_OUT + ("_quick" if args.quick else "")
    parts = (
        tuple(args.parts.split(","))
        if args.parts
        else ("first", "throughput", "accuracy", "scaling")
    )
    bad = set(parts) - {"first", "throughput", "accuracy", "scaling"}
    if bad:
        raise CliError(
            f"--parts: unknown part(s) {sorted(bad)}; use first,throughput,accuracy,scaling"
        )
    if args.max_n is not None and args.max_n < 400:
        raise CliError(f"--max-n must be at least 400 (the sweep's smallest N), got {args.max_n}")
    log = (lambda s: print(s, flush=True)) if not args.quiet else (lambda s: None)
    res = bench.run(quick=args.quick, out=out, log=log, parts=parts, configs=args.config,
                    max_n=args.max_n, resume=args.resume)  # fmt: skip
    tp = res.get("throughput_3d")
    if tp and "s_per_step" in tp:
        print(
            f"3D step, {tp['n']} particles, {tp['dtype']}: {tp['s_per_step']:.3f} s/step, "
            f"{tp['particle_steps_per_s']:.3g} particle-steps/s, "
            f"{tp['pair_interactions_per_s']:.3g} pairs/s"
            + (f", {tp['x_floor']:.0f}x the flop floor" if tp.get("x_floor") else "")
        )
    if "first_result_s" in res:
        print(f"first result (fresh jsph shock-tube): {res['first_result_s']:.1f} s")
    print(f"wrote tables and figures under {out} ({res['total_s']:.0f} s)")
    if args.json:
        keep = {k: v for k, v in res.items() if k not in ("accuracy", "scaling")}
        print(json.dumps(keep))
    return 0


def _add_water_wall_option(p: argparse.ArgumentParser, default: str) -> None:
    p.add_argument("--boundary", choices=("ghost", "adami"),
                   help=f"the tank's walls: ghost (mirror images) or adami (generalised wall "
                   f"particles, the water's pressure extrapolated); default {default}")  # fmt: skip


def _boundary(args: argparse.Namespace) -> dict:
    """{"boundary": ...} from --boundary, {} when it is not given (the configuration's
    default)."""
    return {} if args.boundary is None else {"boundary": args.boundary}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="jsph", description="jsph: differentiable SPH in JAX")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("shock-tube", help="the 1D shock tube against the exact solution")
    _add_shock_tube_options(p)
    p.add_argument("--animate", action="store_true", help="with --out, also write a GIF")
    _add_restart_option(p)
    p.set_defaults(func=cmd_shock_tube)
    p = sub.add_parser("pipe-shock-tube", help="the 3D shock tube in a pipe with walls")
    p.add_argument("--boundary", help="adami (the default: the generalised wall), ghost, "
                   "dynamic, lj, lj+ghost, lj+dynamic")  # fmt: skip
    p.add_argument("--scale", type=float, help="particle-count multiplier (1: 50 000 moving)")
    p.add_argument("--radius", type=float, help="pipe radius R (0.02)")
    p.add_argument("--kernel", choices=("cubic", "quintic", "wendland", "gaussian"),
                   help="smoothing kernel (cubic)")  # fmt: skip
    p.add_argument("--eta", type=float, help="h = eta (m / rho)^(1/3) (1.2)")
    p.add_argument("--cfl", type=float, help="Courant number of the CFL rule (0.3)")
    p.add_argument("--alpha", type=float, help="artificial viscosity alpha (1)")
    p.add_argument("--beta", type=float, help="artificial viscosity beta (1)")
    p.add_argument("--wall-d", type=float, help="eq. (12) strength D (1)")
    p.add_argument("--t-end", type=float, help="end time (0.2)")
    p.add_argument("--backstop", type=_on_off, metavar="on|off",
                   help="put back particles that cross the end planes (and r = R with ghost "
                   "walls) and count them; off: nothing does, the leak shows (default: on "
                   "with ghost walls, which need it, off with the others)")  # fmt: skip
    p.add_argument("--layout", choices=("cored", "rings", "fcc"),
                   help="the gas on three rings about the axis, the wall surface smooth at "
                   "r = R, round an FCC core (cored, the default); on rings all the way in "
                   "(rings); or on FCC lattices cut at r = R (fcc)")  # fmt: skip
    p.add_argument("--no-1d", action="store_true", help="skip the 1D reference run")
    p.add_argument("--frames", type=int, default=11, help="frames kept, evenly in time (11)")
    _add_restart_option(p)
    _add_backend_option(p, "the Gaussian kernel")
    _add_search_option(p)
    _add_run_options(p)
    p.set_defaults(func=cmd_pipe_shock_tube)
    p = sub.add_parser("sedov", help="the Sedov-Taylor point blast (2D/3D) against R(t)")
    p.add_argument("--dim", type=int, default=2, help="2 or 3")
    p.add_argument("--n", type=int, default=64, help="particles across the unit box")
    p.add_argument("--gamma", type=float, default=1.4)
    p.add_argument("--t-end", type=float, default=0.08)
    p.add_argument("--h-cap", type=float, default=2.0, help="h_max / initial h, in [1, 2]")
    p.add_argument("--alpha", type=float, default=1.0, help="artificial viscosity alpha (1)")
    p.add_argument("--beta", type=float, default=1.0, help="artificial viscosity beta (1)")
    _add_switch_options(p)
    _add_backend_option(p, "the switch")
    _add_search_option(p)
    _add_run_options(p)
    p.set_defaults(func=cmd_sedov)
    p = sub.add_parser("blast-waves", help="Woodward-Colella blast waves between two walls (1D)")
    p.add_argument("--n", type=int, default=400, help="particles on [0, 1]")
    p.add_argument("--t-end", type=float, default=0.038)
    p.add_argument("--energy-form", choices=("symmetric", "own"), default="own")
    _add_switch_options(p)
    p.add_argument("--reference", metavar="CSV", help="reference profile (default: the stored)")
    p.add_argument("--no-reference", action="store_true", help="no L1 (no reference needed)")
    _add_backend_option(p, "the switch")
    _add_run_options(p)
    p.set_defaults(func=cmd_blast_waves)
    p = sub.add_parser("hydrostatic", help="water at rest in a tank against rho0 g (H - y)")
    p.add_argument("--n", type=int, default=20, help="particles across the tank (20)")
    p.add_argument("--t-end", type=float, default=0.5, help="end time in s (0.5)")
    p.add_argument("--alpha", type=float, default=0.1, help="artificial viscosity alpha")
    p.add_argument("--dim", type=int, default=2, help="2 or 3 (3: a cubic tank)")
    p.add_argument("--settle", type=float, default=0.2,
                   help="seconds of damped settling before the measured run (0.2)")  # fmt: skip
    _add_water_wall_option(p, "ghost")
    _add_backend_option(p, WATER_NATIVE_GAPS)
    _add_search_option(p)
    _add_run_options(p)
    p.set_defaults(func=cmd_hydrostatic)
    p = sub.add_parser("dam-break", help="2D dam break against Martin & Moyce, Koshizuka & Oka")
    p.add_argument("--n", type=_ints, help="particles across the column, e.g. 20 or 20,40 (20)")
    p.add_argument("--t-end-T", type=float, default=3.0, help="end in T = t sqrt(2g/a) (3)")
    p.add_argument("--tank-length", type=float, default=5.0, help="tank length / a (5)")
    p.add_argument("--alpha", type=float, default=0.1, help="artificial viscosity alpha")
    _add_water_wall_option(p, "adami")
    _add_backend_option(p, WATER_NATIVE_GAPS)
    _add_search_option(p)
    _add_run_options(p)
    p.set_defaults(func=cmd_dam_break)
    p = sub.add_parser("layers", help="water under a gas at rest in a closed box (two phases)")
    p.add_argument("--n", type=int, default=20, help="particles across the box (20)")
    p.add_argument("--rho-gas", type=float, default=5.0, help="gas density; water is 1000 (5)")
    p.add_argument("--t-end", type=float, default=1.0, help="end time in s (1)")
    p.add_argument("--alpha", type=float, default=0.1, help="artificial viscosity alpha")
    p.add_argument("--penalty", type=float, help="penalty force D between the phases (off)")
    _add_search_option(p)
    _add_run_options(p)
    p.set_defaults(func=cmd_layers)
    p = sub.add_parser("bubble", help="Hysing et al.'s 2D rising bubble (two phases)")
    p.add_argument("--case", type=int, default=1, help="test case 1 (1000:100) or 2 (1000:1)")
    p.add_argument("--n", type=int, default=40, help="particles across the unit width (40)")
    p.add_argument("--t-end", type=float, default=3.0, help="end time (3)")
    p.add_argument("--alpha", type=float, default=0.0, help="artificial viscosity alpha (0)")
    _add_search_option(p)
    _add_run_options(p)
    p.set_defaults(func=cmd_bubble)
    p = sub.add_parser("channel", help="stratified water-steam flow in a periodic channel")
    p.add_argument("--n", type=int, default=20, help="particles across the channel (20)")
    p.add_argument("--t-end", type=float, default=6.0, help="end time in s (6)")
    p.add_argument("--drive", type=float, default=80.0, help="imposed -dp/dx in Pa/m (80)")
    _add_search_option(p)
    _add_run_options(p)
    p.set_defaults(func=cmd_channel)
    p = sub.add_parser("kelvin-helmholtz",
                       help="a 2D shear layer's growth rate against linear theory")  # fmt: skip
    p.add_argument("--mode", type=int, help="the seeded wave: k = 2 pi mode / length (1)")
    p.add_argument("--n", type=int, help="particles across the height (64)")
    p.add_argument("--density-ratio", type=float, help="heavy over light density (2)")
    p.add_argument("--shear", type=float, help="the velocity jump dU (1)")
    p.add_argument("--g", type=float, help="gravity (0)")
    p.add_argument("--sigma", type=float, help="surface tension (0)")
    p.add_argument("--thickness", type=float, help="the shear layer's d (0.0625)")
    p.add_argument("--reynolds", type=float, help="dU length / nu (1e5)")
    p.add_argument("--t-end", type=float, help="end time (2 e-foldings of the theory)")
    _add_search_option(p)
    _add_run_options(p)
    p.set_defaults(func=cmd_kelvin_helmholtz)
    p = sub.add_parser("poiseuille", help="3D pipe flow, velocity inlet to pressure outlet")
    p.add_argument("--n", type=int, help="particles across the diameter, even (12)")
    p.add_argument("--re", type=float, help="Reynolds number 2 R U / nu (10)")
    p.add_argument("--length", type=float, help="pipe length; the diameter is 1 (3)")
    p.add_argument("--t-end", type=float, help="end time in R^2 / nu (2)")
    p.add_argument("--inlet", choices=("plug", "parabolic"), help="inlet profile (plug)")
    _add_search_option(p)
    _add_run_options(p)
    p.set_defaults(func=cmd_poiseuille)
    p = sub.add_parser("pipe-flow", help="stratified water-steam flow in a 3D pipe section")
    p.add_argument("--n", type=int, help="particles across the diameter, even (12)")
    p.add_argument("--holdup", type=float, help="the water's share of the cross-section (0.5)")
    p.add_argument("--drive", type=float, help="imposed -dp/dz in Pa/m (800)")
    p.add_argument("--length", type=float, help="the periodic section's length in m (0.5)")
    p.add_argument("--t-end", type=float, help="end time in s (3)")
    _add_search_option(p)
    _add_run_options(p)
    p.set_defaults(func=cmd_pipe_flow)
    p = sub.add_parser("bench", help="speed against error, 3D throughput, scaling, flop floor")
    p.add_argument("--quick", action="store_true", help="a reduced benchmark (under 5 min)")
    p.add_argument("--parts", help="comma list of first,throughput,accuracy,scaling (all)")
    p.add_argument("--out", metavar="DIR", help="tables and figures (default results/bench)")
    p.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    p.add_argument("--quiet", action="store_true", help="no per-run lines")
    p.add_argument("--config", action="append", metavar="NAME",
                   help="accuracy sweep: only this configuration (repeatable; names as in the "
                   "table, e.g. 'centred, CFL 0.5')")  # fmt: skip
    p.add_argument("--max-n", type=int, metavar="N", help="accuracy sweep: N up to this (51200)")
    keep = "accuracy sweep: keep the points in accuracy.csv, run the rest"
    p.add_argument("--resume", action="store_true", help=keep)
    p.set_defaults(func=cmd_bench)
    p = sub.add_parser("run", help="run a scene file (TOML)")
    p.add_argument("file", help="scene file, e.g. experiments/scenes/sod.toml")
    _add_run_options(p)
    p.add_argument("--animate", action="store_true", help="with --out, also write a GIF")
    p.set_defaults(func=cmd_run)
    p = sub.add_parser("calibrate", help="fit alpha, beta by autodiff through the rollout")
    _add_shock_tube_options(p)
    p.add_argument("--iterations", type=int, help="optimiser iterations (20; with --family 12)")
    p.add_argument("--optimizer", choices=("lbfgs", "lbfgs-backtracking", "adam"),
                   help="lbfgs (its zoom line search; the default), lbfgs-backtracking (the "
                   "default with --wall --pipe), adam")  # fmt: skip
    p.add_argument("--lr", type=float, default=0.08, help="Adam learning rate")
    p.add_argument("--eps", type=float, default=1e-6, help="FD step of the gradient check")
    p.add_argument("--no-heldout", action="store_true", help="skip the held-out problems")
    p.add_argument("--no-grad-check", action="store_true", help="skip the gradient check")
    p.add_argument("--starts", type=_floats(), metavar="D1,D2,...",
                   help="with --wall: the starting D of each fit (0.5,12); with --family: "
                        "alpha,beta pairs (1,1,0.5,2)")  # fmt: skip
    p.add_argument("--fit-r0", action="store_true", help="with --wall: fit r0 with D")
    p.add_argument("--scan", type=int, default=16, metavar="N",
                   help="with --wall: the loss at N values of D too (0: none)")  # fmt: skip
    p.add_argument("--fit-ab", action="store_true", help="with --wall: fit alpha, beta with D")
    p.add_argument("--pipe", action="store_true",
                   help="with --wall: fit D in the pipe shock tube with LJ walls (the spacing "
                   "of scale 0.1 over half the length, t = 0.03; --t-end, --alpha, --beta "
                   "change it), its core against the exact 1D solution")  # fmt: skip
    p.add_argument(
        "--pipe-scale",
        type=float,
        metavar="S",
        help="with --wall --pipe: the pipe's particle-count multiplier (0.05, over half "
        "the length)",
    )
    p.add_argument(
        "--family",
        action="store_true",
        help="fit one set of parameters on a family of Riemann problems and judge it "
        "on problems it never saw",
    )
    p.add_argument(
        "--train",
        metavar="A,B,...",
        help="with --family: the training problems (liu,toro1,toro2,toro3)",
    )
    p.add_argument(
        "--heldout",
        metavar="A,B,...",
        help="with --family: the held-out problems (all seven; '' for none)",
    )
    p.add_argument(
        "--aggregate",
        choices=("max", "mean"),
        default="max",
        help="with --family: the smooth maximum of the problems' relative losses (the "
        "default: no problem worse) or their mean",
    )
    p.add_argument(
        "--size",
        type=float,
        default=0.5,
        help="with --family: particles relative to the book's spacing (0.5)",
    )
    p.set_defaults(func=cmd_calibrate)
    p = sub.add_parser("sweep", help="L1 over an (alpha, beta) grid in one vmap call")
    _add_shock_tube_options(p)
    p.add_argument("--alphas", type=_floats(3), default=(0.1, 2.0, 7), metavar="LO,HI,N")
    p.add_argument("--betas", type=_floats(3), default=(0.1, 3.0, 7), metavar="LO,HI,N")
    p.set_defaults(func=cmd_sweep)
    return parser


def enable_compilation_cache() -> str | None:
    """Keep compiled executables on disk (``JSPH_CACHE_DIR``, default ~/.cache/jsph/xla), so
    a second process skips the compiles; ``JSPH_CACHE=off`` turns it off.  Only compiles
    over 0.5 s are kept.  Returns the directory, or None when off."""
    if os.environ.get("JSPH_CACHE", "").lower() in ("off", "0", "no"):
        return None
    path = os.environ.get("JSPH_CACHE_DIR") or str(Path.home() / ".cache" / "jsph" / "xla")
    import jax

    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
    return path


_NEGATIVE = re.compile(r"^-(\d|\.\d)[\d.,eE+-]*$")


def join_negative_values(argv: list[str]) -> list[str]:
    """``--left -1,0,1`` as ``--left=-1,0,1``: argparse takes a value that starts with ``-``
    for an option unless it is one plain number, so a negative list would be refused."""
    out: list[str] = []
    for tok in argv:
        prev = out[-1] if out else ""
        if _NEGATIVE.match(tok) and prev.startswith("--") and "=" not in prev:
            out[-1] = f"{prev}={tok}"
        else:
            out.append(tok)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(join_negative_values(sys.argv[1:] if argv is None else argv))
    enable_compilation_cache()
    from .exact import RiemannError
    from .integrate import SimulationError

    try:
        return args.func(args)
    except (ValueError, RiemannError, SimulationError, CliError) as err:
        print(f"jsph: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
