//! The int16 fixed-point path (`hcmpc_core::mlp::fixed`) on the firmware's trained
//! controller: the loader's overflow proof accepts its quantized networks, and their error
//! is measured against f32 and, as an H-step fingertip error, against the simulator's ground
//! truth (random episodes of the embedded task, shielded as the pipeline's D_RAND and not;
//! other seeds for calibration and for the test).
//!
//!     cargo test -p hcmpc-tests --test fixed_point -- --nocapture
//!
//! prints the figures.

use hcmpc_core::arm::{ArmGeometry, ArmState};
use hcmpc_core::dynamics::{LearnedDynamics, features};
use hcmpc_core::mlp::fixed::{QMlp, quantize};
use hcmpc_firmware_controller::CONTROLLER;
use hcmpc_train::config::{Config, Profile};
use hcmpc_train::deploy::episodes::{Episode, Shield, random_episode, task_config};

/// Model steps of the open-loop error (the int16 model is accepted on its 10-step fingertip
/// error).
const H: usize = 10;

/// Random episodes of the embedded task, through the pipeline's shield (its D_RAND) or not.
fn episodes(seed: u64, n: u64, shielded: bool) -> Vec<Episode> {
    let cfg = Config::profile(Profile::Embedded);
    let task = task_config(&cfg);
    let shield = shielded.then(|| Shield::new(&cfg).expect("shield"));
    (0..n)
        .map(|i| random_episode(&task, seed + i, seed + 10_000 + i, shield.as_ref()).expect("episode"))
        .collect()
}

/// Both kinds, `n` of each.
fn mixed(seed: u64, n: u64) -> Vec<Episode> {
    let mut e = episodes(seed, n, true);
    e.extend(episodes(seed + 1_000, n, false));
    e
}

fn predict_q(d: &LearnedDynamics<64, 64>, q: &QMlp<8, 64, 64, 4>, s: &ArmState, a: &[f32; 2]) -> ArmState {
    let y = q.forward(&d.input.normalize(&features(s, a))).expect("finite input");
    let delta = d.delta.denormalize(&y);
    let s = s.to_array();
    ArmState::from_array(core::array::from_fn(|i| s[i] + delta[i]))
}

