//! One velocity glitch within the monitor's tolerance, in the deployed loop with adaptation on
//! (`DeployConfig::adapt`): a single measured sample with one joint's velocity (or both)
//! 0.5 … 2.9 rad/s off, the arm itself unaffected. The sample ends one period of the gain's
//! evidence and starts the next (the supervisor predicts from it), so it gives the estimate
//! two wrong ratios.
//!
//! - With the simulator's exact one-step map as the model, the gain stays exactly 1 through
//!   the glitch (the supervisor's theorem rests on it), and the glitch costs at most the
//!   certificates of the steps it touches: 4 certified-to-uncertified transitions in 60
//!   glitched episodes, none without the glitch (the least squares estimate the window
//!   replaced moved the gain and cost 20).
//! - On arms whose gear or armature is 20 % off, the closed loop's measured motion replayed
//!   with one sample glitched after ten or more periods of evidence: at armature ×0.8 and ×1.2
//!   the gain moves by 1e-4 at most; at gear ×0.8 and ×1.2, whose ratio of measured to
//!   predicted velocity change varies with the motion (the gear scales the actuation only),
//!   99 % of glitches move it by less than 0.045, none by more than 0.11.

use hcmpc_core::adapt::GainEstimator;
use hcmpc_core::arm::ArmState;
use hcmpc_core::dynamics::Model;
use hcmpc_core::planner::{Evaluation, Rollouts, SafeSamplerConfig};
use hcmpc_core::plant::PlantBounds;
use hcmpc_core::policy::{PolicyStd, Task};
use hcmpc_core::rng::{ControlRng, SeedableRng};
use hcmpc_core::safety::{BoundaryLayer, SweepConfig};
use hcmpc_core::supervisor::{DeployConfig, Mode, MonitorConfig, SensingError, Supervisor};
use hcmpc_tests::*;
use hcmpc_train::bridge::{SimModel, from_core, to_core};
use hcmpc_train::sim::{Arm, ArmParams};

const DELTA: f32 = 0.003;
const STEPS: usize = 50;
const GLITCHES: [f32; 12] = [0.5, 1.0, 1.5, 2.0, 2.5, 2.9, -0.5, -1.0, -1.5, -2.0, -2.5, -2.9];

/// The deployed configuration of `tests/real_arm.rs`'s adaptation tests: K = 64, H = 8, the
/// plant bounds, adaptation and the rescue on.
fn adaptive() -> DeployConfig {
    DeployConfig {
        sampler: SafeSamplerConfig {
            candidates: 64,
            horizon: 8,
            resample_rounds: 0,
            layer: BoundaryLayer::new(DELTA).unwrap(),
            sweep: SweepConfig::DEFAULT,
            std: PolicyStd::new([0.6, 0.6]).unwrap(),
            rho: 0.0,
            brake_gain: 0.25,
            evaluation: Evaluation::Lazy,
            plant: Some(PlantBounds::REACHER),
            brake_tail: false,
        },
        budget: 64,
        monitor: MonitorConfig::REACHER,
        sensing: SensingError::NONE,
        adapt: true,
        rescue: Some(PolicyStd::new([0.6, 0.6]).unwrap()),
        check_budget: u32::MAX,
        shield: false,
    }
}

fn certified(m: &Mode) -> bool {
    matches!(m, Mode::NewPlan(_) | Mode::Backup { certified: true, .. })
}

/// What one episode did: the measured states, the actions, the gain after each step and the
/// certified-to-uncertified transitions.
struct Run {
    states: Vec<ArmState>,
    actions: Vec<[f32; 2]>,
    gains: Vec<[f32; 2]>,
    breaks: u32,
}

/// The plant a loop runs on: the model itself (f32, angles reduced as encoders report them),
/// or the simulated arm.
enum Plant<'a> {
    Model,
    Arm(&'a Arm),
}

