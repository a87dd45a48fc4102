"""Render the documentation's measured tables from the files the experiments wrote.

    python experiments/make_docs.py           # write docs/*.md and README.md's tables
    python experiments/make_docs.py --check   # exit 1 if any of them differs from the disk

Each ``docs/src/NAME.md`` is a template: Markdown prose plus directives, each an HTML
comment that starts a line (it may span lines), replaced by what it renders in
``docs/NAME.md``.  ``README.md`` is written by hand except its regions between
``<!-- begin DIRECTIVE ... -->`` and ``<!-- end DIRECTIVE -->``, which are regenerated in
place.  The directives (paths relative to the repository root; options ``key=value``,
quoted with shell rules when they hold spaces; lists separated by ``;``, or by ``,`` when
there is no ``;``):

``<!-- table PATH.csv [PATH2.csv ...] columns=key:Label;... where=key=a|b;key!=c ... -->``
    a CSV as a Markdown table: ``columns`` picks and labels the columns (all by default),
    ``where`` keeps the rows whose values match (``=`` one of, ``!=`` none of), ``order=KEY``
    sorts the rows by the order of KEY's values in ``where``, ``rename=KEY:old=>new|...``
    replaces values, ``prepend=cell|cell|...`` adds a literal row first (repeatable),
    ``format=SPEC`` or ``format=key=SPEC;...`` formats numbers (default ``.3g``), and
    ``rate=KEY:Label`` adds the observed order of KEY between consecutive rows against
    ``n`` (``rate_group=KEY``: only between rows with the same KEY).
``<!-- pivot PATH.csv ... rows=key;key cols=key cell="{l1_rho:.2g} / {l1_v:.2g}" -->``
    one row per distinct ``rows`` values, one column per ``cols`` value, each cell
    ``cell`` formatted with the row's fields (``missing=`` text where a field it needs is
    empty, ``-`` where no row matches); ``where``, ``rename``, ``labels=key:Label;...``.
``<!-- json PATH.json [PATH2.json ...] keys=a.b:Label;c+d:Label headers=h;h1;h2 -->``
    a key: value table, one value column per file (per file and prefix with
    ``prefixes=p;q``: the keys looked up under ``p.`` and ``q.``); dotted keys go into
    objects and lists (``0.x``, ``-1.x``), ``a+b`` joins several values in one cell;
    ``format`` as above.
``<!-- include PATH.md -->``
    a table an experiment script wrote, verbatim (a ``# title`` line becomes bold text).
``<!-- pyconst PATH.py NAME columns=Label;... -->``
    a module-level literal tuple of rows (e.g. ``PEERS`` in jsph/bench.py), read with
    ``ast``, never imported.

Every rendered table gets a caption: the date of the last commit that touched its source
(``git log -1 --format=%cs -- PATH``; today for a source with uncommitted changes) and the
command that regenerates it (``COMMANDS``).  Where git has no full history (a shallow
clone, no git), ``--check`` ignores the dates.  Relative links in the rendered files must
point at files that exist.  Standard library only; no jax.
"""

from __future__ import annotations

import argparse
import ast
import csv
import datetime
import json
import math
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / "docs" / "src"
OUT = ROOT / "docs"
REGION_FILES = ("README.md",)  # hand-written files with regenerated regions
SCRIPT = "python experiments/make_docs.py"

_BENCH = "jsph bench --out experiments/results/bench --parts"
_PIPE = "jsph pipe-shock-tube --boundary ghost --layout fcc --backend xla --json"
_BENCH_PIPE = "bench_pipe.py --chunks 3 --boundary"


def _script(args: str) -> str:
    """An experiment script's command line, writing to the tracked results (its default
    ``--out`` is the ignored ``results/experiments``)."""
    return f"python experiments/{args} --out experiments/results"


