#!/usr/bin/env bash
# Builds the researcher's guide (mdBook, docs/guide) into OUT (default target/guide, which the
# page's build copies to dist/guide): the field reference from the study definition's own
# source first (scripts/study-fields.py, with the `sa` binary at SA_BIN), then mdBook, then a
# check that no link in the built guide is broken. Installs mdBook when it is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib.sh
out="${1:-target/guide}"
sa="${SA_BIN:-target/debug/sa}"
[ -x "$sa" ] || { echo "no sa binary at $sa (cargo build --bin sa, or set SA_BIN)" >&2; exit 1; }
ensure_mdbook
python3 scripts/study-fields.py "$sa" docs/guide/src/reference/fields.md
rm -rf "$out"
mdbook build docs/guide --dest-dir "$(realpath -m "$out")"
# mdBook's 404 page links to the host's root; the guide lives under the page's sub-path and
# a static host serves its own 404, so it is not published.
rm -f "$out/404.html"
python3 scripts/check-guide-links.py "$out"
