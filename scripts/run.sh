#!/usr/bin/env bash
# The main job: builds the page (release, wasm-opt) and serves the game on localhost with
# the shipped pretrained copilot; installs what is missing first (wasm target,
# wasm-bindgen-cli, Trunk, Node packages for wasm-opt). Open the printed URL.
# URL parameters: scene=lander|quadrotor, mode=human|human-copilot|copilot|laggy|
# laggy-copilot|noisy|noisy-copilot|sensor|sensor-copilot, alpha=0..1, seed=N.
# The user study: ?study=lander-paper (see the researcher's guide, docs/guide/).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib.sh
ensure_wasm_target
ensure_wasm_bindgen_cli
ensure_node_packages
ensure_trunk
# The researcher's guide is served at /guide/: built here when an `sa` binary is (the test
# command builds one), else a page that says how to build it.
sa_bin=""
for b in target/release/sa target/debug/sa; do [ -x "$b" ] && { sa_bin=$b; break; }; done
if [ -n "$sa_bin" ]; then
  SA_BIN=$sa_bin scripts/build-guide.sh target/guide
elif [ ! -f target/guide/index.html ]; then
  mkdir -p target/guide
  printf '%s\n' '<!doctype html><meta charset="utf-8"><title>The researcher&#39;s guide</title>' \
    '<p>The researcher&#39;s guide is built by <code>scripts/test.sh</code>, or by' \
    '<code>cargo build --bin sa</code> then <code>scripts/build-guide.sh</code>, and then' \
    'served here. Its source is <code>docs/guide/src/</code> in the repository.</p>' \
    > target/guide/index.html
fi
build_jspsych_demo
step "serving the game at http://127.0.0.1:8080/ (Ctrl-C stops)"
printf '    the study:          http://127.0.0.1:8080/?study=lander-paper\n'
printf '    stored sessions:    http://127.0.0.1:8080/?researcher\n'
printf '    the guide:          http://127.0.0.1:8080/guide/\n'
printf '    in jsPsych:         http://127.0.0.1:8080/jspsych/?participant=P1\n'
printf '    a preview:          http://127.0.0.1:8080/?study=lander-paper&preview=1  (any study, locked or not: 1 practice, 2 per block, nothing sent)\n'

exec trunk serve --release --locked "$@"
