import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.skipif(
    shutil.which("ruff") is None and not (Path(sys.executable).parent / "ruff").exists(),
    reason="ruff not installed",
)
def test_ruff_clean():
    ruff = shutil.which("ruff") or str(Path(sys.executable).parent / "ruff")
    r = subprocess.run(
        [ruff, "check", "jsph", "tests", "experiments"], cwd=ROOT, capture_output=True, text=True
    )
    assert r.returncode == 0, r.stdout + r.stderr


def test_docs_are_rendered_from_their_sources():
    """docs/*.md and README.md's tables are what experiments/make_docs.py renders from
    docs/src/ and the results files: a changed result or template was regenerated, and
    every relative link in them points at a file that exists."""
    r = subprocess.run([sys.executable, "experiments/make_docs.py", "--check"], cwd=ROOT,
                       capture_output=True, text=True)  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr


def test_readme_is_a_guide():
    """The README stays short and user-facing: no work-log references."""
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 250
    for word in ("session", "issue #", "shared/validation"):
        assert word not in text.lower(), word


def _jsph_imports() -> dict[str, set[str]]:
    """Each jsph module's jsph imports, those inside functions included (parsed, not run)."""
    import ast

    files = {".".join(p.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__"): p
             for p in (ROOT / "jsph").rglob("*.py")}  # fmt: skip
    graph = {}
    for name, path in files.items():
        pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.level or node.module.startswith("jsph")):
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1] if node.level else []
                target = ".".join(base + ([node.module] if node.module else []))
                for alias in node.names:
                    deps.add(f"{target}.{alias.name}" if f"{target}.{alias.name}" in files
                             else target)  # fmt: skip
        graph[name] = {d for d in deps if d in files and d != name}
    return graph


def test_no_import_circle():
    """No jsph module reaches itself through its imports (a scene imports plot, so plot
    takes what it draws from the configuration it is given and imports no scene)."""
    graph = _jsph_imports()
    assert "jsph.plot" in graph["jsph.scenes.shock_tube"]  # the parse sees the imports
    done, path = set(), []

    def visit(m):
        path.append(m)
        for d in sorted(graph[m]):
            assert d not in path, "import circle: " + " -> ".join(path[path.index(d) :] + [d])
            if d not in done:
                visit(d)
        path.pop()
        done.add(m)

    for m in sorted(graph):
        if m not in done:
            visit(m)
