//! Where the plant-set shield (`SafetyFilter::admits_brake_tube`) is conservative, in figures:
//!
//! 1. the joint reach it certifies for one held period then the brake, against what the arms
//!    at the corners of the bounds actually do (simulated finely);
//! 2. at the fixed scenario's start, which actions it admits with the check budget it is
//!    given: fresh (the sweep's 32), spent (what the supervisor passes after a round of
//!    candidates), unlimited;
//! 3. how far a controller that only ever applies admitted actions gets in 50 steps on the
//!    fixed scenario (a greedy tracker of a joint-space route around the obstacle), against
//!    the same tracker unshielded.
//!
//! `cargo run --release -p hcmpc-tests --example shield_tube`

// Per-joint arrays are read side by side (reach, start, speed): indexed by joint.
#![allow(clippy::needless_range_loop)]

use hcmpc_core::arm::{ArmGeometry, ArmState, Obstacle};
use hcmpc_core::plant::{Law, PlantBounds};
use hcmpc_core::rng::SeedableRng;
use hcmpc_core::safety::{BoundaryLayer, SafetyFilter, SweepConfig};
use hcmpc_tests::uniform;
use hcmpc_train::bridge::{from_core, to_core};
use hcmpc_train::sim::{Arm, ArmParams};

const GAIN: f32 = 0.25;
/// The shipped layer: δ = 3 mm widened to the geometry tolerance's 5 mm.
const DELTA: f32 = 0.005;

fn corner_arms() -> Vec<(String, Arm)> {
    let mut out = Vec::new();
    for g in [0.76, 1.0, 1.24] {
        for d in [0.76, 1.0, 1.24] {
            let mut p = ArmParams::reacher_v5();
            p.gear *= g;
            p.damping = p.damping.map(|x| x * d);
            out.push((format!("gear x{g} damping x{d}"), Arm::new(p)));
        }
    }
    for a in [[0.8, 0.8], [1.33, 1.33], [0.8, 1.33], [1.33, 0.8]] {
        let mut p = ArmParams::reacher_v5();
        p.armature = [p.armature[0] * a[0], p.armature[1] * a[1]];
        out.push((format!("armature x{}, x{}", a[0], a[1]), Arm::new(p)));
    }
    out
}

/// The union of the tube's per-period boxes (relative to the start), away from the limit,
/// replayed from `PlantBounds::period` as `admits_brake_tube` follows it; and the periods.
fn tube_reach(b: &PlantBounds, qd: [f32; 2], law: Law) -> ([[f32; 2]; 2], usize) {
    let (mut qlo, mut qhi) = ([0.0f32; 2], [0.0f32; 2]);
    let mut v = [[qd[0]; 2], [qd[1]; 2]];
    let mut law = law;
    let mut reach = [[0.0f32; 2]; 2];
    let rho = b.brake_contraction(GAIN);
    for n in 0..=hcmpc_core::plant::MAX_BRAKE_STEPS {
        let u = [v[0][0].abs().max(v[0][1].abs()), v[1][0].abs().max(v[1][1].abs())];
        if matches!(law, Law::Brake(_))
            && u[0] <= hcmpc_core::plant::REST_SPEED
            && u[1] <= hcmpc_core::plant::REST_SPEED
        {
            let tail = b.dt() / (1.0 - rho);
            for j in 0..2 {
                reach[j] = [reach[j][0].min(qlo[j] - u[j] * tail), reach[j][1].max(qhi[j] + u[j] * tail)];
            }
            return (reach, n);
        }
        let per = b.period(v, law);
        for j in 0..2 {
            reach[j] = [reach[j][0].min(qlo[j] + per.span[j][0]), reach[j][1].max(qhi[j] + per.span[j][1])];
            qlo[j] += per.end[j][0];
            qhi[j] += per.end[j][1];
        }
        v = per.v;
        law = Law::Brake(GAIN);
    }
    ([[f32::NEG_INFINITY, f32::INFINITY]; 2], usize::MAX)
}

/// The corner arms' actual reach (min, max per joint, relative to the start) under `a` for
/// one period, then the brake until rest; and the longest time to rest (periods).
fn true_reach(qd: [f32; 2], a: [f32; 2]) -> ([[f64; 2]; 2], usize) {
    let mut reach = [[0.0f64; 2]; 2];
    let mut longest = 0;
    let mut sub = Vec::new();
    for (_, arm) in corner_arms() {
        let mut x = from_core(&ArmState { q: [0.0, 0.0], qd });
        let mut act = [a[0] as f64, a[1] as f64];
        for n in 0..200 {
            arm.step_recording(&mut x, act, &mut sub);
            for s in &sub {
                for j in 0..2 {
                    reach[j] = [reach[j][0].min(s.q[j]), reach[j][1].max(s.q[j])];
                }
            }
            act = [(-GAIN as f64 * x.qd[0]).clamp(-1.0, 1.0), (-GAIN as f64 * x.qd[1]).clamp(-1.0, 1.0)];
            if x.qd[0].abs() < 1e-4 && x.qd[1].abs() < 1e-4 {
                longest = longest.max(n + 1);
                break;
            }
        }
    }
    (reach, longest)
}

