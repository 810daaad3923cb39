use super::*;
use crate::rng::{seeded, uniform};

fn random_state(rng: &mut crate::rng::Xoshiro256PlusPlus, q2max: f64, vmax: f64) -> ArmState {
    ArmState::new(
        uniform(rng, -3.1, 3.1),
        uniform(rng, -q2max, q2max),
        uniform(rng, -vmax, vmax),
        uniform(rng, -vmax, vmax),
    )
}

#[test]
fn default_constants_match_the_physics_note() {
    let arm = Arm::default();
    let (a, b, d) = arm.inertia_constants();
    assert!((a - 7.0516188702e-4).abs() < 1e-14, "a = {a}");
    assert!((b - 2.2410027596e-4).abs() < 1e-14, "b = {b}");
    assert!((d - 1.7903936533e-4).abs() < 1e-14, "d = {d}");
    // MuJoCo's dof_invweight0 of joint 2, derived rather than copied.
    assert!((arm.limit.invweight0_for_test() - 0.9998211549602818).abs() < 1e-14);
}

#[test]
fn kinetic_energy_never_increases_without_torque_away_from_the_limit() {
    let arm = Arm::default();
    let mut rng = seeded(1);
    for _ in 0..50 {
        let mut s = random_state(&mut rng, 1.0, 1.5);
        let ke0 = arm.kinetic_energy(&s);
        let mut ke = ke0;
        assert!(ke > 0.0);
        for _ in 0..100 {
            arm.step(&mut s, [0.0, 0.0]);
            assert!(s.q[1].abs() < 2.9, "test must stay away from the limit");
            let next = arm.kinetic_energy(&s);
            assert!(next <= ke, "energy rose: {ke} -> {next}");
            ke = next;
        }
        // Damping 1 against inertia ~1: energy decays like exp(-2 t), so to ~2% in 2 s.
        assert!(ke < 0.03 * ke0, "{ke} of {ke0} left");
    }
}

#[test]
fn joint_limit_holds() {
    let arm = Arm::default();
    // Pushing into either side with full torque: a few mrad of soft penetration at rest.
    for sign in [1.0, -1.0] {
        let mut s = ArmState::new(0.0, 2.5 * sign, 0.0, 0.0);
        for _ in 0..300 {
            arm.step(&mut s, [0.0, sign]);
        }
        let depth = s.q[1].abs() - 3.0;
        assert!(depth > 0.0 && depth < 0.01, "resting depth {depth}");
        assert!(s.qd[1].abs() < 1e-3, "comes to rest, qd2 = {}", s.qd[1]);
    }
    // Random full-scale actions for a long time: the elbow never goes far past 3 rad.
    let mut rng = seeded(7);
    let mut s = ArmState::default();
    let mut worst: f64 = 0.0;
    for _ in 0..20_000 {
        let a = [uniform(&mut rng, -1.0, 1.0), uniform(&mut rng, -1.0, 1.0)];
        arm.step(&mut s, a);
        worst = worst.max(s.q[1].abs());
    }
    assert!(worst > 3.0, "random actions reach the limit");
    assert!(worst < 3.3, "worst |q2| = {worst}");
    // And without the limit (a huge range) the same actions would wrap the elbow.
    let free = Arm::new(ArmParams { q2_limit: 1e9, ..ArmParams::default() });
    let (mut rng, mut s, mut worst_free) = (seeded(7), ArmState::default(), 0.0f64);
    for _ in 0..20_000 {
        let a = [uniform(&mut rng, -1.0, 1.0), uniform(&mut rng, -1.0, 1.0)];
        free.step(&mut s, a);
        worst_free = worst_free.max(s.q[1].abs());
    }
    assert!(worst_free > 4.0, "the limit is what keeps q2 bounded ({worst_free})");
}

