#!/usr/bin/env python3
"""The peer of `hcmpc-core/examples/system_step_bench.rs` in PyTorch: the same random-shooting
step on the half-cheetah (K uniform action sequences of H steps through the same-shaped MLP,
the same features, normalization and cost, the cheapest's first action), timed eager and
under `torch.compile`, one thread, float32.

    /work/torchenv/bin/python scripts/torch_system_step_bench.py --k 1000 --h 10 --hidden 500
    /work/torchenv/bin/python scripts/torch_system_step_bench.py --check FILE

Prints one JSON line per backend (eager, compile = torch.compile default mode,
compile-max-autotune-no-cudagraphs), with system_step_bench's fields where they apply: k, h,
hidden, us_per_step (median over --steps measured steps, after --warmup steps), us_p10,
us_p90, gflops (2 x MACs x K x H / median), refused_per_step, plus first_call_s (the first
call, compilation included), threads, torch's version and the CPU. Needs torch (`pip install
torch numpy` in a venv; torch.compile on CPU needs a C++ compiler).

What one step is (system_step_bench's `RandomShooting::step`, `Unconstrained`):
  * K sequences of H actions, each component `-1 + 2 u`, u uniform in [0, 1) (24-bit);
  * for all K at once, H times: features `s[1:18] ++ a` (every state component but rootx,
    then the 6 actions), normalized `(x - mean) * 1/(std + eps)`, MLP 23 -> N -> N -> 18
    (ReLU hidden, identity output), delta `mean_d + std_d * y`, `s' = s + delta`; stage cost
    `0.1 (a0² + ... + a5²) - (s'[0] - s[0]) * 20` (HalfCheetah-v5's reward negated, dt = 0.05 s),
    summed over the horizon;
  * a candidate with a non-finite cost or predicted state is refused; the cheapest of the rest
    (ties to the lowest index, `argmin`), its first action; none left: the fallback 0;
  * the weights are checked finite every step, as `SystemModel::is_valid` does;
  * between steps (untimed, as in system_step_bench) the state advances by the model's
    prediction under the decision, and restarts from rest when non-finite or |qvel| > 50.

What differs:
  * Random numbers: torch's generator (eager: mt19937; compiled: inductor's philox), not one
    xoshiro256++ per candidate seeded from the step's draw; the random weights are drawn like
    system_step_bench's (uniform +-sqrt(6/fan_in), zero bias) but from torch's generator, so
    the values differ (same sizes, distribution and statistics). The work per step is the same.
  * Summation order: a matmul sums its products in MKL's or inductor's order, hcmpc's kernels
    in theirs; inductor may also fuse an add into a multiply (FMA) where Rust rounds twice. So
    costs agree to rounding, not to the bit, and a near-tie may go the other way.
  * hcmpc rolls out whole blocks of 32 candidates (K = 1000: 1024 rolled out, 1000 scored);
    torch exactly K. Both are counted as K in gflops.

`--check FILE` replays the steps `system_step_bench --export FILE` wrote (Rust's weights,
statistics, start states and every candidate's actions) through the same rollout, per backend,
and prints how often the chosen index is Rust's, and how far the costs are apart.
"""

import argparse
import json
import math
import struct
import sys
import time

S, A, F = 18, 6, 23
INV_DT = 20.0  # 1 / 0.05 s
CTRL_COST = 0.1
QVEL_LIMIT = 50.0
EPS = 1e-8
# system_step_bench's statistics.
IN_STD = [0.08, 0.25, 0.4, 0.5, 0.4, 0.4, 0.5, 0.4] + [2.5, 1.2, 2.5, 8.0, 10.0, 8.0, 8.0, 10.0, 8.0] + [0.577] * 6
DELTA_STD = [0.12, 0.03, 0.1, 0.3, 0.35, 0.3, 0.3, 0.35, 0.3, 1.0, 0.8, 1.5, 6.0, 7.0, 6.0, 6.0, 7.0, 6.0]


def parse():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--k", type=int, default=1000)
    p.add_argument("--h", type=int, default=10)
    p.add_argument("--hidden", type=int, default=500)
    p.add_argument("--steps", type=int, default=40, help="measured steps (median over them)")
    p.add_argument("--warmup", type=int, default=3, help="untimed steps first (compilation)")
    p.add_argument(
        "--modes",
        default="eager,default,max-autotune-no-cudagraphs",
        help="comma list: eager, default (torch.compile), or a torch.compile mode",
    )
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--check", metavar="FILE", help="replay system_step_bench --export FILE instead of timing")
    a = p.parse_args()
    if a.k < 1 or a.h < 1 or a.hidden < 1 or a.steps < 1 or a.warmup < 0:
        p.error("need k, h, hidden, steps >= 1, warmup >= 0")
    return a


