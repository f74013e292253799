#!/usr/bin/env bash
# An experiment sweep split into N slices run by GNU parallel on this machine, then the table
# read back from every slice (docs/cluster.md):
#
#   scripts/sweep-parallel.sh N SA_BIN EXPERIMENT [sa experiment options...]
#
# e.g. `scripts/sweep-parallel.sh 2 target/release/sa table1 --out out/sharded`. Each slice
# runs single-threaded; the final command reuses every run and prints the table.
set -euo pipefail
if [ "$#" -lt 3 ]; then
  echo "usage: $0 N SA_BIN EXPERIMENT [sa experiment options...]" >&2
  exit 2
fi
n=$1 sa=$2
shift 2
command -v parallel >/dev/null || { echo "GNU parallel is not installed (apt-get install parallel)" >&2; exit 1; }
parallel --will-cite --halt now,fail=1 -j "$n" \
  "$sa" experiment "$@" --threads 1 --shard {}/"$n" ::: $(seq 0 $((n - 1)))
"$sa" experiment "$@"
