#!/usr/bin/env bash
# Fans the trials of an hcmpc-train experiment out on a Slurm cluster (docs/cluster.md): an
# array job of one task per trial (scripts/slurm/trial.sbatch), then `merge` once every task
# has succeeded (`--dependency=afterok`; a failed task cancels it). The trainer is built once,
# here, and the tasks run that binary, so the nodes need no Rust toolchain, only the same file
# system.
#
#     scripts/slurm/submit.sh NAME OUT TRIALS [experiment options…] [-- sbatch options…]
#     scripts/slurm/submit.sh vs-safe-mpc /shared/experiments 10 --episodes 100 -- --partition=cpu
#
# Prints the two job ids (array, merge). `SBATCH_*` variables and the options after `--` go to
# both jobs (partition, account, time limit). HCMPC_TRAIN: a prebuilt binary instead.
set -euo pipefail
if [ $# -lt 3 ]; then
  echo "usage: $0 NAME OUT TRIALS [experiment options] [-- sbatch options]" >&2
  exit 2
fi
name=$1 out=$2 trials=$3
shift 3
exp=() sb=()
while [ $# -gt 0 ]; do
  if [ "$1" = "--" ]; then shift; sb=("$@"); break; fi
  exp+=("$1"); shift
done
case "$trials" in ''|*[!0-9]*|0) echo "$0: TRIALS must be a positive integer, not '$trials'" >&2; exit 2 ;; esac
root="$(cd "$(dirname "$0")/../.." && pwd)"
if [ -n "${HCMPC_TRAIN:-}" ]; then
  bin=$HCMPC_TRAIN
else
  (cd "$root" && cargo build --release -q -p hcmpc-train)
  bin="${CARGO_TARGET_DIR:-$root/target}/release/hcmpc-train"
fi
[ -x "$bin" ] || { echo "$0: no trainer binary at $bin" >&2; exit 1; }
mkdir -p "$out"
out="$(cd "$out" && pwd)"
logs="$out/slurm-logs"
mkdir -p "$logs"
array=$(sbatch --parsable "${sb[@]}" --array="0-$((trials - 1))" --output="$logs/%x-%A_%a.out" \
  "$root/scripts/slurm/trial.sbatch" "$bin" "$name" "$out" --trials "$trials" "${exp[@]}")
array=${array%%;*}
merge=$(sbatch --parsable "${sb[@]}" --job-name=hcmpc-merge --dependency="afterok:$array" --kill-on-invalid-dep=yes \
  --output="$logs/%x-%j.out" --cpus-per-task=1 \
  --wrap="$(printf '%q ' "$bin" merge "$name" --trials "$trials" --out "$out" "${exp[@]}")")
merge=${merge%%;*}
echo "array $array ($trials trials of $name), merge $merge (after the array succeeds); logs in $logs"
