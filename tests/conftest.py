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


def pytest_collection_modifyitems(config, items):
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
