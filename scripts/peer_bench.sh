#!/usr/bin/env bash
# The peer benchmark: hcmpc-core's full-K control step (step_bench, f32 and i16) against
# torch.compile of the same step (scripts/torch_step_bench.py), in one run on this machine,
# interleaved (hcmpc f32, torch, hcmpc i16 per size, ROUNDS rounds), compared as ratios of the
# same round. Prints the JSON lines as they come, then a table of medians over the rounds,
# the spread (min-max across rounds) and the ratios hcmpc / torch.compile.
#
#   scripts/peer_bench.sh                  # (K,H,N) = (256,10,64) and (1000,15,500), 3 rounds
#   ROUNDS=5 SIZES="256,10,64" scripts/peer_bench.sh
#
# Environment: TORCH_PYTHON (default /work/torchenv/bin/python), ROUNDS (3), STEPS (60, per
# run, median over them), SIZES ("256,10,64 1000,15,500"), TORCH_MODES
# ("eager,default,max-autotune-no-cudagraphs"; see torch_step_bench.py --help), OUT (the raw
# JSON lines; default a temporary file). The Rust side is the README's plain build:
# `cargo build --release`, RUSTFLAGS unset (run-time CPU dispatch picks the kernels).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
TORCH_PYTHON="${TORCH_PYTHON:-/work/torchenv/bin/python}"
ROUNDS="${ROUNDS:-3}"
STEPS="${STEPS:-60}"
SIZES="${SIZES:-256,10,64 1000,15,500}"
TORCH_MODES="${TORCH_MODES:-eager,default,max-autotune-no-cudagraphs}"
OUT="${OUT:-$(mktemp /tmp/peer_bench.XXXXXX.jsonl)}"

if ! "$TORCH_PYTHON" -c 'import torch' 2>/dev/null; then
    cat >&2 <<EOF
peer_bench: cannot import torch with TORCH_PYTHON=$TORCH_PYTHON:
$("$TORCH_PYTHON" -c 'import torch' 2>&1 | tail -1 || true)
Get torch in a venv outside the repository (PyPI; the Linux wheel pulls the CUDA libraries,
several GB; only the CPU is used), and a C++ compiler for torch.compile on CPU:
    python3 -m venv /work/torchenv && /work/torchenv/bin/pip install torch numpy
then run again (or point TORCH_PYTHON at a python that has torch).
EOF
    exit 2
fi

cd "$ROOT"
echo "peer_bench: building step_bench (cargo build --release, RUSTFLAGS unset)" >&2
env -u RUSTFLAGS -u CARGO_ENCODED_RUSTFLAGS cargo build --release -p hcmpc-core --example step_bench >&2
TARGET_DIR="$(cargo metadata --format-version 1 --no-deps | "$TORCH_PYTHON" -c 'import json,sys; print(json.load(sys.stdin)["target_directory"])')"
BENCH="$TARGET_DIR/release/examples/step_bench"

{
    echo "{\"meta\":\"machine\",\"cpu\":\"$(lscpu | sed -n 's/^Model name: *//p' | head -1)\",\"cpus\":$(nproc),\"avx512f\":$(grep -qw avx512f /proc/cpuinfo && echo true || echo false),\"avx512_vnni\":$(grep -qw avx512_vnni /proc/cpuinfo && echo true || echo false),\"torch\":\"$("$TORCH_PYTHON" -c 'import torch; print(torch.__version__)')\",\"load_before\":\"$(cut -d' ' -f1-3 /proc/loadavg)\",\"date\":\"$(date -u +%FT%TZ)\"}"
} | tee "$OUT"

tag() { # round < JSON lines: adds the round to each line
    sed -e "s/^{/{\"round\":$1,/"
}

for r in $(seq 1 "$ROUNDS"); do
    for size in $SIZES; do
        IFS=, read -r k h n <<<"$size"
        "$BENCH" --k "$k" --h "$h" --hidden "$n" --steps "$STEPS" | sed 's/^{/{"impl":"hcmpc",/' | tag "$r" | tee -a "$OUT"
        "$TORCH_PYTHON" "$ROOT/scripts/torch_step_bench.py" --k "$k" --h "$h" --hidden "$n" --steps "$STEPS" \
            --modes "$TORCH_MODES" 2>/dev/null | tag "$r" | tee -a "$OUT" || true
        "$BENCH" --k "$k" --h "$h" --hidden "$n" --steps "$STEPS" --precision i16 | sed 's/^{/{"impl":"hcmpc",/' | tag "$r" | tee -a "$OUT"
    done
done
echo "{\"meta\":\"end\",\"load_after\":\"$(cut -d' ' -f1-3 /proc/loadavg)\",\"date\":\"$(date -u +%FT%TZ)\"}" | tee -a "$OUT"

echo "peer_bench: raw lines in $OUT" >&2
"$TORCH_PYTHON" - "$OUT" <<'EOF'
import json, statistics, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
meta = rows[0]
runs = [r for r in rows if "meta" not in r and "error" not in r and r.get("mode") == "full"]
for r in rows:
    if "error" in r:
        print(f"torch {r['backend']} at {r['k']},{r['h']},{r['hidden']}: {r['error']}")
def col(r):
    if r["impl"] == "hcmpc":
        return "hcmpc " + r["precision"]
    return "torch " + r["backend"]
sizes = sorted({(r["k"], r["h"], r["hidden"]) for r in runs})
cols = []
for r in runs:
    if col(r) not in cols:
        cols.append(col(r))
print()
print(f"machine: {meta['cpu']}, {meta['cpus']} CPUs, avx512f {meta['avx512f']}, avx512_vnni "
      f"{meta['avx512_vnni']}; torch {meta['torch']}; load before {meta['load_before']}, after {rows[-1].get('load_after')}")
rf = {r.get("rustflags") for r in runs if r["impl"] == "hcmpc"}
kern = {(r.get("kernel"), r.get("i16_kernel")) for r in runs if r["impl"] == "hcmpc"}
print(f"hcmpc: rustflags {rf}, kernels {kern}; one thread each; median of the per-run medians over the rounds [min-max across rounds]")
print()
print("| K, H, N | " + " | ".join(c + " (µs)" for c in cols) + " | f32 / torch.compile | i16 / torch.compile |")
print("|---" * (len(cols) + 3) + "|")
def fmt(v):
    return f"{v:,.0f}".replace(",", " ") if v >= 1000 else f"{v:.1f}"
for s in sizes:
    cells = []
    per = {}
    for c in cols:
        by_round = {r["round"]: r["us_per_step"] for r in runs if (r["k"], r["h"], r["hidden"]) == s and col(r) == c}
        per[c] = by_round
        v = list(by_round.values())
        cells.append(f"{fmt(statistics.median(v))} [{fmt(min(v))}-{fmt(max(v))}]" if v else "-")
    ratios = []
    for p in ("hcmpc f32", "hcmpc i16"):
        t = per.get("torch compile", {})
        q = [per.get(p, {})[k] / t[k] for k in t if k in per.get(p, {})]
        ratios.append(f"{statistics.median(q):.2f} [{min(q):.2f}-{max(q):.2f}]" if q else "-")
    print(f"| {s[0]}, {s[1]}, {s[2]} | " + " | ".join(cells) + " | " + " | ".join(ratios) + " |")
print()
print("ratios: per round (hcmpc run and torch run of the same round, back to back), median [min-max] over the rounds")
EOF
