#!/usr/bin/env bash
# Installs what the tests need on a fresh machine (idempotent): the wasm32 target, wasm-opt
# from crates.io (binaryen 116; Debian's 108 breaks the bundle), Debian's chromium (headless
# browser tests) and the e2e driver (playwright-core from npm).
set -euo pipefail
cd "$(dirname "$0")/.."

if ! rustup target list --installed 2>/dev/null | grep -q '^wasm32-unknown-unknown$'; then
    echo "setup: adding rust target wasm32-unknown-unknown"
    rustup target add wasm32-unknown-unknown
fi

wasm_opt_major=$(wasm-opt --version 2>/dev/null | grep -oE '[0-9]+' | head -1 || true)
if [ "${wasm_opt_major:-0}" -lt 116 ]; then
    echo "setup: installing wasm-opt 0.116.1 (crates.io; builds binaryen, several minutes once)"
    cargo install wasm-opt --version 0.116.1 --locked --quiet
fi

if ! command -v chromium >/dev/null 2>&1; then
    echo "setup: installing chromium (apt)"
    SUDO=""; [ "$(id -u)" = 0 ] || SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq chromium fonts-dejavu-core >/dev/null
fi

if [ -f tests/e2e/package.json ] && [ ! -d tests/e2e/node_modules/playwright-core ]; then
    echo "setup: installing e2e driver (npm)"
    (cd tests/e2e && npm install --no-audit --no-fund --loglevel=error)
fi
