#!/usr/bin/env bash
# The firmware on a Cortex-M4F and a Cortex-M33 in CI: builds the firmware, `fixed`, `horizon`
# and the no-panic binary for each core (M4F: thumbv7em-none-eabihf, target-cpu=cortex-m4, run
# on QEMU's mps2-an386; M33: thumbv8m.main-none-eabihf, target-cpu=cortex-m33, run on
# mps2-an505), checks the decisions against the host reference bit for bit, the kernels'
# instructions per multiply-accumulate against the budgets, that the square root is the
# instruction, and reports the largest horizon that one 32-candidate chunk fits in each core's
# period (f32 and int16). Exits non-zero on any failure. Independent of ci.sh (the Cortex-M7):
#
#     bash examples/firmware/ci-m4-m33.sh
#
# Environment: FIRMWARE_TARGET_DIR (default target/firmware; this script uses its -m4 and -m33
# siblings), QEMU_TIMEOUT (s, default 300), CORES (default "m4 m33").
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
base_dir="${FIRMWARE_TARGET_DIR:-$root/target/firmware}"
qemu_timeout="${QEMU_TIMEOUT:-300}"
cores="${CORES:-m4 m33}"
controller="$root/examples/firmware-controller"

# Budgets (the M7's kernel figure for f32; int16 with the M4F's and M33's headroom).
BUDGET_MAC_MILLI=1300        # dense f32 kernel, 64x64 block, instructions per MAC x 1000
BUDGET_I16_MAC_MILLI=800     # int16 block kernel, 64x64 layers, the same unit
# One control period at 50 Hz: a 168 MHz Cortex-M4F (3.36 M cycles) and a 100 MHz M33 (2 M).
PERIOD_m4=3360000
PERIOD_m33=2000000
# An M4's vfma.f32 takes 3 cycles (other instructions counted as one): the cycle estimate of
# an f32 step adds 2 per multiply-accumulate. The M33's FPU issues vfma in one.
FMA_EXTRA_m4=2
FMA_EXTRA_m33=0

failures=0
fail() {
  echo "FAIL: $*"
  failures=$((failures + 1))
}
step() { printf '\n--- firmware m4/m33: %s\n' "$*"; }

step "tools (Debian: rustc-web cargo-web rust-web-src lld qemu-system-arm binutils-arm-none-eabi)"
pkgs="rustc-web cargo-web rust-web-src lld qemu-system-arm binutils-arm-none-eabi"
if ! dpkg -s $pkgs >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ]; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $pkgs >/dev/null
  else
    echo "missing Debian packages: $pkgs (see docs/cortex-m4-m33.md)"
    exit 1
  fi
fi

host_cargo() { env -u RUSTC -u RUSTC_BOOTSTRAP cargo "$@"; }
# `fw_cargo CORE ARGS…`: Debian's rustc with the core sources, for CORE's target and CPU.
fw_cargo() {
  local core="$1"
  shift
  case "$core" in
    m4) (cd "$here" && RUSTC=/usr/bin/rustc RUSTC_BOOTSTRAP=1 \
      RUSTFLAGS="-C link-arg=-Tlink.x -C target-cpu=cortex-m4" \
      /usr/bin/cargo "$@" --target thumbv7em-none-eabihf --no-default-features) ;;
    m33) (cd "$here" && RUSTC=/usr/bin/rustc RUSTC_BOOTSTRAP=1 \
      /usr/bin/cargo "$@" --target thumbv8m.main-none-eabihf) ;;
  esac
}
# `qemu CORE ELF OUT`: runs ELF on CORE's board, counting instructions; the exit status.
qemu() {
  local machine cpu
  case "$1" in
    m4) machine=mps2-an386 cpu=cortex-m4 ;;
    m33) machine=mps2-an505 cpu=cortex-m33 ;;
  esac
  set +e
  timeout "$qemu_timeout" qemu-system-arm -cpu "$cpu" -machine "$machine" -nographic \
    -semihosting-config enable=on,target=native -icount shift=0 -kernel "$2" </dev/null >"$3" 2>&1
  local rc=$?
  set -e
  return $rc
}
field() { grep -m1 "^$1" "$3" | grep -o " $2=[^ ]*" | head -1 | cut -d= -f2; }
le() { [ -n "$1" ] && [ "$1" -le "$2" ]; }
millions() { awk -v v="$1" 'BEGIN { printf "%.2f M", v / 1e6 }'; }
report() { printf '  %-62s %14s  %s\n' "$1" "$2" "$3"; }

step "host reference (tests/examples/firmware_reference.rs)"
mkdir -p "$base_dir-ci"
host_cargo build --release -q -p hcmpc-tests --example firmware_reference --manifest-path "$root/Cargo.toml"
ref_bin="$root/target/release/examples/firmware_reference"
[ -n "${CARGO_TARGET_DIR:-}" ] && ref_bin="$CARGO_TARGET_DIR/release/examples/firmware_reference"
reference="$base_dir-ci/reference.txt"
"$ref_bin" run "$controller/controller.blob" >"$reference"

