#!/usr/bin/env python3
"""The peer of `hcmpc-core/examples/step_bench.rs` (full-K mode) in PyTorch: the same control
step, shapes, scene and law, timed eager and under `torch.compile`, one thread, float32.

    /work/torchenv/bin/python scripts/torch_step_bench.py --k 256 --h 10 --hidden 64

Prints one JSON line per backend (eager, compile = torch.compile default mode,
compile-max-autotune-no-cudagraphs), with the fields step_bench prints where they apply:
k, h, hidden, us_per_step (median over --steps measured steps, after --warmup steps),
gflops (2 x MACs of both MLPs x K x H / median), candidates_per_step, safe_steps, plus
us_p10/us_p90, compile_s and torch's version. Needs torch (`pip install torch numpy` in a venv;
torch.compile on CPU needs a C++ compiler).

What one step is (step_bench's `SafeSampler::step`, Evaluation::Full, resample_rounds 0,
plant None, rho 0):
  * the measured state, q1 reduced into [-pi, pi] (`ArmState::wrapped`);
  * K candidates, H steps, each step for all K at once:
      - observation Reacher10 `[cos q1, cos q2, sin q1, sin q2, goal_x, goal_y, qd1, qd2,
        tip_x - goal_x, tip_y - goal_y]` (the fingertip by the angle-sum formulas from one
        sin/cos per joint), normalized `(o - mean) * 1/(std + eps)` with step_bench's identity
        statistics (mean 0, std 1, eps 1e-8);
      - policy mean MLP 10 -> N -> N -> 2, ReLU hidden, tanh output;
      - Gaussian sample `raw = mu + sigma * xi`, sigma = (1.3, 1.3), xi by Box-Muller from two
        uniforms (u1 in (0, 1], the Rust `normal_pair`), then the clip to [-1, 1] with NaN to
        the lower bound (`ActionBounds::clip`);
      - dynamics features `[cos q1, sin q1, cos q2, sin q2, qd1, qd2, a1, a2]`, normalized
        (identity statistics), MLP 8 -> N -> N -> 4, ReLU hidden, identity output, delta
        denormalized `mu_d + sigma_d * y` with sigma_d = (0.002, 0.002, 0.05, 0.05), s + delta;
  * the safety verdict (`SafetyFilter::check`, no plant bounds) of every candidate, from the
    measured start s_t: every predicted state finite and with clearance >= delta + slack
    (delta = 0.003, slack = FP_SLACK 2e-6 x max(1, scene extent)); clearance = min over the
    obstacles of the distance from both link capsules (base-elbow, elbow-tip, radius 0.01) to
    the circle; and every motion between consecutive states (the first from s_t) certified
    on the joint-space straight line by the same Lipschitz bound B = |dq1|(l1+l2) + |dq2| l2:
    lower = min(c_a, c_b, (c_a + c_b - B)/2) >= requirement, with the first-motion rule (an
    arm inside the layer at s_t is held to max(0, c(s_t) - tol) on its first motion);
    a motion the bound cannot certify at once is bisected as in `SafetyFilter::certify`
    (ends checked, stop when B/2 <= tol = 1 mm or at depth 12, a midpoint's clearance must
    keep the requirement, at most 256 midpoints per trajectory); scripts/torch_filter_check.py
    compares these verdicts with a scalar depth-first port of `SafetyFilter::check`;
  * one certified candidate chosen uniformly at random; its first action is the decision;
    none certified: the brake `clip(-0.25 qd)`.
  * between steps (untimed, as in step_bench) the state advances by the model's prediction
    under the decision, and resets to the start when non-finite or |qd| > 50.

What is not mirrored, or differs:
  * The bisection runs breadth-first over all pending intervals (vectorized) where Rust goes
    depth-first per trajectory and stops at its first failure; the verdict is the same up to
    the 256-midpoint budget, which counts slightly differently. It runs eagerly, outside the
    compiled graph, and only in steps where some motion needs it (`refine_steps` counts them;
    with this scene it is rare). Rust's filter also stops at a trajectory's first failing
    state; torch evaluates all states of all candidates (the same work for a certified one).
  * Random numbers: torch's generator (eager: mt19937; compiled: inductor's philox), not
    per-candidate xoshiro256++; Box-Muller uses torch's log/sin/cos, not libm. Random weights
    are drawn like step_bench's (uniform +-sqrt(6/fan_in), zero bias) but from torch's
    generator, so the values differ (same sizes and distribution).
  * The fingertip is computed in f32 (Rust forms sin/cos(q1+q2) in f64 from f32 sin/cos);
    torch's tanh is not hcmpc's polynomial; matmul summation order is MKL's/inductor's. So
    the decisions are not bit-identical to Rust's; the work per step is the same.
  * The clearance of a predicted state reuses the sin/cos computed for its observation (the
    next rollout step) in torch; Rust's filter recomputes them.
  * Rust checks each step that the dynamics weights are finite (`Model::is_valid`); torch
    does the same (`torch.isfinite(..).all()` in the graph).
  * Rust's per-step telemetry (rejected counts, best clearance) and the workspace copies
    (first raw/mean action) are not produced beyond what the decision needs.
  * Motion pieces start at the unreduced pose (Rust reduces the start angle first: rounding).
"""

