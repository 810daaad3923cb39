#!/usr/bin/env bash
# The Cortex-M7 firmware in CI: builds the firmware and the no-panic binary for
# thumbv7em-none-eabihf, runs the firmware under QEMU (mps2-an500, cortex-m7, -icount shift=0),
# checks its decisions against the host reference and its figures against the budgets of
# the firmware (the deployed mode: Supervisor::step with 64 candidates per step at most, its
# worst step within the step budget), prints them, and exits non-zero on any failure. Called
# by .ci/run; runs alone too:
#
#     bash examples/firmware/ci.sh
#
# Environment: FIRMWARE_TARGET_DIR (default target/firmware), QEMU_TIMEOUT (s, default 300),
# STRICT_PROFILE=1 to fail when the full profile (K=128, H=10) exceeds the step budget,
# PROVENANCE=0 to skip regenerating the controller with the trainer (on by default).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
target_dir="${FIRMWARE_TARGET_DIR:-$root/target/firmware}"
qemu_timeout="${QEMU_TIMEOUT:-300}"
strict_profile="${STRICT_PROFILE:-0}"
provenance="${PROVENANCE:-1}"
elf_dir="$target_dir/thumbv7em-none-eabihf/release"
controller="$root/examples/firmware-controller"
out="$target_dir/ci"

# Budgets: 50 Hz on a 480 MHz Cortex-M7 at one instruction per cycle.
BUDGET_STEP=9600000          # instructions per full-K round; per deployed step, all included
DEPLOY_BUDGET=64             # the deployed mode's candidates per step (scenario::DEPLOY_BUDGET)
BUDGET_MAC_MILLI=1300        # dense kernel, instructions per multiply-accumulate x 1000
BUDGET_I16_MAC_MILLI=700     # int16 block kernel, 64x64 layers, the same unit
BUDGET_STACK=16384           # bytes of stack for one control step
# The full profile (K=128, H=10) does not fit BUDGET_STEP (see docs/firmware.md); this ceiling only
# catches regressions of it. Its worst step depends on the trained weights (how close the
# candidates run to the obstacle: bisection checks): 15.5 M with one controller, 17.1 M with
# the next (median 15.3 / 15.4 M).
PROFILE_CEILING=18000000

failures=0
fail() {
  echo "FAIL: $*"
  failures=$((failures + 1))
}
step() { printf '\n--- firmware: %s\n' "$*"; }

step "tools (Debian: rustc-web cargo-web rust-web-src lld qemu-system-arm binutils-arm-none-eabi)"
pkgs="rustc-web cargo-web rust-web-src lld qemu-system-arm binutils-arm-none-eabi"
if ! dpkg -s $pkgs >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ]; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $pkgs >/dev/null
  else
    echo "missing Debian packages: $pkgs (see docs/cortex-m7.md)"
    exit 1
  fi
fi
mkdir -p "$out"

# Host side: the stable toolchain of the workspace, not Debian's.
host_cargo() { env -u RUSTC -u RUSTC_BOOTSTRAP cargo "$@"; }
# Target side: Debian's rustc with the core sources (-Z build-std=core, set in .cargo/config.toml).
fw_cargo() { (cd "$here" && RUSTC=/usr/bin/rustc RUSTC_BOOTSTRAP=1 /usr/bin/cargo "$@"); }

if [ "$provenance" = 1 ]; then
  step "provenance: the trainer regenerates the controller crate's controller.blob and src/weights.rs (regenerate.sh)"
  t0=$SECONDS
  rm -rf "$out/provenance"
  if RUNS_DIR="$out/provenance/runs" bash "$here/regenerate.sh" "$out/provenance" >"$out/provenance.log" 2>&1; then
    for f in controller.blob src/weights.rs; do
      if cmp -s "$out/provenance/$f" "$controller/$f"; then
        echo "examples/firmware-controller/$f is what the trainer exports"
      else
        fail "examples/firmware-controller/$f differs from the trainer's export; regenerate with: bash examples/firmware/regenerate.sh (and review the diff)"
      fi
    done
  else
    cat "$out/provenance.log"
    fail "regenerate.sh failed"
  fi
  echo "provenance check: $((SECONDS - t0)) s"
