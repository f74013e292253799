# Shared helpers for the project's scripts: each `ensure_*` installs a missing tool the way
# that works on a machine with only the package registries (see docs/toolchain notes in the
# README), and does nothing when the tool is already there.

WASM_BINDGEN_VERSION=0.2.130

step() { printf '\n==> %s\n' "$*"; }

ensure_wasm_target() {
  if ! rustup target list --installed 2>/dev/null | grep -q '^wasm32-unknown-unknown$'; then
    step "installing the wasm32-unknown-unknown target"
    rustup target add wasm32-unknown-unknown
  fi
}

ensure_wasm_bindgen_cli() {
  if ! wasm-bindgen --version 2>/dev/null | grep -q " ${WASM_BINDGEN_VERSION}\$"; then
    step "installing wasm-bindgen-cli ${WASM_BINDGEN_VERSION} (about 5 minutes)"
    cargo install wasm-bindgen-cli --version "${WASM_BINDGEN_VERSION}"
  fi
  export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$PATH"
}

ensure_node() {
  if ! command -v node >/dev/null 2>&1; then
    step "installing Node.js"
    apt-get update -qq && apt-get install -y -qq nodejs
  fi
}
