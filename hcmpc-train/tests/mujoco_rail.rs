//! The constrained cart-pole on MuJoCo itself: the bounds the rail shield assumes hold on the
//! engine's cart-pole, and the shielded cart stays on its rail whatever is proposed, counted
//! on the simulated cart at every millisecond.
#![cfg(feature = "mujoco")]

use hcmpc_core::rng::{ControlRng, Rng, SeedableRng, uniform};
use hcmpc_core::system::RailStatus;
use hcmpc_train::engine::MujocoSim;
use hcmpc_train::engine::systems::{CartPoleRail, Env, RailSettings, System, cartpole_swingup};

/// The swing-up with MuJoCo stepping at 1 ms, ten steps per 10 ms control period: the same
/// period and physics, the ground truth sampled ten times as often.
fn fine() -> System {
    let mut s = cartpole_swingup();
    let xml = s.mjcf.replace(r#"timestep="0.01""#, r#"timestep="0.001""#);
    assert_ne!(xml, s.mjcf);
    s.mjcf = Box::leak(xml.into_boxed_str());
    s.frame_skip = 10;
    s
}

const HALF: f64 = 0.5;

#[test]
fn the_bounds_hold_on_the_engines_cart_pole() {
    // From random states within the hypotheses (|θ̇| <= ω − αT, any angle, |ẋ| <= 3 m/s, the
    // cart well inside the model's own end stop), one period of a random action: the mean
    // acceleration over it, (v' − v)/T, lies within the bounds of that action.
    let shield = CartPoleRail::new(&cartpole_swingup(), RailSettings::new(HALF)).unwrap();
    let rail = shield.rail();
    let p = rail.config().plant;
    eprintln!(
        "swing-up rail bounds: force {:?} N, disturbance {} N, mass {:?} kg, brake {:.3} m/s², max {:.3} m/s², omega admitted {:.3} rad/s, c_min {:.4} m, max speed {:.3} m/s",
        p.force,
        p.disturbance,
        p.mass,
        rail.brake_decel(),
        rail.max_accel(),
        shield.omega_admit(),
        rail.min_keep(),
        rail.max_speed()
    );
    let mut env = Env::new(cartpole_swingup()).unwrap();
    let mut rng = ControlRng::seed_from_u64(1);
    let (mut nearest_hi, mut nearest_lo) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..4000 {
        let w = f64::from(uniform(&mut rng, -1.0, 1.0)) * shield.omega_admit();
        let qpos = [f64::from(uniform(&mut rng, -0.4, 0.4)), f64::from(uniform(&mut rng, -3.2, 3.2))];
        let qvel = [f64::from(uniform(&mut rng, -3.0, 3.0)), w];
        let u = match rng.next_u32() % 3 {
            0 => -1.0,
            1 => 1.0,
            _ => f64::from(uniform(&mut rng, -1.0, 1.0)),
        };
        env.reset_to(&qpos, &qvel).unwrap();
        env.step(&[u]).unwrap();
        let a = (env.qvel()[0] - qvel[0]) / 0.01;
        let [lo, hi] = rail.accel(u as f32);
        assert!(a >= lo && a <= hi, "a {a} outside [{lo}, {hi}] for u {u} at {qpos:?} {qvel:?}");
        nearest_hi = nearest_hi.min(hi - a);
        nearest_lo = nearest_lo.min(a - lo);
    }
    // Not vacuous: the engine comes within a fifth of the bound's width of each side.
    let width = rail.accel(0.0)[1] - rail.accel(0.0)[0];
    eprintln!(
        "closest approach to the bounds: {nearest_hi:.3} above, {nearest_lo:.3} below, of a width {width:.3} m/s²"
    );
    assert!(nearest_hi < 0.2 * width && nearest_lo < 0.2 * width, "{nearest_hi} {nearest_lo} of {width}");
}

/// What a proposal does: drive to the nearer end at full force, push at random, or pump the
/// pole's energy (bang-bang on θ̇ cos θ), which spins it beyond the bounds' ω.
#[derive(Clone, Copy, Debug)]
enum Proposer {
    ToTheEnd,
    Random,
    Pump,
}

struct Tally {
    steps: usize,
    proposed: usize,
    braked: usize,
    uncertified: usize,
    worst_excess: f64,
    out_of_rail: usize,
}

fn run(proposer: Proposer, shielded: bool, episodes: u64, periods: usize) -> Tally {
    let system = fine();
    let shield = CartPoleRail::new(&system, RailSettings::new(HALF)).unwrap();
    let mut sim = MujocoSim::new(&system.model().unwrap()).unwrap();
    let mut rng = ControlRng::seed_from_u64(7);
    let mut t = Tally {
        steps: 0,
        proposed: 0,
        braked: 0,
        uncertified: 0,
        worst_excess: f64::NEG_INFINITY,
        out_of_rail: 0,
    };
    for episode in 0..episodes {
        let (qpos, qvel) = system.reset.draw(episode);
        sim.reset(&qpos, &qvel).unwrap();
        for _ in 0..periods {
            let (x, th, w) = (sim.qpos()[0], sim.qpos()[1], sim.qvel()[1]);
            let p = match proposer {
                Proposer::ToTheEnd => {
                    if x >= 0.0 {
                        1.0
                    } else {
                        -1.0
                    }
                }
                Proposer::Random => f64::from(uniform(&mut rng, -1.0, 1.0)),
                Proposer::Pump => {
                    if w * th.cos() >= 0.0 {
                        1.0
                    } else {
                        -1.0
                    }
                }
            };
            let u = if shielded {
                let d = shield.shield(sim.qpos(), sim.qvel(), p as f32);
                match d.status {
                    RailStatus::Proposed => t.proposed += 1,
                    RailStatus::Brake => t.braked += 1,
                    RailStatus::Uncertified => t.uncertified += 1,
                }
                f64::from(d.action)
            } else {
                p
            };
            // Every millisecond of the period, on the simulated cart.
            for _ in 0..system.frame_skip {
                sim.step(&[u], 1).unwrap();
                t.steps += 1;
                let e = shield.excess(sim.qpos()[0]);
                t.worst_excess = t.worst_excess.max(e);
                if e > 0.0 {
                    t.out_of_rail += 1;
                }
            }
        }
    }
    t
}

#[test]
fn the_shielded_cart_stays_on_its_rail_whatever_is_proposed() {
    for proposer in [Proposer::ToTheEnd, Proposer::Random, Proposer::Pump] {
        let t = run(proposer, true, 10, 1000);
        eprintln!(
            "{proposer:?}: {} ms, {} proposed, {} braked, {} uncertified, worst excess {:.4} m, {} ms out",
            t.steps, t.proposed, t.braked, t.uncertified, t.worst_excess, t.out_of_rail
        );
        assert_eq!(t.out_of_rail, 0, "{proposer:?}: worst excess {} m", t.worst_excess);
        assert_eq!(t.uncertified, 0, "{proposer:?}");
        assert!(t.proposed > 0 && t.braked > 0, "{proposer:?}: {} proposed, {} braked", t.proposed, t.braked);
        // It goes to the kept part's end, not only near it.
        if let Proposer::ToTheEnd = proposer {
            assert!(t.worst_excess > -0.01, "{}", t.worst_excess);
        }
        // Unshielded, the same proposals leave it.
        let free = run(proposer, false, 10, 1000);
        eprintln!(
            "{proposer:?} unshielded: worst excess {:.4} m, {} ms out",
            free.worst_excess, free.out_of_rail
        );
        if let Proposer::ToTheEnd = proposer {
            assert!(free.out_of_rail > 0, "unshielded, it stayed: {}", free.worst_excess);
        }
    }
}

#[test]
fn beyond_its_bounds_the_status_says_so_and_the_cart_is_braked() {
    // Starts with the pole spinning at 12-16 rad/s (beyond the bounds' 10) and the cart
    // moving toward an end: the shield cannot certify those periods and says so; it brakes.
    let system = fine();
    let shield = CartPoleRail::new(&system, RailSettings::new(HALF)).unwrap();
    let mut sim = MujocoSim::new(&system.model().unwrap()).unwrap();
    let mut rng = ControlRng::seed_from_u64(3);
    let (mut uncertified, mut out, mut worst) = (0, 0, f64::NEG_INFINITY);
    for _ in 0..50 {
        let side = if rng.next_u32() % 2 == 0 { 1.0 } else { -1.0 };
        let w = f64::from(uniform(&mut rng, 12.0, 16.0)) * if rng.next_u32() % 2 == 0 { 1.0 } else { -1.0 };
        sim.reset(&[0.2 * side, f64::from(uniform(&mut rng, -3.1, 3.1))], &[0.5 * side, w]).unwrap();
        for _ in 0..300 {
            let p = if sim.qpos()[0] >= 0.0 { 1.0 } else { -1.0 };
            let d = shield.shield(sim.qpos(), sim.qvel(), p);
            if d.status == RailStatus::Uncertified {
                uncertified += 1;
                assert!(d.action.abs() == 1.0, "an uncertified period gets a brake");
            }
            for _ in 0..system.frame_skip {
                sim.step(&[f64::from(d.action)], 1).unwrap();
                let e = shield.excess(sim.qpos()[0]);
                worst = worst.max(e);
                out += usize::from(e > 0.0);
            }
        }
    }
    eprintln!(
        "beyond the bounds: {uncertified} uncertified periods, {out} ms beyond L - delta, worst excess {worst:.4} m"
    );
    assert!(uncertified >= 50, "{uncertified}");
    // Beyond what the theorem covers, measured at these starts: the brakes still stop the
    // cart within the kept part.
    assert_eq!(out, 0, "worst excess {worst} m");
}

#[test]
fn bounds_that_do_not_give_a_rail_are_refused_by_name() {
    use hcmpc_core::error::ConfigError;
    use hcmpc_train::engine::systems::{SystemError, half_cheetah};
    let swingup = cartpole_swingup();
    // At 20 rad/s the pole's reaction beats the motor: no brake is sure.
    let fast = RailSettings { omega_max: 20.0, ..RailSettings::new(HALF) };
    assert_eq!(CartPoleRail::new(&swingup, fast), Err(SystemError::Rail(ConfigError::PlantBounds)));
    // A rail shorter than the bounds' smallest invariant set.
    let short = RailSettings::new(0.025);
    assert_eq!(CartPoleRail::new(&swingup, short), Err(SystemError::Rail(ConfigError::Rail)));
    let band = RailSettings { force_band: 1.5, ..RailSettings::new(HALF) };
    assert_eq!(CartPoleRail::new(&swingup, band), Err(SystemError::Rail(ConfigError::PlantBounds)));
    // Not a cart-pole.
    assert!(matches!(
        CartPoleRail::new(&half_cheetah(), RailSettings::new(HALF)),
        Err(SystemError::Model { what: "nbody (world, cart, pole)", .. })
    ));
    let text = CartPoleRail::new(&swingup, short).unwrap_err().to_string();
    assert!(text.contains("rail"), "{text}");
}

#[test]
fn the_planners_constraint_is_the_set_and_the_admitted_rate() {
    use hcmpc_core::system::Constraint;
    let shield = CartPoleRail::new(&cartpole_swingup(), RailSettings::new(HALF)).unwrap();
    let c = shield.constraint(0, 2, 3);
    let w = shield.omega_admit() as f32;
    let inside = [0.1f32, 3.0, 0.2, 0.9 * w];
    let m = <_ as Constraint<4>>::margin(&c, &inside);
    assert!(m > 0.0 && (f64::from(m) - shield.rail().margin(0.1, f64::from(0.2f32))).abs() < 1e-6, "{m}");
    // Spinning faster than admitted, or off the set: refused; NaN: refused.
    assert!(<_ as Constraint<4>>::margin(&c, &[0.1, 3.0, 0.2, 1.1 * w]) < 0.0);
    assert!(<_ as Constraint<4>>::margin(&c, &[0.47, 3.0, 2.0, 0.0]) < 0.0);
    assert!(<_ as Constraint<4>>::margin(&c, &[0.1, 3.0, 0.2, f32::NAN]).is_nan());
}
