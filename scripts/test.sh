#!/usr/bin/env bash
# Runs every test: the Rust workspace (unit, property, pty-device and server tests) and the
# end-to-end test in headless Chromium. Installs what it needs first (scripts/setup.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh

echo "== cargo test (workspace)"
cargo test --workspace --all-targets --exclude gaitcast-web
cargo test -p gaitcast-web

if [ -f tests/e2e/run.mjs ]; then
    echo "== end-to-end: server + headless chromium"
    cargo build --release -p gaitcast
    node --test tests/e2e/
fi
