#!/usr/bin/env bash
# Compares our lander with Gymnasium's LunarLander-v3 (see scripts/fidelity.py) and prints the
# report in Markdown. Installs Gymnasium with Box2D into .venv the first time.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib.sh
if [ ! -x .venv/bin/python ] || ! .venv/bin/python -c "import gymnasium, Box2D" 2>/dev/null; then
  step "installing Gymnasium with Box2D into .venv"
  python3 -m venv .venv
  .venv/bin/pip install --quiet "gymnasium[box2d]"
fi
cargo build --release --locked --bin sa >&2
.venv/bin/python scripts/fidelity.py --sa target/release/sa "$@"
