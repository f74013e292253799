#!/usr/bin/env bash
# The Python package's release wheel: `maturin build --release --strip`, one abi3 wheel for
# CPython 3.10 and later, linked by zig (from PyPI's `ziglang`) against glibc 2.17 so that it
# is manylinux2014 and installs on any x86_64 Linux of the last ten years; maturin checks the
# extension's symbols against that tag. It lands in target/release-wheels;
# `pip install target/release-wheels/shared_autonomy-*.whl` installs it where there is no Rust.
# Measured: 292 s on a 2-core machine from an empty target folder (the cargo registry warm);
# the wheel then passed the package's golden-hash, continuous and check_env tests installed
# in a fresh virtual environment.
# scripts/test.sh builds and installs a wheel with the test build's profile instead, so that
# CI checks the wheel without a second, optimised build of every dependency.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib.sh
ensure_python_venv
if ! .venv/bin/python -m ziglang version >/dev/null 2>&1; then
  step "installing zig (PyPI's ziglang) into .venv, for the manylinux2014 link"
  .venv/bin/pip install --quiet "ziglang>=0.13,<0.14"
fi
step "maturin build --release --zig (abi3, manylinux2014)"
PATH="$PWD/.venv/bin:$PATH" .venv/bin/maturin build --release --strip --locked \
  --zig --compatibility manylinux2014 -m python/Cargo.toml -o target/release-wheels "$@"
ls -l target/release-wheels
step_times
