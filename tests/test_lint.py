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
