#!/usr/bin/env bash
# A Slurm job array over the slices of one experiment (docs/cluster.md). Submit from the
# repository root on a shared file system, with as many array tasks as slices:
#
#   SLICES=20 sbatch --array=0-19 scripts/slurm/sweep.sbatch table1 --seeds 10 --out /shared/sweep
#
# Each task runs slice $SLURM_ARRAY_TASK_ID of $SLICES single-threaded; when every task is
# done, the same `sa experiment` command without --shard (run anywhere that sees the folder)
# reuses all runs and prints the table. SA_BIN picks the binary (default target/release/sa,
# built once beforehand with `cargo build --release --locked`).
#SBATCH --job-name=sa-sweep
#SBATCH --cpus-per-task=1
#SBATCH --output=slurm-%A_%a.out
set -euo pipefail
: "${SLICES:?set SLICES to the number of array tasks}"
: "${SLURM_ARRAY_TASK_ID:?submit with sbatch --array=0-$((SLICES - 1))}"
exec "${SA_BIN:-target/release/sa}" experiment "$@" --threads 1 --shard "${SLURM_ARRAY_TASK_ID}/${SLICES}"
