use super::*;
use crate::controller::EmbeddedController;
use crate::policy::ObservationKind;
use crate::preset::SHIPPED;
use crate::zeroable::boxed;

/// `step` draws from the supervisor's generator exactly what `step_rng` draws from a
/// generator seeded the same way: the two generators are equal after every step (also
/// after a refused one), and `reseed` restarts it.
#[test]
fn the_owned_generator_is_a_seeded_one_step_by_step() {
    let mut c = boxed::<EmbeddedController>();
    c.geometry = ArmGeometry::REACHER;
    c.bounds = ActionBounds::UNIT;
    c.dt = 0.02;
    c.policy_std = [1.0; 2];
    c.policy.obs = ObservationKind::Reacher13;
    let obstacles = [Obstacle::new([0.1, 0.1], 0.02).unwrap()];
    let task = Task { goal: [0.0, 0.18], obstacles: &obstacles };
    let mut ws = boxed::<Rollouts<128, 10>>();
    let mut owned = Supervisor::<10>::new(SHIPPED.config, &*c, 7).unwrap();
    let mut given = Supervisor::<10>::with_geometry(SHIPPED.config, c.geometry).unwrap();
    let mut rng = ControlRng::seed_from_u64(7);
    let fresh = ControlRng::seed_from_u64(7);
    let states = [
        ArmState::from_array([-1.0, 0.5, 0.0, 0.0]),
        ArmState::from_array([0.6, 0.4, 3.0, -2.0]),
        ArmState::from_array([f32::NAN, 0.0, 0.0, 0.0]),
        ArmState::from_array([0.7, 0.3, -1.0, 1.0]),
    ];
    for (i, s) in states.iter().cycle().take(24).enumerate() {
        let a = owned.step(&*c, s, &task, &mut ws);
        let b = given.step_rng(&*c, s, &task, &mut rng, &mut ws);
        assert_eq!(a, b, "step {i}");
        assert!(owned.rng == rng, "step {i}: the generators parted");
    }
    assert!(owned.rng != fresh, "the steps drew nothing");
    owned.reseed(7);
    assert!(owned.rng == fresh);
}

/// A controller of zero weights on Reacher's geometry (its policy mean is 0).
fn zero_controller() -> alloc::boxed::Box<EmbeddedController> {
    let mut c = boxed::<EmbeddedController>();
    c.geometry = ArmGeometry::REACHER;
    c.bounds = ActionBounds::UNIT;
    c.dt = 0.02;
    c.policy_std = [1.0; 2];
    c.policy.obs = ObservationKind::Reacher13;
    c
}

/// The geometry tolerance widens the layer by what its clearance bound exceeds δ_1 by
/// (the shipped ±1 mm links and radius, ±2 mm obstacles: 5 mm against δ = 3 mm, so 2 mm),
/// and not at all when the layer covers it.
#[test]
fn the_geometry_tolerance_widens_the_layer_by_what_delta_does_not_cover() {
    use crate::plant::GeometryTolerance;
    let tol = GeometryTolerance::REACHER;
    assert!((tol.clearance_bound() - 0.005).abs() < 1e-7);
    let shipped = Supervisor::<10>::with_geometry(SHIPPED.config, ArmGeometry::REACHER).unwrap();
    assert_eq!(SHIPPED.config.sampler.plant.map(|p| p.geometry()), Some(tol));
    let d = SHIPPED.config.sampler.layer.at(0);
    assert!((shipped.layer.at(0) - (d + tol.clearance_bound() - d)).abs() < 1e-7, "{}", shipped.layer.at(0));
    let mut exact = SHIPPED.config;
    exact.sampler.plant = Some(PlantBounds::REACHER);
    let sup = Supervisor::<10>::with_geometry(exact, ArmGeometry::REACHER).unwrap();
    assert_eq!(sup.layer.at(0), d);
    let mut wide = exact;
    wide.sampler.layer = BoundaryLayer::new(0.01).unwrap();
    wide.sampler.plant = Some(PlantBounds::REACHER.with_geometry(tol));
    let sup = Supervisor::<10>::with_geometry(wide, ArmGeometry::REACHER).unwrap();
    assert_eq!(sup.layer.at(0), 0.01);
    assert!(GeometryTolerance::new(f32::NAN, 0.0, 0.0).is_err());
    assert!(GeometryTolerance::new(0.0, -0.001, 0.0).is_err());
}

/// The end-effector measurement: a fingertip within its error and the tolerance's tip
/// bound of the kinematics changes nothing; one beyond it (or not a number) stops the arm
/// at once, degraded, until `reset`; without `sensing.tip` a measurement is ignored.
#[test]
fn a_fingertip_beyond_its_bound_stops_the_arm() {
    let c = zero_controller();
    let obstacles = [Obstacle::new([0.1, 0.1], 0.02).unwrap()];
    let task = Task { goal: [0.0, 0.18], obstacles: &obstacles };
    let mut ws = boxed::<Rollouts<128, 10>>();
    let mut cfg = SHIPPED.config;
    cfg.sensing.tip = Some(0.002);
    let s = ArmState::from_array([-1.0, 0.5, 0.5, -0.5]);
    let tip = ArmGeometry::REACHER.fingertip(s.q);
    // Bound: 2 mm of measurement error + 2 mm of link tolerance.
    for (off, stops) in [(0.0, false), (0.0039, false), (0.0041, true), (f32::NAN, true)] {
        let mut sup = Supervisor::<10>::new(cfg, &*c, 1).unwrap();
        sup.observe_tip([tip[0] + off, tip[1]]);
        let d = sup.step(&*c, &s, &task, &mut ws).unwrap();
        assert_eq!(matches!(d.mode, Mode::Stop { .. }), stops, "offset {off}: {:?}", d.mode);
        assert_eq!(d.degraded, stops);
        assert_eq!(sup.counts().tip, u32::from(stops));
        if stops {
            // It holds without a measurement, until reset.
            assert!(matches!(sup.step(&*c, &s, &task, &mut ws).unwrap().mode, Mode::Stop { .. }));
            sup.reset();
            assert!(!matches!(sup.step(&*c, &s, &task, &mut ws).unwrap().mode, Mode::Stop { .. }));
        }
    }
    let mut off = Supervisor::<10>::new(SHIPPED.config, &*c, 1).unwrap();
    off.observe_tip([tip[0] + 0.05, tip[1]]);
    assert!(!matches!(off.step(&*c, &s, &task, &mut ws).unwrap().mode, Mode::Stop { .. }));
    // A bound that is not a length is refused.
    cfg.sensing.tip = Some(f32::NAN);
    assert!(Supervisor::<10>::new(cfg, &*c, 1).is_err());
}