else
  step "provenance: skipped (PROVENANCE=0)"
fi

step "host reference (tests/examples/firmware_reference.rs)"
host_cargo build --release -q -p hcmpc-tests --example firmware_reference --manifest-path "$root/Cargo.toml"
ref_bin="$root/target/release/examples/firmware_reference"
[ -n "${CARGO_TARGET_DIR:-}" ] && ref_bin="$CARGO_TARGET_DIR/release/examples/firmware_reference"
"$ref_bin" run "$controller/controller.blob" | tee "$out/reference.txt"

step "build: firmware and no-panic binary (LTO, panic handler calls an undefined symbol)"
fw_cargo build --release --locked --target-dir "$target_dir" --bin hcmpc-firmware
# A binary left by an earlier build must not stand in for one that no longer links.
rm -f "$elf_dir/nopanic"
if fw_cargo build --release --locked --target-dir "$target_dir" --bin nopanic 2>"$out/nopanic.log"; then
  echo "no-panic check: nopanic links, so no panicking branch is reachable from the control steps (training and deployed), the blob loader or the filter"
else
  cat "$out/nopanic.log"
  fail "no-panic check: nopanic does not link (a panicking branch is reachable, see the undefined symbol above)"
fi
# The canary: a deliberate panic must make the same binary fail to link.
if fw_cargo build --release --locked --target-dir "$target_dir" --bin nopanic --features canary \
  >"$out/canary.log" 2>&1; then
  fail "no-panic canary linked: the check cannot see a panic"
elif grep -q "undefined symbol: hcmpc_panic_is_reachable" "$out/canary.log"; then
  echo "no-panic canary: a deliberate out-of-range index fails the link, as it must"
else
  cat "$out/canary.log"
  fail "no-panic canary failed for another reason than the undefined symbol"
fi
# The int16 network's paths through the same check.
if fw_cargo build --release --locked --target-dir "$target_dir" --bin nopanic --features int16 2>"$out/nopanic-int16.log"; then
  echo "no-panic check, int16: nopanic --features int16 links (QMlp::from_parts, forward_block_q, forward_q)"
else
  cat "$out/nopanic-int16.log"
  fail "no-panic check, int16: nopanic --features int16 does not link (a panicking branch is reachable)"
fi
# Leave the real nopanic binary in place (the canary build overwrote it).
fw_cargo build --release --locked --target-dir "$target_dir" --bin nopanic 2>/dev/null || true

step "run under QEMU: qemu-system-arm -machine mps2-an500 -cpu cortex-m7 -icount shift=0"
set +e
timeout "$qemu_timeout" qemu-system-arm -cpu cortex-m7 -machine mps2-an500 -nographic \
  -semihosting-config enable=on,target=native -icount shift=0 \
  -kernel "$elf_dir/hcmpc-firmware" </dev/null >"$out/firmware.txt" 2>&1
rc=$?
set -e
cat "$out/firmware.txt"
[ "$rc" = 0 ] || fail "firmware exited with status $rc (124: timeout after ${qemu_timeout}s)"
grep -q "^fw done" "$out/firmware.txt" || fail "firmware did not finish"

# `field LINE-PREFIX KEY FILE`: the value of KEY= on the first line starting with LINE-PREFIX.
field() { grep -m1 "^$1" "$3" | grep -o " $2=[^ ]*" | head -1 | cut -d= -f2; }

step "the flash static: checked, equal to the blob's controller bit for bit"
[ "$(field "fw static" check "$out/firmware.txt")" = ok ] || fail "weights::CONTROLLER.check() failed"
[ "$(field "fw static" equals_blob "$out/firmware.txt")" = ok ] ||
  fail "weights::CONTROLLER differs from the blob's controller"

