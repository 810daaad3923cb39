#!/usr/bin/env bash
# Installs the MuJoCo engine that hcmpc-train's `mujoco` feature links (docs/mujoco.md):
# the pinned `mujoco` wheel from PyPI in a venv at a fixed path (its shared library and C
# headers are MuJoCo's own build, the one its Python bindings load), and a lib/ folder with the
# names the binding's build and the loader look for.
# Idempotent: a second run only checks the install and prints the environment again.
#
#     eval "$(bash scripts/install-mujoco.sh)"
#     cargo test -p hcmpc-train --features mujoco
#
# stdout: the `export` lines the build (MUJOCO_DYNAMIC_LINK_DIR, read by mujoco-rs's build
# script) and the test binaries (LD_LIBRARY_PATH, the library's run-time location) need; the
# same lines are written to $prefix/env.sh for later shells. Progress goes to stderr.
# Environment: HCMPC_MUJOCO_HOME (default $HOME/.local/share/hcmpc), PYTHON (default python3).
set -euo pipefail

# One version for the binding and the library: mujoco-rs 7.0.0+mj-3.17.0 is generated from
# MuJoCo 3.17.0's headers, and hcmpc-train refuses another library when it loads a model.
version=3.17.0
prefix="${HCMPC_MUJOCO_HOME:-$HOME/.local/share/hcmpc}/mujoco-$version"
python="${PYTHON:-python3}"
venv="$prefix/venv"
lib="$prefix/lib"

log() { echo "install-mujoco: $*" >&2; }

if [ ! -x "$venv/bin/python" ]; then
  log "creating $venv"
  "$python" -m venv "$venv" >&2
fi
# Only the wheel: its library and headers are all the build needs (no numpy and the rest of
# what the Python bindings import).
installed="$("$venv/bin/python" -c 'import importlib.metadata as m; print(m.version("mujoco"))' 2>/dev/null || true)"
if [ "$installed" != "$version" ]; then
  log "installing mujoco==$version"
  "$venv/bin/pip" install --quiet --disable-pip-version-check --no-deps "mujoco==$version" >&2
fi

pkg="$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["platlib"])')/mujoco"
so="$pkg/libmujoco.so.$version"
if [ ! -f "$so" ] || [ ! -f "$pkg/include/mujoco/mujoco.h" ]; then
  log "the wheel has no $so or include/mujoco/mujoco.h"
  exit 1
fi
# The linker needs libmujoco.so; the loader looks for the library's soname, libmujoco.so.X.
mkdir -p "$lib"
ln -sfn "$so" "$lib/libmujoco.so.$version"
ln -sfn "$so" "$lib/libmujoco.so"
ln -sfn "$pkg/include" "$prefix/include"

env_lines="export MUJOCO_DYNAMIC_LINK_DIR=$lib
export LD_LIBRARY_PATH=$lib\${LD_LIBRARY_PATH:+:\$LD_LIBRARY_PATH}"
printf '%s\n' "$env_lines" >"$prefix/env.sh"
log "MuJoCo $version in $prefix (environment also in $prefix/env.sh)"
printf '%s\n' "$env_lines"
