use super::*;
use crate::rng::{ControlRng, Rng, SeedableRng};

fn u(r: &mut ControlRng, lo: f32, hi: f32) -> f32 {
    lo + (hi - lo) * ((r.next_u32() >> 8) as f32 / 16_777_216.0)
}

/// The decoupled arm the bounds describe, at one corner (T·kt, D·kd per joint),
/// integrated finely over one period under `law`: (path min, path max, end, end speed).
fn simulate(b: &PlantBounds, v0: f32, j: usize, law: Law, kt: f32, kd: f32) -> (f32, f32, f32, f32) {
    let (t, d) = (b.torque_accel()[j] * kt, b.damping()[j] * kd);
    let a = match law {
        Law::Held(a) => a[j].clamp(-1.0, 1.0),
        Law::Brake(g) => (-g * v0).clamp(-1.0, 1.0),
    };
    let n = 2000;
    let h = b.dt() / n as f32;
    let (mut q, mut v, mut lo, mut hi) = (0.0f32, v0, 0.0f32, 0.0f32);
    for _ in 0..n {
        let acc = t * a - d * v;
        q += v * h + 0.5 * acc * h * h;
        v += acc * h;
        lo = lo.min(q);
        hi = hi.max(q);
    }
    (lo, hi, q, v)
}

/// Every corner arm started anywhere in the speed interval ends inside what `period`
/// says, held action or brake, on both joints.
#[test]
fn one_period_holds_every_corner_arm() {
    let b = PlantBounds::REACHER;
    let mut r = ControlRng::seed_from_u64(7);
    let slack = 1e-5;
    for _ in 0..3000 {
        let c = [u(&mut r, -20.0, 20.0), u(&mut r, -20.0, 20.0)];
        let w = [u(&mut r, 0.0, 3.0), u(&mut r, 0.0, 3.0)];
        let v = [[c[0] - w[0], c[0] + w[0]], [c[1] - w[1], c[1] + w[1]]];
        let law = if r.next_u32() & 1 == 0 {
            Law::Held([u(&mut r, -1.0, 1.0), u(&mut r, -1.0, 1.0)])
        } else {
            Law::Brake(0.25)
        };
        let p = b.period(v, law);
        for j in 0..2 {
            for k in 0..=4 {
                let v0 = v[j][0] + (v[j][1] - v[j][0]) * k as f32 / 4.0;
                for (kt, kd) in [(0.75, 0.75), (0.75, 1.25), (1.25, 0.75), (1.25, 1.25), (1.0, 1.0)] {
                    let (lo, hi, end, ve) = simulate(&b, v0, j, law, kt, kd);
                    assert!(
                        lo >= p.span[j][0] - slack && hi <= p.span[j][1] + slack,
                        "{v:?} {law:?} {j}: path"
                    );
                    assert!(
                        end >= p.end[j][0] - slack && end <= p.end[j][1] + slack,
                        "{v:?} {law:?} {j}: end"
                    );
                    assert!(ve >= p.v[j][0] - 1e-3 && ve <= p.v[j][1] + 1e-3, "{v:?} {law:?} {j}: speed");
                }
            }
        }
    }
}

fn reacher_filter(obs: &[Obstacle]) -> SafetyFilter<'_> {
    SafetyFilter::new(ArmGeometry::REACHER, obs, BoundaryLayer::new(0.003).unwrap(), SweepConfig::DEPLOYED)
        .unwrap()
        .with_plant(PlantBounds::REACHER, 0.25)
        .unwrap()
}

/// The tube admits what stops clear and refuses what cannot; where both admit, it is the
/// finer certificate: it admits every state `admits`' single box admits, and more.
#[test]
fn the_brake_tube_admits_what_stops_clear_and_is_finer_than_one_box() {
    let obs = [Obstacle::new([0.1, 0.1], 0.02).unwrap()];
    let f = reacher_filter(&obs);
    let mut c = 0;
    // Far from the obstacle, at rest: full action and the brake are admitted.
    let rest = ArmState::from_array([-2.0, 0.5, 0.0, 0.0]);
    assert!(f.admits_brake_tube(&rest, Law::Held([1.0, 1.0]), &mut c));
    assert!(f.admits_brake_tube(&rest, Law::Brake(0.25), &mut c));
    // Without plant bounds, or from a non-finite state: never.
    let plain =
        SafetyFilter::new(ArmGeometry::REACHER, &obs, BoundaryLayer::NONE, SweepConfig::DEPLOYED).unwrap();
    assert!(!plain.admits_brake_tube(&rest, Law::Brake(0.25), &mut c));
    assert!(!f.admits_brake_tube(&ArmState::from_array([f32::NAN, 0.0, 0.0, 0.0]), Law::Brake(0.25), &mut c));
    assert!(!f.admits_brake_tube(&rest, Law::Held([f32::NAN, 0.0]), &mut c));
    // Random states: the tube's verdict against `admits`'.
    let mut r = ControlRng::seed_from_u64(11);
    let (mut both, mut tube_only, mut box_only) = (0, 0, 0);
    for _ in 0..4000 {
        let s = ArmState::from_array([
            u(&mut r, -3.1, 3.1),
            u(&mut r, -2.5, 2.5),
            u(&mut r, -12.0, 12.0),
            u(&mut r, -12.0, 12.0),
        ]);
        if f.clearance(s.q) < 0.003 {
            continue;
        }
        let a = [u(&mut r, -1.0, 1.0), u(&mut r, -1.0, 1.0)];
        let t = f.admits_brake_tube(&s, Law::Held(a), &mut c);
        let b = f.admits(&s, &a, &mut c);
        match (t, b) {
            (true, true) => both += 1,
            (true, false) => tube_only += 1,
            (false, true) => box_only += 1,
            _ => {}
        }
    }
    assert_eq!(box_only, 0, "the tube refused what one box admits");
    assert!(tube_only > both / 4, "the tube is hardly finer: {tube_only} more than {both}");
}

