"""The default pipe with its default wall and gas at rest (uniform rho = p = 1 on both
sides, the default particle count and layout, nothing putting particles back) to t = 0.2:
the largest |v| of the moving gas in each frame (every 0.02), and the particles that
crossed a wall surface.  Writes ``pipe_rest_default.json`` into ``--out``.

    python experiments/pipe_rest.py --out experiments/results
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from jsph import integrate  # noqa: E402
from jsph.scenes import pipe_shock_tube as pst  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/experiments"))
    ap.add_argument("--layout", choices=pst.LAYOUTS, default="cored")
    args = ap.parse_args()
    t0 = time.perf_counter()
    cfg = pst.PipeShockTube(left=(1.0, 0.0, 1.0), right=(1.0, 0.0, 1.0), backstop=False,
                            layout=args.layout)  # fmt: skip
    scene, p, params, search = pst.build(cfg)
    res = integrate.run(scene, p, params, t_end=cfg.t_end, search=search, frame_dt=0.02)
    vmax = [
        (float(f["t"]), float(np.abs(f["v"][f["mobile"] & (f["kind"] == 0)]).max()))
        for f in res.frames
    ]
    out = {
        "boundary": cfg.boundary,
        "layout": cfg.layout,
        "n_mobile": int(np.asarray(p.mobile).sum()),
        "steps": res.steps,
        "crossed": res.crossed,
        "leaked": res.leaked,
        "vmax": max(v for _, v in vmax),
        "vmax_at_end": vmax[-1][1],
        "vmax_by_frame": vmax,
        "s_per_step": res.wall_s / max(res.steps, 1),
        "total_s": time.perf_counter() - t0,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "pipe_rest_default.json").write_text(json.dumps(out, indent=1))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