step "decisions: firmware = host (same weights, same seed)"
deployed="deployed-easy deployed-adversarial"
for mode in full lazy $deployed; do
  ref="$(grep -m1 "^ref $mode checksum=" "$out/reference.txt" | cut -d' ' -f3-)"
  fw="$(grep -m1 "^fw $mode checksum=" "$out/firmware.txt" | cut -d' ' -f3- || true)"
  if [ -n "$ref" ] && [ "$ref" = "$fw" ]; then
    echo "$mode: identical: $fw"
  else
    fail "$mode: firmware '$fw' != host '$ref'"
  fi
  case "$mode" in
    full | lazy) zero="errors violations" ;;
    *) zero="errors uncertified_after delta_violations collisions bad_actions odd_candidates degraded" ;;
  esac
  for k in $zero; do
    [ "$(field "fw $mode checksum" $k "$out/firmware.txt")" = 0 ] || fail "$mode: $k != 0"
  done
done

step "the deployed mode (Supervisor::step under plant = model): certified, within its budget, exercised"
for mode in $deployed; do
  line="fw $mode checksum"
  first="$(field "$line" first_certified "$out/firmware.txt")"
  cmax="$(field "$line" candidates_max "$out/firmware.txt")"
  [ -n "$first" ] && [ "$first" != none ] || fail "$mode: no step was ever certified"
  { [ -n "$cmax" ] && [ "$cmax" -le "$DEPLOY_BUDGET" ]; } ||
    fail "$mode: a step rolled out ${cmax:-?} > $DEPLOY_BUDGET candidates"
  echo "$mode: first certified step $first; after it every step certified" \
    "(uncertified_after=$(field "$line" uncertified_after "$out/firmware.txt")), 0 states closer than δ," \
    "0 collisions; candidates per step at most $cmax"
done
# The adversarial scenario must keep exercising what the budget is about: steps that spend
# the whole budget (two chunks), backups that re-check the plan's remainder, and brake phases.
line="fw deployed-adversarial checksum"
[ "$(field "$line" first_certified "$out/firmware.txt")" = 0 ] ||
  fail "deployed-adversarial: the first step is not certified (pick a recoverable start, examples/firmware-scenario)"
[ "$(field "$line" candidates_max "$out/firmware.txt")" = "$DEPLOY_BUDGET" ] ||
  fail "deployed-adversarial: no step spent the whole budget (scenario no longer adversarial)"
for k in new_plan backup; do
  n="$(field "$line" $k "$out/firmware.txt")"
  [ -n "$n" ] && [ "$n" -gt 0 ] || fail "deployed-adversarial: no $k step (scenario no longer exercises it)"
done
# A brake phase needs H steps in a row without a new plan; a controller that always finds one
# sooner never reaches it. Its step is a new-plan attempt plus one stop box, no more than a
# backup step (the remainder's re-check), so it is reported, not required.
n="$(field "$line" brake_phase "$out/firmware.txt")"
[ -n "$n" ] && [ "$n" -gt 0 ] || echo "deployed-adversarial: no brake-phase step with this controller (reported, not required)"
for mode in full lazy; do
  ref="$(field "ref short $mode" checksum "$out/reference.txt")"
  st="$(field "fw short $mode" static_checksum "$out/firmware.txt")"
  bl="$(field "fw short $mode" blob_checksum "$out/firmware.txt")"
  if [ -n "$ref" ] && [ "$st" = "$ref" ] && [ "$bl" = "$ref" ]; then
    echo "short $mode: flash static = blob's RAM copy = host: $ref"
  else
    fail "short $mode: static '$st', blob '$bl', host '$ref'"
  fi
done
[ "$(field "fw selfcheck" block_equals_single "$out/firmware.txt")" = ok ] ||
  fail "block kernel differs from the single-input kernel on the target"
ref_crc="$(field "ref blob" payload_crc "$out/reference.txt")"
[ "$(field "fw blob" payload_crc "$out/firmware.txt")" = "$ref_crc" ] || fail "blob payload CRC differs"

step "budgets"
le() { [ -n "$1" ] && [ "$1" -le "$2" ]; }
millions() { awk -v v="$1" 'BEGIN { printf "%.2f M", v / 1e6 }'; }
report() { printf '  %-58s %14s  %s\n' "$1" "$2" "$3"; }

