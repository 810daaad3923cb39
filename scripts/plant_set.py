#!/usr/bin/env python3
"""The deployed controllers at the edges of the plant bounds, with and without the shield.

    python3 scripts/plant_set.py RUN_DIR [RUN_DIR ...] [--episodes N] [--per-joint]

For every run directory (a finished `pipeline` run) and every arm at the edges of the plant
bounds' (T, D) box, runs `evaluate` of HCMPC and safe MPC in the shipped preset, with the
plant-set shield off and on (`--shield`), and prints one markdown table: per arm and mode the
mean success over the runs, the worst run's success, and the actual violations summed over
the runs. `--per-joint` adds the per-joint armature arms (`armature1`, `armature2`).
Build first: `cargo build --release -p hcmpc-train`.
"""
import json
import subprocess
import sys

BIN = "target/release/hcmpc-train"
ARMS = [
    "",
    "gear=0.76,damping=0.76",
    "gear=0.76,damping=1.24",
    "gear=1.24,damping=0.76",
    "gear=1.24,damping=1.24",
    "gear=0.76",
    "gear=1.24",
    "damping=0.76",
    "damping=1.24",
    "armature=0.8",
    "armature=1.33",
]
PER_JOINT = ["armature1=0.8,armature2=1.33", "armature1=1.33,armature2=0.8"]


def evaluate(run, plant, shield, episodes):
    cmd = [BIN, "evaluate", "--run", run, "--controller", "hcmpc,safe-mpc", "--shield", shield,
           "--episodes", str(episodes), "--json", "--label", f"plantset_{shield}"]
    if plant:
        cmd += ["--plant", plant]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return [json.loads(l) for l in out.splitlines() if l.startswith("{")]


def main():
    args = sys.argv[1:]
    episodes = 100
    if "--episodes" in args:
        i = args.index("--episodes")
        episodes = int(args[i + 1])
        del args[i:i + 2]
    arms = ARMS + (PER_JOINT if "--per-joint" in args else [])
    runs = [a for a in args if not a.startswith("--")]
    if not runs:
        sys.exit(__doc__)
    print(f"{len(runs)} runs x {episodes} held-out episodes per arm\n")
    print("| arm | controller | shield | success mean | worst run | actual violations | backup steps |")
    print("|---|---|---|---|---|---|---|")
    for plant in arms:
        rows = {}
        for run in runs:
            for shield in ["off", "on"]:
                for d in evaluate(run, plant, shield, episodes):
                    if d["controller"] in ("hcmpc", "safe-mpc"):
                        rows.setdefault((d["controller"], shield), []).append(d)
        for (ctl, shield), ds in sorted(rows.items()):
            s = [d["success_rate"] for d in ds]
            print(f"| {plant or 'nominal'} | {ctl} | {shield} | {sum(s) / len(s):.2f} | {min(s):.2f} | "
                  f"{sum(d['actual_violations'] for d in ds)} | {sum(d['backup_steps'] for d in ds)} |", flush=True)


if __name__ == "__main__":
    main()
