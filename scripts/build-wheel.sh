#!/usr/bin/env bash
# The Python package's release wheel: `maturin build --release --strip`, one abi3 wheel for
# CPython 3.10 and later, tagged manylinux for the glibc of the machine that builds it
# (maturin checks the extension's symbols against that tag). It lands in target/release-wheels;
# `pip install target/release-wheels/shared_autonomy-*.whl` installs it where there is no Rust.
# Measured: about 6 minutes on a 2-core machine from an empty target folder.
# scripts/test.sh builds and installs the same wheel with the test build's profile instead,
# so that CI checks the wheel without a second, optimised build of every dependency.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib.sh
ensure_python_venv
step "maturin build --release (abi3 wheel)"
PATH="$PWD/.venv/bin:$PATH" .venv/bin/maturin build --release --strip --locked \
  -m python/Cargo.toml -o target/release-wheels "$@"
ls -l target/release-wheels
step_times
