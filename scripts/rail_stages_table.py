#!/usr/bin/env python3
"""The constrained swing-up through the three stages, over runs of
`pipeline --system cart-pole-swingup-rail`: per run and in total, each phase's env steps and
actual violations (metrics/violations.csv), and each controller's held-out return, success and
final angle (metrics/evaluation.csv). Prints Markdown tables.

    python3 scripts/rail_stages_table.py runs/cart-pole-swingup-rail-default-s{0..4}
"""
import csv
import os
import statistics
import sys

CONTROLLERS = ["mpc", "imitation", "hcmpc"]


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def main(dirs):
    if not dirs:
        sys.exit(__doc__)
    for d in dirs:
        for f in ("violations.csv", "evaluation.csv"):
            if not os.path.exists(os.path.join(d, "metrics", f)):
                sys.exit(f"{d}: metrics/{f} is missing (did the run finish its evaluation?)")
    print("| run | phase | episodes | env steps | violations | closest to the rail's end (m) | brakes | uncertified |")
    print("|---|---|---|---|---|---|---|---|")
    total_steps = total_viol = 0
    for d in dirs:
        groups = {}
        for r in rows(os.path.join(d, "metrics", "violations.csv")):
            p = r["phase"]
            stage = ("stage 1: " + p) if p in ("d_rand", "mpc", "random") else p.replace("_", ": ", 1)
            g = groups.setdefault(stage, [0, 0, 0, float("-inf"), 0, 0])
            g[0] += int(float(r["episodes"]))
            g[1] += int(float(r["steps"]))
            g[2] += int(float(r["violations"]))
            w = float(r["worst_excess_m"])
            g[3] = max(g[3], w)
            g[4] += int(float(r["brakes"]))
            g[5] += int(float(r["uncertified"]))
        for stage, g in groups.items():
            total_steps += g[1]
            total_viol += g[2]
            print(f"| {os.path.basename(d.rstrip('/'))} | {stage} | {g[0]} | {g[1]} | {g[2]} | {-g[3]:.4f} before | {g[4]} | {g[5]} |")
    print(f"\nAll runs, every phase: {total_viol} violations in {total_steps} env steps.\n")
    print("| run | controller | held-out episodes | return | success | final angle (rad), median | violations | brakes | filter failures |")
    print("|---|---|---|---|---|---|---|---|---|")
    per_ctl = {c: [] for c in CONTROLLERS}
    for d in dirs:
        ev = rows(os.path.join(d, "metrics", "evaluation.csv"))
        for i, c in enumerate(CONTROLLERS):
            rs = [r for r in ev if int(float(r["controller"])) == i]
            if not rs:
                continue
            ret = [float(r["return"]) for r in rs]
            succ = statistics.mean(float(r["success"]) for r in rs)
            per_ctl[c].append(succ)
            ang = statistics.median(float(r["final_angle"]) for r in rs)
            viol = sum(int(float(r["violations"])) for r in rs)
            brakes = sum(int(float(r["brakes"])) for r in rs)
            fails = sum(int(float(r["filter_failures"])) for r in rs)
            sd = statistics.pstdev(ret) if len(ret) > 1 else 0.0
            print(f"| {os.path.basename(d.rstrip('/'))} | {c} | {len(rs)} | {statistics.mean(ret):.1f} ± {sd:.1f} | {succ:.2f} | {ang:.3f} | {viol} | {brakes} | {fails} |")
    print()
    for c, v in per_ctl.items():
        if v:
            print(f"- {c}: success mean over runs {statistics.mean(v):.3f}, worst run {min(v):.2f}")


if __name__ == "__main__":
    main(sys.argv[1:])
