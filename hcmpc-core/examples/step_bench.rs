//! Benchmark of one SafeSampler control step (full-K evaluation, and lazy), random weights.
//!
//! `RUSTFLAGS="-C target-cpu=native" cargo run --release -p hcmpc-core --example step_bench -- --k 256 --h 10 --hidden 64 [--plant]`
//!
//! `--plant` certifies the real arm under Reacher's plant bounds (curved motion, stop box).
//! `--precision i16` runs both networks in int16: the candidates are rolled out through the
//! dynamics quantized to int16 (`hcmpc_core::qdynamics`, calibrated on 4 096 random
//! state-action pairs) and drawn around the int16 policy mean (`hcmpc_core::qpolicy`,
//! calibrated on 4 096 random states' observations), through `SafeSampler::step_with`;
//! `i16-dynamics` quantizes f_θ only (`step_model`); `f32` (the default) is the controller's
//! own.
//!
//! Prints one JSON line per mode: k, h, hidden, us_per_step (median over the steps),
//! gflops (2 x MACs of both MLPs x K x H / time), rustflags. Policy 10 -> N -> N -> 2
//! (ReLU hidden, tanh mean), dynamics 8 -> N -> N -> 4 (ReLU). One thread.

use std::time::Instant;

use hcmpc_core::arm::{ArmState, Obstacle};
use hcmpc_core::controller::Controller;
use hcmpc_core::dynamics::Model;
use hcmpc_core::mlp::{Activation, Dense, LANES, Mlp};
use hcmpc_core::norm::Normalizer;
use hcmpc_core::planner::{Evaluation, Rollouts, SafeSampler, SafeSamplerConfig, Status};
use hcmpc_core::policy::{ObservationKind, PolicyStd, Task};
use hcmpc_core::qdynamics::QuantizedDynamics;
use hcmpc_core::qpolicy::QuantizedPolicy;
use hcmpc_core::rng::{ControlRng, Rng, SeedableRng};
use hcmpc_core::safety::{BoundaryLayer, SweepConfig};

const K_MAX: usize = 1024;
const H_MAX: usize = 16;

use hcmpc_core::zeroable::boxed;

fn init_dense<const I: usize, const O: usize>(d: &mut Dense<I, O>, rng: &mut ControlRng) {
    let scale = (6.0 / I as f32).sqrt();
    for w in d.weight.iter_mut().flatten() {
        *w = ((rng.next_u32() >> 8) as f32 / 16_777_216.0 * 2.0 - 1.0) * scale;
    }
    d.bias.iter_mut().for_each(|b| *b = 0.0);
}

fn init_mlp<const I: usize, const H1: usize, const H2: usize, const O: usize>(
    m: &mut Mlp<I, H1, H2, O>,
    output: Activation,
    rng: &mut ControlRng,
) {
    init_dense(&mut m.l1, rng);
    init_dense(&mut m.l2, rng);
    init_dense(&mut m.l3, rng);
    m.hidden = Activation::Relu;
    m.output = output;
}

struct Args {
    k: usize,
    h: usize,
    hidden: usize,
    steps: usize,
    /// Certify the real arm under Reacher's plant bounds (curved motion, stop box).
    plant: bool,
    /// Roll out through the int16 dynamics.
    i16: bool,
    /// And draw around the int16 policy mean.
    i16_policy: bool,
}

fn parse() -> Result<Args, String> {
    let mut a = Args { k: 256, h: 10, hidden: 64, steps: 60, plant: false, i16: false, i16_policy: false };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        if flag == "--plant" {
            a.plant = true;
            continue;
        }
        let v = it.next().ok_or(format!("{flag} needs a value"))?;
        if flag == "--precision" {
            (a.i16, a.i16_policy) = match v.as_str() {
                "f32" => (false, false),
                "i16" => (true, true),
                "i16-dynamics" => (true, false),
                _ => return Err(format!("--precision: f32, i16 or i16-dynamics, not {v}")),
            };
            continue;
        }
        let n: usize = v.parse().map_err(|_| format!("{flag}: not a number: {v}"))?;
        match flag.as_str() {
            "--k" => a.k = n,
            "--h" => a.h = n,
            "--hidden" => a.hidden = n,
            "--steps" => a.steps = n,
            _ => return Err(format!("unknown flag {flag}")),
        }
    }
    if a.k == 0 || a.k > K_MAX || a.h == 0 || a.h > H_MAX || a.steps < 1 {
        return Err(format!("need 1 <= k <= {K_MAX}, 1 <= h <= {H_MAX}, steps >= 1"));
    }
    Ok(a)
}

