#!/usr/bin/env bash
# One trial of an hcmpc-train experiment as one task of a Slurm array job (docs/cluster.md).
# Task i runs `experiment NAME --trial i`: the seed of trial i is the configuration's seed + i,
# its own run directories, so tasks share nothing but the output folder, which must be on a
# file system every node sees. Submitted by scripts/slurm/submit.sh, which also queues `merge`
# after the last task.
#
#     sbatch --array=0-9 scripts/slurm/trial.sbatch BIN NAME OUT [experiment options…]
#
#SBATCH --job-name=hcmpc-trial
#SBATCH --cpus-per-task=2
#SBATCH --output=slurm-%x-%A_%a.out
set -euo pipefail
if [ $# -lt 3 ] || [ -z "${SLURM_ARRAY_TASK_ID:-}" ]; then
  echo "usage: sbatch --array=0-N $0 BIN NAME OUT [experiment options]" >&2
  exit 2
fi
bin=$1 name=$2 out=$3
shift 3
# One trial per task: its episodes take the task's cores.
exec "$bin" experiment "$name" --trial "$SLURM_ARRAY_TASK_ID" --jobs 1 --out "$out" "$@"
