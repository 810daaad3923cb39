#!/usr/bin/env python3
"""Reference trajectories of an N-link planar arm (an MJCF model written by hcmpc-train's
`chain::mjcf::to_mjcf`) from MuJoCo's own mj_step.

Starts and controls come from splitmix64 (seed = SEED_BASE + run, as mujoco_reference.py),
drawn in this order per run: every joint's angle, joint 1 to N (U(lower, upper) of the joint's
range if it is limited, else U(-pi, pi)); every joint's velocity, U(-10, 10); then per env step
every joint's control, U(ctrlrange of its motor); u = (x >> 11) * 2^-53 and
U(lo, hi) = lo + (hi - lo) * u. For Reacher's arm these are mujoco_reference.py's draws.
hcmpc-train's `chain::parity::case` draws the same numbers, so the file holds MuJoCo's states
only. One env step is `frame_skip` mj_steps (the model's custom numeric `frame_skip`).

Output CSV: run,step,q1..qN,qd1..qdN (the state after `step` env steps; step 0 is the start),
every `--every`-th step. Usage (needs `pip install mujoco==3.17.0`, the version hcmpc-train's `mujoco` feature links):

    python3 scripts/parity/mujoco_chain.py examples/arms/arm3.xml --runs 20 --steps 200 \\
        --every 10 --out hcmpc-train/tests/data/mujoco_arm3.csv
"""

import argparse
import math
import sys

# The same generator and seeds as the Reacher reference (this folder is on sys.path when the
# script runs).
from mujoco_reference import SEED_BASE, SplitMix64


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("model", help="MJCF file")
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--every", type=int, default=1)
    ap.add_argument("--out", required=True)
    ap.add_argument("--no-warmstart", action="store_true",
                    help="disable the solver warm start (shows the residual is solver tolerance)")
    args = ap.parse_args()

    import mujoco

    model = mujoco.MjModel.from_xml_path(args.model)
    n = model.njnt
    assert model.nq == n and model.nv == n and model.nu == n, "one hinge and one motor per link"
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert all(model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE for j in range(n))
    # Motor a drives joint a.
    assert all(model.actuator_trnid[a][0] == a for a in range(n))
    frame_skip = int(model.numeric("frame_skip").data[0])
    if args.no_warmstart:
        model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_WARMSTART
    data = mujoco.MjData(model)
    ranges = [tuple(model.jnt_range[j]) if model.jnt_limited[j] else (-math.pi, math.pi) for j in range(n)]
    ctrl = [tuple(model.actuator_ctrlrange[a]) for a in range(n)]

    rows = ["run,step," + ",".join(f"q{j + 1}" for j in range(n)) + "," + ",".join(f"qd{j + 1}" for j in range(n))]
    runs_at_limit = 0
    steps_multiple = 0
    for run in range(args.runs):
        rng = SplitMix64(SEED_BASE + run)
        q = [rng.uniform(float(lo), float(hi)) for lo, hi in ranges]
        qd = [rng.uniform(-10.0, 10.0) for _ in range(n)]
        actions = [[rng.uniform(float(lo), float(hi)) for lo, hi in ctrl] for _ in range(args.steps)]
        mujoco.mj_resetData(model, data)
        data.qpos[:] = q
        data.qvel[:] = qd
        rows.append(f"{run},0," + ",".join(repr(x) for x in q + qd))
        hit = False
        for k, a in enumerate(actions, start=1):
            data.ctrl[:] = a
            mujoco.mj_step(model, data, nstep=frame_skip)
            if k % args.every == 0 or k == args.steps:
                rows.append(f"{run},{k}," + ",".join(repr(float(x)) for x in list(data.qpos) + list(data.qvel)))
            past = sum(1 for j in range(n) if model.jnt_limited[j]
                       and not ranges[j][0] <= data.qpos[j] <= ranges[j][1])
            hit |= past > 0
            steps_multiple += past > 1
        runs_at_limit += hit
    with open(args.out, "w") as f:
        f.write("\n".join(rows) + "\n")
    print(f"wrote {len(rows) - 1} rows of {n} joints to {args.out} (mujoco {mujoco.__version__}); "
          f"{runs_at_limit} of {args.runs} runs were past a limit after some env step, "
          f"{steps_multiple} env steps ended past two or more at once", file=sys.stderr)


if __name__ == "__main__":
    main()
