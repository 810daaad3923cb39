#!/usr/bin/env bash
# Regenerates the firmware's trained controller from the trainer's main job: a fresh
# `hcmpc-train pipeline` run of the embedded profile (deterministic: same seed, same bits),
# whose final controller (f_θ* and stage 3's π_TRPO: export/hcmpc.*) is copied to
#
#     OUT/controller.blob        the weight blob (docs/blob-format.md)
#     OUT/src/weights.rs         the Rust source with the `static CONTROLLER`
#
# OUT defaults to examples/firmware-controller (the crate the firmware and the host tests
# depend on: rewrites the committed files); ci.sh passes a scratch directory and compares.
# RUNS_DIR (default: a new temporary directory) holds the run; it must not hold another run
# of the same name.
#
#     bash examples/firmware/regenerate.sh [OUT]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
out="${1:-$root/examples/firmware-controller}"
runs="${RUNS_DIR:-$(mktemp -d)}"
command="cargo run --release -p hcmpc-train -- pipeline --profile embedded --seed 0 --name embedded"

mkdir -p "$out/src"
# The host's stable toolchain, not Debian's (ci.sh may have set RUSTC for the target build).
env -u RUSTC -u RUSTC_BOOTSTRAP cargo run --release -q --manifest-path "$root/Cargo.toml" -p hcmpc-train -- \
  pipeline --profile embedded --seed 0 --name embedded --runs-dir "$runs" --quiet
cp "$runs/embedded/export/hcmpc.blob" "$out/controller.blob"
{
  echo "// Committed by examples/firmware/regenerate.sh: \`$command\`, then its export/hcmpc.rs."
  cat "$runs/embedded/export/hcmpc.rs"
} >"$out/src/weights.rs"
echo "regenerated $out/controller.blob and $out/src/weights.rs from $runs/embedded"
