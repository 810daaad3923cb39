#!/usr/bin/env bash
# hcmpc on aarch64 (64-bit Arm Linux: Raspberry Pi, Jetson, i.MX 8) under QEMU user mode.
# Builds for aarch64-unknown-linux-gnu with Debian's rustc and its std sources
# (-Z build-std), then, under qemu-aarch64:
#   1. hcmpc-core's tests (the NEON kernels against the portable tile and the integer
#      reference, and every other test of the library; AARCH64_TESTS=all adds its
#      integration tests);
#   2. the firmware's int16 check (tests/tests/fixed_point.rs: the quantizer and both int16
#      kernels give the hashes the x86-64 host and the Cortex-M7 give, EXPECTED);
#   3. the firmware's host reference (tests/examples/firmware_reference.rs) on the trained
#      controller (examples/firmware-controller/controller.blob): every `ref` line (the
#      decision checksums of full-K, lazy, both deployed scenarios and the short loops, and
#      their counts) must equal the x86-64 build's.
# Prints each step's wall time and exits non-zero on any failure. Runs alone:
#
#     bash scripts/aarch64.sh
#
# Environment: AARCH64_TARGET_DIR (default target/aarch64), AARCH64_TESTS=lib|all (default
# lib), QEMU_TIMEOUT (s per run under QEMU, default 900).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
target=aarch64-unknown-linux-gnu
target_dir="${AARCH64_TARGET_DIR:-$root/target/aarch64}"
tests="${AARCH64_TESTS:-lib}"
qemu_timeout="${QEMU_TIMEOUT:-900}"
out="$target_dir/ci"
blob="$root/examples/firmware-controller/controller.blob"

failures=0
fail() {
  echo "FAIL: $*"
  failures=$((failures + 1))
}
t_all=$SECONDS
t_step=$SECONDS
step() {
  printf '\n--- aarch64: %s\n' "$*"
  t_step=$SECONDS
}
took() { echo "($((SECONDS - t_step)) s)"; }

step "tools (Debian: qemu-user gcc-aarch64-linux-gnu libc6-dev-arm64-cross rustc-web cargo-web rust-web-src)"
pkgs="qemu-user gcc-aarch64-linux-gnu libc6-dev-arm64-cross rustc-web cargo-web rust-web-src"
if ! dpkg -s $pkgs >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ]; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $pkgs >/dev/null
  else
    echo "missing Debian packages: $pkgs (see docs/aarch64.md)"
    exit 1
  fi
fi
mkdir -p "$out"

# Host side: the stable toolchain of the workspace, not Debian's.
host_cargo() { (cd "$root" && env -u RUSTC -u RUSTC_BOOTSTRAP cargo "$@"); }
# Target side: Debian's rustc builds std for aarch64 from rust-web-src; the linker is the
# cross gcc, and cargo runs test binaries through qemu-aarch64 with the target's libraries.
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=aarch64-linux-gnu-gcc
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_RUNNER="timeout $qemu_timeout qemu-aarch64 -L /usr/aarch64-linux-gnu"
# The release profile, built faster: no line tables, 16 codegen units (std and the large
# crates compile on both cores). Neither changes a bit of the results (no fast-math: every
# float operation is the one written; the checks below compare bits). Only for the aarch64
# build, so that the host's release build stays the one CI shares.
a64_cargo() {
  local sub="$1"
  shift
  (cd "$root" && RUSTC=/usr/bin/rustc RUSTC_BOOTSTRAP=1 CARGO_PROFILE_RELEASE_DEBUG=0 \
    CARGO_PROFILE_RELEASE_CODEGEN_UNITS=16 /usr/bin/cargo "$sub" --release --locked \
    -Z build-std=std,panic_abort --target "$target" --target-dir "$target_dir" "$@")
}
# The reference links the trainer (through hcmpc-tests) but runs none of its code: the trainer
# and the crates only it uses compile unoptimised, which halves the build. hcmpc-core, libm,
# the scenario and the controller keep the release profile.
core_deps="$(host_cargo tree -p hcmpc-core -e normal --prefix none --format '{p}' | awk '{ print $1 }' | sort -u)"
unoptimised=()
for p in $(host_cargo tree -p hcmpc-train -e normal --prefix none --format '{p}' --target "$target" |
  awk '{ print $1 }' | sort -u); do
  echo "$core_deps" | grep -qxF "$p" || unoptimised+=(--config "profile.release.package.$p.opt-level=0")