/// Episode `e` with `model` on `plant`, the sample of step `glitch.0` measured with the
/// velocities of `glitch.1` (a mask) `glitch.2` rad/s off.
fn episode(e: u32, model: &SimModel, plant: Plant, glitch: Option<(usize, [bool; 2], f32)>) -> Option<Run> {
    let mut rng = ControlRng::seed_from_u64(21_000 + e as u64);
    let obs = [random_obstacle(&mut rng)];
    let g = geometry();
    let q = (0..200).find_map(|_| {
        let q = [uniform(&mut rng, -3.1, 3.1), uniform(&mut rng, -2.5, 2.5)];
        (g.clearance(q, &obs) > DELTA + 0.01).then_some(q)
    })?;
    let goal = [-obs[0].centre()[0], -obs[0].centre()[1]];
    let task = Task { goal, obstacles: &obs };
    let ctl = controller(PolicyKind::Random(e as u64));
    let mut ws = boxed::<Rollouts<64, 8>>();
    let mut sup = Supervisor::<8>::with_geometry(adaptive(), geometry()).unwrap();
    let mut truth = ArmState { q, qd: [0.0; 2] };
    let mut x = from_core(&truth);
    let mut run = Run { states: Vec::new(), actions: Vec::new(), gains: Vec::new(), breaks: 0 };
    let mut was = false;
    for t in 0..STEPS {
        let mut s = truth;
        if let Some((k, joints, size)) = glitch
            && t == k
        {
            for (v, hit) in s.qd.iter_mut().zip(joints) {
                if hit {
                    *v += size;
                }
            }
        }
        let d = sup.step_model(model, &*ctl, &s, &task, &mut rng, &mut *ws).unwrap();
        run.breaks += u32::from(was && !certified(&d.mode));
        was = certified(&d.mode);
        run.states.push(s);
        run.actions.push(d.action);
        run.gains.push(sup.gain());
        // The arm steps from where it is, not from the glitched sample.
        truth = match plant {
            Plant::Model => model.predict(&truth, &d.action).wrapped(),
            Plant::Arm(arm) => {
                arm.step(&mut x, [d.action[0] as f64, d.action[1] as f64]);
                to_core(&x)
            }
        };
    }
    Some(run)
}

#[test]
fn a_glitch_leaves_the_gain_at_one_under_a_perfect_model() {
    let model = SimModel::new(Arm::new(ArmParams::reacher_v5()));
    let (mut episodes, mut clean_breaks, mut glitch_breaks, mut worst_extra) = (0u32, 0u32, 0u32, 0i64);
    for e in 1..=60u32 {
        let Some(clean) = episode(e, &model, Plant::Model, None) else { continue };
        let k = 8 + e as usize % 30;
        let joints = [[true, false], [false, true], [true, true]][e as usize % 3];
        let size = GLITCHES[e as usize % GLITCHES.len()];
        let glitched = episode(e, &model, Plant::Model, Some((k, joints, size))).unwrap();
        for (t, g) in clean.gains.iter().chain(&glitched.gains).enumerate() {
            assert_eq!(*g, [1.0, 1.0], "e {e} step {}: the gain moved", t % STEPS);
        }
        episodes += 1;
        clean_breaks += clean.breaks;
        glitch_breaks += glitched.breaks;
        worst_extra = worst_extra.max(i64::from(glitched.breaks) - i64::from(clean.breaks));
    }
    eprintln!(
        "perfect model, {episodes} episodes of {STEPS} steps: certified-to-uncertified transitions {clean_breaks} \
         without a glitch, {glitch_breaks} with one (at most {worst_extra} more in an episode)"
    );
    assert!(episodes >= 50);
    assert!(worst_extra <= 2, "a glitch cost {worst_extra} more transitions in an episode");
}

