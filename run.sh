#!/usr/bin/env bash
# jsph's one-stop entry point: sets up .venv on first use (or when pyproject.toml changes),
# then runs what you ask for.
#   ./run.sh shock-tube [jsph options]   the main job: 1D shock tube, figure + error table
#   ./run.sh test [--slow] [pytest args] the test suite (--slow adds the long physics runs)
#   ./run.sh jsph ARGS...                any other jsph command
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
stamp=.venv/.jsph-installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
    .venv/bin/python -m pip install -q --upgrade pip
    .venv/bin/python -m pip install -q -e ".[test]"
    touch "$stamp"
fi
cmd=${1:-shock-tube}
shift || true
case "$cmd" in
    # two workers (pytest-xdist), a test file per worker: compiling is single-threaded, so
    # two files at once keep both cores busy (JSPH_TEST_WORKERS=0 runs in this process);
    # the files go out longest first (tests/conftest.py), not by their number of tests
    test) exec .venv/bin/python -m pytest -n "${JSPH_TEST_WORKERS:-2}" --dist loadfile \
        --no-loadscope-reorder "$@" ;;
    jsph) exec .venv/bin/jsph "$@" ;;
    *) exec .venv/bin/jsph "$cmd" "$@" ;;
esac