done

step "build: hcmpc-core's tests, the int16 check and the host reference for $target"
case "$tests" in
  all) core_targets=(--lib --tests) ;;
  *) core_targets=(--lib) ;;
esac
a64_cargo test -p hcmpc-core "${core_targets[@]}" --no-run
a64_cargo build -p hcmpc-tests --example firmware_reference --test fixed_point "${unoptimised[@]}"
took

step "hcmpc-core's tests under qemu-aarch64 (the NEON kernels = the portable bits)"
set +e
a64_cargo test -p hcmpc-core "${core_targets[@]}" >"$out/core-tests.txt" 2>&1
rc=$?
set -e
grep -E '^(test .*neon.* \.\.\. |test .* FAILED$|test result: )' "$out/core-tests.txt" || true
if [ "$rc" != 0 ]; then
  grep -A40 '^failures:' "$out/core-tests.txt" | head -80 || tail -40 "$out/core-tests.txt"
  fail "hcmpc-core's tests failed under qemu-aarch64, status $rc (124: timeout; log: $out/core-tests.txt)"
fi
for t in every_neon_kernel_gives_the_portable_bits neon_tanh_and_relu_are_the_scalar_ones \
  neon_tanh_equals_scalar_tanh neon_kernel_equals_the_portable_tile_at_every_tail; do
  grep -q "^test .*::$t \.\.\. ok$" "$out/core-tests.txt" || fail "the NEON test $t did not run and pass"
done
took

step "int16: the firmware's hashes on aarch64 (= the host's and the Cortex-M7's EXPECTED)"
if a64_cargo test -p hcmpc-tests --test fixed_point "${unoptimised[@]}" -- --nocapture \
  the_fixed_point_scenario_gives_the_expected_bits the_block_kernel_equals_the_single_input_kernel_at_the_edges \
  >"$out/fixed.txt" 2>&1; then
  grep -E '^(neon|test )' "$out/fixed.txt"
  grep -q '^neon relu ' "$out/fixed.txt" || fail "the int16 check did not run on the NEON kernel"
else
  tail -40 "$out/fixed.txt"
  fail "int16: the aarch64 build's hashes differ from EXPECTED, or block != single input"
fi
took

step "decisions: the host reference on aarch64 = on x86-64 (same blob, same seed)"
host_cargo build --release -q -p hcmpc-tests --example firmware_reference
host_bin="${CARGO_TARGET_DIR:-$root/target}/release/examples/firmware_reference"
"$host_bin" run "$blob" >"$out/reference-x86_64.txt"
a64_bin="$target_dir/$target/release/examples/firmware_reference"
set +e
timeout "$qemu_timeout" qemu-aarch64 -L /usr/aarch64-linux-gnu "$a64_bin" run "$blob" >"$out/reference-aarch64.txt" 2>&1
rc=$?
set -e
[ "$rc" = 0 ] || fail "firmware_reference exited with status $rc under qemu-aarch64 (124: timeout after ${qemu_timeout}s)"
n_host="$(grep -c '^ref ' "$out/reference-x86_64.txt" || true)"
n_a64="$(grep -c '^ref ' "$out/reference-aarch64.txt" || true)"
[ "$n_host" -ge 7 ] || fail "the x86-64 reference printed $n_host ref lines (7 expected)"
[ "$n_a64" = "$n_host" ] || fail "aarch64 printed $n_a64 ref lines, x86-64 $n_host"
while read -r line; do
  key="$(echo "$line" | awk '{ print $2 }')"
  [ "$key" = short ] && key="short $(echo "$line" | awk '{ print $3 }')"
  if grep -qxF "$line" "$out/reference-aarch64.txt"; then
    echo "$key: identical: $(echo "$line" | grep -o '\(checksum\|payload_crc\)=[^ ]*')"
  else
    fail "$key: aarch64 '$(grep -m1 "^ref $key " "$out/reference-aarch64.txt" || true)' != x86-64 '$line'"
  fi
done < <(grep '^ref ' "$out/reference-x86_64.txt")
took

echo
echo "aarch64: $((SECONDS - t_all)) s in all"
if [ "$failures" -ne 0 ]; then
  echo "aarch64: $failures check(s) failed"
  exit 1
fi
echo "aarch64: all checks passed"