/// The estimate of a run's measured states and actions, as the supervisor forms it (the
/// model's prediction from each measured state), the sample `k` measured `glitch` off.
fn replay(
    model: &SimModel,
    run: &Run,
    glitch: Option<(usize, [bool; 2], f32)>,
) -> (Vec<[f32; 2]>, Vec<[usize; 2]>) {
    let p = PlantBounds::REACHER;
    let mut est = GainEstimator::new(p.uncertainty(), p.q2_limit());
    let measured = |t: usize| {
        let mut s = run.states[t];
        if let Some((k, joints, size)) = glitch
            && t == k
        {
            for (v, hit) in s.qd.iter_mut().zip(joints) {
                if hit {
                    *v += size;
                }
            }
        }
        s
    };
    let (mut gains, mut evidence) = (vec![est.gain()], vec![[0; 2]]);
    for t in 1..run.states.len() {
        let from = measured(t - 1);
        est.update(&from, &model.predict(&from, &run.actions[t - 1]), &measured(t));
        gains.push(est.gain());
        evidence.push([est.evidence(0), est.evidence(1)]);
    }
    (gains, evidence)
}

/// The largest `q`-quantile of `v`.
fn quantile(v: &mut [f32], q: f64) -> f32 {
    v.sort_by(f32::total_cmp);
    v[((v.len() - 1) as f64 * q) as usize]
}

#[test]
fn a_glitch_does_not_move_the_gain_found_on_arms_20_percent_off() {
    let model = SimModel::new(Arm::new(ArmParams::reacher_v5()));
    for (key, f) in [("armature", 0.8), ("armature", 1.2), ("gear", 0.8), ("gear", 1.2)] {
        let mut p = ArmParams::reacher_v5();
        match key {
            "gear" => p.gear *= f,
            _ => p.armature = p.armature.map(|a| a * f),
        }
        let arm = Arm::new(p);
        // Per joint, the most each glitch moved that joint's gain from the loop's own.
        let mut moved: [Vec<f32>; 2] = [Vec::new(), Vec::new()];
        for e in 1..=40u32 {
            let Some(run) = episode(e, &model, Plant::Arm(&arm), None) else { continue };
            let (clean, evidence) = replay(&model, &run, None);
            assert_eq!(clean, run.gains, "{key} x{f} e {e}: the replay is not the supervisor's estimate");
            for k in (11..STEPS - 1).step_by(3) {
                for joints in [[true, false], [false, true], [true, true]] {
                    // Ten periods of evidence held for each joint the glitch hits.
                    if (0..2).any(|j| joints[j] && evidence[k - 1][j] < 10) {
                        continue;
                    }
                    for size in GLITCHES {
                        let (gains, _) = replay(&model, &run, Some((k, joints, size)));
                        for (j, moved) in moved.iter_mut().enumerate() {
                            if joints[j] {
                                moved.push(
                                    gains
                                        .iter()
                                        .zip(&clean)
                                        .map(|(g, c)| (g[j] - c[j]).abs())
                                        .fold(0.0, f32::max),
                                );
                            }
                        }
                    }
                }
            }
        }
        for (j, moved) in moved.iter_mut().enumerate() {
            let n = moved.len();
            let (p90, p99, max) = (quantile(moved, 0.9), quantile(moved, 0.99), quantile(moved, 1.0));
            eprintln!(
                "{key} x{f}, joint {}: {n} glitches after ten periods of evidence moved the gain by at most {max:.4} \
                 (99 % by {p99:.4}, 90 % by {p90:.4})",
                j + 1
            );
            assert!(n >= 1000, "{key} x{f} joint {}: {n} glitches", j + 1);
            if key == "armature" {
                assert!(max <= 0.02, "{key} x{f} joint {}: {max}", j + 1);
            } else {
                // What the arm's own spread of ratios lets through: bounded, seldom more than
                // the toy's 0.02, never a bound of the gain.
                assert!(p99 <= 0.06 && max <= 0.15, "{key} x{f} joint {}: {p99} {max}", j + 1);
            }
        }
    }
}
