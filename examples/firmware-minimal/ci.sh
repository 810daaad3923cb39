#!/usr/bin/env bash
# The minimal firmware in CI: builds src/main.rs for the host and for the Cortex-M7
# (thumbv7em-none-eabihf, Debian's rustc with the core sources, -Z build-std=core), runs it
# on the host and under QEMU (mps2-an500), and checks both print the same decisions' line.
# Needs the Debian packages of docs/cortex-m7.md (rustc-web cargo-web rust-web-src lld
# qemu-system-arm). Runs alone too:
#
#     bash examples/firmware-minimal/ci.sh
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
target_dir="${FIRMWARE_TARGET_DIR:-$here/../../target}/firmware-minimal"
bin=hcmpc-firmware-minimal
cd "$here"

env -u RUSTC -u RUSTC_BOOTSTRAP cargo fmt --check
host_target="$(env -u RUSTC -u RUSTC_BOOTSTRAP rustc -vV | sed -n 's/^host: //p')"
host="$(env -u RUSTC -u RUSTC_BOOTSTRAP cargo run --quiet --release --locked \
  --target "$host_target" --target-dir "$target_dir")" || { echo "FAIL: host run: $host"; exit 1; }
echo "host:        $host"
RUSTC=/usr/bin/rustc RUSTC_BOOTSTRAP=1 /usr/bin/cargo build --quiet --release --locked \
  -Z build-std=core --target-dir "$target_dir"
target="$(timeout "${QEMU_TIMEOUT:-300}" qemu-system-arm -cpu cortex-m7 -machine mps2-an500 \
  -nographic -semihosting-config enable=on,target=native \
  -kernel "$target_dir/thumbv7em-none-eabihf/release/$bin")" || {
  echo "FAIL: Cortex-M7 run (QEMU exit status $?): $target"
  exit 1
}
echo "Cortex-M7:   $target"
# The plant is the learned model itself (the theorem's plant = model): from its certified
# first step every step is certified, as measured; fewer is a regression.
case "$host" in
  "minimal: checksum "*", 200 of 200 steps certified") ;;
  *) echo "FAIL: the host run did not certify every step (see above)"; exit 1 ;;
esac
if [ "$host" != "$target" ]; then
  echo "FAIL: the Cortex-M7 decided otherwise than the host"
  exit 1
fi
echo "firmware-minimal: the Cortex-M7 decides as the host does"