def stats(torch, in_mean, in_std, d_mean, d_std):
    """The model's statistics; 1/(std + eps) rounded in f32, as `Normalizer::new` does."""
    f32 = torch.float32
    t = lambda v: torch.as_tensor(v, dtype=f32)  # noqa: E731
    inv = 1.0 / (t(in_std) + torch.tensor(EPS, dtype=f32))
    return dict(in_mean=t(in_mean), in_inv=inv, d_mean=t(d_mean), d_std=t(d_std))


def functions(torch, K, H):
    F_ = torch.nn.functional

    def mlp(x, w):
        w1, b1, w2, b2, w3, b3 = w
        h = torch.relu(F_.linear(x, w1, b1))
        h = torch.relu(F_.linear(h, w2, b2))
        return F_.linear(h, w3, b3)

    def predict(s, a, w, st):
        """Next states of a batch: `s + (mean_d + std_d * y)`."""
        x = (torch.cat([s[:, 1:], a], 1) - st["in_mean"]) * st["in_inv"]
        return s + (st["d_mean"] + st["d_std"] * mlp(x, w))

    def rollout(state, acts, w, st):
        """Costs of the K sequences `acts` (H, K, A) from `state`, and which are acceptable."""
        s = state.unsqueeze(0).expand(K, S)
        total = torch.zeros(K)
        finite = torch.ones(K, dtype=torch.bool)
        for t in range(H):
            a = acts[t]
            nxt = predict(s, a, w, st)
            # The control cost summed left to right, as the Rust fold does.
            ctrl = a[:, 0] * a[:, 0]
            for i in range(1, A):
                ctrl = ctrl + a[:, i] * a[:, i]
            total = total + (CTRL_COST * ctrl - (nxt[:, 0] - s[:, 0]) * INV_DT)
            finite = finite & torch.isfinite(nxt).all(1)
            s = nxt
        return total, finite & torch.isfinite(total)

    def step(state, w, st):
        """One step: draw, roll out, choose. Returns the action and (index, refused, valid)."""
        acts = -1.0 + 2.0 * torch.rand(H, K, A)
        total, ok = rollout(state, acts, w, st)
        c = torch.where(ok, total, torch.full_like(total, math.inf))
        j = torch.argmin(c)
        n_ok = ok.sum()
        action = torch.where(n_ok > 0, acts[0].index_select(0, j.reshape(1)).squeeze(0), torch.zeros(A))
        valid = torch.stack([torch.isfinite(x).all() for x in w]).all()
        flags = torch.stack([j, K - n_ok, valid.to(torch.int64)])
        return action, flags

    return predict, rollout, step


def compiled(torch, fn, mode):
    torch._dynamo.reset()
    if mode == "eager":
        return fn
    return torch.compile(fn) if mode == "default" else torch.compile(fn, mode=mode)


def backend_name(mode):
    return "eager" if mode == "eager" else "compile" + ("" if mode == "default" else "-" + mode)


