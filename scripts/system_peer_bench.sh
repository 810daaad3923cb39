#!/usr/bin/env bash
# The half-cheetah peer benchmark: hcmpc-core's random-shooting step (system_step_bench) against
# the same step in PyTorch, eager and torch.compile (scripts/torch_system_step_bench.py), in one
# run on this machine, interleaved (hcmpc, then torch's modes, per size, ROUNDS rounds),
# compared as ratios of the same round. First (CHECK=1) it exports CHECK_STEPS steps of each size
# from Rust and replays them through torch's rollout: the chosen index must agree. Prints the
# JSON lines as they come, then a table of medians over the rounds, the spread (min-max across
# rounds), the ratios hcmpc / torch.compile and what a 1000-step episode costs.
#
#   scripts/system_peer_bench.sh              # (K,H,N) = (1000,10,500) and (1000,10,128), 3 rounds
#   ROUNDS=5 SIZES="1000,10,500" CHECK=0 taskset -c 1 chrt -f 50 scripts/system_peer_bench.sh
#
# Environment: TORCH_PYTHON (default /work/torchenv/bin/python), ROUNDS (3), STEPS (40, per
# run, median over them), SIZES ("1000,10,500 1000,10,128"), TORCH_MODES
# ("eager,default,max-autotune-no-cudagraphs"; see torch_system_step_bench.py --help), CHECK (1),
# CHECK_STEPS (10), OUT (the raw JSON lines; default a temporary file). The Rust side is the
# README's plain build: `cargo build --release`, RUSTFLAGS unset (run-time CPU dispatch picks the
# kernels).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
TORCH_PYTHON="${TORCH_PYTHON:-/work/torchenv/bin/python}"
ROUNDS="${ROUNDS:-3}"
STEPS="${STEPS:-40}"
SIZES="${SIZES:-1000,10,500 1000,10,128}"
TORCH_MODES="${TORCH_MODES:-eager,default,max-autotune-no-cudagraphs}"
CHECK="${CHECK:-1}"
CHECK_STEPS="${CHECK_STEPS:-10}"
OUT="${OUT:-$(mktemp /tmp/system_peer_bench.XXXXXX.jsonl)}"

if ! "$TORCH_PYTHON" -c 'import torch, numpy' 2>/dev/null; then
    cat >&2 <<EOF
system_peer_bench: cannot import torch and numpy with TORCH_PYTHON=$TORCH_PYTHON:
$("$TORCH_PYTHON" -c 'import torch, numpy' 2>&1 | tail -1 || true)
Get them in a venv outside the repository (PyPI; the Linux wheel pulls the CUDA libraries,
several GB; only the CPU is used), and a C++ compiler for torch.compile on CPU:
    python3 -m venv /work/torchenv && /work/torchenv/bin/pip install torch numpy
then run again (or point TORCH_PYTHON at a python that has torch).
EOF
    exit 2
fi

cd "$ROOT"
echo "system_peer_bench: building system_step_bench (cargo build --release, RUSTFLAGS unset)" >&2
env -u RUSTFLAGS -u CARGO_ENCODED_RUSTFLAGS cargo build --release -p hcmpc-core --example system_step_bench >&2
TARGET_DIR="$(cargo metadata --format-version 1 --no-deps | "$TORCH_PYTHON" -c 'import json,sys; print(json.load(sys.stdin)["target_directory"])')"
BENCH="$TARGET_DIR/release/examples/system_step_bench"
TORCH_BENCH="$ROOT/scripts/torch_system_step_bench.py"

echo "{\"meta\":\"machine\",\"cpu\":\"$(lscpu | sed -n 's/^Model name: *//p' | head -1)\",\"cpus\":$(getconf _NPROCESSORS_ONLN),\"affinity\":\"$(taskset -cp $$ 2>/dev/null | sed 's/.*: //')\",\"policy\":\"$(chrt -p $$ 2>/dev/null | sed -n 's/.*policy: //p')\",\"kernel\":\"$(uname -r)\",\"avx512f\":$(grep -qw avx512f /proc/cpuinfo && echo true || echo false),\"torch\":\"$("$TORCH_PYTHON" -c 'import torch; print(torch.__version__)')\",\"load_before\":\"$(cut -d' ' -f1-3 /proc/loadavg)\",\"date\":\"$(date -u +%FT%TZ)\"}" | tee "$OUT"

tag() { # round < JSON lines: adds the round to each line
    sed -e "s/^{/{\"round\":$1,/"
}