# every source a table may cite -> the command that writes it (run from the repository root)
COMMANDS = {
    "experiments/results/ablation_shock_tube.md": _script("ablation_shock_tube.py"),
    "experiments/results/defaults.csv": _script("defaults.py"),
    "experiments/results/search.csv": _script("search.py"),
    "experiments/results/bench/accuracy.csv": f"{_BENCH} accuracy",
    "experiments/results/bench/accuracy.md": f"{_BENCH} accuracy",
    "experiments/results/bench/scaling.csv": f"{_BENCH} scaling",
    "experiments/results/bench/scaling.md": f"{_BENCH} scaling",
    "experiments/results/bench/bench.json": f"{_BENCH} first,throughput",
    "experiments/results/backends.csv": _script("backends.py"),
    "experiments/results/bench_1d.csv": _script("bench_1d.py"),
    "experiments/results/bench_1d.md": _script("bench_1d.py"),
    "experiments/results/bench_pipe_ghost.json": _script(f"{_BENCH_PIPE} ghost"),
    "experiments/results/bench_pipe_ghost.md": _script(f"{_BENCH_PIPE} ghost"),
    "experiments/results/bench_pipe_ghost_native.json": _script(f"{_BENCH_PIPE} ghost --native"),
    "experiments/results/bench_pipe_ghost_native.md": _script(f"{_BENCH_PIPE} ghost --native"),
    "experiments/results/bench_pipe_lj_dynamic.json": _script(
        f"{_BENCH_PIPE} lj+dynamic --dtype float32"
    ),
    "experiments/results/bench_pipe_lj_dynamic.md": _script(
        f"{_BENCH_PIPE} lj+dynamic --dtype float32"
    ),
    "experiments/results/bench_pipe_lj_dynamic_native.json": _script(
        f"{_BENCH_PIPE} lj+dynamic --dtype float32 --native"
    ),
    "experiments/results/bench_pipe_lj_dynamic_native.md": _script(
        f"{_BENCH_PIPE} lj+dynamic --dtype float32 --native"
    ),
    "experiments/results/blasts.csv": _script("blasts.py"),
    "experiments/results/blasts.md": _script("blasts.py"),
    "experiments/results/calibration/calibration_history.json": (
        "jsph calibrate --preset adaptive --out experiments/results/calibration"
    ),
    "experiments/results/calibration_memory.csv": _script("calibration_memory.py"),
    "experiments/results/calibration_memory.md": _script("calibration_memory.py"),
    "experiments/results/gradient_check.md": _script("gradient_check.py"),
    "experiments/results/gradient_check_fits.md": _script("gradient_check.py"),
    "experiments/results/family_heldout.md": _script("family.py"),
    "experiments/results/sensor_training.json": _script("sensor.py"),
    "experiments/results/hard_cases.csv": _script(
        "hard_cases.py --only toro1 toro2 toro3 toro4 toro5 noh"
    ),
    "experiments/results/hard_cases.md": _script(
        "hard_cases.py --only toro1 toro2 toro3 toro4 toro5 noh"
    ),
    "experiments/results/hard_cases_leblanc.csv": _script(
        "hard_cases.py --only leblanc --schemes default default+own-energy"
        " --name hard_cases_leblanc"
    ),
    "experiments/results/hard_cases_leblanc.md": _script(
        "hard_cases.py --only leblanc --schemes default default+own-energy"
        " --name hard_cases_leblanc"
    ),
    "experiments/results/pair_once.csv": _script("pair_once.py"),
    "experiments/results/pair_once.md": _script("pair_once.py"),
    "experiments/results/pipe_ghost_default.json": (
        f"{_PIPE} | tail -n 1 > experiments/results/pipe_ghost_default.json"
    ),
    "experiments/results/pipe_ghost_default_native.json": (
        f"{_PIPE.replace('xla', 'native')} | tail -n 1 > "
        "experiments/results/pipe_ghost_default_native.json"
    ),
    "experiments/results/pipe_adami_default_native.json": (
        "jsph pipe-shock-tube --boundary adami --backstop off --json | tail -n 1 > "
        "experiments/results/pipe_adami_default_native.json"
    ),
    "experiments/results/pipe_ghost_scale0.2.json": (
        f"{_PIPE} --scale 0.2 | tail -n 1 > experiments/results/pipe_ghost_scale0.2.json"
    ),
    "experiments/results/sharding.csv": _script("sharding.py"),
    "experiments/results/sharding.md": _script("sharding.py"),
    "experiments/results/two_phase.csv": _script("two_phase.py"),
    "experiments/results/two_phase.md": _script("two_phase.py"),
    "experiments/results/walls_1d.md": _script("walls_1d.py"),
    "experiments/results/open_ends.md": _script("open_ends.py"),
    "experiments/results/kelvin_helmholtz.md": _script("kelvin_helmholtz.py"),
    "experiments/results/poiseuille.md": _script("poiseuille.py"),
    "experiments/results/pipe_flow.md": _script("pipe_flow.py"),
    "experiments/results/walls_pipe.md": _script("walls_pipe.py"),
    "experiments/results/walls_pipe_default.md": _script(
        "walls_pipe.py --scale 1 --shock-only --with-1d --name walls_pipe_default"
        " --walls ghost dynamic adami lj+dynamic lj lj@2.02"
    ),
    "experiments/results/wall_strength.json": _script("wall_strength.py"),
    "experiments/results/wall_strength.md": _script("wall_strength.py"),
    "experiments/results/water.csv": _script("water.py"),
    "experiments/results/water.md": _script("water.py"),
}

