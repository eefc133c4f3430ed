#!/usr/bin/env bash
# Sets up handtrack on a fresh Debian machine (run as root): Debian build
# dependencies, a virtual environment in .venv, and the package built and
# installed into it together with the C++ test executable (build/py).
# Idempotent; a second run only rebuilds what changed.
set -euo pipefail
cd "$(dirname "$0")/.."

APT_PACKAGES=(g++ cmake ninja-build pkg-config libeigen3-dev libflann-dev liblz4-dev
              libopencv-dev libgtest-dev clang-format)
missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ! python3 -c "import venv, ensurepip" 2>/dev/null; then missing+=(python3-venv python3-dev); fi
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing Debian packages: ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv"
  python3 -m venv .venv
fi
PY=.venv/bin/python

# Python dependencies (runtime, test and build), reinstalled only when the
# requirements change.
stamp=.venv/.handtrack-deps
want=$(sha1sum requirements-dev.txt pyproject.toml | sha1sum | cut -c1-40)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "setup: installing Python dependencies"
  $PY -m pip install -q --upgrade pip
  $PY -m pip install -q -r requirements-dev.txt
  echo "$want" > "$stamp"
fi

echo "setup: building handtrack (build/py)"
$PY -m pip install -q --no-build-isolation --no-deps \
  -Cbuild-dir=build/py -Ccmake.define.HANDTRACK_BUILD_TESTS=ON .
echo "setup: done"
