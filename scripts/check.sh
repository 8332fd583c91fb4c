#!/usr/bin/env bash
# The one thing CI runs after the fresh-start check: rustfmt, clippy -D warnings (native and
# wasm32), rustdoc with warnings denied, then every test (scripts/test.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
# The lsl feature builds liblsl 1.13 (bundled by the lsl-sys crate), whose boost copy tests
# `#if PTHREAD_STACK_MIN > 0`: glibc 2.34+ makes that a function call unless it is defined.
export CXXFLAGS_x86_64_unknown_linux_gnu="${CXXFLAGS_x86_64_unknown_linux_gnu:--DPTHREAD_STACK_MIN=16384}"
echo "== rustfmt"
cargo fmt --all -- --check
echo "== clippy (native)"
cargo clippy --workspace --all-targets --features gaitcast/lsl -- -D warnings
echo "== clippy (wasm32)"
cargo clippy -p gaitcast-web -p gaitcast-method -p gaitcast-wire --target wasm32-unknown-unknown -- -D warnings
echo "== rustdoc"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps
scripts/test.sh
