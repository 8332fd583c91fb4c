#!/usr/bin/env bash
# Installs what the tests need on a fresh machine (idempotent): the wasm32 target, Debian's
# chromium (headless browser tests), cmake and a C++ compiler (the `lsl` feature builds liblsl
# from source) and the e2e driver (playwright-core from npm). wasm-opt is not installed here:
# the release build (server/build.rs) builds its own into target/tools the first time.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! rustup target list --installed 2>/dev/null | grep -q '^wasm32-unknown-unknown$'; then
    echo "setup: adding rust target wasm32-unknown-unknown"
    rustup target add wasm32-unknown-unknown
fi

if ! command -v chromium >/dev/null 2>&1; then
    echo "setup: installing chromium (apt)"
    SUDO=""; [ "$(id -u)" = 0 ] || SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq chromium fonts-dejavu-core >/dev/null
fi

if ! command -v cmake >/dev/null 2>&1 || ! command -v c++ >/dev/null 2>&1; then
    echo "setup: installing cmake and g++ (apt), for liblsl (the lsl feature)"
    SUDO=""; [ "$(id -u)" = 0 ] || SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq cmake g++ >/dev/null
fi

if [ -f tests/e2e/package.json ] && [ ! -d tests/e2e/node_modules/playwright-core ]; then
    echo "setup: installing e2e driver (npm)"
    (cd tests/e2e && npm install --no-audit --no-fund --loglevel=error)
fi

# Python readers the interop tests run against (MCAP, C3D, LSL): a venv under target/ so
# that it is cached with the build and never touches the system Python.
PY_VENV=target/pyenv
PY_PACKAGES="mcap==1.6.0 c3d==0.6.0 ezc3d==1.7.2 pylsl==1.18.6 websockets==17.4"
if ! "$PY_VENV/bin/python" -c "import mcap, c3d, ezc3d, pylsl, websockets" >/dev/null 2>&1; then
    echo "setup: creating the Python venv $PY_VENV ($PY_PACKAGES)"
    if ! python3 -m venv "$PY_VENV" >/dev/null 2>&1; then
        SUDO=""; [ "$(id -u)" = 0 ] || SUDO="sudo"
        $SUDO apt-get update -qq
        DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq python3-venv >/dev/null
        python3 -m venv "$PY_VENV"
    fi
    "$PY_VENV/bin/pip" install -q --disable-pip-version-check $PY_PACKAGES
fi
