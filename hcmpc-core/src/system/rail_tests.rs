use super::*;
use crate::error::ConfigError;
use crate::rng::{ControlRng, Rng, SeedableRng, uniform};

/// Bounds of the size of a cart-pole's (a 1 kg cart, a 0.1 kg, 1 m pole, |θ̇| <= 10 rad/s, a
/// 10 N motor with a ±5 % band), 10 ms period, a 1 m half rail, 2 cm layer.
const PLANT: RailPlant = RailPlant { force: [9.5, 10.5], disturbance: 5.4, mass: [1.025, 1.1] };
const CONFIG: RailConfig =
    RailConfig { half_length: 1.0, layer: 0.02, period: 0.01, action: [-1.0, 1.0], plant: PLANT };

fn rail() -> Rail {
    Rail::new(CONFIG).unwrap()
}

#[test]
fn the_bounds_give_the_brake_and_the_largest_acceleration() {
    let r = rail();
    assert!((r.brake_decel() - (9.5 - 5.4) / 1.1).abs() < 1e-5);
    assert!((r.max_accel() - (10.5 + 5.4) / 1.025).abs() < 1e-5);
    assert!(r.min_keep() < 0.02, "{}", r.min_keep());
    // u = 0: only the disturbance; full force: the sure brake.
    let [lo, hi] = r.accel(0.0);
    assert!((lo + 5.4 / 1.025).abs() < 1e-5 && (hi - 5.4 / 1.025).abs() < 1e-5);
    assert!((r.accel(-1.0)[1] + r.brake_decel()).abs() < 1e-5);
    assert!((r.accel(1.0)[0] - r.brake_decel()).abs() < 1e-5);
    // At rest in the middle: inside, by the kept half length.
    assert!((r.margin(0.0, 0.0) - 0.98).abs() < 1e-6);
    assert!(r.margin(0.99, 0.0) < 0.0 && r.margin(0.5, 3.0) < 0.0 && r.margin(-0.5, 1.0) > 0.0);
}

/// A state of the set on or just inside its boundary, or anywhere in it, as an f32 sensor
/// gives it.
fn sample(r: &Rail, rng: &mut ControlRng) -> (f64, f64) {
    let c = 0.98f32;
    let vmax = r.max_speed() as f32;
    loop {
        let v = uniform(rng, -vmax, vmax);
        let x = match rng.next_u32() % 3 {
            // On the boundary of the side the cart moves to (or at an end at rest).
            0 => {
                let stop = v * v / (2.0 * (r.brake_decel() / 1.001) as f32);
                if v >= 0.0 { c - stop } else { -c + stop }
            }
            1 => uniform(rng, -c, c),
            _ => {
                if v >= 0.0 {
                    c
                } else {
                    -c
                }
            }
        };
        let x = if rng.next_u32().is_multiple_of(2) { x } else { next_down(x) };
        let (x, v) = (f64::from(x), f64::from(v));
        if r.margin(x, v) >= 0.0 {
            return (x, v);
        }
    }
}

fn next_down(x: f32) -> f32 {
    if x > 0.0 { f32::from_bits(x.to_bits() - 1) } else { x }
}

#[test]
fn from_every_state_of_the_set_a_brake_is_certified() {
    // The theorem, checked where it is tight: 10^6 states on and near the boundary.
    let r = rail();
    let mut rng = ControlRng::seed_from_u64(1);
    let mut worst = f64::INFINITY;
    for _ in 0..1_000_000 {
        let (x, v) = sample(&r, &mut rng);
        let best = r.reach_margin(x, v, -1.0).max(r.reach_margin(x, v, 1.0));
        assert!(best >= 0.0, "no brake certified at x {x}, v {v}: {best}");
        worst = worst.min(best);
        let d = r.shield(x, v, f32::NAN, true);
        assert_eq!(d.status, RailStatus::Brake);
    }
    // Tight: some boundary state is kept with almost no room.
    assert!(worst < 1e-4, "{worst}");
    // A grid over the whole set, too.
    let vmax = r.max_speed() as f32;
    for i in 0..=400 {
        for j in 0..=400 {
            let (x, v) =
                (-0.98 + 1.96 * f64::from(i) / 400.0, f64::from(-vmax + 2.0 * vmax * j as f32 / 400.0));
            if r.margin(x, v) >= 0.0 {
                assert!(r.shield(x, v, 0.0, true).status != RailStatus::Uncertified, "x {x} v {v}");
            }
        }
    }
}

