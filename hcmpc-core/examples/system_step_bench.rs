//! Benchmark of one random-shooting step (Alg. 1's π_MPC, `hcmpc_core::system`) on a
//! half-cheetah-sized system, random weights: Nagabandi et al.'s model-based stage, an MLP
//! 23 -> N -> N -> 18 (ReLU hidden) over K uniform action sequences of H steps.
//!
//! `cargo run --release -p hcmpc-core --example system_step_bench -- --k 1000 --h 10 --hidden 500`
//!
//! The system is gymnasium's HalfCheetah-v5: state qpos (rootx, rootz, rooty, 6 joints) ++ qvel
//! (9) = 18, action 6 in [-1, 1], dt = 0.05 s. The model sees every state component but rootx
//! (`State(1..=17)`) and the 6 actions (F = 23); the stage cost is the negated reward,
//! `0.1 Σ a² − (x' − x) / dt`; no constraint. Between steps (untimed) the state advances by the
//! model's prediction under the decision, and restarts from rest when non-finite or a velocity
//! exceeds 50.
//!
//! Prints one JSON line: k, h, hidden, us_per_step (median over --steps steps after --warmup
//! steps), us_p10, us_p90, gflops (2 x MACs x K x H / median), the kernel, the CPU, rustflags.
//! One thread.
//!
//! `--export FILE` runs `--export-steps` steps (untimed) instead and writes what
//! `scripts/torch_system_step_bench.py --check FILE` needs to replay them: the weights, the
//! statistics, and per step the start state, every candidate's actions and the decision.
//! The actions are regenerated here from the step's generator and checked against the
//! decision (the cheapest candidate's cost, recomputed through `predict`, must give the
//! step's bits) before the file is written. Layout: one JSON line (sizes, decisions), then
//! little-endian f32s: l1 weight `[o][i]`, l1 bias, l2 weight, l2 bias, l3 weight, l3 bias,
//! input mean, std (ε = `EPSILON`), delta mean, std; then per step the state (18) and the actions
//! `[candidate][t][component]` (K x H x 6).

use std::time::Instant;

use hcmpc_core::mlp::{Activation, Dense, Mlp};
use hcmpc_core::norm::{EPSILON, Normalizer};
use hcmpc_core::rng::{ControlRng, Rng, SeedableRng, uniform};
use hcmpc_core::system::{
    DeltaModel, Feature, FeatureMap, RandomShooting, ShootingConfig, ShootingDecision, StageCost,
    SystemModel, Unconstrained,
};
use hcmpc_core::zeroable::boxed;

const S: usize = 18;
const A: usize = 6;
const F: usize = 23;
/// 1 / dt (dt = 0.05 s): exact in f32, so a peer that multiplies gets the same bits.
const INV_DT: f32 = 20.0;
const CTRL_COST: f32 = 0.1;
const QVEL_LIMIT: f32 = 50.0;

/// HalfCheetah-v5's reward, negated: forward progress of rootx over the step, less the
/// control cost.
struct CheetahCost;

impl StageCost<S, A> for CheetahCost {
    #[inline]
    fn stage(&self, s: &[f32; S], a: &[f32; A], next: &[f32; S]) -> f32 {
        let ctrl = a.iter().fold(0.0f32, |acc, x| acc + x * x);
        CTRL_COST * ctrl - (next[0] - s[0]) * INV_DT
    }
}

/// Input statistics of the kind a trained model has: the positions (rootz, rooty, joints,
/// radians or metres) spread less than the velocities; the actions uniform on [-1, 1].
fn input_std() -> [f32; F] {
    let mut std = [0.0; F];
    let pos = [0.08, 0.25, 0.4, 0.5, 0.4, 0.4, 0.5, 0.4];
    let vel = [2.5, 1.2, 2.5, 8.0, 10.0, 8.0, 8.0, 10.0, 8.0];
    std[..8].copy_from_slice(&pos);
    std[8..17].copy_from_slice(&vel);
    std[17..].fill(0.577);
    std
}

/// The state changes over 0.05 s: a position moves by about dt × its velocity's spread.
fn delta_std() -> [f32; S] {
    [0.12, 0.03, 0.1, 0.3, 0.35, 0.3, 0.3, 0.35, 0.3, 1.0, 0.8, 1.5, 6.0, 7.0, 6.0, 6.0, 7.0, 6.0]
}

fn init_dense<const I: usize, const O: usize>(d: &mut Dense<I, O>, rng: &mut ControlRng) {
    let scale = (6.0 / I as f32).sqrt();
    for w in d.weight.iter_mut().flatten() {
        *w = ((rng.next_u32() >> 8) as f32 / 16_777_216.0 * 2.0 - 1.0) * scale;
    }
    d.bias.iter_mut().for_each(|b| *b = 0.0);
}