fn p95(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[(v.len() as f64 * 0.95) as usize]
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// max and RMS of |a − b| and the RMS of `a`.
fn errors<const N: usize>(pairs: impl Iterator<Item = ([f32; N], [f32; N])>) -> (f64, f64, f64) {
    let (mut max, mut se, mut ss, mut n) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    for (a, b) in pairs {
        for (a, b) in a.iter().zip(&b) {
            let e = (*a as f64 - *b as f64).abs();
            max = max.max(e);
            se += e * e;
            ss += (*a as f64).powi(2);
            n += 1;
        }
    }
    (max, (se / n as f64).sqrt(), (ss / n as f64).sqrt())
}

#[test]
fn the_trained_dynamics_quantize_within_the_proof_and_keep_the_model_error() {
    let dyn_ = &CONTROLLER.dynamics;
    let calib: Vec<[f32; 8]> = mixed(70_000, 100)
        .iter()
        .flat_map(|e| {
            let t = &e.traj;
            t.actions
                .iter()
                .zip(&t.states)
                .map(|(a, s)| dyn_.input.normalize(&features(&ArmState::from_array(*s), a)))
                .collect::<Vec<_>>()
        })
        .collect();
    let q = quantize(&dyn_.net, &calib).expect("the loader's proof accepts the trained dynamics");
    let fr = |l: (u8, u8, u8)| format!("{}/{}/{}", l.0, l.1, l.2);
    println!(
        "dynamics 8-64-64-4 ({} calibration pairs): frac bits in/w/out {} {} {}",
        calib.len(),
        fr((q.l1().in_frac, q.l1().w_frac, q.l1().out_frac)),
        fr((q.l2().in_frac, q.l2().w_frac, q.l2().out_frac)),
        fr((q.l3().in_frac, q.l3().w_frac, q.l3().out_frac)),
    );
    // The same quantized network through the checked loader.
    let again = QMlp::from_parts(q.l1().clone(), q.l2().clone(), q.l3().clone(), q.hidden(), q.output());
    assert_eq!(again.as_ref(), Ok(&q));

    for (name, test) in
        [("shielded", episodes(80_000, 200, true)), ("unshielded", episodes(85_000, 200, false))]
    {
        let (max, rms, scale) = errors(test.iter().flat_map(|e| {
            let t = &e.traj;
            t.actions
                .iter()
                .zip(&t.states)
                .map(|(a, s)| {
                    let x = dyn_.input.normalize(&features(&ArmState::from_array(*s), a));
                    (dyn_.net.forward(&x), q.forward(&x).unwrap())
                })
                .collect::<Vec<_>>()
        }));
        println!(
            "{name}: dynamics network (normalized delta): max {max:.2e} rms {rms:.2e}, output rms {scale:.3}"
        );

        let geo = ArmGeometry::REACHER;
        let tip = |s: &ArmState| geo.fingertip(s.q);
        let dist = |a: [f32; 2], b: [f32; 2]| ((a[0] - b[0]) as f64).hypot((a[1] - b[1]) as f64);
        let (mut e32, mut e16, mut d16) = (vec![], vec![], vec![]);
        for e in &test {
            let t = &e.traj;
            for s0 in 0..=t.actions.len() - H {
                let (mut sf, mut sq) =
                    (ArmState::from_array(t.states[s0]), ArmState::from_array(t.states[s0]));
                for a in &t.actions[s0..s0 + H] {
                    sf = dyn_.predict(&sf, a);
                    sq = predict_q(dyn_, &q, &sq, a);
                }
                let truth = tip(&ArmState::from_array(t.states[s0 + H]));
                e32.push(dist(tip(&sf), truth));
                e16.push(dist(tip(&sq), truth));
                d16.push(dist(tip(&sq), tip(&sf)));
            }
        }
        let (m32, m16, md) = (mean(&e32), mean(&e16), mean(&d16));
        let (p32, p16, pd) = (p95(&mut e32), p95(&mut e16), p95(&mut d16));
        println!(
            "{name}: {H}-step fingertip error on {} segments, mm: f32 mean {:.3} p95 {:.3}; int16 mean {:.3} p95 {:.3} ({:.4}x); |int16 - f32| mean {:.4} p95 {:.4}",
            e32.len(),
            m32 * 1e3,
            p32 * 1e3,
            m16 * 1e3,
            p16 * 1e3,
            p16 / p32,
            md * 1e3,
            pd * 1e3
        );
        // The acceptance: the int16 model's p95 10-step fingertip error at most 1.05x the f32
        // model's.
        assert!(p16 <= 1.05 * p32, "{name}: int16 p95 {p16} vs f32 {p32}");
    }
}

#[test]
fn the_trained_policy_quantizes_within_the_proof() {
    let pol = &CONTROLLER.policy;
    let obs = |seed, n| -> Vec<[f32; 13]> {
        mixed(seed, n)
            .iter()
            .flat_map(|e| e.obs.iter().map(|o| pol.obs_norm.normalize(o)).collect::<Vec<_>>())
            .collect()
    };
    let calib = obs(90_000, 100);
    let q = quantize(&pol.mean, &calib).expect("the loader's proof accepts the trained policy");
    let test = obs(95_000, 200);
    let (max, rms, scale) = errors(test.iter().map(|x| (pol.mean.forward(x), q.forward(x).unwrap())));
    println!(
        "policy 13-32-32-2 tanh ({} test observations): |int16 - f32| max {max:.2e} rms {rms:.2e}, action rms {scale:.3}",
        test.len()
    );
    // The actions are in (-1, 1); measured: max 1.3e-3, rms 1.8e-4.
    assert!(max <= 5e-3 && rms <= 1e-3, "{max} {rms}");
}

/// The host's half of the firmware's `fixed` check (`hcmpc_firmware_scenario::fixed`): the
/// quantizer and both kernels give the figures the Cortex-M7 must give too.
#[test]
fn the_fixed_point_scenario_gives_the_expected_bits() {
    use hcmpc_core::mlp::Activation::{Identity, Relu, Tanh};
    use hcmpc_core::mlp::Mlp;
    use hcmpc_firmware_scenario::fixed::{self, EXPECTED, INPUTS, RELU_SCALE, TANH_SCALE, WIDE_SCALE};
    let clock = |f: &mut dyn FnMut()| {
        f();
        0
    };
    let mut m1 = hcmpc_tests::boxed::<Mlp<8, 64, 64, 4>>();
    let mut q1 = Box::new(QMlp::<8, 64, 64, 4>::ZERO);
    let mut x1 = Box::new([[0.0f32; 8]; INPUTS]);
    let r1 = fixed::run(&mut m1, &mut q1, &mut x1, 1, RELU_SCALE, (Relu, Identity), clock);
    let mut m2 = hcmpc_tests::boxed::<Mlp<13, 32, 32, 2>>();
    let mut q2 = Box::new(QMlp::<13, 32, 32, 2>::ZERO);
    let mut x2 = Box::new([[0.0f32; 13]; INPUTS]);
    let r2 = fixed::run(&mut m2, &mut q2, &mut x2, 2, TANH_SCALE, (Tanh, Tanh), clock);
    let mut m3 = hcmpc_tests::boxed::<Mlp<64, 64, 64, 64>>();
    let mut q3 = Box::new(QMlp::<64, 64, 64, 64>::ZERO);
    let mut x3 = Box::new([[0.0f32; 64]; INPUTS]);
    let r3 = fixed::run(&mut m3, &mut q3, &mut x3, 3, WIDE_SCALE, (Relu, Identity), clock);
    println!(
        "{} relu {:#018x} {:#018x} {:#018x}",
        hcmpc_core::mlp::fixed::kernel(),
        r1.weights,
        r1.single,
        r1.block
    );
    println!(
        "{} tanh {:#018x} {:#018x} {:#018x}",
        hcmpc_core::mlp::fixed::kernel(),
        r2.weights,
        r2.single,
        r2.block
    );
    println!(
        "{} wide {:#018x} {:#018x} {:#018x}",
        hcmpc_core::mlp::fixed::kernel(),
        r3.weights,
        r3.single,
        r3.block
    );
    assert_ne!(*q1, QMlp::ZERO, "the quantizer accepted the network");
    assert_ne!(*q2, QMlp::ZERO, "the quantizer accepted the network");
    assert_ne!(*q3, QMlp::ZERO, "the quantizer accepted the network");
    assert_eq!(r1.single, r1.block);
    assert_eq!(r2.single, r2.block);
    assert_eq!(r3.single, r3.block);
    assert_eq!([(r1.weights, r1.single), (r2.weights, r2.single), (r3.weights, r3.single)], EXPECTED);
}

/// The host's half of the firmware's edge-case check: block = single-input kernel.
#[test]
fn the_block_kernel_equals_the_single_input_kernel_at_the_edges() {
    let n = hcmpc_firmware_scenario::fixed::edge_cases();
    println!("{} edge cases: {n:?} outputs", hcmpc_core::mlp::fixed::kernel());
    assert!(n.is_some_and(|n| n > 0));
}

/// The deployed mode on the int16 model: `Supervisor::step_model` with the trained
/// controller's dynamics quantized, on both of the firmware's deployed scenarios, the plant
/// being that model (plant = model: the recursive-feasibility theorem's setting). Every step
/// runs, every action is in range, and once a step was certified the arm never enters the
/// boundary layer.
#[test]
fn the_deployed_mode_runs_on_the_int16_model() {
    use hcmpc_core::dynamics::Model;
    use hcmpc_core::planner::Rollouts;
    use hcmpc_core::policy::Task;
    use hcmpc_core::qdynamics::QuantizedDynamics;
    use hcmpc_core::rng::{ControlRng, SeedableRng};
    use hcmpc_core::supervisor::{Mode, Supervisor};
    use hcmpc_firmware_scenario as scenario;

    let ctl = &CONTROLLER;
    let calib: Vec<[f32; 8]> = mixed(70_000, 100)
        .iter()
        .flat_map(|e| {
            let t = &e.traj;
            t.actions
                .iter()
                .zip(&t.states)
                .map(|(a, s)| {
                    QuantizedDynamics::calibration_input(&ctl.dynamics, &ArmState::from_array(*s), a)
                })
                .collect::<Vec<_>>()
        })
        .collect();
    let q = Box::new(QuantizedDynamics::<64, 64>::quantize(&ctl.dynamics, &calib).expect("quantizable"));
    let mut ws = hcmpc_tests::boxed::<Rollouts<{ scenario::K }, { scenario::H }>>();
    let obstacles = scenario::obstacles().unwrap();
    let task = Task { goal: scenario::GOAL, obstacles: &obstacles };
    // The policy mean in int16 too, calibrated on the observations of the same episodes.
    let obs_calib: Vec<[f32; 13]> = mixed(70_000, 100)
        .iter()
        .flat_map(|e| {
            let g = ArmGeometry::REACHER;
            e.traj.states.iter().map(move |s| ctl.policy.observation(&g, &ArmState::from_array(*s), &task))
        })
        .collect();
    let qp = Box::new(
        hcmpc_core::qpolicy::QuantizedPolicy::quantize(&ctl.policy, &obs_calib)
            .expect("the policy quantizes"),
    );
    for (what, int16_policy) in [("f_θ in int16", false), ("f_θ and μ_φ in int16", true)] {
        for sc in scenario::DEPLOYED {
            let mut sup =
                Supervisor::<{ scenario::H }>::with_geometry(scenario::deploy_config(), ArmGeometry::REACHER)
                    .unwrap();
            let mut rng = ControlRng::seed_from_u64(scenario::PLANNER_SEED);
            let mut state = ArmState::from_array(sc.start);
            let (mut certified, mut min_clear, mut modes) = (false, f32::INFINITY, [0u32; 3]);
            for _ in 0..sc.steps {
                let d = if int16_policy {
                    sup.step_with(&*q, &*qp, ctl, &state, &task, &mut rng, &mut ws)
                } else {
                    sup.step_model(&*q, ctl, &state, &task, &mut rng, &mut ws)
                }
                .expect("the step runs");
                match d.mode {
                    Mode::NewPlan(_) => modes[0] += 1,
                    Mode::Backup { certified: true, .. } => modes[1] += 1,
                    _ => modes[2] += 1,
                }
                certified |= !matches!(d.mode, Mode::Backup { certified: false, .. });
                assert!(d.action.iter().all(|a| a.is_finite() && (-1.0..=1.0).contains(a)));
                state = q.predict(&state, &d.action);
                let c = ArmGeometry::REACHER.clearance(state.q, &obstacles);
                if certified {
                    min_clear = min_clear.min(c);
                    assert!(c >= scenario::DELTA, "{}: clearance {c} inside the layer", sc.name);
                }
            }
            // The layer check above ran: some step was certified.
            assert!(certified, "{what}, {}: no step was certified", sc.name);
            let goal = ArmGeometry::REACHER.fingertip(state.q);
            println!(
                "{what}, {}: {} steps on the int16 model, new plan / certified backup / other {:?}, min clearance after the first certified step {:.2} mm, goal distance {:.1} mm",
                sc.name,
                sc.steps,
                modes,
                min_clear * 1e3,
                (goal[0] - scenario::GOAL[0]).hypot(goal[1] - scenario::GOAL[1]) * 1e3
            );
        }
    }
}
