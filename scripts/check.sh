#!/usr/bin/env bash
# The one thing CI runs after the fresh-start check: rustfmt, clippy -D warnings (native and
# wasm32), rustdoc with warnings denied, then every test (scripts/test.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
echo "== rustfmt"
cargo fmt --all -- --check
echo "== clippy (native)"
cargo clippy --workspace --all-targets -- -D warnings
echo "== clippy (wasm32)"
cargo clippy -p gaitcast-web -p gaitcast-method -p gaitcast-wire --target wasm32-unknown-unknown -- -D warnings
echo "== rustdoc"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps
scripts/test.sh
