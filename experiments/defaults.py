"""The shock tube's presets as a user meets them, in one run: L1 and steady wall time.

    python experiments/defaults.py [--out results/experiments] [--repeat 3]
    python experiments/defaults.py --out experiments/results   # the tracked results

Runs the book's 400-particle Liu & Liu case with ``jsph shock-tube`` (the default), ``--book``
and ``--preset adaptive`` on the backend each picks by itself (``auto``), and each again on
XLA's path (``--backend xla``), so that the default's cost is compared with the previous
default's (the adaptive preset on XLA's path) on the same machine in the same sitting.
Steady wall time: compile and the first call of each compiled chunk excluded (as in
``jsph bench``), the best of ``--repeat`` runs.  Writes ``defaults.{csv,md}``.
"""

from __future__ import annotations

import argparse
import csv
import platform
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

from jsph.scenes import shock_tube as st  # noqa: E402

RUNS = [  # (label, the command line a user types, configuration)
    ("default", "jsph shock-tube", st.DEFAULT),
    ("default, XLA", "jsph shock-tube --backend xla", st.DEFAULT.replace(native=False)),
    ("book", "jsph shock-tube --book", st.BOOK),
    ("book, XLA", "jsph shock-tube --book --backend xla", st.BOOK.replace(native=False)),
    ("adaptive", "jsph shock-tube --preset adaptive", st.ADAPTIVE),
    (
        "adaptive, XLA (the previous default)",
        "jsph shock-tube --preset adaptive --backend xla",
        st.ADAPTIVE.replace(native=False),
    ),
]
KEYS = ["preset", "command", "backend", "l1_rho", "l1_v", "l1_p", "l1_e", "steps", "wall_s"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/experiments")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each; the fastest counts")
    args = ap.parse_args()
    rows = []
    for label, command, cfg in RUNS:
        runs = [st.run(cfg, warmup=True) for _ in range(args.repeat)]
        r = min(runs, key=lambda r: r["wall_s"])
        assert all(x["l1"] == r["l1"] for x in runs)  # the same answer every time
        rows.append(
            {"preset": label, "command": command, "backend": r["backend"], "steps": r["steps"],
             "wall_s": f"{r['wall_s']:.4g}", **{f"l1_{k}": f"{v:.4g}" for k, v in r["l1"].items()}}
        )  # fmt: skip
        print(rows[-1], flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "defaults.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=KEYS)
        w.writeheader()
        w.writerows(rows)
    lines = [
        f"Steady wall time, best of {args.repeat}, {platform.processor() or platform.machine()}",
        "",
        "| " + " | ".join(KEYS) + " |",
        "|" + "---|" * len(KEYS),
    ]
    lines += ["| " + " | ".join(str(r[k]) for k in KEYS) + " |" for r in rows]
    (out / "defaults.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
