#!/usr/bin/env bash
# Optional, not part of CI: a one-node Slurm cluster on this machine (Debian's slurm-wlm and
# munge, started here), the job array of scripts/slurm/sweep.sbatch over an experiment at its
# --quick size, and the table it gives compared with one process's, bit for bit.
#
#   scripts/slurm/local-cluster.sh [SLICES] [EXPERIMENT]     (default: 4 table1)
#
# Needs root (it installs packages and starts daemons). Stops the daemons it started.
set -euo pipefail
cd "$(dirname "$0")/../.."
source scripts/lib.sh
slices=${1:-4} which=${2:-table1}
command -v slurmctld >/dev/null || apt_install slurm-wlm munge
cargo build --locked --bin sa
host=$(hostname -s)
cpus=$(nproc)
conf=/etc/slurm/slurm.conf
mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm /run/munge
cat > "$conf" <<CONF
ClusterName=sa-local
SlurmctldHost=$host
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
NodeName=$host CPUs=$cpus State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
[ -s /etc/munge/munge.key ] || { mkdir -p /etc/munge; dd if=/dev/urandom bs=1 count=1024 of=/etc/munge/munge.key 2>/dev/null; }
chown -R munge:munge /etc/munge /run/munge 2>/dev/null || true
chmod 400 /etc/munge/munge.key
started=()
cleanup() { for p in "${started[@]}"; do kill "$p" 2>/dev/null || true; done; }
trap cleanup EXIT
pgrep -x munged >/dev/null || { sudo -u munge /usr/sbin/munged 2>/dev/null || /usr/sbin/munged --force; }
pgrep -x slurmctld >/dev/null || { slurmctld -D & started+=($!); }
pgrep -x slurmd >/dev/null || { slurmd -D & started+=($!); }
for _ in $(seq 30); do sinfo -h 2>/dev/null | grep -q idle && break; sleep 1; done
sinfo
out=$(mktemp -d)
job=$(SLICES=$slices SA_BIN=target/debug/sa sbatch --parsable --chdir "$PWD" --output "$out/slurm-%A_%a.out" \
  --array=0-$((slices - 1)) scripts/slurm/sweep.sbatch "$which" --quick --out "$out/slurm")
echo "submitted job array $job ($slices tasks)"
start=$SECONDS
while squeue -h -j "$job" 2>/dev/null | grep -q .; do sleep 1; done
echo "job array finished in $((SECONDS - start)) s"
sacct -j "$job" --format=JobID,State,Elapsed 2>/dev/null || true
cat "$out"/slurm-*.out
target/debug/sa experiment "$which" --quick --out "$out/slurm" > "$out/slurm.txt"
target/debug/sa experiment "$which" --quick --out "$out/one" > "$out/one.txt"
cmp "$out/slurm/lander-$which/$which.md" "$out/one/lander-$which/$which.md"
echo "the job array's table equals one process's, bit for bit ($out)"
