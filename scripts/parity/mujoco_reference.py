#!/usr/bin/env python3
"""Reference trajectories of gymnasium's Reacher-v5 arm from MuJoCo's own mj_step.

Starts and actions come from splitmix64 (seed = SEED_BASE + run), drawn in this order per run:
q1 ~ U(-pi, pi), q2 ~ U(-3, 3), qd1, qd2 ~ U(-10, 10), then 200 x (a1, a2) ~ U(-1, 1), with
u = (x >> 11) * 2^-53 and U(lo, hi) = lo + (hi - lo) * u. hcmpc-train's parity test draws the
same numbers (tests/parity.rs), so the reference file needs to hold only MuJoCo's states.

Output CSV: run,step,q1,q2,qd1,qd2 (state after `step` env steps; step 0 is the start), every
`--every`-th step. Usage (needs `pip install mujoco "gymnasium[mujoco]"`):

    python3 scripts/parity/mujoco_reference.py --every 1 --out /tmp/reacher_full.csv
    python3 scripts/parity/mujoco_reference.py --every 10 --out hcmpc-train/tests/data/mujoco_reacher_v5.csv
"""

import argparse
import math
import sys

SEED_BASE = 0x5EED_0000
MASK = (1 << 64) - 1


class SplitMix64:
    def __init__(self, seed):
        self.state = seed & MASK

    def next_u64(self):
        self.state = (self.state + 0x9E3779B97F4A7C15) & MASK
        z = self.state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
        return z ^ (z >> 31)

    def unit(self):
        return (self.next_u64() >> 11) * (1.0 / (1 << 53))

    def uniform(self, lo, hi):
        return lo + (hi - lo) * self.unit()

    def normal(self):
        """Box-Muller, the cosine branch; 1 - u1 is in (0, 1], so the log is finite."""
        u1 = self.unit()
        u2 = self.unit()
        return math.sqrt(-2.0 * math.log(1.0 - u1)) * math.cos(2.0 * math.pi * u2)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--every", type=int, default=1)
    ap.add_argument("--out", required=True)
    ap.add_argument("--no-warmstart", action="store_true",
                    help="disable the solver warm start (shows the residual is solver tolerance)")
    args = ap.parse_args()

    import gymnasium
    import mujoco

    env = gymnasium.make("Reacher-v5").unwrapped
    model = env.model
    frame_skip = env.frame_skip
    assert frame_skip == 2 and model.opt.timestep == 0.01 and model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    if args.no_warmstart:
        model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_WARMSTART
    data = mujoco.MjData(model)

    rows = ["run,step,q1,q2,qd1,qd2"]
    for run in range(args.runs):
        rng = SplitMix64(SEED_BASE + run)
        q = [rng.uniform(-math.pi, math.pi), rng.uniform(-3.0, 3.0)]
        qd = [rng.uniform(-10.0, 10.0), rng.uniform(-10.0, 10.0)]
        actions = [(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)) for _ in range(args.steps)]
        mujoco.mj_resetData(model, data)
        data.qpos[:2] = q
        data.qvel[:2] = qd
        rows.append(f"{run},0,{q[0]!r},{q[1]!r},{qd[0]!r},{qd[1]!r}")
        for k, a in enumerate(actions, start=1):
            data.ctrl[:] = a
            mujoco.mj_step(model, data, nstep=frame_skip)
            if k % args.every == 0 or k == args.steps:
                p, v = data.qpos, data.qvel
                rows.append(f"{run},{k},{float(p[0])!r},{float(p[1])!r},{float(v[0])!r},{float(v[1])!r}")
    with open(args.out, "w") as f:
        f.write("\n".join(rows) + "\n")
    print(f"wrote {len(rows) - 1} rows to {args.out} (mujoco {mujoco.__version__}, gymnasium {gymnasium.__version__})",
          file=sys.stderr)


if __name__ == "__main__":
    main()
