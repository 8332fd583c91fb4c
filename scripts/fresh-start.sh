#!/usr/bin/env bash
# The README's first command the way a new user runs it: `cargo run --release` on a Rust
# installation that has no wasm32 target (a copy of this machine's rustup home with that
# target removed; rustup does not add rust-toolchain.toml's targets to an installed toolchain).
# Passes when the dashboard page, its wasm bundle and the status API answer on port 8080, the
# copied toolchain then has the wasm32 target (server/build.rs added it), and the served bundle
# is the one the build's wasm-opt pass wrote (server/build.rs builds wasm-opt the first time).
set -euo pipefail
cd "$(dirname "$0")/.."
TARGET=wasm32-unknown-unknown
PORT=8080
src_home="${RUSTUP_HOME:-$HOME/.rustup}"
toolchain=$(rustup show active-toolchain | awk '{print $1}')
toolchain_dir=$(readlink -f "$src_home/toolchains/$toolchain")
work=$(mktemp -d /tmp/gaitcast-fresh.XXXXXX)
server_pid=""
cleanup() {
    if [ -n "$server_pid" ]; then kill -- "-$server_pid" 2>/dev/null || kill "$server_pid" 2>/dev/null || true; fi
    rm -rf "$work"
}
trap cleanup EXIT

echo "== fresh start: copying toolchain $toolchain without $TARGET"
mkdir -p "$work/rustup/toolchains"
cp -a "$src_home/settings.toml" "$work/rustup/"
# Hard links (cheap): the two files rustup rewrites are replaced by new files below, and what
# `rustup target add` installs goes into new files, so the original toolchain is untouched.
cp -al "$toolchain_dir" "$work/rustup/toolchains/$toolchain"
lib="$work/rustup/toolchains/$toolchain/lib/rustlib"
rm -rf "$lib/$TARGET" "$lib/manifest-rust-std-$TARGET"
grep -v "^rust-std-$TARGET\$" "$lib/components" > "$lib/components.new" || true
rm -f "$lib/components" && mv "$lib/components.new" "$lib/components"
awk -v t="target = \"$TARGET\"" 'BEGIN { RS = ""; ORS = "\n\n" } index($0, t) == 0' \
    "$lib/multirust-config.toml" > "$lib/multirust-config.toml.new"
rm -f "$lib/multirust-config.toml" && mv "$lib/multirust-config.toml.new" "$lib/multirust-config.toml"
export RUSTUP_HOME="$work/rustup"
if rustup target list --installed | grep -q "^$TARGET\$"; then
    echo "fresh start: FAILED to prepare a toolchain without $TARGET" >&2; exit 1
fi
if curl -s -o /dev/null "http://127.0.0.1:$PORT/"; then
    echo "fresh start: port $PORT is already in use" >&2; exit 1
fi

echo "== fresh start: cargo run --release (log: $work/run.log)"
set -m
cargo run --release > "$work/run.log" 2>&1 &
server_pid=$!
set +m
# The first release build compiles the server, the wasm bundle and binaryen for wasm-opt (the
# last about 25 CPU-minutes, BENCHMARKS.md "The build's own wasm-opt"): allow for a busy machine.
deadline=$(( $(date +%s) + 70 * 60 ))
until curl -sf -o "$work/index.html" "http://127.0.0.1:$PORT/"; do
    if ! kill -0 "$server_pid" 2>/dev/null; then
        echo "fresh start: FAILED: \`cargo run --release\` exited before the dashboard answered:" >&2
        tail -40 "$work/run.log" >&2; exit 1
    fi
    if [ "$(date +%s)" -gt "$deadline" ]; then
        echo "fresh start: FAILED: no answer on port $PORT within 70 min" >&2; tail -40 "$work/run.log" >&2; exit 1
    fi
    sleep 5
done
grep -q gaitcast_web "$work/index.html" || { echo "fresh start: FAILED: / does not load the dashboard bundle" >&2; exit 1; }
wasm_bytes=$(curl -sf "http://127.0.0.1:$PORT/pkg/gaitcast_web_bg.wasm" | wc -c)
[ "$wasm_bytes" -gt 1000000 ] || { echo "fresh start: FAILED: the wasm bundle is missing or tiny ($wasm_bytes bytes)" >&2; exit 1; }
curl -sf "http://127.0.0.1:$PORT/api/status" > "$work/status.json" || { echo "fresh start: FAILED: /api/status does not answer" >&2; exit 1; }
rustup target list --installed | grep -q "^$TARGET\$" || { echo "fresh start: FAILED: $TARGET was not added" >&2; exit 1; }
# The build's own wasm-opt pass: "wasm-opt -Oz: BEFORE -> AFTER bytes (...)", and the served
# bundle is the optimised one.
opt_line=$(grep -o 'wasm-opt -Oz: [0-9]* -> [0-9]* bytes.*' "$work/run.log" | tail -1 || true)
[ -n "$opt_line" ] || { echo "fresh start: FAILED: the release build did not run wasm-opt on the bundle:" >&2; grep -i 'wasm-opt' "$work/run.log" >&2 || tail -20 "$work/run.log" >&2; exit 1; }
after_bytes=$(printf '%s\n' "$opt_line" | awk '{print $5}')
[ "$wasm_bytes" -eq "$after_bytes" ] || { echo "fresh start: FAILED: the served bundle has $wasm_bytes bytes, not the optimised $after_bytes ($opt_line)" >&2; exit 1; }
echo "fresh start: $opt_line"
echo "fresh start: OK (dashboard, ${wasm_bytes}-byte optimised bundle and /api/status answered; $TARGET added by the build)"
