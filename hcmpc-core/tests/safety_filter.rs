//! The boundary-layer filter against an independent f64 oracle that samples the motion densely.

mod common;
use common::*;
use hcmpc_core::arm::{ArmGeometry, ArmState, Obstacle};
use hcmpc_core::safety::{BoundaryLayer, FP_SLACK, SafetyFilter, SweepConfig};
use proptest::prelude::*;

fn filter<'a>(g: ArmGeometry, obs: &'a [Obstacle], delta: f32) -> SafetyFilter<'a> {
    filter_with(g, obs, delta, false)
}

/// The default sweep, with the bound of second order when `second_order`.
fn sweep(second_order: bool) -> SweepConfig {
    SweepConfig { second_order, ..SweepConfig::DEFAULT }
}

fn filter_with<'a>(g: ArmGeometry, obs: &'a [Obstacle], delta: f32, second_order: bool) -> SafetyFilter<'a> {
    SafetyFilter::new(g, obs, BoundaryLayer::new(delta).unwrap(), sweep(second_order)).unwrap()
}

/// Swept oracle clearance of a whole trajectory start -> states.
fn oracle_trajectory(g: &ArmGeometry, start: &ArmState, states: &[ArmState], obs: &[Obstacle]) -> (f64, f64) {
    let mut first = f64::INFINITY;
    let mut rest = f64::INFINITY;
    let mut prev = start.q;
    for (i, s) in states.iter().enumerate() {
        let m = oracle_sweep(g, prev, s.q, obs, 400);
        if i == 0 {
            first = m
        } else {
            rest = rest.min(m)
        }
        rest = rest.min(oracle_clearance(g, [s.q[0] as f64, s.q[1] as f64], obs, 200));
        prev = s.q;
    }
    (first, rest)
}

/// Oracle margin of each motion start -> ŝ_1, ŝ_1 -> ŝ_2, … against the per-step layer's
/// requirement: the first motion min(δ_1, c(s_t) − tol) ≥ 0 throughout, motion i the ramp from
/// δ_{i−1} to δ_i; each end state against its own δ_i as well.
fn oracle_margins(
    g: &ArmGeometry,
    layer: &BoundaryLayer,
    start: &ArmState,
    states: &[ArmState],
    obs: &[Obstacle],
) -> Vec<f64> {
    let c0 = oracle_clearance(g, [start.q[0] as f64, start.q[1] as f64], obs, 200);
    let tol = SweepConfig::DEFAULT.tolerance as f64;
    let mut prev = start.q;
    states
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let d = layer.at(i) as f64;
            let (ra, rb) = if i == 0 {
                let r = d.min(c0 - tol).max(0.0);
                (r, r)
            } else {
                (layer.at(i - 1) as f64, d)
            };
            let end = oracle_clearance(g, [s.q[0] as f64, s.q[1] as f64], obs, 200) - d;
            let m = oracle_sweep_margin(g, prev, s.q, ra, rb, obs, 400).min(end);
            prev = s.q;
            m
        })
        .collect()
}

#[test]
fn tunnelling_through_an_obstacle_is_caught() {
    // Fingertip sweeps across a small obstacle between two samples that are both clear.
    let g = reacher();
    let obs = [obstacle(0.0, 0.21, 0.01)];
    let a = state(1.2, 0.0, 40.0, 0.0);
    let b = state(1.95, 0.0, 40.0, 0.0);
    assert!(g.clearance(a.q, &obs) > 0.02 && g.clearance(b.q, &obs) > 0.02);
    assert!(oracle_sweep(&g, a.q, b.q, &obs, 2000) < 0.0, "the motion really hits");
    let v = filter(g, &obs, 0.0).check(&a, &[b]);
    assert!(!v.safe);
    // The same two samples with the obstacle moved out of the swept sector pass.
    let obs = [obstacle(0.0, -0.21, 0.01)];
    assert!(filter(g, &obs, 0.0).check(&a, &[b]).safe);
}

#[test]
fn every_predicted_state_counts_including_the_last() {
    let g = reacher();
    let obs = [obstacle(0.0, 0.21, 0.02)];
    let start = state(-1.0, 0.0, 0.0, 0.0);
    let mut states = [state(-0.9, 0.0, 0.0, 0.0), state(-0.8, 0.0, 0.0, 0.0), state(-0.7, 0.0, 0.0, 0.0)];
    assert!(filter(g, &obs, 0.01).check(&start, &states).safe);
    states[2] = state(core::f32::consts::FRAC_PI_2, 0.0, 0.0, 0.0); // last one inside
    let v = filter(g, &obs, 0.01).check(&start, &states);
    assert!(!v.safe);
    assert!(v.min_clearance < 0.0);
}

