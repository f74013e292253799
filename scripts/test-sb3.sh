#!/usr/bin/env bash
# The Python package with Stable-Baselines3: the tests marked slow (python/tests/test_sb3.py:
# the SB3 VecEnv adapter against SB3's DummyVecEnv, PPO on it, and control sharing over an
# SB3 DQN) and a short run of python/examples/sb3_shared_control.py. SB3 pulls PyTorch with
# its CUDA packages (about 5 GB, several minutes to install), which is why scripts/test.sh
# does not run these: they get their own environment, .venv-sb3.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib.sh

if ! .venv-sb3/bin/python -c "import stable_baselines3, gymnasium, Box2D, pytest, maturin" 2>/dev/null; then
  step "installing .venv-sb3 (python/requirements-test.txt and stable-baselines3)"
  python3 -m venv .venv-sb3 || { apt_install python3-venv && python3 -m venv .venv-sb3; }
  .venv-sb3/bin/pip install --quiet --upgrade pip
  .venv-sb3/bin/pip install --quiet -r python/requirements-test.txt "stable-baselines3>=2.3,<3"
fi

step "Python package into .venv-sb3 (maturin, dev profile)"
PATH="$PWD/.venv-sb3/bin:$PATH" MATURIN_PEP517_ARGS="--profile dev" \
  .venv-sb3/bin/pip install --quiet --no-build-isolation --force-reinstall --no-deps ./python

step "pytest -m slow (Stable-Baselines3)"
.venv-sb3/bin/python -m pytest -q -p no:cacheprovider -m slow python/tests

step "python/examples/sb3_shared_control.py, a short run"
.venv-sb3/bin/python python/examples/sb3_shared_control.py --steps 20000 --episodes 20
step_times
