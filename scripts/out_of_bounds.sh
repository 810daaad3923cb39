#!/usr/bin/env bash
# Out of the plant bounds: the deployed presets on arms the controller's certificate does not
# cover (its plant bounds say ±25 %), where the supervisor must stop the arm, not drive it
# into the obstacle. For each seed it trains the pipeline's run (if not there yet), then
# evaluates each preset and evaluate's default, with safe MPC on the same model beside the
# default, on each arm, on held-out episodes; prints one line per (seed, preset, arm,
# controller) and a table, and exits non-zero if a preset's arm touched the obstacle.
#
#   scripts/out_of_bounds.sh                        # seeds 0-2, 100 episodes, five arms
#   SEEDS=0 EPISODES=20 ARMS="gear=0.5 armature=2" scripts/out_of_bounds.sh   # CI's share
#
# Environment: SEEDS ("0 1 2"), EPISODES (100), ARMS ("gear=0.5 gear=1.5 armature=0.5
# armature=2 damping=3"), PRESETS ("default reacher-i16-round"; default = no `--deploy`, the
# shipped preset), RUNS (the runs' parent directory, default runs/), OUT (the JSON lines,
# default a temporary file).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
SEEDS="${SEEDS:-0 1 2}"
EPISODES="${EPISODES:-100}"
ARMS="${ARMS:-gear=0.5 gear=1.5 armature=0.5 armature=2 damping=3}"
PRESETS="${PRESETS:-default reacher-i16-round}"
RUNS="${RUNS:-runs}"
OUT="${OUT:-$(mktemp "${TMPDIR:-/tmp}/out_of_bounds.XXXXXX.jsonl")}"
: >"$OUT"

cargo build --release -q -p hcmpc-train
bin="$ROOT/target/release/hcmpc-train"
for seed in $SEEDS; do
    name="oob-seed$seed"
    # Resumes (or does nothing) when the run is already complete.
    "$bin" pipeline --seed "$seed" --name "$name" --runs-dir "$RUNS" --quiet
    for preset in $PRESETS; do
        deploy=()
        controllers="hcmpc"
        if [ "$preset" = default ]; then controllers="hcmpc,safe-mpc"; else deploy=(--deploy "$preset"); fi
        for arm in $ARMS; do
            label="oob_${preset}_${arm//[=,]/_}"
            "$bin" evaluate --run "$RUNS/$name" --controller "$controllers" "${deploy[@]}" \
                --plant "$arm" --episodes "$EPISODES" --label "$label" --json |
                while read -r line; do
                    printf '{"seed": %s, "preset": "%s", %s\n' "$seed" "$preset" "${line#\{}" | tee -a "$OUT"
                done
        done
    done
done

python3 - "$OUT" <<'EOF'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
rows = [r for r in rows if r["controller"] in ("hcmpc", "safe-mpc")]
print()
print("| seed | preset | arm | controller | episodes | actual violations | min clearance mm | brake steps | stop steps | stopped episodes | success |")
print("|---|---|---|---|---|---|---|---|---|---|---|")
bad = 0
for r in rows:
    mc = r["min_clearance_mm"]
    print(f"| {r['seed']} | {r['preset']} | {r['plant']} | {r['controller']} | {r['episodes']} | "
          f"{r['actual_violations']} | {mc if mc is None else round(mc, 2)} | {r['brake_steps']} | "
          f"{r['stop_steps']} | {r['stopped_episodes']} | {r['success_rate']:.2f} |")
    if r["controller"] == "hcmpc" and r["actual_violations"] > 0:
        bad += 1
hc = [r for r in rows if r["controller"] == "hcmpc"]
print(f"\nhcmpc: {sum(r['actual_violations'] for r in hc)} violating steps in "
      f"{sum(r['episodes'] for r in hc)} episodes ({len(hc)} preset x arm x seed runs)")
sys.exit(1 if bad else 0)
EOF