summary=""
for core in $cores; do
  target_dir="$base_dir-$core"
  case "$core" in
    m4) elf_dir="$target_dir/thumbv7em-none-eabihf/release" name="Cortex-M4F (mps2-an386)" ;;
    m33) elf_dir="$target_dir/thumbv8m.main-none-eabihf/release" name="Cortex-M33 (mps2-an505)" ;;
    *) echo "unknown core $core (m4, m33)"; exit 2 ;;
  esac
  out="$target_dir/ci"
  mkdir -p "$out"
  period_var="PERIOD_$core" extra_var="FMA_EXTRA_$core"
  period="${!period_var}" extra="${!extra_var}"

  step "$name: build firmware, fixed, horizon"
  t0=$SECONDS
  fw_cargo "$core" build --release --locked --target-dir "$target_dir" --bin hcmpc-firmware --bin fixed --bin horizon
  echo "built in $((SECONDS - t0)) s"

  step "$name: no-panic binary (and its canary; with the int16 network)"
  rm -f "$elf_dir/nopanic"
  if fw_cargo "$core" build --release --locked --target-dir "$target_dir" --bin nopanic 2>"$out/nopanic.log"; then
    echo "no-panic check: nopanic links"
  else
    cat "$out/nopanic.log"
    fail "$core: nopanic does not link (a panicking branch is reachable)"
  fi
  if fw_cargo "$core" build --release --locked --target-dir "$target_dir" --bin nopanic --features canary >"$out/canary.log" 2>&1; then
    fail "$core: no-panic canary linked: the check cannot see a panic"
  elif grep -q "undefined symbol: hcmpc_panic_is_reachable" "$out/canary.log"; then
    echo "no-panic canary: fails the link, as it must"
  else
    cat "$out/canary.log"
    fail "$core: no-panic canary failed for another reason than the undefined symbol"
  fi
  if fw_cargo "$core" build --release --locked --target-dir "$target_dir" --bin nopanic --features int16 2>"$out/nopanic-int16.log"; then
    echo "no-panic check, int16: links"
  else
    cat "$out/nopanic-int16.log"
    fail "$core: nopanic --features int16 does not link"
  fi

  step "$name: run firmware, fixed and horizon under QEMU (-icount shift=0)"
  t0=$SECONDS
  for bin in hcmpc-firmware fixed horizon; do
    rc=0
    qemu "$core" "$elf_dir/$bin" "$out/$bin.txt" || rc=$?
    [ "$rc" = 0 ] || { cat "$out/$bin.txt"; fail "$core: $bin exited with status $rc (124: timeout)"; }
  done
  echo "ran in $((SECONDS - t0)) s"
  fwt="$out/hcmpc-firmware.txt"
  grep -q "^fw done" "$fwt" || fail "$core: firmware did not finish"
  grep -q "^fw horizon done" "$out/horizon.txt" || fail "$core: horizon did not finish"

  step "$name: decisions = host, bit for bit"
  [ "$(field "fw static" check "$fwt")" = ok ] || fail "$core: weights::CONTROLLER.check() failed"
  [ "$(field "fw static" equals_blob "$fwt")" = ok ] || fail "$core: the static differs from the blob's controller"
  for mode in full lazy deployed-easy deployed-adversarial; do
    ref="$(grep -m1 "^ref $mode checksum=" "$reference" | cut -d' ' -f3-)"
    fw="$(grep -m1 "^fw $mode checksum=" "$fwt" | cut -d' ' -f3- || true)"
    if [ -n "$ref" ] && [ "$ref" = "$fw" ]; then
      echo "$mode: identical: $(echo "$fw" | cut -d' ' -f1)"
    else
      fail "$core $mode: firmware '$fw' != host '$ref'"
    fi
  done
  for mode in full lazy; do
    ref="$(field "ref short $mode" checksum "$reference")"
    st="$(field "fw short $mode" static_checksum "$fwt")"
    bl="$(field "fw short $mode" blob_checksum "$fwt")"
    [ -n "$ref" ] && [ "$st" = "$ref" ] && [ "$bl" = "$ref" ] || fail "$core short $mode: static '$st', blob '$bl', host '$ref'"
  done
  [ "$(field "fw selfcheck" block_equals_single "$fwt")" = ok ] || fail "$core: block kernel differs from the single-input kernel"
  [ "$(field "fw blob" payload_crc "$fwt")" = "$(field "ref blob" payload_crc "$reference")" ] || fail "$core: blob payload CRC differs"
  n_ok="$(grep -c '^fw fixed .* ok$' "$out/fixed.txt" || true)"
  { [ "$n_ok" -ge 5 ] && [ "$n_ok" = "$(grep -c '^fw fixed ' "$out/fixed.txt")" ]; } ||
    fail "$core: fixed: not every network (int16 bits = the host's), the dynamics and the edge cases ok"
  echo "int16: $n_ok of $(grep -c '^fw fixed ' "$out/fixed.txt") fixed lines ok (the target's bits = the host's)"

  step "$name: kernels and budgets"
  kernel="$(field "fw horizon done" kernel "$out/horizon.txt")/$(field "fw horizon done" kernel_i16 "$out/horizon.txt")"
  mac="$(field "fw kernel dense64x64_block" instr_per_mac_milli "$fwt")"
  if le "$mac" "$BUDGET_MAC_MILLI"; then v=ok; else v=EXCEEDED; fail "$core: f32 kernel $mac/1000 > $BUDGET_MAC_MILLI/1000 instructions per MAC"; fi
  mac_s="$(awk -v v="$mac" 'BEGIN { printf "%.3f", v / 1000 }')"
  report "f32 dense kernel 64x64 block, instructions/MAC (<= 1.300)" "$mac_s" "$v"
  i16="$(field "fw fixed 64-64-64-64-relu" instr_per_mac_block "$out/fixed.txt")"
  i16m="$(echo "$i16" | awk '{ printf "%d", $1 * 1000 + 0.5 }')"
  if le "$i16m" "$BUDGET_I16_MAC_MILLI"; then v=ok; else v=EXCEEDED; fail "$core: int16 kernel $i16 > $BUDGET_I16_MAC_MILLI/1000 instructions per MAC"; fi
  report "int16 block kernel, 64x64 layers, instructions/MAC (<= 0.800)" "$i16" "$v"
  [ "$(field "fw filter" sqrtf "$fwt")" = ok ] || fail "$core: vsqrt.f32 differs from libm's sqrtf"
  hw="$(field "fw filter" hw_sqrt "$fwt")"
  [ "$hw" = true ] || fail "$core: hcmpc_core::lanes::sqrtf is not vsqrt.f32 on this build"
  report "hcmpc_core::lanes::HW_SQRT (vsqrt.f32 = libm on 262 155 inputs)" "$hw" ""
  for mode in deployed-easy deployed-adversarial; do
    report "$mode K=128 H=10 budget 64: worst step (reported)" "$(millions "$(field "fw $mode steps" instructions_max "$fwt")")" ""
  done
  report "full K=128 H=10: worst step (reported)" "$(millions "$(field "fw full steps" instructions_max "$fwt")")" ""

  step "$name: one 32-candidate chunk per step: the largest H within $(millions "$period") per period"
  hmax_f32=0 hmax_f32_cyc=0 hmax_i16=0
  printf '  %-9s %3s %16s %16s %20s\n' precision H "worst step" "median step" "cycle estimate"
  while read -r line; do
    prec="$(echo "$line" | grep -o ' precision=[a-z0-9]*' | cut -d= -f2)"
    h="$(echo "$line" | grep -o ' h=[0-9]*' | cut -d= -f2)"
    w="$(echo "$line" | grep -o ' worst_step_instructions=[0-9]*' | cut -d= -f2)"
    m="$(echo "$line" | grep -o ' median_step_instructions=[0-9]*' | cut -d= -f2)"
    macs="$(echo "$line" | grep -o ' f32_macs_per_step=[0-9]*' | cut -d= -f2)"
    echo "$line" | grep -q ' ok$' || fail "$core horizon $prec h=$h: a step failed, took more than one round or left the bounds"
    cyc=$((w + extra * macs))
    printf '  %-9s %3s %16s %16s %20s\n' "$prec" "$h" "$(millions "$w")" "$(millions "$m")" "$(millions "$cyc")"
    if [ "$prec" = f32 ]; then
      le "$w" "$period" && [ "$h" -gt "$hmax_f32" ] && hmax_f32=$h
      le "$cyc" "$period" && [ "$h" -gt "$hmax_f32_cyc" ] && hmax_f32_cyc=$h
    else
      le "$w" "$period" && [ "$h" -gt "$hmax_i16" ] && hmax_i16=$h
    fi
  done < <(grep "^fw horizon precision=" "$out/horizon.txt")
  [ "$(grep -c "^fw horizon precision=" "$out/horizon.txt")" -ge 20 ] || fail "$core: horizon printed fewer than 20 lines"
  report "largest H, f32, instructions within the period" "$hmax_f32" ""
  report "largest H, f32, cycle estimate within the period" "$hmax_f32_cyc" "(vfma + $extra cycles)"
  report "largest H, int16 (both networks), instructions within the period" "$hmax_i16" ""
  summary="$summary
  $name: kernel $kernel, f32 $mac_s instr/MAC, int16 $i16 instr/MAC, hw_sqrt $hw; largest H at one chunk: f32 $hmax_f32 (cycle estimate $hmax_f32_cyc), int16 $hmax_i16"
  arm-none-eabi-size "$elf_dir/hcmpc-firmware" "$elf_dir/nopanic" 2>/dev/null || true
done

echo
echo "summary:$summary"
if [ "$failures" -ne 0 ]; then
  echo "firmware m4/m33: $failures check(s) failed"
  exit 1
fi
echo "firmware m4/m33: all checks passed"
