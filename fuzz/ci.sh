#!/usr/bin/env bash
# Builds the cargo-fuzz targets with nightly and runs each for a bounded time.
#
#   fuzz/ci.sh [SECONDS]      # SECONDS per target, default 60
#
# Installs cargo-fuzz from crates.io if it is missing. Each target starts from a temporary copy
# of its committed seed corpus (fuzz/corpus/<target>, so CI never grows it) plus the saved
# reproducers (fuzz/regressions/<target>, read only), runs one target at a time, and the script
# exits non-zero on any crash, property violation, timeout or out-of-memory. Per target it
# prints executions, exec/s and libFuzzer's coverage counters (cov: edges, ft: features).
# A crashing input is printed in base64 so it can be recovered from a CI log.
#
# Environment: CARGO_TARGET_DIR (default fuzz/target), FUZZ_TARGETS (default all five),
# FUZZ_SANITIZER (cargo fuzz -s: address (default) or none).
set -euo pipefail

secs="${1:-60}"
case "$secs" in '' | *[!0-9]*) echo "usage: fuzz/ci.sh [SECONDS]" >&2; exit 2 ;; esac
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
cd "$here"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$here/target}"
targets="${FUZZ_TARGETS:-safety_filter blob planner_step qblob scene}"
sanitizer="${FUZZ_SANITIZER:-address}"

if ! rustup run nightly rustc --version >/dev/null 2>&1; then
    echo "fuzz/ci.sh: no nightly toolchain (cargo-fuzz needs one: rustup toolchain install nightly)" >&2
    exit 1
fi
if ! cargo fuzz --version >/dev/null 2>&1; then
    echo "== installing cargo-fuzz from crates.io"
    env -u CARGO_TARGET_DIR cargo install cargo-fuzz --locked
fi
echo "== $(cargo fuzz --version), $(rustup run nightly rustc --version)"

echo "== building fuzz targets (nightly, sanitizer: $sanitizer)"
cargo +nightly fuzz build -s "$sanitizer"

work="$(mktemp -d "${TMPDIR:-/tmp}/hcmpc-fuzz-ci.XXXXXX")"
trap 'rm -rf "$work"' EXIT
status=0
summary=()
for t in $targets; do
    mkdir -p "$work/corpus/$t" "$work/artifacts/$t"
    cp -r corpus/"$t"/. "$work/corpus/$t/"
    seeds=("$work/corpus/$t")
    if [ -d "regressions/$t" ] && [ -n "$(ls -A "regressions/$t")" ]; then
        seeds+=("regressions/$t")
    fi
    log="$work/$t.log"
    echo "== fuzzing $t for ${secs}s (seeds: $(ls "$work/corpus/$t" | wc -l) corpus files${seeds[1]:+, $(ls "regressions/$t" | wc -l) reproducers})"
    rc=0
    cargo +nightly fuzz run -s "$sanitizer" "$t" "${seeds[@]}" -- \
        -max_total_time="$secs" -timeout=20 -rss_limit_mb=2048 -print_final_stats=1 \
        -artifact_prefix="$work/artifacts/$t/" >"$log" 2>&1 || rc=$?
    execs="$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)"
    rate="$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)"
    cov="$(grep -oE 'cov: [0-9]+ ft: [0-9]+' "$log" | tail -1 || true)"
    line="$t: ${execs:-?} executions, ${rate:-?} exec/s, ${cov:-cov: ?}"
    if [ "$rc" -ne 0 ]; then
        status=1
        line="$line  FAILED (exit $rc)"
        echo "---- $t: the violated property / crash"
        grep -A4 -E "panicked at|ERROR: (libFuzzer|AddressSanitizer)|SUMMARY" "$log" | head -40 || true
        echo "---- $t: last lines of the libFuzzer log"
        grep -vE '^(#[0-9]+|INFO:|MERGE|    #[0-9]+ )' "$log" | tail -20 || true
        for f in "$work/artifacts/$t"/*; do
            [ -f "$f" ] || continue
            echo "---- reproducer $(basename "$f") (base64; save it under fuzz/regressions/$t/):"
            base64 -w0 "$f"
            echo
        done
    fi
    echo "$line"
    summary+=("$line")
done

echo "== fuzz summary (${secs}s per target)"
printf '%s\n' "${summary[@]}"
if [ "$status" -ne 0 ]; then
    echo "fuzz/ci.sh: a fuzz target failed" >&2
fi
exit "$status"