fn model<const N: usize>(seed: u64) -> Result<Box<DeltaModel<S, A, F, N, N>>, String> {
    let mut rng = ControlRng::seed_from_u64(seed);
    let mut m = boxed::<DeltaModel<S, A, F, N, N>>();
    let net = m.net_mut();
    init_dense(&mut net.l1, &mut rng);
    init_dense(&mut net.l2, &mut rng);
    init_dense(&mut net.l3, &mut rng);
    net.hidden = Activation::Relu;
    net.output = Activation::Identity;
    let features: [Feature; F] = core::array::from_fn(|i| {
        if i < S - 1 { Feature::State(i as u16 + 1) } else { Feature::Action((i - (S - 1)) as u16) }
    });
    let features = FeatureMap::new(features, S, A).map_err(|e| format!("feature map: {e:?}"))?;
    let input =
        Normalizer::new([0.0; F], input_std(), EPSILON).map_err(|e| format!("input statistics: {e:?}"))?;
    let delta =
        Normalizer::new([0.0; S], delta_std(), EPSILON).map_err(|e| format!("delta statistics: {e:?}"))?;
    m.set_layout(input, delta, features).map_err(|e| format!("layout: {e:?}"))?;
    if !m.is_valid() {
        return Err("random weights not finite".into());
    }
    Ok(m)
}

struct Args {
    k: usize,
    h: usize,
    hidden: usize,
    steps: usize,
    warmup: usize,
    seed: u64,
    export: Option<String>,
    export_steps: usize,
}

fn parse() -> Result<Args, String> {
    let mut a =
        Args { k: 1000, h: 10, hidden: 500, steps: 40, warmup: 3, seed: 7, export: None, export_steps: 5 };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let v = it.next().ok_or(format!("{flag} needs a value"))?;
        if flag == "--export" {
            a.export = Some(v);
            continue;
        }
        let n: u64 = v.parse().map_err(|_| format!("{flag}: not a number: {v}"))?;
        let u = usize::try_from(n).map_err(|_| format!("{flag}: too large: {v}"))?;
        match flag.as_str() {
            "--k" => a.k = u,
            "--h" => a.h = u,
            "--hidden" => a.hidden = u,
            "--steps" => a.steps = u,
            "--warmup" => a.warmup = u,
            "--seed" => a.seed = n,
            "--export-steps" => a.export_steps = u,
            _ => return Err(format!("unknown flag {flag}")),
        }
    }
    if a.steps < 1 || a.export_steps < 1 {
        return Err("need steps >= 1 and export-steps >= 1".into());
    }
    Ok(a)
}

fn cpu() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

/// The next state between steps: the model's prediction, or rest when it runs away.
fn advance<M: SystemModel<S, A>>(m: &M, s: &[f32; S], a: &[f32; A]) -> [f32; S] {
    let n = m.predict(s, a);
    if n.iter().all(|x| x.is_finite()) && n[9..].iter().all(|v| v.abs() <= QVEL_LIMIT) { n } else { [0.0; S] }
}

fn run<const N: usize>(a: &Args) -> Result<(), String> {
    let m = model::<N>(a.seed)?;
    let mpc = RandomShooting::new(ShootingConfig {
        candidates: a.k,
        horizon: a.h,
        hold: 1,
        low: [-1.0; A],
        high: [1.0; A],
        fallback: [0.0; A],
    })
    .map_err(|e| format!("--k {} --h {}: {e:?}", a.k, a.h))?;
    let mut rng = ControlRng::seed_from_u64(a.seed ^ 0x5EED);
    if let Some(path) = &a.export {
        return export(&*m, &mpc, a, &mut rng, path);
    }
    let mut times = Vec::with_capacity(a.steps);
    let mut s = [0.0f32; S];
    let mut refused = 0u64;
    for step in 0..a.warmup + a.steps {
        let t0 = Instant::now();
        let d = mpc
            .step(&*m, &CheetahCost, &Unconstrained, &s, &mut rng)
            .map_err(|e| format!("step {step}: {e:?}"))?;
        let dt = t0.elapsed().as_secs_f64();
        if step >= a.warmup {
            times.push(dt);
            refused += u64::from(d.refused);
        }
        s = advance(&*m, &s, &d.action);
    }
    times.sort_by(f64::total_cmp);
    let q = |p: usize| times.get((times.len() * p) / 100).copied().unwrap_or(f64::NAN) * 1e6;
    let med = times.get(times.len() / 2).copied().unwrap_or(f64::NAN);
    let macs = mpc.macs(DeltaModel::<S, A, F, N, N>::MACS) as f64;
    println!(
        "{{\"impl\":\"hcmpc\",\"system\":\"half-cheetah\",\"k\":{},\"h\":{},\"hidden\":{N},\"us_per_step\":{:.1},\"us_p10\":{:.1},\"us_p90\":{:.1},\"gflops\":{:.2},\"refused_per_step\":{:.1},\"steps\":{},\"warmup\":{},\"lanes\":{},\"kernel\":\"{}\",\"cpu\":\"{}\",\"rustflags\":\"{}\"}}",
        a.k,
        a.h,
        med * 1e6,
        q(10),
        q(90),
        2.0 * macs / med / 1e9,
        refused as f64 / a.steps as f64,
        a.steps,
        a.warmup,
        hcmpc_core::mlp::LANES,
        hcmpc_core::mlp::kernel(),
        cpu(),
        option_env!("RUSTFLAGS").unwrap_or("")
    );
    Ok(())
}