import argparse
import json
import math
import sys
import time

# The scene and law of step_bench.rs.
L1, L2, RADIUS = 0.1, 0.11, 0.01  # ArmGeometry::REACHER
OBSTACLES = [((0.1, 0.1), 0.03)]
GOAL = (0.0, 0.18)
START = (-1.2, 0.4, 0.0, 0.0)
DELTA = 0.003  # BoundaryLayer::new(0.003)
TOL = 1e-3  # SweepConfig::DEFAULT
MAX_CHECKS = 256
MAX_DEPTH = 12
STD = (1.3, 1.3)
BRAKE_GAIN = 0.25
DELTA_STD = (0.002, 0.002, 0.05, 0.05)
EPS = 1e-8
FP_SLACK = 2e-6
_EXTENT = L1 + L2 + RADIUS + max(abs(c[0]) + abs(c[1]) + r for c, r in OBSTACLES)
SLACK = FP_SLACK * max(1.0, _EXTENT)


def parse():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--k", type=int, default=256)
    p.add_argument("--h", type=int, default=10)
    p.add_argument("--hidden", type=int, default=64)
    p.add_argument("--steps", type=int, default=60, help="measured steps (median over them)")
    p.add_argument("--warmup", type=int, default=5, help="untimed steps first (compilation)")
    p.add_argument(
        "--modes",
        default="eager,default,max-autotune-no-cudagraphs",
        help="comma list: eager, default (torch.compile), or a torch.compile mode; a suffix "
        "+freezing compiles with the weights frozen as constants (inductor's freezing)",
    )
    p.add_argument("--seed", type=int, default=7)
    a = p.parse_args()
    if a.k < 1 or a.h < 1 or a.hidden < 1 or a.steps < 1 or a.warmup < 0:
        p.error("need k, h, hidden, steps >= 1, warmup >= 0")
    return a