mac="$(field "fw kernel dense64x64_block" instr_per_mac_milli "$out/firmware.txt")"
if le "$mac" "$BUDGET_MAC_MILLI"; then v=ok; else v=EXCEEDED; fail "dense kernel $mac/1000 > $BUDGET_MAC_MILLI/1000 instructions per MAC"; fi
report "dense kernel 64x64 block, instructions/MAC (<= 1.300)" "$(awk -v v="$mac" 'BEGIN { printf "%.3f", v / 1000 }')" "$v"
[ "$(field "fw filter" sqrtf "$out/firmware.txt")" = ok ] || fail "vsqrt.f32 differs from libm's sqrtf on the target"
# The core's square root must be the instruction on this build (target-cpu=cortex-m7), not a
# silent fallback to libm's integer routine (which the check above would then compare with itself).
[ "$(field "fw filter" hw_sqrt "$out/firmware.txt")" = true ] || fail "hcmpc_core::lanes::sqrtf is not vsqrt.f32 on this build"
report "filter: one clearance, instructions" "$(field "fw filter" clearance_instructions "$out/firmware.txt")" "(reported)"
report "filter: one bisection check (deployed, near miss), instructions" "$(field "fw filter" instructions_per_check "$out/firmware.txt")" "(reported)"
report "filter: one check of second order (a round's filter, near miss), instructions" "$(field "fw filter" second_order_instructions_per_check "$out/firmware.txt")" "($(field "fw filter" second_order_checks "$out/firmware.txt") checks where the deployed filter spends $(field "fw filter" checks "$out/firmware.txt"); reported)"

stack=0
for mode in full lazy $deployed; do
  s="$(field "fw $mode steps" stack_peak_bytes "$out/firmware.txt")"
  [ -n "$s" ] && [ "$s" -gt "$stack" ] && stack="$s"
done
if le "$stack" "$BUDGET_STACK"; then v=ok; else v=EXCEEDED; fail "stack $stack > $BUDGET_STACK bytes"; fi
report "stack of one control step, bytes (<= 16384)" "$stack" "$v"

for mode in full lazy; do
  line="fw $mode steps"
  min="$(field "$line" instructions_min "$out/firmware.txt")"
  med="$(field "$line" instructions_median "$out/firmware.txt")"
  max="$(field "$line" instructions_max "$out/firmware.txt")"
  report "$mode K=128 H=10 instructions/step min / median" "$(millions "$min")" "/ $(millions "$med")"
  report "$mode K=128 H=10 instructions/step max" "$(millions "$max")" ""
done
full_max="$(field "fw full steps" instructions_max "$out/firmware.txt")"
full_rounds="$(field "fw full checksum" max_rounds "$out/firmware.txt")"
per_round=$((full_max / ${full_rounds:-1}))
if le "$per_round" "$BUDGET_STEP"; then
  v=ok
else
  v="NOT MET (known: K=128 H=10 does not fit; see the fit lines and docs/firmware.md)"
  [ "$strict_profile" = 1 ] && fail "full K=128 H=10: $per_round instructions per round > $BUDGET_STEP"
  le "$per_round" "$PROFILE_CEILING" || fail "full K=128 H=10: $per_round instructions per round > regression ceiling $PROFILE_CEILING"
fi
report "full K=128 H=10 worst round (<= 9.60 M)" "$(millions "$per_round")" "$v"
# The deployed mode: the worst single step, everything included (both chunks, the backup's
# re-check or the brake phase's box), against the step budget; beside it the full-K worst step.
full_k_worst="$(field "fw compare" full_k_worst_step "$out/firmware.txt")"
for mode in $deployed; do
  line="fw $mode steps"
  med="$(field "$line" instructions_median "$out/firmware.txt")"
  max="$(field "$line" instructions_max "$out/firmware.txt")"
  cmed="$(field "fw $mode checksum" candidates_median "$out/firmware.txt")"
  cmax="$(field "fw $mode checksum" candidates_max "$out/firmware.txt")"
  if le "$max" "$BUDGET_STEP"; then v=ok; else v=EXCEEDED; fail "$mode K=128 H=10: worst step $max > $BUDGET_STEP instructions"; fi
  report "$mode K=128 H=10 budget 64: median step" "$(millions "$med")" "($cmed candidates median)"
  report "$mode worst step, all included (<= 9.60 M)" "$(millions "$max")" "$v ($cmax candidates max; $(field "$line" worst_mode "$out/firmware.txt") at step $(field "$line" worst_step "$out/firmware.txt"))"
