//! The simulator's f64 ground truth of the constraint against the core's f32 filter code:
//! two independent implementations of the same geometry must agree, so a bug in either shows.

use hcmpc_core::arm as core_arm;
use hcmpc_core::policy::ObservationKind;
use hcmpc_core::rng::{ControlRng, Rng, SeedableRng};
use hcmpc_core::safety::{BoundaryLayer, SafetyFilter, SweepConfig};
use hcmpc_train::sim::ArmState;
use hcmpc_train::task::observation::observe;
use hcmpc_train::task::{ArmGeometry, Obstacle};

fn u(rng: &mut ControlRng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

fn world(rng: &mut ControlRng) -> (Vec<Obstacle>, Vec<core_arm::Obstacle>) {
    let n = 1 + (rng.next_u32() % 3) as usize;
    let sim: Vec<Obstacle> = (0..n)
        .map(|_| {
            let (x, y, r) = (u(rng, -0.3, 0.3), u(rng, -0.3, 0.3), u(rng, 0.0, 0.06));
            // Round to f32 once so both sides see the same obstacle.
            Obstacle { x: x as f32 as f64, y: y as f32 as f64, radius: r as f32 as f64 }
        })
        .collect();
    let core = sim
        .iter()
        .map(|o| core_arm::Obstacle::new([o.x as f32, o.y as f32], o.radius as f32).unwrap())
        .collect();
    (sim, core)
}

#[test]
fn clearance_agrees_on_random_configurations() {
    let mut rng = ControlRng::seed_from_u64(1);
    let (g_sim, g_core) = (ArmGeometry::default(), core_arm::ArmGeometry::REACHER);
    let mut worst = 0.0f64;
    for _ in 0..20_000 {
        let (sim_obs, core_obs) = world(&mut rng);
        let q = [u(&mut rng, -10.0, 10.0) as f32, u(&mut rng, -3.0, 3.0) as f32];
        let truth = g_sim.clearance([q[0] as f64, q[1] as f64], &sim_obs);
        let filt = g_core.clearance(q, &core_obs) as f64;
        worst = worst.max((truth - filt).abs());
    }
    // f32 kinematics of a 0.21 m arm at |q1| <= 10 rad: a few 1e-7 m.
    assert!(worst < 2e-6, "worst disagreement {worst:e} m");
}

#[test]
fn observation_layouts_agree() {
    let mut rng = ControlRng::seed_from_u64(2);
    let (g_sim, g_core) = (ArmGeometry::default(), core_arm::ArmGeometry::REACHER);
    for _ in 0..2_000 {
        let (sim_obs, core_obs) = world(&mut rng);
        let s = [
            u(&mut rng, -4.0, 4.0) as f32,
            u(&mut rng, -3.0, 3.0) as f32,
            u(&mut rng, -40.0, 40.0) as f32,
            u(&mut rng, -40.0, 40.0) as f32,
        ];
        let goal = [u(&mut rng, -0.2, 0.2) as f32, u(&mut rng, -0.2, 0.2) as f32];
        let truth = observe(
            &g_sim,
            &ArmState::new(s[0] as f64, s[1] as f64, s[2] as f64, s[3] as f64),
            [goal[0] as f64, goal[1] as f64],
            &sim_obs,
        );
        let mut ours = [0.0f32; 13];
        ObservationKind::Reacher13.observe(
            &g_core,
            &core_arm::ArmState::from_array(s),
            goal,
            &core_obs,
            &mut ours,
        );
        for (i, (a, b)) in truth.iter().zip(&ours).enumerate() {
            assert!((a - *b as f64).abs() < 1e-5, "component {i}: {a} vs {b}");
        }
    }
}

/// The filter's guarantee, checked with the simulator's geometry: along every accepted
/// joint-space motion the ground-truth clearance keeps δ.
#[test]
fn accepted_motions_keep_delta_in_ground_truth() {
    let mut rng = ControlRng::seed_from_u64(3);
    let (g_sim, g_core) = (ArmGeometry::default(), core_arm::ArmGeometry::REACHER);
    let delta = 0.003;
    let mut accepted = 0;
    for _ in 0..3_000 {
        let (sim_obs, core_obs) = world(&mut rng);
        let a = [u(&mut rng, -3.2, 3.2) as f32, u(&mut rng, -3.0, 3.0) as f32];
        let b = [a[0] + u(&mut rng, -0.8, 0.8) as f32, a[1] + u(&mut rng, -0.8, 0.8) as f32];
        let f =
            SafetyFilter::new(g_core, &core_obs, BoundaryLayer::new(delta).unwrap(), SweepConfig::DEFAULT)
                .unwrap();
        let start = core_arm::ArmState::from_array([a[0], a[1], 0.0, 0.0]);
        let end = core_arm::ArmState::from_array([b[0], b[1], 0.0, 0.0]);
        let c0 = g_sim.clearance([a[0] as f64, a[1] as f64], &sim_obs);
        if !f.check(&start, &[end]).safe {
            continue;
        }
        accepted += 1;
        let need = (delta as f64).min(c0 - SweepConfig::DEFAULT.tolerance as f64).max(0.0);
        for k in 0..=2000 {
            let t = k as f64 / 2000.0;
            let q = [
                a[0] as f64 + t * (b[0] as f64 - a[0] as f64),
                a[1] as f64 + t * (b[1] as f64 - a[1] as f64),
            ];
            let c = g_sim.clearance(q, &sim_obs);
            assert!(c >= need - 1e-6, "ground truth {c} < {need} at t = {t}");
        }
    }
    assert!(accepted > 500, "fixture accepts too little: {accepted}");
}