def build(args, torch):
    F = torch.nn.functional
    f32 = torch.float32
    K, H, N = args.k, args.h, args.hidden
    gen = torch.Generator().manual_seed(args.seed)

    def dense(i, o):
        scale = math.sqrt(6.0 / i)
        w = (torch.rand(o, i, generator=gen, dtype=f32) * 2.0 - 1.0) * scale
        return w.contiguous(), torch.zeros(o, dtype=f32)

    # step_bench draws the dynamics first, then the policy.
    dyn = dense(8, N) + dense(N, N) + dense(N, 4)
    pol = dense(10, N) + dense(N, N) + dense(N, 2)
    t = lambda v: torch.tensor(v, dtype=f32)  # noqa: E731
    inv1 = 1.0 / (1.0 + EPS)
    stats = dict(
        obs_mean=t([0.0] * 10),
        obs_inv=t([inv1] * 10),
        in_mean=t([0.0] * 8),
        in_inv=t([inv1] * 8),
        d_mean=t([0.0] * 4),
        d_std=t(list(DELTA_STD)),
        sigma=t(list(STD)),
    )
    goal = t(list(GOAL))

    def segment_distance(ax, ay, bx, by, px, py):
        abx, aby = bx - ax, by - ay
        apx, apy = px - ax, py - ay
        len2 = abx * abx + aby * aby
        tt = torch.where(len2 > 0.0, (apx * abx + apy * aby) / len2, torch.zeros_like(len2))
        tt = torch.clamp(tt, 0.0, 1.0)
        dx, dy = apx - tt * abx, apy - tt * aby
        return torch.sqrt(dx * dx + dy * dy)

    def kinematics(s1, c1, s2, c2):
        s12 = s1 * c2 + c1 * s2
        c12 = c1 * c2 - s1 * s2
        ex, ey = L1 * c1, L1 * s1
        return ex, ey, ex + L2 * c12, ey + L2 * s12

    def clearance_from(ex, ey, tx, ty):
        best = None
        for (ox, oy), r in OBSTACLES:
            d1 = segment_distance(0.0, 0.0, ex, ey, ox, oy)
            d2 = segment_distance(ex, ey, tx, ty, ox, oy)
            c = torch.minimum(d1, d2) - r - RADIUS
            best = c if best is None else torch.minimum(best, c)
        return best

    def clearance_q(q1, q2):
        s1, c1, s2, c2 = torch.sin(q1), torch.cos(q1), torch.sin(q2), torch.cos(q2)
        c = clearance_from(*kinematics(s1, c1, s2, c2))
        return torch.where(torch.isfinite(q1) & torch.isfinite(q2), c, torch.full_like(c, math.nan))

    def clip(x):
        # ActionBounds::clip: x >= hi -> hi, x > lo -> x, else lo (NaN too).
        return torch.where(x >= 1.0, torch.ones_like(x), torch.where(x > -1.0, x, -torch.ones_like(x)))

    def mlp(x, p, out):
        w1, b1, w2, b2, w3, b3 = p
        h = torch.relu(F.linear(x, w1, b1))
        h = torch.relu(F.linear(h, w2, b2))
        y = F.linear(h, w3, b3)
        return torch.tanh(y) if out == "tanh" else y

    def core(state, pol, dyn, st, goal):
        """Rollout of K candidates over H, level-0 verdicts, the uniform pick among them."""
        q1 = state[0]
        q1 = torch.where(torch.abs(q1) > math.pi, torch.atan2(torch.sin(q1), torch.cos(q1)), q1)
        start = torch.stack([q1, state[1], state[2], state[3]])
        s = start.unsqueeze(0).expand(K, 4)
        u = torch.rand(H, K, 2)
        clear = []
        states = []
        first_action = None
        for t_ in range(H):
            q1, q2, qd1, qd2 = s.unbind(1)
            s1, c1, s2, c2 = torch.sin(q1), torch.cos(q1), torch.sin(q2), torch.cos(q2)
            ex, ey, tx, ty = kinematics(s1, c1, s2, c2)
            if t_ > 0:
                # Clearance of predicted state t_-1, from the sin/cos its observation uses.
                clear.append(clearance_from(ex, ey, tx, ty))
            gx = goal[0].expand(K)
            gy = goal[1].expand(K)
            obs = torch.stack([c1, c2, s1, s2, gx, gy, qd1, qd2, tx - gx, ty - gy], 1)
            obs = (obs - st["obs_mean"]) * st["obs_inv"]
            mu = mlp(obs, pol, "tanh")
            u1 = 1.0 - u[t_, :, 0]
            u2 = u[t_, :, 1]
            r = torch.sqrt(-2.0 * torch.log(u1))
            ang = (2.0 * math.pi) * u2
            xi = torch.stack([r * torch.cos(ang), r * torch.sin(ang)], 1)
            raw = mu + st["sigma"] * xi
            a = clip(raw)
            if t_ == 0:
                first_action = a
            f = torch.stack([c1, s1, c2, s2, qd1, qd2, a[:, 0], a[:, 1]], 1)
            f = (f - st["in_mean"]) * st["in_inv"]
            y = mlp(f, dyn, "identity")
            s = s + (st["d_mean"] + st["d_std"] * y)
            states.append(s)
        q1, q2 = s[:, 0], s[:, 1]
        clear.append(clearance_from(*kinematics(torch.sin(q1), torch.cos(q1), torch.sin(q2), torch.cos(q2))))
        S = torch.stack(states)  # (H, K, 4)
        finite = torch.isfinite(S).all(2)  # (H, K)
        c = torch.where(finite, torch.stack(clear), torch.full((H, K), math.nan))
        # The filter, from the measured start.
        c0 = clearance_q(start[0], start[1])
        first_req = torch.where(c0 >= DELTA + SLACK, torch.full_like(c0, DELTA), torch.clamp(c0 - TOL, min=0.0))
        req = torch.cat([first_req.reshape(1, 1).expand(1, K), torch.full((H - 1, K), DELTA)], 0) + SLACK
        state_ok = c >= DELTA + SLACK  # NaN fails
        Q = torch.cat([start[:2].reshape(1, 1, 2).expand(1, K, 2), S[:, :, :2]], 0)
        dq = Q[1:] - Q[:-1]  # (H, K, 2)
        ca = torch.cat([c0.reshape(1, 1).expand(1, K), c[:-1]], 0)
        cb = c
        B = torch.abs(dq[..., 0]) * (L1 + L2) + torch.abs(dq[..., 1]) * L2
        lower = torch.minimum(torch.minimum(ca, cb), 0.5 * (ca + cb - B))
        motion_ok = lower >= req
        refinable = (~motion_ok) & torch.isfinite(lower) & (ca >= req) & (cb >= req) & (0.5 * B > TOL)
        safe = (state_ok & motion_ok).all(0)
        # Candidates whose every state passed and every motion passed or may pass by bisection.
        maybe = state_ok.all(0) & (motion_ok | refinable).all(0) & refinable.any(0)
        pick = torch.where(safe, torch.rand(K), torch.full((K,), -1.0))
        j = torch.argmax(pick)
        n_safe = safe.sum()
        brake = clip(-BRAKE_GAIN * start[2:])
        action = torch.where(n_safe > 0, first_action.index_select(0, j.reshape(1)).squeeze(0), brake)
        valid = torch.stack([torch.isfinite(w).all() for w in dyn]).all()
        flags = torch.stack([maybe.any().to(torch.int32), valid.to(torch.int32), n_safe.to(torch.int32)])
        return action, flags, (Q, dq, ca, cb, req, safe, maybe, first_action, brake)

    def refine_safe(aux):
        """Bisection of the motions the bound did not certify at once (breadth-first)."""
        Q, dq, ca, cb, req, safe, maybe, first_action, brake = aux
        need = (~(torch.minimum(torch.minimum(ca, cb), 0.5 * (ca + cb - (torch.abs(dq[..., 0]) * (L1 + L2) + torch.abs(dq[..., 1]) * L2))) >= req)) & maybe.unsqueeze(0)
        t_idx, j_idx = torch.nonzero(need, as_tuple=True)
        qa = Q[:-1][t_idx, j_idx]
        d = dq[t_idx, j_idx]
        r = req[t_idx, j_idx]
        ua = torch.zeros_like(r)
        ub = torch.ones_like(r)
        a_c, b_c = ca[t_idx, j_idx], cb[t_idx, j_idx]
        failed = torch.zeros(K, dtype=torch.bool)
        checks = torch.zeros(K, dtype=torch.int64)
        cand = j_idx
        for depth in range(MAX_DEPTH + 1):
            if cand.numel() == 0:
                break
            live = ~failed[cand]
            cand, qa, d, r, ua, ub, a_c, b_c = (x[live] for x in (cand, qa, d, r, ua, ub, a_c, b_c))
            w = ub - ua
            b = torch.abs(d[:, 0]) * w * (L1 + L2) + torch.abs(d[:, 1]) * w * L2
            lower = torch.minimum(torch.minimum(a_c, b_c), 0.5 * (a_c + b_c - b))
            pend = ~(lower >= r)
            bad = pend & (
                ~torch.isfinite(lower) | ~(a_c >= r) | ~(b_c >= r) | (0.5 * b <= TOL) | (depth >= MAX_DEPTH)
            )
            failed[cand[bad]] = True
            split = pend & ~bad
            cand, qa, d, r, ua, ub, a_c, b_c = (x[split] for x in (cand, qa, d, r, ua, ub, a_c, b_c))
            um = 0.5 * (ua + ub)
            qm = qa + um.unsqueeze(1) * d
            cm = clearance_q(qm[:, 0], qm[:, 1])
            checks.index_add_(0, cand, torch.ones_like(cand))
            failed[cand[~(cm >= r)]] = True
            cand = torch.cat([cand, cand])
            qa, d, r = torch.cat([qa, qa]), torch.cat([d, d]), torch.cat([r, r])
            ua, ub = torch.cat([um, ua]), torch.cat([ub, um])
            a_c, b_c = torch.cat([cm, a_c]), torch.cat([b_c, cm])
        failed |= checks > MAX_CHECKS
        return safe | (maybe & ~failed)

    def refine(aux):
        """The verdicts after bisection, and the uniform pick among the certified."""
        first_action, brake = aux[7], aux[8]
        safe = refine_safe(aux)
        n = int(safe.sum())
        if n == 0:
            return brake, 0
        j = torch.nonzero(safe, as_tuple=True)[0][torch.randint(n, (1,))].squeeze(0)
        return first_action[j], n

    def predict(s, a):
        """The model's next state for one state (untimed, between steps)."""
        q1, q2, qd1, qd2 = s.tolist()
        f = torch.tensor(
            [[math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2), qd1, qd2, float(a[0]), float(a[1])]], dtype=f32
        )
        f = (f - stats["in_mean"]) * stats["in_inv"]
        y = mlp(f, dyn, "identity")[0]
        return s + (stats["d_mean"] + stats["d_std"] * y)

    build.refine_safe = refine_safe  # for tests
    return core, refine, predict, pol, dyn, stats, goal