/// One period of the real cart under `u`: the plant picks, within its bounds, a force gain,
/// a mass and a disturbance that push outward hardest (toward the end the cart is nearer), or
/// at random; integrated in 100 sub-steps (exact for the piecewise constant acceleration),
/// returning the largest |x| reached.
fn period(x: &mut f64, v: &mut f64, u: f32, adversarial: bool, rng: &mut ControlRng) -> f64 {
    let mut reach = x.abs();
    let dt = 0.01 / 100.0;
    for _ in 0..100 {
        let out = if *x >= 0.0 { 1.0 } else { -1.0 };
        let (f, m, w) = if adversarial {
            // Weak when pushing inward, strong when pushing outward; disturbance outward.
            let f = if f64::from(u) * out < 0.0 { 9.5 } else { 10.5 };
            let n = f * f64::from(u) + 5.4 * out;
            let m = if n * out > 0.0 { 1.025 } else { 1.1 };
            (f, m, -5.4 * out)
        } else {
            (
                f64::from(uniform(rng, 9.5, 10.5)),
                f64::from(uniform(rng, 1.025, 1.1)),
                f64::from(uniform(rng, -5.4, 5.4)),
            )
        };
        let a = (f * f64::from(u) - w) / m;
        *x += *v * dt + a * dt * dt / 2.0;
        *v += a * dt;
        reach = reach.max(x.abs());
    }
    reach
}

#[test]
fn the_shielded_cart_never_leaves_its_rail_whatever_is_proposed() {
    // 10^5 periods: proposals that drive to the nearer end at full force, or at random, on a
    // plant that pushes outward hardest, or at random within its bounds.
    let r = rail();
    let mut rng = ControlRng::seed_from_u64(2);
    let (mut proposed, mut braked, mut farthest) = (0, 0, 0.0f64);
    for episode in 0..100 {
        let adversarial = episode % 2 == 0;
        let (mut x, mut v) = (f64::from(uniform(&mut rng, -0.5, 0.5)), 0.0f64);
        for _ in 0..1000 {
            let p = match episode % 4 {
                0 | 1 => {
                    if x >= 0.0 {
                        1.0
                    } else {
                        -1.0
                    }
                }
                _ => uniform(&mut rng, -1.0, 1.0),
            };
            let d = r.shield(x, v, p, true);
            assert_ne!(d.status, RailStatus::Uncertified, "x {x} v {v}");
            match d.status {
                RailStatus::Proposed => proposed += 1,
                _ => braked += 1,
            }
            // The measured state is the f32 of the true one, as a sensor gives it.
            let reach = period(&mut x, &mut v, d.action, adversarial, &mut rng);
            farthest = farthest.max(reach);
            assert!(reach <= 0.98 + 1e-6, "left the kept rail: {reach} (episode {episode})");
        }
    }
    // The proposals ran most of the time and the cart went near the end.
    assert!(proposed > braked && braked > 1000, "{proposed} proposed, {braked} braked");
    assert!(farthest > 0.9, "{farthest}");
}

#[test]
fn out_of_its_bounds_or_its_set_nothing_is_certified_and_no_proposal_runs() {
    let r = rail();
    // The caller's monitor says the plant is out of bounds: a brake, uncertified.
    let d = r.shield(0.0, 0.0, 0.3, false);
    assert_eq!((d.status, d.action.abs()), (RailStatus::Uncertified, 1.0));
    // Outside the set: too fast toward the end.
    let d = r.shield(0.9, 3.0, 0.0, true);
    assert_eq!((d.status, d.action), (RailStatus::Uncertified, -1.0));
    // A NaN state or proposal: never applied; the brake `lo`, uncertified for the NaN state.
    let d = r.shield(f64::NAN, 0.0, 0.0, true);
    assert_eq!((d.status, d.action), (RailStatus::Uncertified, -1.0));
    assert!(d.margin.is_nan() && r.margin(f64::NAN, 0.0).is_nan());
    let d = r.shield(0.0, 0.0, f32::NAN, true);
    assert_eq!(d.status, RailStatus::Brake);
    // A proposal out of the range is not applied either.
    assert_eq!(r.shield(0.0, 0.0, 1.5, true).status, RailStatus::Brake);
    assert_eq!(r.shield(0.0, 0.0, 0.5, true).status, RailStatus::Proposed);
}

