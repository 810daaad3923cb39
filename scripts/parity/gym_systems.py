#!/usr/bin/env python3
"""References for hcmpc-train's MuJoCo systems (hcmpc-train/src/engine/systems/, docs/systems.md).

Three commands:

  models      compiles gymnasium 1.4.0's InvertedPendulum-v5 and HalfCheetah-v5 models and the
              project's (hcmpc-train/models/), and compares their compiled physics field by field;
              with --dm-control DIR, dm_control's cartpole.xml and the swing-up's model too.
  reference   runs gymnasium's own envs (env.unwrapped, so no wrapper) and writes, per run and
              env step, the observation, reward and termination gymnasium returned.
  swingup     evaluates dm_control's cartpole.swingup reward (dm_control's own Balance task on
              its own Physics) at fixed states and writes them with the reward.

Draws (`reference`), splitmix64, u = (x >> 11) * 2^-53, U(lo, hi) = lo + (hi - lo) * u; the
project's Env draws the same numbers, so the files hold only gymnasium's outputs:
  * run r of a system has seed = SEED[system] + r;
  * its start: SplitMix64(seed) draws the reset distribution of the system's description,
    qpos[0..nq] then qvel[0..nv], each entry `center + U(-h, h)` (uniform noise) or
    `mean + std * z` with z = sqrt(-2 ln(1 - u1)) * cos(2 pi u2) from two consecutive draws
    (normal noise). InvertedPendulum-v5: uniform h = 0.01 on all four around 0. HalfCheetah-v5:
    uniform h = 0.1 on qpos, normal std 0.1 on qvel, around 0. This is gymnasium's distribution
    (its stream is numpy's PCG64, which the project does not reproduce), set with
    env.unwrapped.set_state after env.reset(seed=seed);
  * its actions: SplitMix64(seed ^ (2^64 - 1)) draws STEPS x nu values, action by action and
    actuator by actuator, U(-1.2 hi, 1.2 hi) with hi the actuator's ctrl bound (3 and 1): a
    fifth beyond the range on each side, which MuJoCo clamps and the reward sees raw.
After a termination gymnasium's unwrapped env keeps stepping; the reference does too.

CSV (`reference`): run,step,<state>,reward,terminated with step 0 the reset (reward 0); the
state is the observation, plus, for HalfCheetah-v5, the torso's x (qpos[0]) in front of it,
which the observation leaves out. Floats are Python's repr (they parse back exactly).

Usage (gymnasium[mujoco]==1.4.0, mujoco==3.17.0; `swingup` needs dm_control 1.0.54 with the
mujoco it requires, docs/systems.md):

    python3 scripts/parity/gym_systems.py models [--dm-control .../site-packages/dm_control]
    python3 scripts/parity/gym_systems.py reference --system pendulum --out hcmpc-train/tests/data/gym_inverted_pendulum_v5.csv
    python3 scripts/parity/gym_systems.py reference --system cheetah --out hcmpc-train/tests/data/gym_half_cheetah_v5.csv
    python3 scripts/parity/gym_systems.py swingup --out hcmpc-train/tests/data/gym_dm_control_swingup_reward.csv
"""

import argparse
import math
import os
import sys

# The generator of the other parity references (this folder is on sys.path when the script
# runs).
from mujoco_reference import MASK, SplitMix64
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
MODELS = os.path.join(ROOT, "hcmpc-train", "models")

# name: (gymnasium id, project model, seed base, ctrl bound, reset noise (qpos, qvel))
SYSTEMS = {
    "pendulum": ("InvertedPendulum-v5", "inverted_pendulum.xml", 0x1E7D_0000, 3.0,
                 (("uniform", 0.01), ("uniform", 0.01))),
    "cheetah": ("HalfCheetah-v5", "half_cheetah.xml", 0xC4EE_0000, 1.0,
                (("uniform", 0.1), ("normal", 0.1))),
}
ACTION_SCALE = 1.2


def noise(rng, kind, scale, center):
    if kind == "uniform":
        return center + rng.uniform(-scale, scale)
    return center + scale * rng.normal()