DIRECTIVES = ("table", "pivot", "json", "include", "pyconst")
_NAMES = "|".join(DIRECTIVES)
TEMPLATE_RE = re.compile(rf"^<!--\s*({_NAMES})\b(.*?)-->[ \t]*$", re.M | re.S)
REGION_RE = re.compile(
    rf"^(<!--\s*begin\s+({_NAMES})\b(.*?)-->)[ \t]*\n.*?^(<!--\s*end\s+\2\s*-->)", re.M | re.S
)
DATE_RE = re.compile(r"Measured \d{4}-\d{2}-\d{2}")
LINK_RE = re.compile(r"\]\(([^)\s]+)\)")


class DocError(Exception):
    """A template or a source that cannot be rendered; the message names it."""


# --- git dates ----------------------------------------------------------------------------


class Dates:
    """The date of the last commit that touched each path (one ``git log`` for all)."""

    def __init__(self) -> None:
        self.reliable = False
        self._dates: dict[str, str] = {}
        self._dirty: set[str] = set()
        self._today = datetime.date.today().isoformat()
        try:
            shallow = _git("rev-parse", "--is-shallow-repository").strip()
            log = _git("log", "--format=@%cs", "--name-only", "--no-renames")
            status = _git("status", "--porcelain", "--untracked-files=all", "--no-renames")
        except (OSError, subprocess.CalledProcessError):
            return
        self.reliable = shallow == "false"
        date = None
        for line in log.splitlines():
            if line.startswith("@"):
                date = line[1:]
            elif line and date:
                self._dates.setdefault(line, date)
        for line in status.splitlines():
            self._dirty.add(line[3:].strip().strip('"'))

    def __call__(self, path: str) -> str:
        if path in self._dirty or path not in self._dates:
            return self._today  # measured now, not yet committed
        return self._dates[path]


def _git(*args: str) -> str:
    return subprocess.run(
        ["git", *args], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout


# --- parsing ------------------------------------------------------------------------------


def parse_args(text: str) -> tuple[list[str], dict[str, list[str]]]:
    """The paths (leading words) and the ``key=value`` options (a list per key)."""
    try:
        words = shlex.split(text.replace("\n", " "))
    except ValueError as err:
        raise DocError(f"cannot split the options ({err}): {text.strip()!r}") from None
    paths, opts = [], {}
    for w in words:
        key, eq, value = w.partition("=")
        if eq and re.fullmatch(r"[a-z_]+", key):
            opts.setdefault(key, []).append(value)
        elif opts:
            raise DocError(f"a path after the options: {w!r} in {text.strip()!r}")
        else:
            paths.append(w)
    return paths, opts


def items(value: str) -> list[str]:
    return [s.strip() for s in value.split(";" if ";" in value else ",") if s.strip()]


def labelled(value: str) -> list[tuple[str, str]]:
    """``key:Label;key2`` as [(key, Label), (key2, key2)]."""
    out = []
    for item in items(value):
        key, _, label = item.partition(":")
        out.append((key.strip(), label.strip() or key.strip()))
    return out


def one(opts: dict, key: str, default=None):
    values = opts.get(key)
    if not values:
        return default
    if len(values) > 1:
        raise DocError(f"option {key}= given twice")
    return values[0]


def number(s):
    """A CSV cell as an int or float where it is one, else the string (None if empty)."""
    if s is None or s == "":
        return None
    if not isinstance(s, str):
        return s
    try:
        return int(s)
    except ValueError:
        pass
    try:
        return float(s)
    except ValueError:
        return s


def formats(opts: dict) -> tuple[str, dict[str, str]]:
    """The default number format and the per-key ones of ``format=``."""
    default, per = ".3g", {}
    for value in opts.get("format", []):
        for item in items(value):
            key, eq, spec = item.partition("=")
            if eq:
                per[key.strip()] = spec.strip()
            else:
                default = item
    return default, per


def show(value, spec: str) -> str:
    if value is None or value == "":
        return ""
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if spec == ".3g" and 1000 <= abs(value) < 1e5:  # 2963.4 as 2963, not 2.96e+03
            return f"{value:.0f}"
        return format(value, spec)
    if isinstance(value, list):
        return ", ".join(show(v, spec) for v in value)
    return str(value)


def cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(cell(h) for h in header) + " |"]
    lines.append("|" + "---|" * len(header))
    for r in rows:
        lines.append("| " + " | ".join(cell(c) for c in r) + " |")
    return "\n".join(lines)