/// Candidate `j`'s actions, `[t][component]`, as the step draws them from `round`.
fn actions(round: u64, j: usize, h: usize) -> Vec<[f32; A]> {
    // The step's own seeding (`system::candidate_rng`); `--export` checks the replay against
    // the step's decision.
    let mut r = hcmpc_core::system::candidate_rng(round, j);
    (0..h).map(|_| core::array::from_fn(|_| uniform(&mut r, -1.0, 1.0))).collect()
}

/// The cost of one sequence through `predict`, and whether the step would accept it.
fn cost_of<M: SystemModel<S, A>>(m: &M, s: &[f32; S], seq: &[[f32; A]]) -> (f32, bool) {
    let (mut cur, mut total, mut finite) = (*s, 0.0f32, true);
    for act in seq {
        let next = m.predict(&cur, act);
        total += CheetahCost.stage(&cur, act, &next);
        finite &= next.iter().all(|x| x.is_finite());
        cur = next;
    }
    (total, finite && total.is_finite())
}

fn push(out: &mut Vec<u8>, xs: &[f32]) {
    out.extend(xs.iter().flat_map(|x| x.to_le_bytes()));
}

fn export<const N: usize>(
    m: &DeltaModel<S, A, F, N, N>,
    mpc: &RandomShooting<A>,
    a: &Args,
    rng: &mut ControlRng,
    path: &str,
) -> Result<(), String> {
    let net: &Mlp<F, N, N, S> = m.net();
    let mut blob = Vec::new();
    push(&mut blob, net.l1.weight.as_flattened());
    push(&mut blob, &net.l1.bias);
    push(&mut blob, net.l2.weight.as_flattened());
    push(&mut blob, &net.l2.bias);
    push(&mut blob, net.l3.weight.as_flattened());
    push(&mut blob, &net.l3.bias);
    push(&mut blob, m.input().mean());
    push(&mut blob, m.input().std());
    push(&mut blob, m.delta_stats().mean());
    push(&mut blob, m.delta_stats().std());
    let mut decisions = Vec::new();
    let mut s = [0.0f32; S];
    for step in 0..a.export_steps {
        let round = rng.clone().next_u64();
        let d: ShootingDecision<A> =
            mpc.step(m, &CheetahCost, &Unconstrained, &s, rng).map_err(|e| format!("step {step}: {e:?}"))?;
        let seqs: Vec<Vec<[f32; A]>> = (0..a.k).map(|j| actions(round, j, a.h)).collect();
        // The regenerated actions are the step's: its cheapest is theirs, to the bit.
        let mut best: Option<(usize, f32)> = None;
        for (j, seq) in seqs.iter().enumerate() {
            let (c, ok) = cost_of(m, &s, seq);
            if ok && best.is_none_or(|(_, b)| c < b) {
                best = Some((j, c));
            }
        }
        let mine = best.map(|(j, c)| (j as u32, c.to_bits()));
        if mine != d.best.map(|j| (j, d.cost.to_bits())) {
            return Err(format!(
                "step {step}: regenerated actions give {mine:?}, the step {:?} cost {}",
                d.best, d.cost
            ));
        }
        push(&mut blob, &s);
        for seq in &seqs {
            push(&mut blob, seq.as_flattened());
        }
        decisions.push(format!(
            "{{\"best\":{},\"cost\":{:e},\"cost_bits\":{},\"refused\":{}}}",
            d.best.map_or(-1, i64::from),
            d.cost,
            d.cost.to_bits(),
            d.refused
        ));
        s = advance(m, &s, &d.action);
    }
    let header = format!(
        "{{\"format\":\"hcmpc-system-step-v1\",\"s\":{S},\"a\":{A},\"f\":{F},\"hidden\":{N},\"k\":{},\"h\":{},\"steps\":{},\"eps\":{EPSILON:e},\"inv_dt\":{INV_DT},\"ctrl_cost\":{CTRL_COST},\"kernel\":\"{}\",\"decisions\":[{}]}}\n",
        a.k,
        a.h,
        a.export_steps,
        hcmpc_core::mlp::kernel(),
        decisions.join(",")
    );
    let mut out = header.into_bytes();
    out.extend(blob);
    std::fs::write(path, out).map_err(|e| format!("--export {path}: {e}"))?;
    eprintln!("system_step_bench: {} steps of K = {}, H = {} written to {path}", a.export_steps, a.k, a.h);
    Ok(())
}

fn main() {
    let r = parse().and_then(|a| match a.hidden {
        64 => run::<64>(&a),
        128 => run::<128>(&a),
        256 => run::<256>(&a),
        500 => run::<500>(&a),
        n => Err(format!("--hidden {n} not compiled in (64, 128, 256, 500)")),
    });
    if let Err(e) = r {
        eprintln!("system_step_bench: {e}");
        std::process::exit(2);
    }
}
