#!/usr/bin/env bash
# The whole test suite: the C++ tests under ctest, then the Python tests.
set -euo pipefail
cd "$(dirname "$0")/.."
ctest --test-dir build/py --output-on-failure -j2
.venv/bin/python -m pytest -q "$@"
