#!/usr/bin/env python3
"""The shipped controller on arms at the edges of what its certificate states.

    python3 scripts/plant_set.py RUN_DIR [RUN_DIR ...] [--set dynamics|geometry|all]
        [--shield on|off] [--controllers hcmpc[,safe-mpc]] [--episodes N] [--first N]
        [--deploy PRESET] [--arms "PLANT;PLANT;..."] [--evaluate "MORE EVALUATE ARGS"]

For every finished `pipeline` run given and every arm of the set, runs `evaluate` in the
shipped preset, or `--deploy PRESET` (`--shield` overrides the plant-set shield), on the run's
held-out episodes, and prints one markdown table: per arm, controller and scenario, the mean
success over the runs, the worst run's success (and which), the actual violations summed over
the runs, and the stopped episodes. The sets:

- dynamics: the (T, D) box's 4 corners and 4 edge midpoints at x0.76 / x1.24 (gear and
  damping), armature x0.8 and x1.33 on both joints and per joint (x0.8, x1.33), (x1.33, x0.8);
- geometry: the 8 corners of (l1, l2, capsule radius) +-1 mm, each with the obstacle +-2 mm off
  in x and y (4 offsets: 32 arms), and l2 x1.1 with an end-effector measurement of 2 mm
  (`--marker 0.002`).

`--first N` keeps the set's first N arms (dynamics: nominal, then the four corners); `--arms`
names the arms instead (`--plant` lists, `nominal` for the nominal arm); `--evaluate` passes
more options to every `evaluate` (e.g. "--adapt off").

Build first: `cargo build --release -p hcmpc-train` (or name another binary in HCMPC_TRAIN).
"""
import itertools
import os
import json
import subprocess
import sys

BIN = os.environ.get("HCMPC_TRAIN", "target/release/hcmpc-train")
L1, L2, RADIUS = 0.1, 0.11, 0.01

DYNAMICS = [
    "",
    "gear=0.76,damping=0.76", "gear=0.76,damping=1.24", "gear=1.24,damping=0.76", "gear=1.24,damping=1.24",
    "gear=0.76", "gear=1.24", "damping=0.76", "damping=1.24",
    "armature=0.8", "armature=1.33",
    "armature1=0.8,armature2=1.33", "armature1=1.33,armature2=0.8",
]


def geometry_arms():
    arms = []
    for s1, s2, sr in itertools.product([-1, 1], repeat=3):
        base = (f"l1={(L1 + s1 * 0.001) / L1:.6f},l2={(L2 + s2 * 0.001) / L2:.6f},"
                f"radius={(RADIUS + sr * 0.001) / RADIUS:.6f}")
        for dx, dy in itertools.product([-0.002, 0.002], repeat=2):
            arms.append((f"{base},obstacle_dx={dx},obstacle_dy={dy}", None))
    arms.append(("l2=1.1", 0.002))
    return arms


def evaluate(run, plant, marker, shield, controllers, episodes, deploy, extra):
    cmd = [BIN, "evaluate", "--run", run, "--controller", controllers, "--episodes", str(episodes),
           "--json", "--quiet", "--label", "plantset"] + extra
    if deploy:
        cmd += ["--deploy", deploy]
    if shield:
        cmd += ["--shield", shield]
    if plant:
        cmd += ["--plant", plant]
    if marker is not None:
        cmd += ["--marker", str(marker)]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return [json.loads(l) for l in out.splitlines() if l.startswith("{")]


def option(args, name, default):
    if name in args:
        i = args.index(name)
        v = args[i + 1]
        del args[i:i + 2]
        return v
    return default


def main():
    args = sys.argv[1:]
    which = option(args, "--set", "all")
    shield = option(args, "--shield", None)
    controllers = option(args, "--controllers", "hcmpc")
    episodes = int(option(args, "--episodes", "100"))
    first = int(option(args, "--first", "0"))
    deploy = option(args, "--deploy", None)
    extra = option(args, "--evaluate", "").split()
    only = option(args, "--arms", None)
    runs = [a for a in args if not a.startswith("--")]
    if not runs:
        sys.exit(__doc__)
    arms = []
    if which in ("dynamics", "all"):
        arms += [(a, None) for a in DYNAMICS]
    if which in ("geometry", "all"):
        arms += geometry_arms()
    if first > 0:
        arms = arms[:first]
    if only is not None:
        arms = [(a if a != "nominal" else "", None) for a in only.split(";")]
    print(f"{len(runs)} runs x {episodes} held-out episodes per arm; preset: {deploy or 'the shipped one'}; "
          f"shield: {shield or 'the preset'}\n")
    print("| arm | controller | scenario | success mean | worst run | actual violations | stopped episodes |")
    print("|---|---|---|---|---|---|---|")
    for plant, marker in arms:
        rows = {}
        for run in runs:
            for d in evaluate(run, plant, marker, shield, controllers, episodes, deploy, extra):
                if d["controller"] in controllers.split(","):
                    rows.setdefault((d["controller"], d["scenario"]), []).append((run, d))
        label = (plant or "nominal") + (f" (marker {marker * 1e3:g} mm)" if marker is not None else "")
        for (ctl, scenario), ds in sorted(rows.items()):
            s = [d["success_rate"] for _, d in ds]
            worst_run, worst = min(((r, d["success_rate"]) for r, d in ds), key=lambda x: x[1])
            print(f"| {label} | {ctl} | {scenario} | {sum(s) / len(s):.3f} | {worst:.2f} ({worst_run.rstrip('/').split('/')[-1]}) | "
                  f"{sum(d['actual_violations'] for _, d in ds)} | {sum(d['stopped_episodes'] for _, d in ds)} |",
                  flush=True)


if __name__ == "__main__":
    main()
