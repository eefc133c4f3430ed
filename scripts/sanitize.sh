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
# SKIP_CTEST=1 / SKIP_PYTEST=1 to run one half only, SNAPSHOT=1 (or a commit)
# to build and test the committed HEAD (git archive into $BUILD_DIR/src, kept
# while the commit is the same) instead of the working tree -- for a checkout
# that others are editing while this runs.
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
  REV=$(git rev-parse "$([ "$SNAPSHOT" = 1 ] && echo HEAD || echo "$SNAPSHOT")")
  if [ "$(cat "$BUILD_DIR/src/.snapshot" 2>/dev/null)" != "$REV" ]; then
    rm -rf "$BUILD_DIR/src" && mkdir -p "$BUILD_DIR/src"
    git archive "$REV" | tar -x -C "$BUILD_DIR/src"
    echo "$REV" > "$BUILD_DIR/src/.snapshot"
  fi
  echo "sanitize: commit ${REV:0:7} in $BUILD_DIR/src"
  # The tests find ../shared/data beside the checkout: give the snapshot one too.
  [ -d "$ROOT/../shared" ] && ln -sfn "$(cd "$ROOT/../shared" && pwd)" "$BUILD_DIR/shared"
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
  # libstdc++ too: python does not link it, and without it loaded at start-up
  # ASan cannot resolve the real __cxa_throw ("CHECK failed ... real___cxa_throw")
  # and aborts at the first C++ exception.
  PRELOAD="$LIBASAN:$(gcc -print-file-name=libstdc++.so)"
  # pytest captures fd 2, and an aborting report would be lost with it.
  LOGS="$BUILD_DIR/sanitizer-logs"
  rm -rf "$LOGS" && mkdir -p "$LOGS"
  export ASAN_OPTIONS="$ASAN_OPTIONS:log_path=$LOGS/asan"
  export UBSAN_OPTIONS="$UBSAN_OPTIONS:log_path=$LOGS/ubsan"
  echo "sanitize: pytest with $PRELOAD preloaded, handtrack from $PKG"
  # Check the sanitized module is the one imported before running anything.
  LD_PRELOAD="$PRELOAD" PYTHONPATH="$PKG" "$PY" -c \
    "import handtrack._core as c, sys; assert '$PKG' in c.__file__, c.__file__; print(c.__file__)"
  if [ $# -eq 0 ]; then set -- -m "not slow"; fi
  status=0
  LD_PRELOAD="$PRELOAD" PYTHONPATH="$PKG" "$PY" -m pytest -q -p no:cacheprovider "$@" || status=$?
  if compgen -G "$LOGS/*" > /dev/null; then
    echo "sanitize: sanitizer reports:" >&2
    cat "$LOGS"/* >&2
    status=${status/#0/1}
  fi
  [ "$status" -eq 0 ] || exit "$status"
fi
echo "sanitize: clean"