if [ "$CHECK" = 1 ]; then
    EXPORT="$(mktemp /tmp/system_peer_bench.XXXXXX.bin)"
    trap 'rm -f "$EXPORT"' EXIT
    for size in $SIZES; do
        IFS=, read -r k h n <<<"$size"
        "$BENCH" --k "$k" --h "$h" --hidden "$n" --export "$EXPORT" --export-steps "$CHECK_STEPS" 2>/dev/null
        "$TORCH_PYTHON" "$TORCH_BENCH" --check "$EXPORT" --modes "$TORCH_MODES" 2>/dev/null | tag 0 | tee -a "$OUT" || true
    done
fi

for r in $(seq 1 "$ROUNDS"); do
    for size in $SIZES; do
        IFS=, read -r k h n <<<"$size"
        "$BENCH" --k "$k" --h "$h" --hidden "$n" --steps "$STEPS" | tag "$r" | tee -a "$OUT"
        "$TORCH_PYTHON" "$TORCH_BENCH" --k "$k" --h "$h" --hidden "$n" --steps "$STEPS" \
            --modes "$TORCH_MODES" 2>/dev/null | tag "$r" | tee -a "$OUT" || true
    done
done
echo "{\"meta\":\"end\",\"load_after\":\"$(cut -d' ' -f1-3 /proc/loadavg)\",\"date\":\"$(date -u +%FT%TZ)\"}" | tee -a "$OUT"

echo "system_peer_bench: raw lines in $OUT" >&2
"$TORCH_PYTHON" - "$OUT" <<'EOF'
import json, statistics, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
meta = rows[0]
runs = [r for r in rows if "meta" not in r and "error" not in r and "check" not in r]
checks = [r for r in rows if "check" in r]
for r in rows:
    if "error" in r:
        print(f"torch {r['backend']} at {r['k']},{r['h']},{r['hidden']}: {r['error']}")
def col(r):
    return "hcmpc" if r["impl"] == "hcmpc" else "torch " + r["backend"]
sizes = sorted({(r["k"], r["h"], r["hidden"]) for r in runs}, reverse=True)
cols = []
for r in runs:
    if col(r) not in cols:
        cols.append(col(r))
print()
print(f"machine: {meta['cpu']}, {meta['cpus']} CPUs (this run on CPUs {meta['affinity']}, {meta['policy']}), Linux {meta['kernel']}, "
      f"avx512f {meta['avx512f']}; torch {meta['torch']}; "
      f"load before {meta['load_before']}, after {rows[-1].get('load_after')}")
rf = {r.get("rustflags") for r in runs if r["impl"] == "hcmpc"}
kern = {r.get("kernel") for r in runs if r["impl"] == "hcmpc"}
print(f"hcmpc: rustflags {rf}, kernel {kern}; one thread each; median of the per-run medians over the rounds [min-max across rounds]")
if checks:
    print()
    print("agreement (Rust's exported steps replayed through torch's rollout):")
    for c in checks:
        print(f"  {c['k']}, {c['h']}, {c['hidden']} {c['backend']}: same index in {c['same_index']} of {c['steps']} steps; "
              f"|cost diff| at Rust's choice <= {c['max_abs_cost_diff_at_rust_best']:.3g}; smallest first-second gap {c['min_gap_first_second']:.3g}")
print()
peers = [c for c in ("torch compile", "torch compile-max-autotune-no-cudagraphs") if c in cols]
print("| K, H, N | " + " | ".join(c + " (µs)" for c in cols) + " | " + " | ".join(f"hcmpc / {p[6:]}" for p in peers)
      + " | 1000-step episode, hcmpc (s) |")
print("|---" * (len(cols) + len(peers) + 2) + "|")
def fmt(v):
    return f"{v:,.0f}".replace(",", " ") if v >= 1000 else f"{v:.1f}"
for s in sizes:
    cells, per = [], {}
    for c in cols:
        by_round = {r["round"]: r["us_per_step"] for r in runs if (r["k"], r["h"], r["hidden"]) == s and col(r) == c}
        per[c] = by_round
        v = list(by_round.values())
        cells.append(f"{fmt(statistics.median(v))} [{fmt(min(v))}-{fmt(max(v))}]" if v else "-")
    ratios = []
    for p in peers:
        t, h = per.get(p, {}), per.get("hcmpc", {})
        q = [h[k] / t[k] for k in t if k in h]
        ratios.append(f"{statistics.median(q):.2f} [{min(q):.2f}-{max(q):.2f}]" if q else "-")
    h = list(per.get("hcmpc", {}).values())
    episode = f"{statistics.median(h) * 1000 / 1e6:.1f}" if h else "-"
    print(f"| {s[0]}, {s[1]}, {s[2]} | " + " | ".join(cells) + " | " + " | ".join(ratios) + f" | {episode} |")
print()
print("ratios: per round (hcmpc run and torch run of the same round, back to back), median [min-max] over the rounds")
EOF
