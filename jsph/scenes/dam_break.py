"""The 2D dam break against Martin & Moyce (1952) and Koshizuka & Oka (1996).

A water column a wide and ``height_ratio`` a high stands at the left end of a tank
``tank_length`` a long and is released at t = 0.  Same water as the tank
(``common.water_box``: Cole's EOS with c0 = ``c_factor`` sqrt(2 g H), continuity density),
free-slip walls on the left, right and bottom: by default generalised wall particles
(``boundary="adami"``), or ghost images.  The surge front is the largest x of
the fluid; it is compared in the experiments' dimensionless form, Z = x/a against
T = t sqrt(2 g / a), with the published fronts shipped in ``jsph/data``.
"""

from __future__ import annotations

import csv
import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import integrate, io, plot
from .. import neighbours as nb
from ..boundaries import FLUID
from .common import WATER_WALLS, check_water_terms, water_box

__all__ = ["DamBreak", "REFERENCES", "read_reference", "build", "front", "front_error", "run"]

DATA = Path(__file__).resolve().parents[1] / "data"
REFERENCES = {
    "Martin & Moyce 1952, a = 1.125 in": "damfront_martin_moyce_1952_n2_2_a1.125in.csv",
    "Martin & Moyce 1952, a = 2.25 in": "damfront_martin_moyce_1952_n2_2_a2.25in.csv",
    "Koshizuka & Oka 1996": "damfront_koshizuka_oka_1996_pysph.csv",
}


def read_reference(name: str) -> dict[str, np.ndarray]:
    """A published front as arrays ``T`` and ``Z`` (``name``: a key of REFERENCES or a path)."""
    path = Path(name) if name not in REFERENCES else DATA / REFERENCES[name]
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in ("T", "Z")}