#[test]
fn mirror_symmetry() {
    // (q, q', a) -> (-q, -q', -a) maps trajectories onto trajectories, limit included.
    let arm = Arm::default();
    let mut rng = seeded(3);
    for _ in 0..20 {
        let mut s = random_state(&mut rng, 3.0, 10.0);
        let mut m = ArmState::new(-s.q[0], -s.q[1], -s.qd[0], -s.qd[1]);
        for _ in 0..200 {
            let a = [uniform(&mut rng, -1.0, 1.0), uniform(&mut rng, -1.0, 1.0)];
            arm.step(&mut s, a);
            arm.step(&mut m, [-a[0], -a[1]]);
        }
        for (x, y) in s.to_array().iter().zip(m.to_array()) {
            assert!((x + y).abs() < 1e-9, "{x} vs {y}");
        }
    }
}

#[test]
fn shoulder_rotation_invariance() {
    // Nothing depends on q1: shifting it shifts the trajectory and changes nothing else.
    let arm = Arm::default();
    let mut rng = seeded(4);
    let mut s = random_state(&mut rng, 3.0, 10.0);
    let mut r = ArmState { q: [s.q[0] + 1.25, s.q[1]], ..s };
    for _ in 0..200 {
        let a = [uniform(&mut rng, -1.0, 1.0), uniform(&mut rng, -1.0, 1.0)];
        arm.step(&mut s, a);
        arm.step(&mut r, a);
    }
    assert!((r.q[0] - s.q[0] - 1.25).abs() < 1e-9);
    assert!((r.q[1] - s.q[1]).abs() < 1e-9);
    assert!((r.qd[0] - s.qd[0]).abs() < 1e-8 && (r.qd[1] - s.qd[1]).abs() < 1e-8);
}

#[test]
fn controls_are_clamped() {
    let arm = Arm::default();
    let mut a = ArmState::new(0.2, 0.3, 1.0, -1.0);
    let mut b = a;
    arm.step(&mut a, [5.0, -7.0]);
    arm.step(&mut b, [1.0, -1.0]);
    assert_eq!(a, b);
}

#[test]
fn nearly_the_armature_model() {
    // Armature is ~99.9% of M: one step from rest under full torque is close to q'' = 200 a.
    let arm = Arm::default();
    let mut s = ArmState::default();
    arm.step(&mut s, [1.0, 0.0]);
    let expect = 200.0 * (1.0 - (-0.02f64).exp()); // q' of q'' = 200 - q' after 0.02 s
    assert!((s.qd[0] - expect).abs() / expect < 2e-3, "qd1 = {}", s.qd[0]);
}

#[test]
fn batched_rollout_equals_plain_stepping() {
    let arm = Arm::default();
    let mut rng = seeded(5);
    let starts: Vec<ArmState> = (0..4).map(|_| random_state(&mut rng, 3.0, 10.0)).collect();
    let n = 30;
    let actions: Vec<[f64; 2]> =
        (0..4 * n).map(|_| [uniform(&mut rng, -1.0, 1.0), uniform(&mut rng, -1.0, 1.0)]).collect();
    let mut traj = vec![ArmState::default(); 4 * n];
    arm.rollout(&starts, &actions, &mut traj);
    let mut batch = starts.clone();
    for k in 0..n {
        let acts: Vec<[f64; 2]> = (0..4).map(|i| actions[i * n + k]).collect();
        arm.step_batch(&mut batch, &acts);
        for i in 0..4 {
            let mut s = starts[i];
            for a in &actions[i * n..i * n + k + 1] {
                arm.step(&mut s, *a);
            }
            assert_eq!(traj[i * n + k], s);
            assert_eq!(batch[i], s);
        }
    }
}

#[test]
fn invalid_parameters_are_rejected() {
    let bad = ArmParams { m2: -1.0, ..ArmParams::default() };
    assert_eq!(Arm::try_new(bad).unwrap_err(), super::ParamError::NotPositive { name: "m2", value: -1.0 });
    let bad = ArmParams { timestep: f64::NAN, ..ArmParams::default() };
    assert!(Arm::try_new(bad).is_err());
}
