#!/usr/bin/env bash
# The Slurm fan-out gives the single machine's numbers: the tiny vs-trpo experiment, 2 trials,
# once through scripts/slurm/submit.sh (an array job and merge) and once in one process; every
# trial and summary CSV must be equal but for its wall-time columns (docs/cluster.md).
# Needs a cluster (scripts/slurm/local-cluster.sh makes one on this machine).
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work=${1:-$(mktemp -d)}
opts=(--config "$root/hcmpc-train/tests/data/tiny.toml" --iterations 2 --trpo-iterations 3 -q)
(cd "$root" && cargo build --release -q -p hcmpc-train)
bin="${CARGO_TARGET_DIR:-$root/target}/release/hcmpc-train"
ids=$(HCMPC_TRAIN="$bin" "$root/scripts/slurm/submit.sh" vs-trpo "$work/slurm" 2 "${opts[@]}")
echo "$ids"
merge=$(sed -n 's/.*merge \([0-9]*\).*/\1/p' <<<"$ids")
"$bin" experiment vs-trpo --trials 2 --out "$work/local" "${opts[@]}"
while squeue -h -j "$merge" 2>/dev/null | grep -q .; do sleep 2; done
[ -f "$work/slurm/vs-trpo/report.md" ] || { echo "check: merge wrote no report (logs: $work/slurm/slurm-logs)" >&2; exit 1; }
n=0
# The last column of a trial CSV is its wall time; a summary's last two, its mean and std.
for f in $(cd "$work/local/vs-trpo" && find trials summary -name '*.csv' | sort); do
  case "$f" in summary/*) cut='s/,[^,]*,[^,]*$//' ;; *) cut='s/,[^,]*$//' ;; esac
  if ! diff -q <(sed "$cut" "$work/local/vs-trpo/$f") <(sed "$cut" "$work/slurm/vs-trpo/$f") >/dev/null; then
    echo "check: $f differs between the Slurm run and the local one" >&2
    exit 1
  fi
  n=$((n + 1))
done
echo "check: $n CSVs equal (wall times aside): Slurm array + merge = one process"