@dataclass(frozen=True)
class DamBreak:
    """The column (width ``a``, height ``height_ratio`` a), the tank length in units of a,
    particles across a, the end in dimensionless time T, water, viscosity, frames."""

    a: float = 1.0
    height_ratio: float = 2.0
    tank_length: float = 5.0
    n: int = 20
    t_end_T: float = 3.0
    g: float = 9.81
    rho0: float = 1000.0
    c_factor: float = 10.0
    alpha: float = 0.1
    eta: float = 1.2
    frames: int = 61
    delta: float | None = None  # density diffusion coefficient (None: off)
    nu: float | None = None  # laminar kinematic viscosity in m^2/s (None: off)
    dtype: str = "float64"
    search: str = "grid"  # 2D/3D neighbour search: "grid" (jsph's) or "jax-md"
    # "adami" (generalised wall particles, the default: at 20 across its front error against
    # Martin & Moyce is 0.198 where ghost walls' is 0.263, at the same cost, nothing through)
    # or "ghost" (mirror images)
    boundary: str = "adami"
    # jsph's compiled pair sums and grid search (jsph.native): None (auto) wherever they build
    # and cover the terms, True (refuses terms they do not cover) or False (XLA's path)
    native: bool | None = None

    def validate(self) -> None:
        nb.check_search(self.search)
        if self.boundary not in WATER_WALLS:
            raise ValueError(f"boundary must be one of {WATER_WALLS}, got {self.boundary!r}")
        if self.n < 4:
            raise ValueError(f"need at least 4 particles across the column, got n={self.n}")
        for name in ("a", "height_ratio", "g", "rho0", "c_factor", "t_end_T", "eta"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {name}={getattr(self, name)}")
        if not self.tank_length > 1:
            raise ValueError(f"tank_length (in units of a) must exceed 1, got {self.tank_length}")
        check_water_terms(self)
        if self.frames < 2:
            raise ValueError(f"frames must be >= 2, got {self.frames}")

    @property
    def time_scale(self) -> float:
        """t per unit of T: sqrt(a / (2 g))."""
        return float(np.sqrt(self.a / (2 * self.g)))

    @property
    def c0(self) -> float:
        return self.c_factor * float(np.sqrt(2 * self.g * self.height_ratio * self.a))


def build(cfg: DamBreak):
    """Scene, particles, params and search of the dam break."""
    cfg.validate()
    return water_box(
        dim=2,
        fluid=(cfg.a, cfg.height_ratio * cfg.a),
        tank=(cfg.tank_length * cfg.a,),
        spacing=cfg.a / cfg.n,
        g=cfg.g,
        rho0=cfg.rho0,
        c0=cfg.c0,
        alpha=cfg.alpha,
        eta=cfg.eta,
        dtype=cfg.dtype,
        delta=cfg.delta,
        nu=cfg.nu,
        headroom=1.2,
        at_rest=False,
        search=cfg.search,
        boundary=cfg.boundary,
        native=cfg.native,
    )


def front(fr: dict) -> float:
    """The surge front: the largest x of a fluid particle."""
    return float(np.max(fr["x"][fr["kind"] == 0, 0]))


def front_error(T: np.ndarray, Z: np.ndarray, ref: dict) -> dict:
    """|Z_SPH - Z_ref| at the reference times inside the run (Z_SPH interpolated in T)."""
    inside = ref["T"] <= T[-1] + 1e-9
    dz = np.abs(np.interp(ref["T"][inside], T, Z) - ref["Z"][inside])
    bias = np.interp(ref["T"][inside], T, Z) - ref["Z"][inside]
    return {
        "points": int(inside.sum()),
        "mean_abs": float(dz.mean()) if dz.size else None,
        "max_abs": float(dz.max()) if dz.size else None,
        "mean_signed": float(bias.mean()) if dz.size else None,
    }


def run(cfg: DamBreak = DamBreak(), *, out=None, progress=None) -> dict:
    """Run the dam break; the front against time and its error against each experiment.
    With ``out``, write the frames there (``dam_break_n{n}.h5`` + XDMF)."""
    t0 = time.perf_counter()
    scene, p, params, search = build(cfg)
    t_end = cfg.t_end_T * cfg.time_scale
    res = integrate.run(
        scene,
        p,
        params,
        t_end=t_end,
        search=search,
        progress=progress,
        frame_dt=t_end / (cfg.frames - 1),
    )
    T = np.array([fr["t"] for fr in res.frames]) / cfg.time_scale
    Z = np.array([front(fr) for fr in res.frames]) / cfg.a
    summary = {
        "n": cfg.n,
        "n_particles": p.n,
        "n_fluid": int(np.sum(np.asarray(p.kind) == FLUID)),  # without wall particles
        **res.speed(p.n),
        "a": cfg.a,
        "T": T.tolist(),
        "Z": Z.tolist(),
        "front_error": {k: front_error(T, Z, read_reference(k)) for k in REFERENCES},
        "config": dataclasses.asdict(cfg),
        "total_s": time.perf_counter() - t0,
    }
    if out is not None:
        name = f"dam_break_n{cfg.n}"
        summary["files"] = {"hdf5": str(io.write_frames(out, name, res.frames, meta=summary))}
    return summary | {"final": res.frames[-1]}


def error_table(runs: list[dict]) -> str:
    """Markdown: per resolution, the mean (max) |Z_SPH - Z_ref| against each experiment."""
    head = "| particles across a | N | " + " | ".join(REFERENCES) + " | s/step | leaked |"
    lines = [head, "|" + "---|" * (len(REFERENCES) + 4)]
    for r in runs:
        cells = []
        for k in REFERENCES:
            e = r["front_error"][k]
            cells.append(
                "-" if e["mean_abs"] is None else f"{e['mean_abs']:.3f} ({e['max_abs']:.3f})"
            )
        lines.append(
            f"| {r['n']} | {r['n_fluid']} | " + " | ".join(cells)
            + f" | {r['s_per_step'] * 1e3:.2f} ms | {r['leaked']} |"
        )  # fmt: skip
    return "\n".join(lines)


def study(cfg: DamBreak, ns: tuple[int, ...], *, out=None, progress=None) -> dict:
    """The dam break at each resolution in ``ns`` (particles across a): the runs, the error
    table, and with ``out`` the frames, ``dam_break.png`` and ``dam_break.md``."""
    runs = []
    for n in ns:
        if progress is not None and hasattr(progress, "label"):
            progress.label = f"dam-break n={n}"
        runs.append(run(dataclasses.replace(cfg, n=n), out=out, progress=progress))
    table = error_table(runs)
    res = {"runs": runs, "table": table}
    if out is not None:
        refs = {k: read_reference(k) for k in REFERENCES}
        fig = plot.dam_break_figure(out, runs, refs, t_max=cfg.t_end_T)
        md = Path(out) / "dam_break.md"
        md.write_text(
            "Dam break, surge front against experiment: mean (max) |Z_SPH - Z_exp| at the "
            f"experiments' times up to T = {cfg.t_end_T:g}\n\n" + table + "\n"
        )
        res["files"] = {"figure": str(fig), "table": str(md)}
    return res