# --- sources ------------------------------------------------------------------------------


def source(path: str) -> Path:
    if path not in COMMANDS and not path.endswith(".py"):
        raise DocError(f"no command is known to write {path}: add it to COMMANDS in {SCRIPT}")
    p = ROOT / path
    if not p.is_file():
        raise DocError(f"{path} does not exist")
    return p


def read_csv(paths: list[str]) -> list[dict]:
    rows: list[dict] = []
    for path in paths:
        with open(source(path), newline="") as f:
            rows += [{k: number(v) for k, v in r.items()} for r in csv.DictReader(f)]
    return rows


def filters(opts: dict) -> list[tuple[str, bool, list[str]]]:
    out = []
    for value in opts.get("where", []):
        for cond in value.split(";"):
            m = re.fullmatch(r"\s*([A-Za-z0-9_]+)\s*(!?=)(.*)", cond)
            if not m:
                raise DocError(f"where= needs key=a|b or key!=a|b, got {cond!r}")
            out.append((m[1], m[2] == "=", [v.strip() for v in m[3].split("|")]))
    return out


def keep(rows: list[dict], opts: dict) -> list[dict]:
    conds = filters(opts)

    def ok(r: dict) -> bool:
        for key, positive, values in conds:
            if key not in r:
                raise DocError(f"where= names {key!r}, not a column ({', '.join(r)})")
            v = r[key]
            text = "" if v is None else (str(v) if not isinstance(v, float) else repr(v))
            match = text in values or any(number(x) == v for x in values if x)
            if match != positive:
                return False
        return True

    out = [r for r in rows if ok(r)]
    if not out:
        raise DocError(f"no row matches where={opts.get('where')}")
    order = one(opts, "order")
    if order:
        values = next((vals for k, pos, vals in conds if k == order and pos), None)
        if values is None:
            raise DocError(f"order={order} needs where={order}=a|b|...")
        out.sort(key=lambda r: values.index(str(r[order])))
    return out


def renames(opts: dict) -> dict[str, dict[str, str]]:
    out: dict[str, dict[str, str]] = {}
    for value in opts.get("rename", []):
        key, _, pairs = value.partition(":")
        for pair in pairs.split("|"):
            old, arrow, new = pair.partition("=>")
            if not arrow:
                raise DocError(f"rename= needs KEY:old=>new|..., got {value!r}")
            out.setdefault(key.strip(), {})[old.strip()] = new.strip()
    return out


def renamed(rows: list[dict], opts: dict) -> list[dict]:
    table = renames(opts)
    out = []
    for r in rows:
        r = dict(r)
        for key, pairs in table.items():
            if str(r.get(key)) in pairs:
                r[key] = pairs[str(r[key])]
        out.append(r)
    return out


# --- the directives -----------------------------------------------------------------------


