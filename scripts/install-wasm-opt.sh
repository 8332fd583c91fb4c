#!/usr/bin/env bash
# Installs the wasm-opt that server/build.rs runs on the dashboard bundle: binaryen 116 built
# from the `wasm-opt` registry crate (Debian's binaryen 108 breaks the bundle). Without the
# crate's default `dwarf` feature (only needed for bundles with debug info; the release bundle
# has none), which leaves out LLVM's DWARF sources and shortens the C++ build. Idempotent: does
# nothing when a wasm-opt of version 116 or later is already on PATH. CI does not run it: the
# C++ build takes 15 min or more on a 2-core machine, which CI's time cannot spare.
set -euo pipefail
version=$(wasm-opt --version 2>/dev/null || true)
major=$(printf '%s\n' "$version" | tr -c '0-9\n' ' ' | awk '{ for (i = 1; i <= NF; i++) if ($i + 0 >= 100) { print $i; exit } }')
if [ -n "${major:-}" ] && [ "$major" -ge 116 ]; then
    echo "install-wasm-opt: $version already on PATH"
    exit 0
fi
echo "install-wasm-opt: cargo install wasm-opt 0.116.1 (binaryen, C++; a few minutes)"
start=$(date +%s)
cargo install wasm-opt --version 0.116.1 --locked --no-default-features --quiet
echo "install-wasm-opt: $(wasm-opt --version) in $(( $(date +%s) - start )) s"
