import os
import shutil
import tempfile

# The tests compile with LLVM's optimisation off: the same XLA programs, compiled two to
# three times faster and run slower, and most tests here are compile-bound (measured back
# to back: the CI suite 25 min 34 s -> 21 min 59 s, the per-test sum -16 %).  Users' runs
# are optimised; XLA_FLAGS=--xla_backend_optimization_level=2 ./run.sh test --slow tests
# those programs.
# Likewise XLA's older loop emitters in place of its fusion emitters: the same programs
# compiled in about half the time (a 3D native-against-XLA box test 27 -> 15 s, the blast
# convergence test 41 -> 26 s, measured one after the other); the results agree to
# round-off, not bit for bit, so a test compares two programs to a tolerance, never with ==.
_TEST_FLAGS = {
    "xla_backend_optimization_level": "0",
    "xla_cpu_use_fusion_emitters": "false",
}
_flags = os.environ.get("XLA_FLAGS", "")
for _name, _value in _TEST_FLAGS.items():
    if _name not in _flags:
        _flags += f" --{_name}={_value}"
os.environ["XLA_FLAGS"] = _flags.strip()

import jax  # noqa: E402  (XLA_FLAGS is read when the backend starts, after the import)
import pytest  # noqa: E402

jax.config.update("jax_enable_x64", True)

# One disk cache of compiled executables for the whole test run, fresh at its start and
# removed at its end, shared by both workers, the CLI runs in subprocesses and the
# notebooks' kernels: a program that several tests compile (the same scene at the same
# size) is compiled once.  test_cli checks the CLI's own cache on a folder of its own.
_CACHE_VAR = "JSPH_TEST_XLA_CACHE"


def _use_shared_cache(path: str) -> None:
    from jsph import cli

    # the CLI's own cache settings, here and in its subprocesses
    os.environ.update(JSPH_CACHE="on", JSPH_CACHE_DIR=path)
    cli.enable_compilation_cache()
    # the same through JAX's environment for the notebooks' kernels, which are not the CLI
    os.environ.update(
        JAX_COMPILATION_CACHE_DIR=path,
        JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=str(
            jax.config.jax_persistent_cache_min_compile_time_secs
        ),
        JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES=str(
            jax.config.jax_persistent_cache_min_entry_size_bytes
        ),
    )


def pytest_addoption(parser):
    parser.addoption("--slow", action="store_true", help="also run tests marked slow")


def pytest_configure(config):
    # the first process (xdist's controller, or the only one) makes the folder before the
    # workers start; they inherit its name through the environment
    if _CACHE_VAR not in os.environ:
        os.environ[_CACHE_VAR] = tempfile.mkdtemp(prefix="jsph-test-xla-")
        config._jsph_cache_owner = True
    _use_shared_cache(os.environ[_CACHE_VAR])


def pytest_unconfigure(config):
    if getattr(config, "_jsph_cache_owner", False):
        shutil.rmtree(os.environ.pop(_CACHE_VAR), ignore_errors=True)


# The test files in the order the two workers take them (run.sh: --dist loadfile, whole
# files, without xdist's reordering by test count): the long ones first, so that no worker
# runs the last long file alone.  Longest first by CI's --durations of 2026-12-18; longest
# first by the sums of 2026-12-20 (native, boundaries, notebooks, calibrate, ...) measured no
# better in a fresh clone (pytest 23 min 24 s against 23 min 21 s in this order), nor did
# test_calibrate after the notebooks so as to share their compiles (21 min 47 s against
# 21 min 18 s: the notebooks then ran beside the pipe runs and took as much longer).
LONGEST_FIRST = (
    "test_notebooks.py", "test_calibrate.py", "test_boundaries.py", "test_native.py",
    "test_water.py", "test_family.py", "test_blocked.py", "test_two_phase.py", "test_blasts.py",
    "test_failures.py", "test_openings.py", "test_poiseuille.py", "test_cli.py", "test_search.py",
    "test_channel.py",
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