/// The decoupled arm the bounds describe (per joint T·kt[j], D·kd[j]) under `a` for one
/// period, then the brake `clip(−0.25·q̇)` read at each period's start, integrated finely:
/// the lowest clearance along the joint-space path until rest.
fn lowest_clearance_held_then_brake(
    f: &SafetyFilter<'_>,
    s: &ArmState,
    a: [f32; 2],
    kt: [f32; 2],
    kd: [f32; 2],
) -> f32 {
    let b = PlantBounds::REACHER;
    let (t, d) = (b.torque_accel(), b.damping());
    let (mut q, mut v) = (s.q, s.qd);
    let n = 100;
    let h = b.dt() / n as f32;
    let mut lowest = f.clearance(q);
    for period in 0..60 {
        let act: [f32; 2] =
            core::array::from_fn(|j| if period == 0 { a[j] } else { (-0.25 * v[j]).clamp(-1.0, 1.0) });
        for _ in 0..n {
            for j in 0..2 {
                let acc = t[j] * kt[j] * act[j] - d[j] * kd[j] * v[j];
                q[j] += v[j] * h + 0.5 * acc * h * h;
                v[j] += acc * h;
            }
            lowest = lowest.min(f.clearance(q));
        }
        if v[0].abs() < 1e-4 && v[1].abs() < 1e-4 {
            break;
        }
    }
    lowest
}

/// Each box of the tube has a check budget of its own, so boxes near the obstacle are split
/// and admitted where the shared budget refused them; what it admits must still stop clear
/// for every corner arm. States near the obstacle, moving at it, where the boxes need the
/// splits: no admitted action whose simulated corner arm comes within the layer, and many
/// admitted that a budget shared over the tube's boxes refuses (the splits are used).
#[test]
fn the_tube_admits_near_the_obstacle_only_what_every_corner_arm_stops_clear_of() {
    let obs = [Obstacle::new([0.115, 0.09], 0.025).unwrap()];
    let f = reacher_filter(&obs);
    let mut r = ControlRng::seed_from_u64(26);
    let corners = [0.75f32, 1.25];
    let (mut admitted, mut split_needed, mut near) = (0u32, 0u32, 0u32);
    while near < 600 {
        let s = ArmState::from_array([
            u(&mut r, -0.4, 1.2),
            u(&mut r, -2.8, 2.8),
            u(&mut r, -6.0, 6.0),
            u(&mut r, -6.0, 6.0),
        ]);
        let c = f.clearance(s.q);
        if !(0.004..0.03).contains(&c) {
            continue;
        }
        near += 1;
        let a = [u(&mut r, -1.0, 1.0), u(&mut r, -1.0, 1.0)];
        let mut checks = 0;
        if !f.admits_brake_tube(&s, Law::Held(a), &mut checks) {
            continue;
        }
        admitted += 1;
        // The same tube without splits (what a count shared with a round of candidates
        // leaves): the boxes must be certified whole.
        let whole = SafetyFilter::new(
            ArmGeometry::REACHER,
            &obs,
            BoundaryLayer::new(0.003).unwrap(),
            SweepConfig { max_checks: 0, ..SweepConfig::DEPLOYED },
        )
        .unwrap()
        .with_plant(PlantBounds::REACHER, 0.25)
        .unwrap();
        let mut none = 0;
        split_needed += u32::from(!whole.admits_brake_tube(&s, Law::Held(a), &mut none));
        for k in 0..16 {
            let kt = [corners[k & 1], corners[(k >> 1) & 1]];
            let kd = [corners[(k >> 2) & 1], corners[(k >> 3) & 1]];
            let low = lowest_clearance_held_then_brake(&f, &s, a, kt, kd);
            assert!(low >= 0.003 - 1e-5, "{s:?} {a:?} {kt:?} {kd:?}: admitted, the arm comes to {low}");
        }
    }
    assert!(admitted > 60, "too few admitted near the obstacle to test: {admitted}");
    assert!(
        split_needed > admitted / 10,
        "the boxes' own budgets are not used: {split_needed} of {admitted}"
    );
}