#[test]
fn non_finite_is_never_accepted() {
    let g = reacher();
    let obs = [obstacle(1.0, 1.0, 0.01)];
    let f = filter(g, &obs, 0.0);
    let start = state(0.0, 0.0, 0.0, 0.0);
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        for i in 0..4 {
            let mut s = [0.1f32, 0.1, 0.0, 0.0];
            s[i] = bad;
            assert!(!f.check(&start, &[ArmState::from_array(s)]).safe);
            assert!(!f.check(&ArmState::from_array(s), &[start]).safe);
        }
    }
    assert!(!f.check(&start, &[]).safe, "an empty trajectory proves nothing");
    // Without obstacles everything finite is safe.
    assert!(filter(g, &[], 0.5).check(&start, &[state(3.0, 2.0, 1.0, 1.0)]).safe);
}

#[test]
fn the_arm_may_leave_the_layer_it_was_pushed_into() {
    let g = reacher();
    let obs = [obstacle(0.21, 0.05, 0.02)];
    // Fingertip at (0.21, 0): clearance 0.05 - 0.02 - 0.01 = 0.02 < δ = 0.025.
    let start = state(0.0, 0.0, 0.0, 0.0);
    let c0 = g.clearance(start.q, &obs);
    assert!((c0 - 0.02).abs() < 1e-5);
    let away = [state(-0.2, 0.0, 0.0, 0.0), state(-0.4, 0.0, 0.0, 0.0)];
    assert!(filter(g, &obs, 0.025).check(&start, &away).safe);
    let towards = [state(0.1, 0.0, 0.0, 0.0)];
    assert!(!filter(g, &obs, 0.025).check(&start, &towards).safe);
    // In actual collision nothing is safe.
    let inside = state(0.24, 0.0, 0.0, 0.0);
    assert!(g.clearance(inside.q, &obs) < 0.0);
    assert!(!filter(g, &obs, 0.0).check(&inside, &away).safe);
}

#[test]
fn refuses_bad_settings() {
    assert!(BoundaryLayer::new(-1e-3).is_err());
    assert!(BoundaryLayer::new(f32::NAN).is_err());
    let bad = SweepConfig { tolerance: 0.0, max_checks: 10, second_order: false };
    assert!(SafetyFilter::new(reacher(), &[], BoundaryLayer::NONE, bad).is_err());
}

#[test]
fn a_per_step_layer_holds_each_predicted_state_to_its_own_delta() {
    let g = reacher();
    let obs = [obstacle(0.0, 0.21, 0.02)];
    // A resting arm 9 mm from the obstacle: no motion, so only the states' δ_i decide.
    let mut s = state(core::f32::consts::FRAC_PI_2, 0.0, 0.0, 0.0);
    while g.clearance(s.q, &obs) < 0.009 {
        s.q[0] += 1e-4;
    }
    let c = g.clearance(s.q, &obs);
    assert!((0.009..0.0095).contains(&c), "{c}");
    let states = [s; 5];
    let check = |layer: BoundaryLayer, n: usize| {
        SafetyFilter::new(g, &obs, layer, SweepConfig::DEFAULT).unwrap().check(&s, &states[..n]).safe
    };
    let per = |d: &[f32]| BoundaryLayer::per_step(d).unwrap();
    assert!(check(per(&[0.005, 0.005, 0.008]), 5));
    assert!(!check(per(&[0.005, 0.005, 0.02]), 5), "step 3 needs 2 cm");
    assert!(check(per(&[0.005, 0.005, 0.02]), 2), "a 2-step trajectory never meets step 3's δ");
    assert!(!check(per(&[0.005, 0.02]), 5), "past the schedule its last δ holds");
    assert!(!check(per(&[0.02, 0.0]), 5), "the first state's δ");
    // A one-value schedule is the constant layer.
    assert_eq!(per(&[0.007]), BoundaryLayer::new(0.007).unwrap());
    let l = per(&[0.001, 0.004, 0.002]);
    assert_eq!((l.at(0), l.at(1), l.at(2), l.at(9)), (0.001, 0.004, 0.002, 0.002));
    assert_eq!((l.delta(), l.max(), l.schedule()), (0.001, 0.004, &[0.001, 0.004, 0.002][..]));
}

