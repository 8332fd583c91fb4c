#!/usr/bin/env bash
# fmt, clippy -D warnings (native and wasm32), then every test.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo fmt --all -- --check
cargo clippy --workspace --all-targets -- -D warnings
cargo clippy -p gaitcast-web -p gaitcast-method -p gaitcast-wire --target wasm32-unknown-unknown -- -D warnings
scripts/test.sh
