#!/usr/bin/env bash
# The Python package's speed benchmark (python/bench/speed.py) on a release build of the
# package, beside Gymnasium's LunarLander-v3 and, when it installs, EnvPool. Not part of CI:
# the figures go to docs/results.md by hand.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib.sh
ensure_python_venv
if ! .venv/bin/python -c "import envpool" 2>/dev/null; then
  .venv/bin/pip install --quiet envpool || echo "EnvPool did not install: its figures are left out"
fi
step "release build of the package into .venv"
PATH="$PWD/.venv/bin:$PATH" .venv/bin/pip install --quiet --no-build-isolation --force-reinstall --no-deps ./python
step "benchmark"
.venv/bin/python python/bench/speed.py "$@"
