# Shared helpers for the project's scripts: each `ensure_*` installs a missing tool the way
# that works on a machine with only the package registries (see docs/toolchain notes in the
# README), and does nothing when the tool is already there.

WASM_BINDGEN_VERSION=0.2.130

# Each `step` starts a timed step; `step_times` prints every step's wall time and the total
# (scripts/test.sh calls it on exit, failed or not, so a slow step is always visible).
STEP_NAMES=()
STEP_SECONDS=()
_step_name=""
_step_start=0
_step_close() {
  if [ -n "$_step_name" ]; then
    STEP_NAMES+=("$_step_name")
    STEP_SECONDS+=($((SECONDS - _step_start)))
    _step_name=""
  fi
}
step() {
  _step_close
  _step_name="$*"
  _step_start=$SECONDS
  printf '\n==> %s\n' "$*"
}
# Runs "NAME=command" pairs at once, each into its own log; prints the logs in the order given,
# each with its time, and fails naming those that failed. For checks that mostly wait on real
# time (the browser tests play the page's frames at 60 Hz), not for builds.
run_together() {
  local dir names=() pids=() starts=() ends=() i failed=()
  dir=$(mktemp -d)
  for i in "$@"; do
    local name="${i%%=*}" cmd="${i#*=}"
    names+=("$name")
    ( start=$SECONDS; bash -c "$cmd" >"$dir/$name.log" 2>&1; rc=$?; echo $((SECONDS - start)) >"$dir/$name.time"; exit $rc ) &
    pids+=($!)
  done
  for i in "${!pids[@]}"; do
    wait "${pids[$i]}" || failed+=("${names[$i]}")
  done
  for i in "${!names[@]}"; do
    printf '\n--- %s (%ss)\n' "${names[$i]}" "$(cat "$dir/${names[$i]}.time" 2>/dev/null || echo '?')"
    cat "$dir/${names[$i]}.log"
  done
  rm -rf "$dir"
  if [ "${#failed[@]}" -gt 0 ]; then
    echo "failed: ${failed[*]}" >&2
    return 1
  fi
}
step_times() {
  _step_close
  printf '\n==> wall time per step\n'
  local i
  for i in "${!STEP_NAMES[@]}"; do
    printf '%6ss  %s\n' "${STEP_SECONDS[$i]}" "${STEP_NAMES[$i]}"
  done
  printf '%6ss  total\n' "$SECONDS"
}

ensure_wasm_target() {
  if ! rustup target list --installed 2>/dev/null | grep -q '^wasm32-unknown-unknown$'; then
    step "installing the wasm32-unknown-unknown target"
    rustup target add wasm32-unknown-unknown
  fi
}

ensure_wasm_bindgen_cli() {
  if ! wasm_bindgen_present; then
    step "installing wasm-bindgen-cli ${WASM_BINDGEN_VERSION} (about 3.5 minutes)"
    quick_install wasm-bindgen-cli --version "${WASM_BINDGEN_VERSION}"
  fi
  export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$PATH"
}

ensure_node() {
  if ! command -v node >/dev/null 2>&1; then
    step "installing Node.js"
    apt-get update -qq && apt-get install -y -qq nodejs
  fi
}

TRUNK_VERSION=0.21.14

# Build tools, installed the quick way: their own release profiles ask for fat LTO and one
# codegen unit (Trunk's alone took about 10 minutes on 2 cores), which a tool that mostly
# runs other programs does not need; and without default features, so no TLS stack is
# compiled for downloads that cannot happen here. Measured on 2 cores: Trunk 303 s,
# wasm-bindgen-cli 206 s at opt-level 1. Trunk is built unoptimised (QUICK_OPT_LEVEL=0):
# it copies files and runs wasm-bindgen and wasm-opt, while wasm-bindgen itself rewrites a
# 5 MB module and stays at 1. The tool's own crates are compiled with plain rustc, whatever
# lint wrapper the caller set for this project's builds (see `lint_in_builds`).
quick_install() {
  env -u RUSTC_WORKSPACE_WRAPPER -u CLIPPY_ARGS \
    CARGO_PROFILE_RELEASE_LTO=false CARGO_PROFILE_RELEASE_CODEGEN_UNITS=16 \
    CARGO_PROFILE_RELEASE_OPT_LEVEL="${QUICK_OPT_LEVEL:-1}" CARGO_PROFILE_RELEASE_DEBUG=0 \
    cargo install --no-default-features "$@"
}

