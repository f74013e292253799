#!/usr/bin/env bash
# Runs every check CI runs, installing what is missing first (wasm target, wasm-bindgen-cli,
# Trunk, Node packages, Chromium, lavapipe, R with lme4, SciPy and statsmodels): fmt, clippy
# (native and wasm32, warnings denied, run inside the builds: see `lint_in_builds` in
# scripts/lib.sh), native tests (reference images included, the study analysis refit by R
# and SciPy), the Python package's tests (pytest), the wasm32 golden-hash tests in
# Node, the experiments at their quick size, the release Trunk build, the browser tests on
# WebGPU and WebGL2, and the whole-study test. `.ci/run` calls this script; it prints each
# step's wall time at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib.sh
trap 'stop_tool_installs; step_times' EXIT

ensure_wasm_target
start_tool_installs
ensure_node_packages
ensure_apt_packages
ensure_python_venv
start_stats_installs
lint_in_builds
# Every build below is made once: incremental compilation's caches cost CPU and are not
# reused by a clean clone.
export CARGO_INCREMENTAL=0

step "cargo fmt --check"
cargo fmt --all -- --check

# The architecture as rules: the crate graph's edges (cargo metadata) and the files' imports.
step "the layer rule (crate graph) and the files (no import cycles, at most 600 lines of code)"
python3 scripts/check-layers.py --self-test
python3 scripts/check-layers.py
python3 scripts/check-files.py --self-test
python3 scripts/check-files.py

# One native build for the whole script: the tests, the `sa` binary the browser and study
# tests drive, the benches (built, not run) and, below, the Python extension, all linted as
# they compile.
step "native build with clippy (every target, the Python bindings included)"
cargo test --workspace --all-targets --locked --no-run

wait_for_stats_tools
step "native tests (with the experiments at --quick size and the reference images)"
cargo test --workspace --locked

# The cluster recipe as far as it can run here: two slices under GNU parallel must give the
# table one process gives, bit for bit (the records' provenance lets the reader reuse them).
step "sharded sweep (GNU parallel, 2 slices) against one process"
sweep=$(mktemp -d)
scripts/sweep-parallel.sh 2 target/debug/sa table1 --quick --out "$sweep/sharded" >/dev/null
target/debug/sa experiment table1 --quick --out "$sweep/one" >/dev/null
cmp "$sweep/sharded/lander-table1/table1.md" "$sweep/one/lander-table1/table1.md"
.venv/bin/python -c 'import json, sys; rows = [json.load(open(f))["rows"] for f in sys.argv[1:]]; sys.exit(rows[0] != rows[1])' \
  "$sweep/sharded/lander-table1/summary.json" "$sweep/one/lander-table1/summary.json"
echo "the sharded table equals the one-process table"
rm -rf "$sweep"

# maturin's dev profile is set like the test profile, so the extension links against the
# dependencies the tests just built. The package is tested as users install it: maturin
# builds the abi3 wheel (checking its manylinux tag), pip installs the wheel. The release
# wheel is scripts/build-wheel.sh's.
step "Python package (maturin builds the wheel, pip installs it into .venv, pytest)"
rm -rf target/wheels
PATH="$PWD/.venv/bin:$PATH" .venv/bin/maturin build --quiet --profile dev --locked \
  -m python/Cargo.toml -o target/wheels
.venv/bin/pip install --quiet --force-reinstall --no-deps target/wheels/shared_autonomy-*-abi3-*.whl
SA_REQUIRE_RENDER=1 .venv/bin/python -m pytest -q -p no:cacheprovider python/tests

# The page's wasm32 build (the web profile: fat LTO, long stretches on one core) and the
# golden test's are compiled while the tools finish in the background: the cargo command is
# Trunk's own, so Trunk below finds it built and only binds, optimises and copies. The page's
# crate and binary are linted for wasm32 as they compile here, and the golden test too; the
# wasm32 build of the other test targets is code the native build lints already (no test
# code is wasm32-only).
step "wasm32 builds with clippy (the page's binary and the golden test, web profile)"
cargo build --target=wasm32-unknown-unknown --profile web --locked --bin sa
cargo test --profile web --target wasm32-unknown-unknown --test golden --locked --no-run

wait_for_tools

# The guide is published with the page: Trunk copies target/guide into dist/guide.
step "the researcher's guide (mdBook: the field reference from the source, the book, its links)"
SA_BIN=target/debug/sa scripts/build-guide.sh target/guide

step "the jsPsych plugin's demo timeline (npm packages at pinned versions, esbuild)"
build_jspsych_demo
plugin_gz=$(gzip -9c target/jspsych/plugin.js | wc -c)
printf 'jsPsych plugin: %s bytes gzipped beside the page'"'"'s wasm (budget 100000)\n' "$plugin_gz"
if [ "$plugin_gz" -gt 100000 ]; then
  echo "the jsPsych plugin is over its 100 KB gzipped budget" >&2
  exit 1
fi

step "release build of the page (trunk build --release: wasm-bindgen, wasm-opt -O1, assets, the guide, the jsPsych demo)"
trunk build --release --locked
wasm_gz=$(gzip -9c dist/*.wasm | wc -c)
printf 'wasm bundle: %s bytes, %s bytes gzipped (budget 1500000)\n' "$(stat -c %s dist/*.wasm)" "$wasm_gz"
# The size is deterministic for a given lock file and toolchain, so the budget is a check.
if [ "$wasm_gz" -gt 1500000 ]; then
  echo "the page's wasm is over its 1.5 MB gzipped budget: see README, 'The page'" >&2
  exit 1
fi

# In the page's profile, so it reuses the page's wasm32 build instead of compiling everything
# again (and checks the hashes with the dependencies optimised for size, as the page runs them).
step "wasm32 tests (Node): golden trajectory and learner hashes"
cargo test --profile web --target wasm32-unknown-unknown --test golden --locked

# The native `sa` is the test build above: one native build for the whole script. The two
# backends and the study test run at once, since each mostly waits on the page's real-time
# frames (the backends one after the other took 201 s on a fresh 2-core machine, and the
# study test after them another 190 s); the study test's pause checks allow a few frames.
step "browser tests, the study test and the jsPsych timeline (Playwright, headless Chromium: all at once)"
export SA_BIN=target/debug/sa
# The jsPsych timeline runs after the WebGPU backend, the shortest of the three (148 s
# against 183 s and 198 s on a fresh machine), so that three browsers share the two cores.
run_together "webgpu-then-jspsych=node web/tests/browser.mjs webgpu && node web/tests/jspsych.mjs" \
  "webgl2=node web/tests/browser.mjs webgl2" "study=node web/tests/study.mjs"

step "all checks passed"