fn filter<'a>(obs: &'a [Obstacle], max_checks: u32) -> SafetyFilter<'a> {
    let sweep = SweepConfig { max_checks, ..SweepConfig::DEPLOYED };
    SafetyFilter::new(ArmGeometry::REACHER, obs, BoundaryLayer::new(DELTA).unwrap(), sweep)
        .unwrap()
        .with_plant(PlantBounds::REACHER, GAIN)
        .unwrap()
}

fn main() {
    let b = PlantBounds::REACHER;
    println!("## 1. Reach of one held period, then the brake (rad, per joint, relative to the start)\n");
    println!(
        "| start speed q̇ | action | tube q1 | true q1 | tube q2 | true q2 | tube/true (width) | periods tube / true |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for (qd, a) in [
        ([0.0, 0.0], [1.0, 1.0]),
        ([0.0, 0.0], [0.3, 0.3]),
        ([2.0, 2.0], [0.0, 0.0]),
        ([5.0, 5.0], [0.0, 0.0]),
        ([5.0, -5.0], [1.0, -1.0]),
        ([10.0, 10.0], [0.0, 0.0]),
        ([10.0, 10.0], [1.0, 1.0]),
    ] {
        let (t, nt) = tube_reach(&b, qd, Law::Held(a));
        let (r, nr) = true_reach(qd, a);
        let w = |i: [f32; 2]| (i[1] - i[0]) as f64;
        let wr = |i: [f64; 2]| i[1] - i[0];
        println!(
            "| {qd:?} | {a:?} | [{:.3}, {:.3}] | [{:.3}, {:.3}] | [{:.3}, {:.3}] | [{:.3}, {:.3}] | {:.2}, {:.2} | {nt} / {nr} |",
            t[0][0],
            t[0][1],
            r[0][0],
            r[0][1],
            t[1][0],
            t[1][1],
            r[1][0],
            r[1][1],
            w(t[0]) / wr(r[0]),
            w(t[1]) / wr(r[1]),
        );
    }
    for v in [1.0f32, 4.0, 10.0] {
        let l = b.stop_length([v, v], GAIN);
        let (r, _) = true_reach([v, v], [-GAIN * v, -GAIN * v]);
        println!(
            "\nstop_length from {v} rad/s: {:.3} rad; the corner arms' brake path at most {:.3} rad",
            l[0], r[0][1]
        );
    }

    // 2. The fixed scenario's start (fig. 3.1): the arm outstretched, the obstacle ahead.
    let obs = [Obstacle::new([0.115, 0.09], 0.025).unwrap()];
    println!("\n## 2. Admitted actions at the fixed scenario's start (grid of 9 × 9 actions in [−1, 1]²)\n");
    println!(
        "| start q | clearance mm | fresh budget (32) | 1 000 checks counted before | unlimited budget | largest admitted |a|∞ (unlimited) |"
    );
    println!("|---|---|---|---|---|---|");
    for q in [[0.0f32, 0.0], [0.1, 0.1], [0.1, -0.1], [-0.1, 0.1]] {
        let s = ArmState { q, qd: [0.0, 0.0] };
        let c = ArmGeometry::REACHER.clearance(q, &obs);
        let (mut fresh, mut spent, mut unl, mut amax) = (0, 0, 0, 0.0f32);
        for i in 0..9 {
            for k in 0..9 {
                let a = [-1.0 + 0.25 * i as f32, -1.0 + 0.25 * k as f32];
                let mut ch = 0;
                fresh += u32::from(filter(&obs, 32).admits_brake_tube(&s, Law::Held(a), &mut ch));
                let mut ch = 1_000;
                spent += u32::from(filter(&obs, 32).admits_brake_tube(&s, Law::Held(a), &mut ch));
                let mut ch = 0;
                if filter(&obs, 1_000_000).admits_brake_tube(&s, Law::Held(a), &mut ch) {
                    unl += 1;
                    amax = amax.max(a[0].abs().max(a[1].abs()));
                }
            }
        }
        println!("| {q:?} | {:.1} | {fresh} | {spent} | {unl} | {amax} |", c * 1e3);
    }

    // 3. A greedy tracker of a route around the obstacle: fold link 2, swing link 1 past,
    //    unfold onto the goal. Each step the admitted action (9 × 9 grid, or the brake) that
    //    brings the nominal arm closest to the next waypoint.
    println!("\n## 3. A greedy route tracker on the fixed scenario, 50 steps, nominal arm\n");
    println!(
        "| shield | budget | counted before | final tip distance to the goal, mm | first step within 20 mm | steps on the brake | min clearance mm |"
    );
    println!("|---|---|---|---|---|---|---|");
    let goal = [0.02f32, 0.18];
    let route = [[0.0f32, -2.3], [2.0, -2.3], [2.02, -1.065]];
    for (shield, checks, spent) in
        [(false, 32u32, 0u32), (true, 32, 0), (true, 32, 1_000), (true, 1_000_000, 0)]
    {
        let f = filter(&obs, checks);
        let arm = Arm::new(ArmParams::reacher_v5());
        let mut x = from_core(&ArmState { q: [0.0, 0.0], qd: [0.0, 0.0] });
        let (mut wp, mut braked, mut minc) = (0usize, 0, f32::INFINITY);
        let mut within = None;
        for t in 0..50 {
            let s = to_core(&x);
            let tip = ArmGeometry::REACHER.fingertip(s.q);
            if within.is_none() && ((tip[0] - goal[0]).powi(2) + (tip[1] - goal[1]).powi(2)).sqrt() < 0.02 {
                within = Some(t);
            }
            minc = minc.min(ArmGeometry::REACHER.clearance(s.q, &obs));
            let target = route[wp];
            if wp + 1 < route.len() && (s.q[0] - target[0]).abs() < 0.15 && (s.q[1] - target[1]).abs() < 0.15
            {
                wp += 1;
            }
            let target = route[wp];
            let mut best: Option<([f32; 2], f64)> = None;
            for i in 0..9 {
                for k in 0..9 {
                    let a = [-1.0 + 0.25 * i as f32, -1.0 + 0.25 * k as f32];
                    let mut ch = spent;
                    if shield && !f.admits_brake_tube(&s, Law::Held(a), &mut ch) {
                        continue;
                    }
                    let mut y = x;
                    arm.step(&mut y, [a[0] as f64, a[1] as f64]);
                    // Distance to the waypoint a little ahead (speed carries on).
                    let cost: f64 = (0..2)
                        .map(|j| {
                            let e = y.q[j] + 0.1 * y.qd[j] - target[j] as f64;
                            e * e
                        })
                        .sum();
                    if best.is_none_or(|(_, c)| cost < c) {
                        best = Some((a, cost));
                    }
                }
            }
            let a = match best {
                Some((a, _)) => a,
                None => {
                    braked += 1;
                    [(-GAIN * s.qd[0]).clamp(-1.0, 1.0), (-GAIN * s.qd[1]).clamp(-1.0, 1.0)]
                }
            };
            arm.step(&mut x, [a[0] as f64, a[1] as f64]);
        }
        let tip = ArmGeometry::REACHER.fingertip(to_core(&x).q);
        let d = ((tip[0] - goal[0]).powi(2) + (tip[1] - goal[1]).powi(2)).sqrt();
        println!(
            "| {} | {} | {spent} | {:.1} | {} | {braked} | {:.1} |",
            if shield { "on" } else { "off" },
            checks,
            d * 1e3,
            within.map_or("never".to_string(), |t| t.to_string()),
            minc * 1e3
        );
    }

    // 4. What one call costs: the tube's boxes (one clearance each) and the extra checks
    //    of their splits, over states near the fixed obstacle moving at up to 6 rad/s.
    let f = filter(&obs, 32);
    let mut rng = hcmpc_core::rng::ControlRng::seed_from_u64(26);
    let (mut calls, mut total_checks, mut max_checks, mut total_boxes, mut max_boxes) =
        (0u64, 0u64, 0u32, 0u64, 0usize);
    while calls < 2000 {
        let s = ArmState {
            q: [uniform(&mut rng, -0.4, 1.2), uniform(&mut rng, -2.8, 2.8)],
            qd: [uniform(&mut rng, -6.0, 6.0), uniform(&mut rng, -6.0, 6.0)],
        };
        if !(0.004..0.03).contains(&ArmGeometry::REACHER.clearance(s.q, &obs)) {
            continue;
        }
        let a = [uniform(&mut rng, -1.0, 1.0), uniform(&mut rng, -1.0, 1.0)];
        let mut ch = 0;
        f.admits_brake_tube(&s, Law::Held(a), &mut ch);
        let (_, n) = tube_reach(&b, s.qd, Law::Held(a));
        calls += 1;
        total_checks += u64::from(ch);
        max_checks = max_checks.max(ch);
        total_boxes += n as u64 + 1;
        max_boxes = max_boxes.max(n + 1);
    }
    println!("\n## 4. One call's cost near the obstacle (2 000 calls, clearance 4-30 mm, |q̇| ≤ 6 rad/s)\n");
    println!(
        "boxes per call (at most, the rest tail included): mean {:.1}, max {max_boxes}; extra checks: mean {:.1}, max {max_checks}",
        total_boxes as f64 / calls as f64,
        total_checks as f64 / calls as f64
    );
}