fn run<const N: usize>(a: &Args) {
    let mut rng = ControlRng::seed_from_u64(7);
    let mut c = boxed::<Controller<10, N, N, N, N>>();
    c.geometry = hcmpc_core::arm::ArmGeometry::REACHER;
    c.bounds = hcmpc_core::policy::ActionBounds::UNIT;
    c.dt = 0.02;
    c.policy_std = [1.3, 1.3];
    init_mlp(&mut c.dynamics.net, Activation::Identity, &mut rng);
    // Small deltas, as a trained model of a 0.02 s step predicts.
    c.dynamics.input = Normalizer::new([0.0; 8], [1.0; 8], 1e-8).unwrap();
    c.dynamics.delta = Normalizer::new([0.0; 4], [0.002, 0.002, 0.05, 0.05], 1e-8).unwrap();
    init_mlp(&mut c.policy.mean, Activation::Tanh, &mut rng);
    c.policy.obs = ObservationKind::Reacher10;
    c.policy.obs_norm = Normalizer::new([0.0; 10], [1.0; 10], 1e-8).unwrap();
    c.check().unwrap();

    let q = a.i16.then(|| {
        let calib: Vec<[f32; 8]> = (0..4096)
            .map(|_| {
                let mut u = || (rng.next_u32() >> 8) as f32 / 16_777_216.0 * 2.0 - 1.0;
                let s = ArmState::from_array([u() * 3.2, u() * 3.2, u() * 10.0, u() * 10.0]);
                QuantizedDynamics::calibration_input(&c.dynamics, &s, &[u(), u()])
            })
            .collect();
        Box::new(QuantizedDynamics::quantize(&c.dynamics, &calib).expect("quantizable"))
    });
    let obstacles = [Obstacle::new([0.1, 0.1], 0.03).unwrap()];
    let task = Task { goal: [0.0, 0.18], obstacles: &obstacles };
    let qp = a.i16_policy.then(|| {
        let calib: Vec<[f32; 10]> = (0..4096)
            .map(|_| {
                let mut u = || (rng.next_u32() >> 8) as f32 / 16_777_216.0 * 2.0 - 1.0;
                let s = ArmState::from_array([u() * 3.2, u() * 3.2, u() * 10.0, u() * 10.0]);
                c.policy.observation(&c.geometry, &s, &task)
            })
            .collect();
        Box::new(QuantizedPolicy::quantize(&c.policy, &calib).expect("quantizable"))
    });
    let mut ws = boxed::<Rollouts<K_MAX, H_MAX>>();
    let flags = option_env!("RUSTFLAGS").unwrap_or("");
    let macs = (Mlp::<8, N, N, 4>::MACS + Mlp::<10, N, N, 2>::MACS) as f64;
    for evaluation in [Evaluation::Full, Evaluation::Lazy] {
        let sampler = SafeSampler::new(SafeSamplerConfig {
            candidates: a.k,
            horizon: a.h,
            resample_rounds: 0,
            layer: BoundaryLayer::new(0.003).unwrap(),
            sweep: SweepConfig::DEFAULT,
            std: PolicyStd::new([1.3, 1.3]).unwrap(),
            rho: 0.0,
            brake_gain: 0.25,
            evaluation,
            plant: a.plant.then_some(hcmpc_core::plant::PlantBounds::REACHER),
            brake_tail: false,
        })
        .unwrap();
        let mut times = Vec::with_capacity(a.steps);
        let mut s = ArmState::from_array([-1.2, 0.4, 0.0, 0.0]);
        let (mut safe, mut candidates) = (0, 0u64);
        for step in 0..a.steps + 3 {
            let t0 = Instant::now();
            let members: &[&QuantizedDynamics<N, N>] = &[];
            let d = match (&q, &qp) {
                (None, _) => sampler.step(&*c, None, &s, &task, &mut rng, &mut *ws).unwrap(),
                (Some(q), None) => {
                    sampler.step_model(&**q, &*c, members, None, &s, &task, &mut rng, &mut *ws).unwrap()
                }
                (Some(q), Some(p)) => {
                    sampler.step_with(&**q, &**p, &*c, members, None, &s, &task, &mut rng, &mut *ws).unwrap()
                }
            };
            let dt = t0.elapsed().as_secs_f64();
            if step >= 3 {
                times.push(dt);
                candidates += d.telemetry.candidates as u64;
            }
            if let Status::Safe(_) = d.status {
                safe += 1;
            }
            s = match &q {
                None => c.dynamics.predict(&s, &d.action),
                Some(q) => q.predict(&s, &d.action),
            };
            if !s.is_finite() || s.qd.iter().any(|v| v.abs() > 50.0) {
                s = ArmState::from_array([-1.2, 0.4, 0.0, 0.0]);
            }
        }
        times.sort_by(f64::total_cmp);
        let med = times[times.len() / 2];
        // Lazy work varies: count the candidates it really rolled out.
        let cand = candidates as f64 / a.steps as f64;
        let gflops = 2.0 * macs * cand * a.h as f64 / med / 1e9;
        let mode = match evaluation {
            Evaluation::Full => "full",
            Evaluation::Lazy => "lazy",
        };
        println!(
            "{{\"mode\":\"{mode}\",\"precision\":\"{}\",\"plant\":{},\"k\":{},\"h\":{},\"hidden\":{N},\"us_per_step\":{:.1},\"gflops\":{:.2},\"candidates_per_step\":{:.1},\"safe_steps\":{safe},\"lanes\":{LANES},\"kernel\":\"{}\",\"i16_kernel\":\"{}\",\"rustflags\":\"{flags}\"}}",
            match (a.i16, a.i16_policy) {
                (false, _) => "f32",
                (true, true) => "i16",
                (true, false) => "i16-dynamics",
            },
            a.plant,
            a.k,
            a.h,
            med * 1e6,
            gflops,
            cand,
            hcmpc_core::mlp::kernel(),
            hcmpc_core::mlp::fixed::kernel()
        );
    }
}

fn main() {
    let a = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("step_bench: {e}");
            std::process::exit(2);
        }
    };
    match a.hidden {
        32 => run::<32>(&a),
        64 => run::<64>(&a),
        128 => run::<128>(&a),
        256 => run::<256>(&a),
        500 => run::<500>(&a),
        n => {
            eprintln!("step_bench: --hidden {n} not compiled in (32, 64, 128, 256, 500)");
            std::process::exit(2);
        }
    }
}