done
report "  beside it: full-K K=128 H=10 worst step (training mode)" "$(millions "$full_k_worst")" ""
while read -r line; do
  k="$(echo "$line" | grep -o ' k=[0-9]*' | cut -d= -f2)"
  h="$(echo "$line" | grep -o ' h=[0-9]*' | cut -d= -f2)"
  max="$(echo "$line" | grep -o ' instructions_max=[0-9]*' | cut -d= -f2)"
  rounds="$(echo "$line" | grep -o ' max_rounds=[0-9]*' | cut -d= -f2)"
  max=$((max / ${rounds:-1}))
  if le "$max" "$BUDGET_STEP"; then v=ok; else v=EXCEEDED; fail "full K=$k H=$h: $max > $BUDGET_STEP instructions per round"; fi
  echo "$line" | grep -q ' errors=0 violations=0' || fail "full K=$k H=$h: errors or violations"
  report "full K=$k H=$h worst round (<= 9.60 M)" "$(millions "$max")" "$v"
done < <(grep "^fw fit " "$out/firmware.txt")

step "int16 fixed point (bin fixed): the target's bits = the host's (EXPECTED), block = single input, the kernel's figure"
fw_cargo build --release --locked --target-dir "$target_dir" --bin fixed
set +e
timeout "$qemu_timeout" qemu-system-arm -cpu cortex-m7 -machine mps2-an500 -nographic \
  -semihosting-config enable=on,target=native -icount shift=0 \
  -kernel "$elf_dir/fixed" </dev/null >"$out/fixed.txt" 2>&1
rc=$?
set -e
cat "$out/fixed.txt"
[ "$rc" = 0 ] || fail "fixed exited with status $rc (a hash differs, or the block kernel differs from the single-input one)"
n_ok="$(grep -c '^fw fixed .* ok$' "$out/fixed.txt" || true)"
{ [ "$n_ok" -ge 5 ] && [ "$n_ok" = "$(grep -c '^fw fixed ' "$out/fixed.txt")" ]; } ||
  fail "fixed: not every network, the dynamics and the edge cases ok"
i16="$(field "fw fixed 64-64-64-64-relu" instr_per_mac_block "$out/fixed.txt" | awk '{ printf "%d", $1 * 1000 + 0.5 }')"
if le "$i16" "$BUDGET_I16_MAC_MILLI"; then v=ok; else v=EXCEEDED; fail "int16 kernel $i16/1000 > $BUDGET_I16_MAC_MILLI/1000 instructions per MAC"; fi
report "int16 block kernel, 64x64 layers, instructions/MAC (<= 0.700)" "$(field "fw fixed 64-64-64-64-relu" instr_per_mac_block "$out/fixed.txt")" "$v"
report "  int16 8-64-64-4 ReLU / 13-32-32-2 tanh network, instructions/MAC" "$(field "fw fixed 8-64-64-4-relu" instr_per_mac_block "$out/fixed.txt")" "/ $(field "fw fixed 13-32-32-2-tanh" instr_per_mac_block "$out/fixed.txt")"
# The int16 dynamics in the control step (policy f32; reported, not budgeted: not yet the
# product's path).
report "  int16 f_theta: full K=128 H=10 worst round" "$(millions "$(field "fw fixed i16-full-k" worst_round_instructions "$out/fixed.txt")")" "(f32: see above)"
report "  int16 f_theta and mu_phi: full K=128 H=10 worst round" "$(millions "$(field "fw fixed i16-both-full-k" worst_round_instructions "$out/fixed.txt")")" "(all the policy's tanh layers on the network kernel, its odd first layer too)"
report "  int16 f_theta: deployed-adversarial worst step, all included" "$(millions "$(field "fw fixed i16-deployed-adversarial" worst_step_instructions "$out/fixed.txt")")" "($(field "fw fixed i16-deployed-adversarial" backups "$out/fixed.txt") backups, $(field "fw fixed i16-deployed-adversarial" uncertified_after "$out/fixed.txt") uncertified after, $(field "fw fixed i16-deployed-adversarial" delta_violations "$out/fixed.txt") inside δ)"
report "  int16 both: deployed-adversarial, budget K=128, worst step" "$(millions "$(field "fw fixed i16-both-deployed-adversarial-k128" worst_step_instructions "$out/fixed.txt")")" "($(field "fw fixed i16-both-deployed-adversarial-k128" worst_candidates "$out/fixed.txt") candidates, backup re-check included, each candidate's own check budget only; reported)"
# One whole int16 round of K = 128 per step with the round's step-wide check budget
# (scenario::ROUND_CHECK_BUDGET): the worst step of both deployed loops, everything included,
# against the period.
for sc in adversarial easy; do
  line="fw fixed i16-both-deployed-$sc-k128-bounded"
  max="$(field "$line" worst_step_instructions "$out/fixed.txt")"
  if le "$max" "$BUDGET_STEP"; then v=ok; else v=EXCEEDED; fail "int16 K=128 round, $sc: worst step $max > $BUDGET_STEP instructions"; fi
  report "int16 both: deployed-$sc, K=128 round, $(field "$line" check_budget "$out/fixed.txt") checks/step (<= 9.60 M)" "$(millions "$max")" "$v (step $(field "$line" worst_step "$out/fixed.txt"), $(field "$line" backups "$out/fixed.txt") backups)"