def run_mode(mode, args, torch):
    core, refine, predict, pol, dyn, stats, goal = build(args, torch)
    torch.manual_seed(args.seed)
    base, _, freeze = mode.partition("+")
    if freeze not in ("", "freezing"):
        raise ValueError(f"unknown mode suffix +{freeze} (only +freezing)")
    torch._dynamo.reset()
    torch._inductor.config.freezing = bool(freeze)
    call = core
    if freeze:
        # The weights as frozen constants of the graph (inductor's `freezing`: constant
        # folding, weight prepacking, and on CPU the C++ GEMM templates of max-autotune).

        class Step(torch.nn.Module):
            def __init__(self):
                super().__init__()
                self.pol = torch.nn.ParameterList([torch.nn.Parameter(w, requires_grad=False) for w in pol])
                self.dyn = torch.nn.ParameterList([torch.nn.Parameter(w, requires_grad=False) for w in dyn])

            def forward(self, state, pol_, dyn_, st, g):
                return core(state, tuple(self.pol), tuple(self.dyn), st, g)

        call = Step().eval()
    fn = call
    if base != "eager":
        fn = torch.compile(call) if base == "default" else torch.compile(call, mode=base)
    start = torch.tensor(START, dtype=torch.float32)
    s = start.clone()
    times, safe_steps, refine_steps, compile_s = [], 0, 0, 0.0
    with torch.no_grad():
        for step in range(args.warmup + args.steps):
            t0 = time.perf_counter()
            action, flags, aux = fn(s, pol, dyn, stats, goal)
            maybe, valid, n_safe = flags.tolist()
            if not valid:
                raise RuntimeError("dynamics weights not finite")
            if maybe:
                action, n_safe = refine(aux)
            dt = time.perf_counter() - t0
            if step == 0:
                compile_s = dt
            if step >= args.warmup:
                times.append(dt)
                refine_steps += bool(maybe)
            safe_steps += n_safe > 0
            s = predict(s, action)
            if not bool(torch.isfinite(s).all()) or float(s[2:].abs().max()) > 50.0:
                s = start.clone()
    times.sort()
    med = times[len(times) // 2]
    n = args.hidden
    macs = (8 * n + n * n + n * 4) + (10 * n + n * n + n * 2)
    gflops = 2.0 * macs * args.k * args.h / med / 1e9
    return {
        "impl": "torch",
        "mode": "full",
        "backend": "eager" if mode == "eager" else ("compile" + ("" if base == "default" else "-" + base) + ("+freezing" if freeze else "")),
        "precision": "f32",
        "k": args.k,
        "h": args.h,
        "hidden": n,
        "us_per_step": round(med * 1e6, 1),
        "us_p10": round(times[len(times) // 10] * 1e6, 1),
        "us_p90": round(times[(len(times) * 9) // 10] * 1e6, 1),
        "gflops": round(gflops, 2),
        "candidates_per_step": float(args.k),
        "safe_steps": safe_steps,
        "refine_steps": refine_steps,
        "steps": args.steps,
        "warmup": args.warmup,
        "first_call_s": round(compile_s, 2),
        "threads": torch.get_num_threads(),
        "torch": torch.__version__,
    }


def main():
    args = parse()
    try:
        import torch
    except ImportError as e:
        print(
            f"torch_step_bench: cannot import torch ({e}). Install it in a venv outside the repo:\n"
            "  python3 -m venv /work/torchenv && /work/torchenv/bin/pip install torch numpy\n"
            "and run this script with /work/torchenv/bin/python.",
            file=sys.stderr,
        )
        sys.exit(2)
    torch.set_num_threads(1)
    torch.set_default_dtype(torch.float32)
    ok = True
    for mode in [m.strip() for m in args.modes.split(",") if m.strip()]:
        try:
            print(json.dumps(run_mode(mode, args, torch)), flush=True)
        except Exception as e:  # a compile mode that does not work here: say so, go on
            ok = False
            msg = f"{type(e).__name__}: {e}".splitlines()[0][:300]
            print(json.dumps({"impl": "torch", "mode": "full", "backend": mode, "k": args.k, "h": args.h,
                              "hidden": args.hidden, "error": msg}), flush=True)
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