def render_table(paths: list[str], opts: dict) -> str:
    rows = renamed(keep(read_csv(paths), opts), opts)
    cols = labelled(one(opts, "columns")) if "columns" in opts else [(k, k) for k in rows[0]]
    for key, _ in cols:
        if key not in rows[0]:
            raise DocError(f"columns= names {key!r}, not a column of {', '.join(paths)}")
    default, per = formats(opts)
    body = [[show(r[k], per.get(k, default)) for k, _ in cols] for r in rows]
    header = [label for _, label in cols]
    rate = one(opts, "rate")
    if rate:
        key, _, label = rate.partition(":")
        group = one(opts, "rate_group")
        header.append(label or f"order ({key})")
        prev = None
        for r, line in zip(rows, body, strict=True):
            text = ""
            if prev is not None and (group is None or prev[group] == r[group]):
                try:
                    text = f"{math.log(prev[key] / r[key]) / math.log(r['n'] / prev['n']):.2f}"
                except (TypeError, ValueError, ZeroDivisionError, KeyError):
                    text = ""
            line.append(text)
            prev = r
    for extra in reversed(opts.get("prepend", [])):
        cells = [c.strip() for c in extra.split("|")]
        if len(cells) != len(header):
            raise DocError(f"prepend= has {len(cells)} cells, the table {len(header)}")
        body.insert(0, cells)
    return markdown_table(header, body)


def render_pivot(paths: list[str], opts: dict) -> str:
    rows = renamed(keep(read_csv(paths), opts), opts)
    row_keys = items(one(opts, "rows", ""))
    col_key = one(opts, "cols")
    fmt = one(opts, "cell")
    if not row_keys or not col_key or not fmt:
        raise DocError("pivot needs rows=, cols= and cell=")
    missing = one(opts, "missing", "")
    labels = dict(labelled(one(opts, "labels", ""))) if "labels" in opts else {}
    cols: list = []
    table: dict[tuple, dict] = {}
    for r in rows:
        if r[col_key] not in cols:
            cols.append(r[col_key])
        table.setdefault(tuple(r[k] for k in row_keys), {})[r[col_key]] = r
    body = []
    for key, by_col in table.items():
        line = [show(v, ".3g") for v in key]
        for c in cols:
            r = by_col.get(c)
            if r is None:
                line.append("-")
                continue
            try:
                line.append(fmt.format_map(r))
            except (TypeError, ValueError):  # a field it needs is empty
                line.append(missing.format_map(r))
            except KeyError as err:
                raise DocError(f"cell= names {err}, not a column of {', '.join(paths)}") from None
        body.append(line)
    header = [labels.get(k, k) for k in row_keys] + [str(c) for c in cols]
    return markdown_table(header, body)


def lookup(data, key: str, path: str):
    value = data
    for part in key.split("."):
        try:
            value = value[int(part)] if isinstance(value, list) else value[part]
        except (KeyError, IndexError, ValueError, TypeError):
            raise DocError(f"{path} has no {key!r}") from None
    return value


def render_json(paths: list[str], opts: dict) -> str:
    data = [json.loads(source(p).read_text()) for p in paths]
    keys = labelled(one(opts, "keys", ""))
    if not keys:
        raise DocError("json needs keys=")
    default, per = formats(opts)
    prefixes = items(one(opts, "prefixes", "")) or [""]
    columns = [(d, p, pre) for d, p in zip(data, paths, strict=True) for pre in prefixes]
    names = [Path(p).name + (f" {pre}" if pre else "") for _, p, pre in columns]
    headers = items(one(opts, "headers", "")) or ["quantity", *names]
    if len(headers) != len(columns) + 1:
        raise DocError(f"headers= needs {len(columns) + 1} names")
    body = []
    for key, label in keys:
        line = [label]
        for d, p, pre in columns:
            parts = [lookup(d, f"{pre}.{k}" if pre else k, p) for k in key.split("+")]
            line.append(", ".join(show(v, per.get(key, default)) for v in parts))
        body.append(line)
    return markdown_table(headers, body)


def render_include(paths: list[str], opts: dict) -> str:
    out = []
    for path in paths:
        for line in source(path).read_text().rstrip("\n").splitlines():
            m = re.match(r"#+\s+(.*)", line)
            out.append(f"**{m[1]}**" if m else line)
    return "\n".join(out)


def render_pyconst(paths: list[str], opts: dict) -> str:
    if len(paths) != 2:
        raise DocError("pyconst needs PATH.py NAME")
    path, name = paths
    tree = ast.parse(source(path).read_text())
    for node in tree.body:
        targets = node.targets if isinstance(node, ast.Assign) else []
        if any(isinstance(t, ast.Name) and t.id == name for t in targets):
            rows = ast.literal_eval(node.value)
            break
    else:
        raise DocError(f"{path} has no module-level {name} = ...")
    header = items(one(opts, "columns", "")) or [str(i) for i in range(len(rows[0]))]
    default, _ = formats(opts)
    return markdown_table(header, [[show(v, default) for v in r] for r in rows])


