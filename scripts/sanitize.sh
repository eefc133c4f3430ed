#!/usr/bin/env bash
# AddressSanitizer + UndefinedBehaviorSanitizer build of the C++ core, the C++
# tests and the extension (HANDTRACK_SANITIZE=ON), then ctest and pytest on it.
#
#   bash scripts/sanitize.sh                 # ctest + pytest -m "not slow"
#   bash scripts/sanitize.sh tests/python/test_fuzz_extension.py   # pytest args
#
# Environment: BUILD_DIR (default build/asan), PY (an interpreter with the
# requirements-dev.txt packages; default .venv/bin/python), JOBS (default 2),
# BUILD_TYPE (default RelWithDebInfo; Release with OPT=-O1 compiles ~2x faster),
# SKIP_CTEST=1 / SKIP_PYTEST=1 to run one half only, SNAPSHOT=1 to build and
# test the committed HEAD (git archive into $BUILD_DIR/src) instead of the
# working tree -- for a checkout that others are editing while this runs.
#
# The extension is not pip-installed: the Python sources are symlinked into
# $BUILD_DIR/pkg/handtrack next to the sanitized _core*.so and put first on
# PYTHONPATH, so the normal install in the venv is left alone. A sanitized
# extension inside an unsanitized interpreter needs the ASan runtime loaded
# first (LD_PRELOAD) and leak detection off (CPython keeps its arenas until
# exit). UBSan findings abort (-fno-sanitize-recover=undefined), so any report
# fails the run.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
BUILD_DIR=${BUILD_DIR:-build/asan}
mkdir -p "$BUILD_DIR" && BUILD_DIR=$(cd "$BUILD_DIR" && pwd)
PY=${PY:-.venv/bin/python}
JOBS=${JOBS:-2}
BUILD_TYPE=${BUILD_TYPE:-RelWithDebInfo}
PY=$(command -v "$PY" || echo "$PY")
PY=$(cd "$(dirname "$PY")" && pwd)/$(basename "$PY")
[ -x "$PY" ] || { echo "sanitize: no Python interpreter at $PY (set PY=...)" >&2; exit 2; }
CMAKE=$(command -v cmake || echo "$(dirname "$PY")/cmake")
if [ -n "${SNAPSHOT:-}" ]; then
  rm -rf "$BUILD_DIR/src" && mkdir -p "$BUILD_DIR/src"
  git archive HEAD | tar -x -C "$BUILD_DIR/src"
  echo "sanitize: HEAD $(git rev-parse --short HEAD) in $BUILD_DIR/src"
  ROOT="$BUILD_DIR/src"
fi
cd "$ROOT"
OPT_ARGS=()
if [ -n "${OPT:-}" ]; then OPT_ARGS=("-DCMAKE_CXX_FLAGS_RELEASE=$OPT -DNDEBUG"); fi

"$CMAKE" -S . -B "$BUILD_DIR/cmake" -G Ninja \
  -DCMAKE_BUILD_TYPE="$BUILD_TYPE" "${OPT_ARGS[@]}" \
  -DHANDTRACK_SANITIZE=ON -DHANDTRACK_BUILD_TESTS=ON -DHANDTRACK_BUILD_PYTHON=ON \
  -DPython_EXECUTABLE="$PY" \
  -Dpybind11_DIR="$("$PY" -m pybind11 --cmakedir)"
"$CMAKE" --build "$BUILD_DIR/cmake" -j "$JOBS"

export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=0:abort_on_error=1:strict_string_checks=1:detect_stack_use_after_return=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}

if [ -z "${SKIP_CTEST:-}" ]; then
  echo "sanitize: ctest ($BUILD_DIR)"
  ctest --test-dir "$BUILD_DIR/cmake" --output-on-failure -j "$JOBS"
fi

if [ -z "${SKIP_PYTEST:-}" ]; then
  PKG="$BUILD_DIR/pkg"
  rm -rf "$PKG"
  mkdir -p "$PKG/handtrack"
  for f in "$ROOT"/python/handtrack/*.py; do ln -s "$f" "$PKG/handtrack/"; done
  cp "$BUILD_DIR"/cmake/_core*.so "$PKG/handtrack/"
  LIBASAN=$(gcc -print-file-name=libasan.so)
  [ -f "$LIBASAN" ] || { echo "sanitize: libasan.so not found (gcc -print-file-name)" >&2; exit 2; }
  echo "sanitize: pytest with $LIBASAN preloaded, handtrack from $PKG"
  # Check the sanitized module is the one imported before running anything.
  LD_PRELOAD="$LIBASAN" PYTHONPATH="$PKG" "$PY" -c \
    "import handtrack._core as c, sys; assert '$PKG' in c.__file__, c.__file__; print(c.__file__)"
  if [ $# -eq 0 ]; then set -- -m "not slow"; fi
  LD_PRELOAD="$LIBASAN" PYTHONPATH="$PKG" "$PY" -m pytest -q -p no:cacheprovider "$@"
fi
echo "sanitize: clean"