done

step "footprint (arm-none-eabi-size; nopanic holds the core, cortex-m-rt, the blob and the flash static)"
if [ ! -f "$elf_dir/nopanic" ]; then
  fail "nopanic: no binary to measure (it did not link, see above)"
  echo
  echo "firmware: $failures check(s) failed"
  exit 1
fi
arm-none-eabi-size "$elf_dir/hcmpc-firmware" "$elf_dir/nopanic"
np_text="$(arm-none-eabi-size "$elf_dir/nopanic" | awk 'NR == 2 { print $1 }')"
np_bss="$(arm-none-eabi-size "$elf_dir/nopanic" | awk 'NR == 2 { print $2 + $3 }')"
# `sym NAME`: size in bytes and nm type letter of a symbol of nopanic.
sym() { arm-none-eabi-nm -S -C "$elf_dir/nopanic" | awk -v s="$1" '$4 == s { print $2, $3; exit }'; }
read -r h_static t_static < <(sym "hcmpc_firmware_controller::weights::CONTROLLER") || true
read -r h_blob _ < <(sym "hcmpc_firmware_controller::BLOB") || true
read -r h_loaded _ < <(sym "nopanic::LOADED") || true
read -r h_ws _ < <(sym "nopanic::WORKSPACE") || true
if [ -n "${h_static:-}" ] && [ -n "${h_blob:-}" ] && [ -n "${h_loaded:-}" ] && [ -n "${h_ws:-}" ]; then
  s_static=$((16#$h_static)) s_blob=$((16#$h_blob)) s_loaded=$((16#$h_loaded)) s_ws=$((16#$h_ws))
  # The generated static must stay read-only data (flash), never a RAM copy.
  case "$t_static" in
    r | R) echo "weights::CONTROLLER is read-only data (flash), $s_static bytes" ;;
    *) fail "weights::CONTROLLER is not read-only data (nm type '$t_static')" ;;
  esac
  echo "nopanic: flash $np_text bytes = blob $s_blob + static controller $s_static" \
    "+ code and constants $((np_text - s_blob - s_static)); static RAM $np_bss bytes" \
    "= the blob's controller $s_loaded + workspace $s_ws + other $((np_bss - s_loaded - s_ws))"
  # One copy only (the other copy's bytes taken away; its loader or check code is not).
  echo "  flash static only: flash <= $((np_text - s_blob)) bytes, static RAM $((np_bss - s_loaded)) bytes;" \
    "blob only: flash ~ $((np_text - s_static)) bytes, static RAM $np_bss bytes"
else
  fail "nopanic: symbols CONTROLLER, BLOB, LOADED, WORKSPACE not found (arm-none-eabi-nm)"
fi

echo
if [ "$failures" -ne 0 ]; then
  echo "firmware: $failures check(s) failed"
  exit 1
fi
echo "firmware: all checks passed"