trunk_present() { trunk --version 2>/dev/null | grep -q " ${TRUNK_VERSION}\$"; }
# mdBook builds the researcher's guide (scripts/build-guide.sh); unoptimised, like Trunk: it
# renders a few dozen pages.
MDBOOK_VERSION=0.5.4
mdbook_present() { mdbook --version 2>/dev/null | grep -q "v${MDBOOK_VERSION}\$"; }
ensure_mdbook() {
  export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$PATH"
  if ! mdbook_present; then
    step "installing mdBook ${MDBOOK_VERSION} (about 2 minutes on 2 cores)"
    QUICK_OPT_LEVEL=0 quick_install --locked mdbook --version "${MDBOOK_VERSION}"
  fi
}
wasm_bindgen_present() { wasm-bindgen --version 2>/dev/null | grep -q " ${WASM_BINDGEN_VERSION}\$"; }

ensure_trunk() {
  export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$PATH"
  if ! trunk_present; then
    step "installing Trunk ${TRUNK_VERSION} (about 5 minutes on 2 cores)"
    QUICK_OPT_LEVEL=0 quick_install --locked trunk --version "${TRUNK_VERSION}"
  fi
}

# scripts/test.sh: the two tools the page needs (Trunk, wasm-bindgen-cli) are compiled in the
# background at low priority while the native checks run, since those leave a core idle
# often (linking, one crate at the end of a build, tests that wait on sockets or a single
# thread); `wait_for_tools` joins them before the page is built. Their output goes to
# target/tool-installs.log, shown in full if an install fails.
TOOLS_PID=""
TOOLS_LOG=target/tool-installs.log
start_tool_installs() {
  export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$PATH"
  local need=()
  wasm_bindgen_present || need+=("wasm-bindgen-cli ${WASM_BINDGEN_VERSION}")
  trunk_present || need+=("Trunk ${TRUNK_VERSION}")
  mdbook_present || need+=("mdBook ${MDBOOK_VERSION}")
  [ "${#need[@]}" -gt 0 ] || return 0
  mkdir -p target
  printf '\n==> compiling %s in the background (log: %s)\n' "$(IFS=,; echo "${need[*]}")" "$TOOLS_LOG"
  (
    set -e
    wasm_bindgen_present || quick_install wasm-bindgen-cli --version "${WASM_BINDGEN_VERSION}"
    trunk_present || QUICK_OPT_LEVEL=0 quick_install --locked trunk --version "${TRUNK_VERSION}"
    mdbook_present || QUICK_OPT_LEVEL=0 quick_install --locked mdbook --version "${MDBOOK_VERSION}"
  ) >"$TOOLS_LOG" 2>&1 < /dev/null &
  TOOLS_PID=$!
  renice -n 15 -p "$TOOLS_PID" >/dev/null 2>&1 || true
}
# On exit (scripts/test.sh's trap), an install still running is stopped with the script.
stop_tool_installs() {
  local pid
  for pid in "$TOOLS_PID" "$STATS_PID"; do
    if [ -n "$pid" ]; then
      pkill -TERM -P "$pid" 2>/dev/null || true
      kill -TERM "$pid" 2>/dev/null || true
    fi
  done
}

# R with lme4 (Debian's r-cran-lme4) and SciPy, statsmodels and pandas in .venv
# (python/requirements-stats.txt): what tests/study_design.rs refits the analysis's mixed
# model and recomputes its statistics with. Installed in the background while the native
# build compiles (mostly downloads and unpacking); `wait_for_stats_tools` joins them before
# the native tests, which then require them (SA_REQUIRE_STATS_TOOLS=1) rather than skip.
STATS_PID=""
STATS_LOG=target/stats-installs.log
r_lme4_present() { Rscript -e 'suppressMessages(library(lme4))' >/dev/null 2>&1; }
python_stats_present() { .venv/bin/python -c 'import scipy, statsmodels, pandas' 2>/dev/null; }
start_stats_installs() {
  if r_lme4_present && python_stats_present; then return 0; fi
  mkdir -p target
  printf '\n==> installing R with lme4 and SciPy/statsmodels in the background (log: %s)\n' "$STATS_LOG"
  (
    set -e
    r_lme4_present || apt_install --no-install-recommends r-cran-lme4
    python_stats_present || .venv/bin/pip install --quiet -r python/requirements-stats.txt
  ) >"$STATS_LOG" 2>&1 < /dev/null &
  STATS_PID=$!
}
# Waits for background job PID (a step named WHAT); on failure shows LOG and says so.
join_background() {
  local pid=$1 log=$2 what=$3
  step "waiting for the background installs of $what"
  if ! wait "$pid"; then
    cat "$log" >&2
    echo "installing $what failed (log above)" >&2
    return 1
  fi
}
wait_for_stats_tools() {
  if [ -n "$STATS_PID" ]; then
    join_background "$STATS_PID" "$STATS_LOG" "R (lme4) and SciPy/statsmodels"
    STATS_PID=""
  fi
  r_lme4_present || { echo "Rscript cannot load lme4" >&2; return 1; }
  python_stats_present || { echo ".venv cannot import scipy, statsmodels and pandas" >&2; return 1; }
  export SA_REQUIRE_STATS_TOOLS=1
}
wait_for_tools() {
  if [ -n "$TOOLS_PID" ]; then
    join_background "$TOOLS_PID" "$TOOLS_LOG" "the page's build tools and mdBook"
    TOOLS_PID=""
  fi
  ensure_wasm_bindgen_cli
  ensure_trunk
  ensure_mdbook
}