def cpu():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def run_mode(mode, args, torch):
    K, H, N = args.k, args.h, args.hidden
    f32 = torch.float32
    gen = torch.Generator().manual_seed(args.seed)

    def dense(i, o):
        scale = math.sqrt(6.0 / i)
        return ((torch.rand(o, i, generator=gen, dtype=f32) * 2.0 - 1.0) * scale).contiguous(), torch.zeros(o, dtype=f32)

    w = dense(F, N) + dense(N, N) + dense(N, S)
    st = stats(torch, [0.0] * F, IN_STD, [0.0] * S, DELTA_STD)
    predict, _, step = functions(torch, K, H)
    torch.manual_seed(args.seed)
    fn = compiled(torch, step, mode)
    rest = torch.zeros(S)
    s = rest.clone()
    times, refused, first = [], 0, 0.0
    with torch.no_grad():
        for i in range(args.warmup + args.steps):
            t0 = time.perf_counter()
            action, flags = fn(s, w, st)
            _, n_ref, valid = flags.tolist()
            if not valid:
                raise RuntimeError("weights not finite")
            dt = time.perf_counter() - t0
            if i == 0:
                first = dt
            if i >= args.warmup:
                times.append(dt)
                refused += n_ref
            s = predict(s.unsqueeze(0), action.unsqueeze(0), w, st)[0]
            if not bool(torch.isfinite(s).all()) or float(s[9:].abs().max()) > QVEL_LIMIT:
                s = rest.clone()
    times.sort()
    med = times[len(times) // 2]
    macs = F * N + N * N + N * S
    return {
        "impl": "torch",
        "system": "half-cheetah",
        "backend": backend_name(mode),
        "k": K,
        "h": H,
        "hidden": N,
        "us_per_step": round(med * 1e6, 1),
        "us_p10": round(times[len(times) // 10] * 1e6, 1),
        "us_p90": round(times[(len(times) * 9) // 10] * 1e6, 1),
        "gflops": round(2.0 * macs * K * H / med / 1e9, 2),
        "refused_per_step": refused / args.steps,
        "steps": args.steps,
        "warmup": args.warmup,
        "first_call_s": round(first, 2),
        "threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "cpu": cpu(),
    }


def load(path, torch):
    """system_step_bench --export's file: the header, the weights and statistics, the steps."""
    import numpy as np

    with open(path, "rb") as f:
        head = json.loads(f.readline())
        blob = np.frombuffer(f.read(), dtype="<f4")
    if head.get("format") != "hcmpc-system-step-v1" or (head["s"], head["a"], head["f"]) != (S, A, F):
        raise ValueError(f"{path}: not a half-cheetah export of system_step_bench (format {head.get('format')})")
    N, K, H, n = head["hidden"], head["k"], head["h"], head["steps"]
    sizes = [N * F, N, N * N, N, S * N, S, F, F, S, S] + [S, K * H * A] * n
    if blob.size != sum(sizes):
        raise ValueError(f"{path}: {blob.size} floats, the header's sizes need {sum(sizes)}")
    parts, at = [], 0
    for z in sizes:
        parts.append(torch.from_numpy(blob[at : at + z].copy()))
        at += z
    w = (parts[0].reshape(N, F), parts[1], parts[2].reshape(N, N), parts[3], parts[4].reshape(S, N), parts[5])
    if head.get("eps") != EPS:
        raise ValueError(f"{path}: eps {head.get('eps')}, this script's {EPS}")
    st = stats(torch, parts[6], parts[7], parts[8], parts[9])
    steps = [(parts[10 + 2 * i], parts[11 + 2 * i].reshape(K, H, A).transpose(0, 1).contiguous()) for i in range(n)]
    return head, w, st, steps


def check(args, torch):
    head, w, st, steps = load(args.check, torch)
    K, H = head["k"], head["h"]
    _, rollout, _ = functions(torch, K, H)
    ok = True
    for mode in [m.strip() for m in args.modes.split(",") if m.strip()]:
        fn = compiled(torch, rollout, mode)
        agree, rank, diff_best, diff_all, gaps = 0, [], 0.0, 0.0, []
        with torch.no_grad():
            for (state, acts), d in zip(steps, head["decisions"]):
                total, acc = fn(state, acts, w, st)
                c = torch.where(acc, total, torch.full_like(total, math.inf))
                j = int(torch.argmin(c))
                rj = d["best"]
                agree += j == rj
                if rj >= 0:
                    rust_cost = struct.unpack("<f", struct.pack("<I", d["cost_bits"]))[0]
                    diff_best = max(diff_best, abs(float(c[rj]) - rust_cost))
                    rank.append(int((c < c[rj]).sum()))
                srt = torch.sort(c).values
                gaps.append(float(srt[1] - srt[0]) if K > 1 else math.inf)
        # The Rust costs of every candidate are not exported: `diff_best` is at the chosen one.
        line = {
            "impl": "torch",
            "check": args.check,
            "backend": backend_name(mode),
            "k": K,
            "h": H,
            "hidden": head["hidden"],
            "steps": len(steps),
            "same_index": agree,
            "rank_of_rust_best": rank,
            "max_abs_cost_diff_at_rust_best": diff_best,
            "min_gap_first_second": min(gaps),
            "rust_kernel": head.get("kernel"),
        }
        print(json.dumps(line), flush=True)
        ok &= agree == len(steps)
    return ok


def main():
    args = parse()
    try:
        import torch
    except ImportError as e:
        print(
            f"torch_system_step_bench: cannot import torch ({e}). Install it in a venv outside the repo:\n"
            "  python3 -m venv /work/torchenv && /work/torchenv/bin/pip install torch numpy\n"
            "and run this script with /work/torchenv/bin/python.",
            file=sys.stderr,
        )
        sys.exit(2)
    torch.set_num_threads(1)
    torch.set_default_dtype(torch.float32)
    if args.check:
        try:
            sys.exit(0 if check(args, torch) else 1)
        except (OSError, ValueError, KeyError) as e:
            print(f"torch_system_step_bench: --check {args.check}: {e}", file=sys.stderr)
            sys.exit(2)
    ok = True
    for mode in [m.strip() for m in args.modes.split(",") if m.strip()]:
        try:
            print(json.dumps(run_mode(mode, args, torch)), flush=True)
        except Exception as e:  # a compile mode that does not work here: say so, go on
            ok = False
            msg = f"{type(e).__name__}: {e}".splitlines()[0][:300]
            print(json.dumps({"impl": "torch", "system": "half-cheetah", "backend": backend_name(mode), "k": args.k,
                              "h": args.h, "hidden": args.hidden, "error": msg}), flush=True)
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
