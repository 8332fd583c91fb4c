#!/usr/bin/env bash
# Installs what the tests need on a fresh machine (idempotent): the wasm32 target, Debian's
# chromium (headless browser tests) and the e2e driver (playwright-core from npm). wasm-opt is
# optional (server/build.rs uses it when installed: `cargo install wasm-opt --version 0.116.1`,
# about 7 min of compiling binaryen once), so CI does not spend its time building it.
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

if [ -f tests/e2e/package.json ] && [ ! -d tests/e2e/node_modules/playwright-core ]; then
    echo "setup: installing e2e driver (npm)"
    (cd tests/e2e && npm install --no-audit --no-fund --loglevel=error)
fi
