import os

import jax
import pytest

# the CLI keeps compiled code in a disk cache; the tests' CLI runs compile afresh
# (test_cli checks the cache on its own folder).  A session-wide shared cache was measured
# and bought nothing: test_native + test_blocked, one core, 1016 s with it, 1020 s without.
os.environ.setdefault("JSPH_CACHE", "off")

jax.config.update("jax_enable_x64", True)


def pytest_addoption(parser):
    parser.addoption("--slow", action="store_true", help="also run tests marked slow")


# The test files that take longest with --slow, longest first (CI's --durations, summed
# per file, 2026-12-18).  Two workers take whole files (run.sh: --dist loadfile, without
# xdist's reordering by test count), so handing out the long ones first keeps one worker
# from running the last long file alone.
LONGEST_FIRST = (
    "test_notebooks.py", "test_calibrate.py", "test_boundaries.py", "test_native.py",
    "test_water.py", "test_blocked.py", "test_two_phase.py", "test_blasts.py",
    "test_failures.py", "test_cli.py", "test_search.py", "test_channel.py",
    "test_shock_tube.py", "test_bench.py", "test_paraview.py", "test_neighbours.py",
)  # fmt: skip


def _file_rank(item) -> int:
    name = item.path.name
    return LONGEST_FIRST.index(name) if name in LONGEST_FIRST else len(LONGEST_FIRST)


def pytest_collection_modifyitems(config, items):
    items.sort(key=_file_rank)  # stable: each file's own order is kept
    if config.getoption("--slow"):
        return
    skip = pytest.mark.skip(reason="slow physics run: use --slow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(autouse=True)
def _float64_again():
    """A CLI call in this process with --float32 turns x64 off: turn it back on after."""
    yield
    jax.config.update("jax_enable_x64", True)