def models(args):
    import gymnasium
    import mujoco
    import numpy as np

    fields = ["nq", "nv", "nu", "nbody", "njnt", "ngeom"]
    arrays = ["body_parentid", "body_pos", "body_quat", "body_ipos", "body_iquat", "body_mass",
              "body_inertia", "jnt_type", "jnt_bodyid", "jnt_axis", "jnt_pos", "jnt_range",
              "jnt_limited", "jnt_stiffness", "jnt_solref", "jnt_solimp", "qpos0", "qpos_spring",
              "dof_damping", "dof_armature", "dof_frictionloss", "geom_type", "geom_bodyid",
              "geom_size", "geom_pos", "geom_quat", "geom_friction", "geom_contype",
              "geom_conaffinity", "geom_condim", "geom_solref", "geom_solimp", "geom_margin",
              "actuator_gear", "actuator_trnid", "actuator_ctrlrange", "actuator_ctrllimited",
              "actuator_gainprm", "actuator_biasprm"]
    options = ["timestep", "integrator", "gravity", "disableflags", "enableflags", "cone",
               "solver", "iterations", "tolerance", "impratio", "noslip_iterations"]
    pairs = [(name, gid, gymnasium.make(gid).unwrapped.model, xml, fields, arrays)
             for name, (gid, xml, *_rest) in SYSTEMS.items()]
    if args.dm_control:
        # dm_control's cart-pole has a floor and two rails the project's model leaves out (its
        # contacts are off), so the geoms are compared for the cart and the pole only.
        ref = mujoco.MjModel.from_xml_path(os.path.join(args.dm_control, "suite", "cartpole.xml"))
        keep = [f for f in arrays if not f.startswith("geom_")]
        pairs.append(("swingup", "dm_control cartpole.xml", ref, "cartpole_swingup.xml",
                      [f for f in fields if f != "ngeom"], keep))
    all_ok = True
    for name, gid, ref, xml, fields, arrays in pairs:
        ok = True
        own = mujoco.MjModel.from_xml_path(os.path.join(MODELS, xml))
        if name == "swingup":
            moving = [g for g in range(ref.ngeom) if ref.geom_bodyid[g] != 0]
            for f in ("geom_type", "geom_size", "geom_pos", "geom_quat", "geom_bodyid"):
                if not np.array_equal(getattr(ref, f)[moving], getattr(own, f)):
                    print(f"{name}: {f} of the moving geoms differs")
                    ok = False
        worst = 0.0
        for f in fields:
            if getattr(ref, f) != getattr(own, f):
                print(f"{name}: {f} {getattr(ref, f)} != {getattr(own, f)}")
                ok = False
        for f in arrays:
            a, b = np.asarray(getattr(ref, f), dtype=float), np.asarray(getattr(own, f), dtype=float)
            if a.shape != b.shape or not np.array_equal(a, b):
                d = float(np.max(np.abs(a - b))) if a.shape == b.shape else math.inf
                print(f"{name}: {f} differs (max {d})")
                worst = max(worst, d)
                ok = ok and d == 0.0
        for f in options:
            a, b = np.asarray(getattr(ref.opt, f)), np.asarray(getattr(own.opt, f))
            if not np.array_equal(a, b):
                print(f"{name}: opt.{f} {a} != {b}")
                ok = False
        print(f"{name}: {gid} vs models/{xml}: {len(fields) + len(arrays) + len(options)} fields compared, "
              f"{'all equal' if ok else 'DIFFERENT'}")
        all_ok = all_ok and ok
    sys.exit(0 if all_ok else 1)


