#!/usr/bin/env bash
# Runs every check CI runs, installing what is missing first:
# fmt, clippy (native and wasm32, warnings denied), native tests, the wasm32 build, and the
# golden-hash tests on wasm32 in Node. `.ci/run` calls this script.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib.sh

ensure_wasm_target
ensure_wasm_bindgen_cli
ensure_node

step "cargo fmt --check"
cargo fmt --all -- --check

step "clippy (native)"
cargo clippy --all-targets --locked -- -D warnings

step "clippy (wasm32)"
cargo clippy --target wasm32-unknown-unknown --lib --tests --locked -- -D warnings

step "native tests"
cargo test --locked

step "wasm32 build"
cargo build --target wasm32-unknown-unknown --lib --release --locked

step "wasm32 tests (Node): golden trajectory hashes"
cargo test --target wasm32-unknown-unknown --test golden --locked

step "all checks passed"