RENDER = {
    "table": render_table,
    "pivot": render_pivot,
    "json": render_json,
    "include": render_include,
    "pyconst": render_pyconst,
}


def caption(name: str, paths: list[str], dates: Dates, where: Path) -> str:
    def link(path: str) -> str:
        rel = os.path.relpath(ROOT / path, where.parent).replace(os.sep, "/")
        return f"[{Path(path).name}]({rel})"

    if name == "pyconst":
        return f"_From `{paths[1]}` in {link(paths[0])}._"
    lines = []
    for path in paths:
        lines.append(
            f"_Measured {dates(path)} ({link(path)}); regenerate with: `{COMMANDS[path]}`_"
        )
    return "\n\n".join(lines)


def render(name: str, args: str, dates: Dates, where: Path) -> str:
    paths, opts = parse_args(args)
    if not paths:
        raise DocError(f"{name} needs a path")
    return RENDER[name](paths, opts) + "\n\n" + caption(name, paths, dates, where)


# --- files --------------------------------------------------------------------------------


def header(src: Path) -> str:
    rel = src.relative_to(ROOT).as_posix()
    return f"<!-- Generated by `{SCRIPT}` from {rel}: do not edit by hand. -->\n\n"


def render_template(src: Path, dest: Path, dates: Dates) -> str:
    text = src.read_text()

    def sub(m: re.Match) -> str:
        return render(m[1], m[2], dates, dest)

    return header(src) + TEMPLATE_RE.sub(sub, text)


def render_regions(path: Path, dates: Dates) -> str:
    text = path.read_text()

    def sub(m: re.Match) -> str:
        return f"{m[1]}\n{render(m[2], m[3], dates, path)}\n{m[4]}"

    return REGION_RE.sub(sub, text)


def broken_links(path: Path, text: str, rendered) -> list[str]:
    text = re.sub(r"```.*?```", "", text, flags=re.S)
    bad = []
    for target in LINK_RE.findall(text):
        if re.match(r"[a-z]+:", target) or target.startswith("#"):
            continue
        dest = Path(os.path.normpath(path.parent / target.split("#")[0]))
        if not dest.exists() and dest not in rendered:
            bad.append(f"{path.relative_to(ROOT)}: broken link {target}")
    return bad


def build() -> tuple[dict[Path, str], list[str], bool]:
    """Every rendered file's text, the problems found (errors, broken links), and whether
    the git dates can be trusted."""
    dates = Dates()
    out: dict[Path, str] = {}
    problems: list[str] = []
    for src in sorted(SRC.glob("*.md")):
        dest = OUT / src.name
        try:
            out[dest] = render_template(src, dest, dates)
        except DocError as err:
            problems.append(f"{src.relative_to(ROOT)}: {err}")
    for name in REGION_FILES:
        path = ROOT / name
        try:
            out[path] = render_regions(path, dates)
        except DocError as err:
            problems.append(f"{name}: {err}")
    for path, text in out.items():
        problems += broken_links(path, text, out)
    for page in sorted(OUT.glob("*.md")):  # generated pages whose template is gone
        if page not in out and page.read_text().startswith("<!-- Generated by"):
            gone = f"docs/src/{page.name} is gone"
            problems.append(f"{page.relative_to(ROOT)}: generated, but {gone}")
    return out, problems, dates.reliable


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if a file is out of date")
    args = ap.parse_args(argv)
    out, problems, dates_reliable = build()
    for p in problems:
        print(p, file=sys.stderr)
    if problems:
        return 1
    stale = []
    for path, text in out.items():
        old = path.read_text() if path.exists() else None
        if old == text:
            continue
        if args.check and old is not None and not dates_reliable:
            if DATE_RE.sub("Measured DATE", old) == DATE_RE.sub("Measured DATE", text):
                continue  # only the dates differ, and git cannot tell them here
        stale.append(path)
        if not args.check:
            path.write_text(text)
    rel = ", ".join(str(p.relative_to(ROOT)) for p in stale)
    if args.check:
        if stale:
            print(f"out of date: {rel}; run {SCRIPT}", file=sys.stderr)
            return 1
        return 0
    print(f"wrote {rel}" if stale else "all up to date")
    return 0


if __name__ == "__main__":
    sys.exit(main())