def reference(args):
    import gymnasium
    import mujoco
    import numpy as np

    gid, _xml, seed_base, hi, (qpos_noise, qvel_noise) = SYSTEMS[args.system]
    env = gymnasium.make(gid).unwrapped
    model, data = env.model, env.data
    header = ["run", "step"]
    if args.system == "cheetah":
        header.append("x")
    header += [f"obs{i}" for i in range(env.observation_space.shape[0])] + ["reward", "terminated"]
    rows = [",".join(header)]

    def row(run, step, obs, reward, terminated):
        state = ([float(data.qpos[0])] if args.system == "cheetah" else []) + [float(v) for v in obs]
        return ",".join([str(run), str(step)] + [repr(v) for v in state] + [repr(float(reward)), str(int(terminated))])

    for run in range(args.runs):
        seed = seed_base + run
        rng = SplitMix64(seed)
        qpos = np.array([noise(rng, *qpos_noise, c) for c in env.init_qpos])
        qvel = np.array([noise(rng, *qvel_noise, c) for c in env.init_qvel])
        env.reset(seed=seed)
        env.set_state(qpos, qvel)
        obs = env._get_obs()
        rows.append(row(run, 0, obs, 0.0, False))
        arng = SplitMix64(seed ^ MASK)
        for k in range(1, args.steps + 1):
            a = np.array([arng.uniform(-ACTION_SCALE * hi, ACTION_SCALE * hi) for _ in range(model.nu)])
            obs, reward, terminated, truncated, _ = env.step(a)
            assert not truncated
            rows.append(row(run, k, obs, reward, terminated))
    with open(args.out, "w") as f:
        f.write("\n".join(rows) + "\n")
    print(f"wrote {len(rows) - 1} rows to {args.out} ({gid}; gymnasium {gymnasium.__version__}, "
          f"mujoco {mujoco.__version__})", file=sys.stderr)


def swingup(args):
    import types
    # dm_control.suite imports every domain; quadruped's scipy is not needed for cart-pole.
    if "scipy" not in sys.modules:
        try:
            import scipy  # noqa: F401
        except ImportError:
            stub = types.ModuleType("scipy")
            stub.ndimage = types.ModuleType("scipy.ndimage")
            sys.modules["scipy"], sys.modules["scipy.ndimage"] = stub, stub.ndimage
    from importlib.metadata import version

    import mujoco
    from dm_control.suite import cartpole

    env = cartpole.swingup()
    physics, task = env.physics, env.task
    # Fixed states: the rest (hanging, upright), on and past each tolerance's margin, past the
    # rail, out of the control range, and splitmix64 draws across the whole state space.
    states = [
        (0.0, math.pi, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0, 0.0), (0.3, 0.5, -1.0, 2.0, 0.4),
        (2.0, 0.0, 0.0, 0.0, 0.0), (-2.0, math.pi / 2, 0.0, 5.0, 1.0), (1.8, -1.0, 3.0, -5.0, -1.0),
        (0.0, 0.0, 0.0, 10.0, 0.5), (-3.5, 2.0, 0.0, -7.5, 1.5), (0.0, 7.0, 0.0, 0.0, -2.0),
    ]
    rng = SplitMix64(0xCA27_0000)
    for _ in range(40):
        states.append((rng.uniform(-3, 3), rng.uniform(-7, 7), rng.uniform(-5, 5), rng.uniform(-12, 12),
                       rng.uniform(-1.5, 1.5)))
    rows = ["x,theta,xdot,thetadot,u,reward"]
    for x, th, xd, thd, u in states:
        with physics.reset_context():
            physics.data.qpos[:] = (x, th)
            physics.data.qvel[:] = (xd, thd)
        physics.data.ctrl[:] = (u,)
        r = task.get_reward(physics)
        rows.append(",".join(repr(float(v)) for v in (x, th, xd, thd, u, r)))
    with open(args.out, "w") as f:
        f.write("\n".join(rows) + "\n")
    print(f"wrote {len(rows) - 1} rows to {args.out} (dm_control {version('dm_control')}, "
          f"mujoco {mujoco.__version__})", file=sys.stderr)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    m = sub.add_parser("models")
    m.add_argument("--dm-control", metavar="DIR",
                   help="dm_control's package directory: also compare the swing-up's model with its cartpole.xml")
    m.set_defaults(func=models)
    r = sub.add_parser("reference")
    r.add_argument("--system", choices=sorted(SYSTEMS), required=True)
    r.add_argument("--runs", type=int, default=2)
    r.add_argument("--steps", type=int, default=1000)
    r.add_argument("--out", required=True)
    r.set_defaults(func=reference)
    s = sub.add_parser("swingup")
    s.add_argument("--out", required=True)
    s.set_defaults(func=swingup)
    args = ap.parse_args()
    args.func(args)


if __name__ == "__main__":
    main()
