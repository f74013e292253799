#!/usr/bin/env bash
# The main job. For now: a native headless demo that plays seeded episodes of both scenes with
# the goal-aware heuristic pilot and prints each outcome. Extra arguments go to `sa play`.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib.sh
step "building the simulator (release)"
cargo build --release --locked --bin sa
step "Lunar Lander, paper task, heuristic pilot"
./target/release/sa play --scene lander --episodes 10 "$@"
step "Quadrotor perching, heuristic pilot"
./target/release/sa play --scene quadrotor --episodes 10 "$@"