# Clippy inside the builds: every build of this workspace's crates below goes through
# clippy-driver with warnings denied, as `cargo clippy` itself arranges it
# (RUSTC_WORKSPACE_WRAPPER and CLIPPY_ARGS), but with code generation, so each crate is
# compiled once for its lints and its tests instead of once more in check mode (the two
# clippy passes, native and wasm32, took 257 s and 253 s on a fresh 2-core machine, mostly
# checking dependencies the builds compile anyway). Dependencies are built by plain rustc.
lint_in_builds() {
  # The pinned toolchain's driver (rust-toolchain.toml), the one cargo's rustc comes from.
  RUSTC_WORKSPACE_WRAPPER="$(rustup which clippy-driver)"
  CLIPPY_ARGS="-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__"
  export RUSTC_WORKSPACE_WRAPPER CLIPPY_ARGS
}

# Node packages: playwright-core (browser tests), axe-core (their accessibility checks) and
# binaryen (wasm-opt for release builds, newer than Debian's). Trunk finds wasm-opt on PATH instead of downloading one.
ensure_node_packages() {
  ensure_node
  if [ ! -x node_modules/.bin/wasm-opt ] || [ ! -d node_modules/playwright-core ] || [ ! -d node_modules/axe-core ]; then
    step "installing Node packages (playwright-core, axe-core, binaryen)"
    npm ci --no-audit --no-fund
  fi
  export PATH="$PWD/node_modules/.bin:$PATH"
}

# The jsPsych plugin's demo timeline (jspsych/: jsPsych and two of its plugins from npm at
# pinned versions, bundled by esbuild), built into target/jspsych for the site's jspsych/.
build_jspsych_demo() {
  ensure_node
  if [ ! -d jspsych/node_modules/jspsych ] || [ ! -x jspsych/node_modules/.bin/esbuild ]; then
    step "installing the jsPsych demo's Node packages (jsPsych 8.3, two of its plugins, esbuild)"
    (cd jspsych && npm ci --no-audit --no-fund)
  fi
  node jspsych/build.mjs target/jspsych
}

apt_install() {
  step "installing $* (apt)"
  if [ "$(id -u)" = 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@"
  else
    sudo apt-get update -qq && sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@"
  fi
}

# Debian's Chromium (browser tests) and lavapipe (mesa-vulkan-drivers: the software Vulkan
# adapter the native renderer draws with when there is no GPU), in one apt run.
ensure_apt_packages() {
  local missing=()
  [ -x /usr/bin/chromium ] || missing+=(chromium)
  ls /usr/share/vulkan/icd.d/lvp_icd*.json >/dev/null 2>&1 || missing+=(mesa-vulkan-drivers)
  command -v parallel >/dev/null 2>&1 || missing+=(parallel)
  if [ "${#missing[@]}" -gt 0 ]; then apt_install "${missing[@]}"; fi
}

# The Python virtual environment of the package's tests (and scripts/fidelity.sh): .venv with
# Gymnasium (Box2D included, for its LunarLander-v3 and heuristic), pytest, maturin and
# safetensors from PyPI.
ensure_python_venv() {
  if ! .venv/bin/python -c "import gymnasium, Box2D, pytest, safetensors, maturin" 2>/dev/null; then
    step "installing the Python test environment into .venv (python/requirements-test.txt)"
    python3 -m venv .venv || { apt_install python3-venv && python3 -m venv .venv; }
    .venv/bin/pip install --quiet --upgrade pip
    .venv/bin/pip install --quiet -r python/requirements-test.txt
  fi
}