#[test]
fn a_thin_near_layer_is_not_held_to_the_far_one() {
    // The arm moves away from the obstacle: ŝ_1 at 9 mm, ŝ_2 at 30 mm. With δ = (5 mm, 20 mm)
    // each state keeps its own δ and the motion keeps the layer interpolated between them, so
    // the trajectory is safe; ŝ_1 is not held to ŝ_2's 20 mm.
    let g = reacher();
    let obs = [obstacle(0.0, 0.21, 0.02)];
    let at = |c: f32| {
        let mut s = state(core::f32::consts::FRAC_PI_2, 0.0, 0.0, 0.0);
        while g.clearance(s.q, &obs) < c {
            s.q[0] += 1e-4;
        }
        s
    };
    let (s1, s2) = (at(0.009), at(0.030));
    let f = |d: &[f32]| {
        SafetyFilter::new(g, &obs, BoundaryLayer::per_step(d).unwrap(), SweepConfig::DEFAULT).unwrap()
    };
    assert!(f(&[0.005, 0.02]).check(&s1, &[s1, s2]).safe);
    // Moving towards the obstacle instead (30 mm, then 9 mm): ŝ_2 misses its 20 mm.
    assert!(!f(&[0.005, 0.02]).check(&s2, &[s2, s1]).safe);
    // Constant 20 mm: ŝ_1 at 9 mm fails.
    assert!(!f(&[0.02]).check(&s1, &[s1, s2]).safe);
}

#[test]
fn refuses_bad_schedules() {
    assert!(BoundaryLayer::per_step(&[]).is_err());
    assert!(BoundaryLayer::per_step(&[0.001; 33]).is_err());
    assert!(BoundaryLayer::per_step(&[0.001; 32]).is_ok());
    assert!(BoundaryLayer::per_step(&[0.001, -1e-9]).is_err());
    assert!(BoundaryLayer::per_step(&[0.001, f32::NAN]).is_err());
    assert!(BoundaryLayer::per_step(&[f32::INFINITY]).is_err());
}

fn arb_state(range_q: f32, step: f32) -> impl Strategy<Value = (ArmState, Vec<ArmState>)> {
    (-range_q..range_q, -3.0f32..3.0, prop::collection::vec((-step..step, -step..step), 1..8)).prop_map(
        |(q1, q2, steps)| {
            let start = state(q1, q2, 0.0, 0.0);
            let mut q = [q1, q2];
            let states = steps
                .into_iter()
                .map(|(d1, d2)| {
                    q = [q[0] + d1, q[1] + d2];
                    state(q[0], q[1], d1 / 0.02, d2 / 0.02)
                })
                .collect();
            (start, states)
        },
    )
}

