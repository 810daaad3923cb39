#!/usr/bin/env python3
"""Checks torch_step_bench.py's vectorized filter (level-0 Lipschitz bound, breadth-first
bisection) against a scalar, depth-first port of `SafetyFilter::check` (safety/filter.rs, no plant
bounds, margin 0), on candidates rolled out by torch_step_bench's own step from starts near
the obstacle, with the delta scale multiplied by --scale so that motions need bisection.

    /work/torchenv/bin/python scripts/torch_filter_check.py --scale 20 --trials 20

Prints agreements and exits 1 on any disagreement. (A port in Python, not the Rust code: it
checks the torch mirror against the algorithm as written in safety/filter.rs.)
"""

import argparse
import importlib.util
import math
import os
import sys

import numpy as np
import torch

spec = importlib.util.spec_from_file_location(
    "tsb", os.path.join(os.path.dirname(os.path.abspath(__file__)), "torch_step_bench.py")
)
tsb = importlib.util.module_from_spec(spec)
spec.loader.exec_module(tsb)


def seg(a, b, p):
    ab, ap = b - a, p - a
    l2 = ab @ ab
    t = (ap @ ab) / l2 if l2 > 0 else 0.0
    t = min(max(t, 0.0), 1.0)
    d = ap - t * ab
    return math.sqrt(d @ d)


def clearance(q):
    if not all(map(math.isfinite, q)):
        return math.nan
    s1, c1, s2, c2 = math.sin(q[0]), math.cos(q[0]), math.sin(q[1]), math.cos(q[1])
    e = np.array([tsb.L1 * c1, tsb.L1 * s1])
    t = e + tsb.L2 * np.array([c1 * c2 - s1 * s2, s1 * c2 + c1 * s2])
    return min(
        min(seg(np.zeros(2), e, np.array(c)), seg(e, t, np.array(c))) - r - tsb.RADIUS for c, r in tsb.OBSTACLES
    )


def sweep_bound(dq):
    return abs(dq[0]) * (tsb.L1 + tsb.L2) + abs(dq[1]) * tsb.L2


def certify(qa, dq, ca, ra, cb, rb, checks):
    """SafetyFilter::certify, straight line, depth-first."""
    stack = [(0.0, ca, ra, 1.0, cb, rb, 0)]
    while stack:
        ua, ca, ra, ub, cb, rb, depth = stack.pop()
        b = sweep_bound(dq * (ub - ua))
        lower = min(ca, cb, 0.5 * (ca + cb - b))
        if lower >= max(ra, rb):
            continue
        if not (math.isfinite(lower) and ca >= ra and cb >= rb):
            return False
        if 0.5 * b <= tsb.TOL or depth >= tsb.MAX_DEPTH or checks[0] >= tsb.MAX_CHECKS:
            return False
        um, rm = 0.5 * (ua + ub), 0.5 * (ra + rb)
        cm = clearance(qa + um * dq)
        checks[0] += 1
        if not cm >= rm:
            return False
        stack.append((um, cm, rm, ub, cb, rb, depth + 1))
        stack.append((ua, ca, ra, um, cm, rm, depth + 1))
    return True


def check(start_q, traj_q):
    """SafetyFilter::check over the predicted joint angles."""
    c0, d, sl = clearance(start_q), tsb.DELTA, tsb.SLACK
    first = d if c0 >= d + sl else max(c0 - tsb.TOL, 0.0)
    prev, ca, checks = start_q, c0, [0]
    for i, q in enumerate(traj_q):
        if not np.all(np.isfinite(q)):
            return False
        cb = clearance(q)
        if not cb >= d + sl:
            return False
        r = (first if i == 0 else d) + sl
        if not certify(prev, q - prev, ca, r, cb, r, checks):
            return False
        prev, ca = q, cb
    return True


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scale", type=float, default=20.0)
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--k", type=int, default=256)
    ap.add_argument("--h", type=int, default=10)
    a = ap.parse_args()
    tsb.DELTA_STD = tuple(x * a.scale for x in tsb.DELTA_STD)
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    agree = disagree = safe = bisected = 0
    for trial in range(a.trials):
        while True:  # a start near the obstacle
            q = rng.uniform(-math.pi, math.pi, 2)
            if 0.0 < clearance(q) < 0.02:
                break
        tsb.START = (float(q[0]), float(q[1]), float(rng.uniform(-3, 3)), float(rng.uniform(-3, 3)))
        core, _, _, pol, dyn, stats, goal = tsb.build(argparse.Namespace(k=a.k, h=a.h, hidden=64, seed=trial), torch)
        with torch.no_grad():
            _, flags, aux = core(torch.tensor(tsb.START, dtype=torch.float32), pol, dyn, stats, goal)
            verdict = tsb.build.refine_safe(aux).numpy()
        Q = aux[0].numpy().astype(np.float64)  # (H+1, K, 2): start, then the predicted angles
        bisected += int(flags[0])
        for j in range(a.k):
            v = check(Q[0, j], [Q[t, j] for t in range(1, Q.shape[0])])
            agree += v == verdict[j]
            disagree += v != verdict[j]
            safe += v
    print(
        f"agree {agree}, disagree {disagree}, certified {safe} of {agree + disagree} candidates; "
        f"trials with bisection {bisected}/{a.trials}"
    )
    sys.exit(1 if disagree else 0)


if __name__ == "__main__":
    main()
