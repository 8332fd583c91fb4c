#!/usr/bin/env bash
# Runs every test: the Rust workspace (unit, property, pty-device and server tests) and the
# end-to-end test in headless Chromium. Installs what it needs first (scripts/setup.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
# The lsl feature builds liblsl 1.13 (bundled by the lsl-sys crate), whose boost copy tests
# `#if PTHREAD_STACK_MIN > 0`: glibc 2.34+ makes that a function call unless it is defined.
export CXXFLAGS_x86_64_unknown_linux_gnu="${CXXFLAGS_x86_64_unknown_linux_gnu:--DPTHREAD_STACK_MIN=16384}"

echo "== cargo test (workspace)"
cargo test --workspace --all-targets --exclude gaitcast-web --features gaitcast/lsl
cargo test -p gaitcast-web

if [ -f tests/e2e/run.mjs ]; then
    echo "== end-to-end: server + headless chromium"
    cargo build --release -p gaitcast
    node --test tests/e2e/
fi