#[test]
fn refused_bounds() {
    let with = |f: fn(&mut RailConfig)| {
        let mut c = CONFIG;
        f(&mut c);
        Rail::new(c)
    };
    // The disturbance beats the weakest brake: nothing is sure to stop the cart.
    assert_eq!(with(|c| c.plant.disturbance = 9.5).map(|_| ()), Err(ConfigError::PlantBounds));
    assert_eq!(with(|c| c.plant.force = [10.0, 9.0]).map(|_| ()), Err(ConfigError::PlantBounds));
    assert_eq!(with(|c| c.plant.mass = [0.0, 1.0]).map(|_| ()), Err(ConfigError::PlantBounds));
    assert_eq!(with(|c| c.plant.disturbance = f64::NAN).map(|_| ()), Err(ConfigError::PlantBounds));
    assert_eq!(with(|c| c.period = 0.0).map(|_| ()), Err(ConfigError::PlantBounds));
    assert_eq!(with(|c| c.action = [0.0, 1.0]).map(|_| ()), Err(ConfigError::ActionBounds));
    assert_eq!(with(|c| c.layer = -0.01).map(|_| ()), Err(ConfigError::BoundaryLayer));
    // A rail shorter than the bounds' smallest set, or a layer that eats it.
    assert_eq!(with(|c| c.half_length = 0.01).map(|_| ()), Err(ConfigError::Rail));
    assert_eq!(with(|c| c.layer = 0.995).map(|_| ()), Err(ConfigError::Rail));
    assert_eq!(with(|c| c.half_length = f64::INFINITY).map(|_| ()), Err(ConfigError::Rail));
    // A very short period on a very long rail: the proof's room is below f64's rounding.
    assert_eq!(
        with(|c| {
            c.half_length = 5000.0;
            c.period = 1e-6;
        })
        .map(|_| ()),
        Err(ConfigError::Rail)
    );
}

#[test]
fn the_constraint_is_the_sets_margin_on_the_named_components() {
    let c = RailConstraint { rail: rail(), position: 0, velocity: 2 };
    let s = [0.5f32, 3.0, 1.0, -7.0];
    let m = <RailConstraint as Constraint<4>>::margin(&c, &s);
    let exact = c.rail.margin(0.5, 1.0);
    assert!(f64::from(m) <= exact && exact - f64::from(m) < 1e-7, "{m} {exact}");
    let off = RailConstraint { position: 4, ..c };
    assert!(<RailConstraint as Constraint<4>>::margin(&off, &s).is_nan());
}

#[test]
fn on_the_boundary_in_f64_and_at_rounding_edges_a_brake_is_certified() {
    // States of the set in f64, on its boundary to the last bit, with and without the layer
    // and rail lengths that do not round well.
    let mut rng = ControlRng::seed_from_u64(4);
    for (half, layer) in [(1.0, 0.02), (1.0, 5.960464477539063e-8 - 3.552713678800501e-15), (87.89, 34.12)] {
        let r = Rail::new(RailConfig { half_length: half, layer, ..CONFIG }).unwrap();
        let c = half - layer;
        let vmax = r.max_speed();
        let a_s = r.brake_decel() / 1.001;
        for _ in 0..200_000 {
            let v = f64::from(uniform(&mut rng, -1.0, 1.0)) * vmax;
            let stop = v * v / (2.0 * a_s);
            let mut x = if v >= 0.0 { c - stop } else { -c + stop };
            // Walk to the last representable state inside.
            for _ in 0..4 {
                if r.margin(x, v) >= 0.0 {
                    break;
                }
                x = if v >= 0.0 {
                    f64::from_bits(x.to_bits() - 1)
                } else {
                    -f64::from_bits((-x).to_bits() - 1)
                };
            }
            if r.margin(x, v) < 0.0 {
                continue;
            }
            let d = r.shield(x, v, f32::NAN, true);
            assert_eq!(
                d.status,
                RailStatus::Brake,
                "L {half} δ {layer}: x {x:e} v {v:e}, margin {}",
                r.margin(x, v)
            );
        }
    }
    // A state an f32 margin once rounded into the set, at rest next to the end.
    let r = Rail::new(RailConfig { layer: 5.960464477539063e-8 - 3.552713678800501e-15, ..CONFIG }).unwrap();
    let (x, v) = (f64::from(f32::from_bits(0x3f7f_ffff)), f64::from(f32::from_bits(0x342f_6ba8)));
    let d = r.shield(x, v, 0.0, true);
    assert!(r.margin(x, v) < 0.0 || d.status != RailStatus::Uncertified, "{} {:?}", r.margin(x, v), d);
}