fn arb_obstacles() -> impl Strategy<Value = Vec<Obstacle>> {
    prop::collection::vec((-0.3f32..0.3, -0.3f32..0.3, 0.0f32..0.05), 1..4)
        .prop_map(|v| v.into_iter().map(|(x, y, r)| obstacle(x, y, r)).collect())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, .. ProptestConfig::default() })]

    /// Soundness: an accepted trajectory keeps δ over the whole densely sampled motion
    /// (first motion: min(δ, c(s_t) − tol), ≥ 0), up to the oracle's own resolution.
    #[test]
    fn accepted_means_clear_along_the_motion(
        (start, states) in arb_state(3.2, 0.8),
        obs in arb_obstacles(),
        delta in 0.0f32..0.02,
        l1 in 0.05f32..0.2, l2 in 0.05f32..0.2, r in 0.0f32..0.02,
        so in any::<bool>(),
    ) {
        let g = ArmGeometry::new(l1, l2, r).unwrap();
        let f = filter_with(g, &obs, delta, so);
        let v = f.check(&start, &states);
        if v.safe {
            let (first, rest) = oracle_trajectory(&g, &start, &states, &obs);
            let c0 = oracle_clearance(&g, [start.q[0] as f64, start.q[1] as f64], &obs, 200);
            let tol = SweepConfig::DEFAULT.tolerance as f64;
            let first_req = (delta as f64).min(c0 - tol).max(0.0);
            // 1e-5: the oracle's point spacing and f32 inputs.
            prop_assert!(first >= first_req - 1e-5, "first motion {first} < {first_req}");
            prop_assert!(rest >= delta as f64 - 1e-5, "motion {rest} < delta {delta}");
        }
    }

    /// Completeness up to the tolerance: a trajectory whose whole motion keeps δ + tol (plus
    /// the oracle's resolution) is accepted.
    #[test]
    fn clear_by_tolerance_means_accepted(
        (start, states) in arb_state(3.2, 0.3),
        obs in arb_obstacles(),
        delta in 0.0f32..0.02,
        so in any::<bool>(),
    ) {
        let g = reacher();
        let (first, rest) = oracle_trajectory(&g, &start, &states, &obs);
        let tol = SweepConfig::DEFAULT.tolerance as f64;
        let need = delta as f64 + tol + 2e-4 + FP_SLACK as f64;
        prop_assume!(first.min(rest) >= need);
        let v = filter_with(g, &obs, delta, so).check(&start, &states);
        prop_assert!(v.safe, "clearance {} >= {need} but rejected (second order {so})", first.min(rest));
    }

    /// Soundness with a per-step layer: every predicted state of an accepted trajectory
    /// keeps its own δ_i and every motion the layer interpolated between its ends (the
    /// first: min(δ_1, c(s_t) − tol), ≥ 0).
    #[test]
    fn per_step_accepted_means_each_motion_keeps_its_layer(
        (start, states) in arb_state(3.2, 0.8),
        obs in arb_obstacles(),
        schedule in prop::collection::vec(0.0f32..0.02, 1..8),
        so in any::<bool>(),
    ) {
        let g = reacher();
        let layer = BoundaryLayer::per_step(&schedule).unwrap();
        let f = SafetyFilter::new(g, &obs, layer, sweep(so)).unwrap();
        if f.check(&start, &states).safe {
            for (i, m) in oracle_margins(&g, &layer, &start, &states, &obs).iter().enumerate() {
                prop_assert!(*m >= -1e-5, "motion {i}: margin {m}");
            }
        }
    }

    /// Completeness with a per-step layer: every motion clear of its layer by the tolerance
    /// plus the layer's change across it means accepted.
    #[test]
    fn per_step_clear_by_tolerance_means_accepted(
        (start, states) in arb_state(3.2, 0.3),
        obs in arb_obstacles(),
        schedule in prop::collection::vec(0.0f32..0.02, 1..8),
        so in any::<bool>(),
    ) {
        let g = reacher();
        let layer = BoundaryLayer::per_step(&schedule).unwrap();
        let tol = SweepConfig::DEFAULT.tolerance as f64;
        let margins = oracle_margins(&g, &layer, &start, &states, &obs);
        let need = |i: usize| {
            let step = if i == 0 { 0.0 } else { (layer.at(i) - layer.at(i - 1)).abs() as f64 };
            tol + step + 2e-4 + FP_SLACK as f64
        };
        prop_assume!(margins.iter().enumerate().all(|(i, m)| *m >= need(i)));
        let v = SafetyFilter::new(g, &obs, layer, sweep(so)).unwrap().check(&start, &states);
        prop_assert!(v.safe, "each motion clear of its layer by the tolerance, but rejected: {margins:?}");
    }

    /// Growing δ never turns a rejected trajectory into an accepted one, as long as the start
    /// is on the same side of both layers. (Across the boundary it may: a start inside the
    /// thicker layer is held only to c(s_t) − tol on its first motion, a start outside the
    /// thinner one to its δ, which can be more. Both are the documented first-motion rule.)
    #[test]
    fn monotone_in_delta(
        (start, states) in arb_state(3.2, 0.8),
        obs in arb_obstacles(),
        d1 in 0.0f32..0.03, extra in 0.0f32..0.03,
        so in any::<bool>(),
    ) {
        let g = reacher();
        let (thin, thick) = (filter_with(g, &obs, d1, so), filter_with(g, &obs, d1 + extra, so));
        let c0 = thin.clearance(start.q);
        let outside = |f: &SafetyFilter<'_>| c0 >= f.delta() + f.slack();
        prop_assume!(outside(&thin) == outside(&thick));
        let small = thin.check(&start, &states).safe;
        let large = thick.check(&start, &states).safe;
        prop_assert!(small || !large);
    }
}

#[test]
fn slack_grows_with_the_scene() {
    // Reacher's scene: exactly FP_SLACK. A 10 m arm among far obstacles: proportionally more.
    let near = [obstacle(0.1, 0.1, 0.02)];
    assert_eq!(filter(reacher(), &near, 0.0).slack(), FP_SLACK);
    let big = ArmGeometry::new(5.0, 5.0, 0.1).unwrap();
    let far = [obstacle(-300.0, 40.0, 10.0)];
    let f = filter(big, &far, 0.0);
    assert!((f.slack() - FP_SLACK * 360.1).abs() < 1e-6 * FP_SLACK * 360.1);
}
