//! The configuration's tests: defaults, loading, the plant factors, refused values.

use super::*;

fn err(text: &str) -> String {
    format!("{:#}", Config::parse(text, None, "test.toml").unwrap_err())
}

#[test]
fn the_random_scenario_has_its_own_defaults_under_the_users_keys() {
    let fixed = Config::profile(Profile::Embedded);
    assert_eq!(fixed.stage1.mpc.cost, MpcCost::Distance, "the fixed scenario keeps the thesis' cost");
    let r = Config::random_profile(Profile::Embedded);
    assert_eq!(r.task.scenario, Scenario::Random);
    assert_eq!(r.stage1.mpc.cost, MpcCost::CostToGo);
    assert_eq!(
        (r.stage2.expert_trajectories, r.stage2.dagger_iterations, r.stage2.dagger_episodes),
        (200, 4, 50)
    );
    // Nothing else moves.
    let mut back = r.clone();
    back.task.scenario = Scenario::Fixed;
    back.stage1.mpc.cost = MpcCost::Distance;
    back.stage2 = fixed.stage2.clone();
    assert_eq!(back, fixed);
    let parse = |text: &str, sc: Option<Scenario>| Config::parse_for(text, None, sc, "t").unwrap();
    assert_eq!(parse("", Some(Scenario::Random)), r);
    assert_eq!(parse("[task]\nscenario = \"random\"", None), r);
    // The file's keys win, whether the scenario comes from the file or from `--scenario`,
    // also when they name the fixed profile's value.
    let own = "[stage1.mpc]\ncost = \"distance\"\n[stage2]\nexpert_trajectories = 20";
    let in_file = format!("[task]\nscenario = \"random\"\n{own}");
    for c in
        [parse(&in_file, None), parse(&in_file, Some(Scenario::Random)), parse(own, Some(Scenario::Random))]
    {
        assert_eq!((c.task.scenario, c.stage1.mpc.cost), (Scenario::Random, MpcCost::Distance));
        assert_eq!((c.stage2.expert_trajectories, c.stage2.dagger_episodes), (20, 50));
    }
    // `--scenario fixed` over a random file: the fixed profile's defaults.
    assert_eq!(parse("[task]\nscenario = \"random\"", Some(Scenario::Fixed)), fixed);
    assert_eq!(parse("[stage2]\ndagger_iterations = 1", Some(Scenario::Random)).stage2.dagger_iterations, 1);
    // A run's config.toml of before the key reads as the configuration it ran with: the
    // distance cost, on either scenario (every other key is written there in full).
    let dir = std::env::temp_dir().join(format!("hcmpc-cfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for c in [&fixed, &r] {
        let mut old = c.clone();
        old.stage1.mpc.cost = MpcCost::Distance;
        let text = old.to_toml().replace("cost = \"distance\"\n", "");
        assert!(!text.contains("cost = \"distance\""));
        let path = dir.join("config.toml");
        std::fs::write(&path, text).unwrap();
        assert_eq!(Config::load_run(&path).unwrap(), old, "{:?}", c.task.scenario);
    }
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(
        err("[stage1.mpc]\ncost = \"wavefront\"").contains("cost"),
        "{}",
        err("[stage1.mpc]\ncost = \"wavefront\"")
    );
    assert!(err("task = 3").contains("task"), "{}", err("task = 3"));
}

#[test]
fn defaults_are_valid_and_round_trip() {
    for p in [Profile::Embedded, Profile::Thesis] {
        let c = Config::profile(p);
        c.validate().unwrap();
        assert_eq!(Config::parse(&c.to_toml(), None, "x").unwrap(), c);
        assert_eq!(Config::parse("", Some(p), "x").unwrap(), c);
    }
    assert_eq!(Config::parse("", None, "x").unwrap().dynamics.hidden, [64, 64]);
    let t = Config::parse("profile = \"thesis\"\nseed = 3\n", None, "x").unwrap();
    assert_eq!((t.dynamics.hidden, t.seed), ([500, 500], 3));
    let c = Config::parse("[stage1]\nlearning_rate = 1\n[policy]\nstd = [2, 0.5]", None, "x").unwrap();
    assert_eq!((c.stage1.learning_rate, c.policy.std), (1.0, [2.0, 0.5]));
}

#[test]
fn plant_lists_and_sections_share_one_parser() {
    let p = PlantScale::parse("mass=1.2, damping=0.8,gear=0.8,armature=1.2,l2=1.05", "--plant").unwrap();
    assert_eq!(
        p,
        PlantScale { mass: 1.2, damping: 0.8, gear: 0.8, armature: 1.2, l2: 1.05, ..PlantScale::NOMINAL }
    );
    assert_eq!(p.label(), "mass1.2_damping0.8_gear0.8_armature1.2_l21.05");
    assert_eq!(PlantScale::parse(&p.list(), "x").unwrap(), p);
    assert_eq!(PlantScale::parse("", "x").unwrap().label(), "nominal");
    assert_eq!(PlantScale::parse("gear=1.25", "x").unwrap().list(), "gear=1.25");
    for (list, needle) in [
        (
            "inertia=1.1",
            "--plant: unknown key `inertia` (known: mass, damping, gear, armature, l2, gear1, gear2, \
             damping1, damping2, armature1, armature2, l1, radius, obstacle_dx, obstacle_dy)",
        ),
        ("mass=0", "--plant: `mass` must be a finite factor > 0, got 0"),
        ("gear=-0.8", "`gear` must be a finite factor > 0, got -0.8"),
        ("damping=nan", "`damping` must be a finite factor > 0, got NaN"),
        ("armature=inf", "`armature` must be a finite factor > 0, got inf"),
        ("l2=big", "`l2`: not a number"),
        ("mass", "expected key=value"),
        ("mass=1.1,mass=1.2", "`mass` given twice"),
    ] {
        let e = format!("{:#}", PlantScale::parse(list, "--plant").unwrap_err());
        assert!(e.contains(needle), "{list}: {e}");
    }
    // The configuration's section takes the same keys.
    let c = Config::parse("[plant]\ngear = 0.8\nmass = 1.2\n", None, "x").unwrap();
    assert_eq!(c.plant, PlantScale { gear: 0.8, mass: 1.2, ..PlantScale::NOMINAL });
    assert_eq!(Config::parse("", None, "x").unwrap().plant, PlantScale::NOMINAL);
}

#[test]
fn plant_factors_scale_the_arm() {
    let n = crate::sim::ArmParams::reacher_v5();
    assert_eq!(PlantScale::NOMINAL.apply(&n), n);
    let p =
        PlantScale { mass: 1.2, damping: 0.8, gear: 0.8, armature: 1.25, l2: 1.05, ..PlantScale::NOMINAL }
            .apply(&n);
    assert_eq!((p.m1, p.m2, p.i1), (n.m1 * 1.2, n.m2 * 1.2, n.i1 * 1.2));
    assert!((p.i2 - n.i2 * 1.2 * 1.05 * 1.05).abs() < 1e-18);
    assert_eq!((p.damping, p.gear, p.armature), ([0.8, 0.8], n.gear * 0.8, [1.25, 1.25]));
    assert_eq!(p.joint_gear, [1.0, 1.0]);
    assert_eq!((p.l2, p.lc2, p.l1), (n.l2 * 1.05, n.lc2 * 1.05, n.l1));
    p.validate().unwrap();
}

#[test]
fn bad_configs_name_the_key() {
    for (text, needle) in [
        ("[stage1]\nmaxiters = 3", "unknown key `stage1.maxiters`"),
        ("colour = 1", "unknown key `colour`"),
        ("[stage1.mpc]\ncandidates = 0", "key `stage1.mpc.candidates` must be in 1..=4096, got 0"),
        ("[stage3]\ncandidates = 0", "key `stage3.candidates`"),
        ("[stage3]\ndelta = -0.001", "key `stage3.delta` must be finite and >= 0"),
        ("[policy]\nstd = [-1.0, 1.0]", "key `policy.std[0]` must be finite and > 0"),
        ("[policy]\nstd = [1.0]", "key `policy.std` needs 2 values"),
        ("[stage1]\nbatch_size = \"big\"", "key `stage1.batch_size` needs an integer, got a string"),
        ("[stage1]\nbatch_size = -5", "stage1.batch_size"),
        ("[dynamics]\nhidden = [63, 64]", "key `dynamics.hidden` = [63, 64] is not a compiled size"),
        ("[task]\nscenario = \"moon\"", "moon"),
        ("profile = \"huge\"", "key `profile`"),
        ("[stage1\n", "not valid TOML"),
        ("[stage1]\nval_fraction = 1.0", "stage1.val_fraction"),
        ("[stage1]\nlearning_rate = nan", "stage1.learning_rate"),
        ("[stage3]\nensemble = 0", "key `stage3.ensemble` must be in 1..=16, got 0"),
        ("[plant]\nmass = 0", "key `plant.mass` must be a finite factor > 0, got 0"),
        ("[plant]\ngear = -0.8", "key `plant.gear` must be a finite factor > 0, got -0.8"),
        ("[plant]\ndamping = nan", "key `plant.damping` must be a finite factor > 0, got NaN"),
        ("[plant]\narmature = inf", "key `plant.armature` must be a finite factor > 0, got inf"),
        ("[plant]\ninertia = 1.1", "unknown key `plant.inertia`"),
        ("[plant]\ngear1 = 0", "key `plant.gear1` must be a finite factor > 0, got 0"),
        ("[plant]\ndamping2 = -1", "key `plant.damping2` must be a finite factor > 0, got -1"),
        ("[plant]\nl1 = nan", "key `plant.l1` must be a finite factor > 0, got NaN"),
        ("[plant]\nradius = 0", "key `plant.radius` must be a finite factor > 0, got 0"),
        (
            "[plant]\nobstacle_dx = 0.06",
            "key `plant.obstacle_dx` must be a finite offset in metres with |value| <= 0.05 (0: none), got 0.06",
        ),
        ("[plant]\nobstacle_dy = -inf", "key `plant.obstacle_dy` must be a finite offset in metres"),
        ("[plant]\ngear1 = \"big\"", "key `plant.gear1` must be a number, got a string"),
        ("[safety]\nuncertainty = 1.0", "key `safety.uncertainty` must be in [0, 1)"),
        ("[safety]\nv_max = 0", "key `safety.v_max` must be finite and > 0"),
        ("[safety]\nmonitor_q = -1", "key `safety.monitor_q` must be finite and > 0"),
        ("[safety]\nmonitor_widen = 0.5", "key `safety.monitor_widen` must be < 0.1 m"),
        ("[safety]\nrescue_std = 11", "key `safety.rescue_std` must be ≤ 10"),
        ("[safety]\nrescue_std = -1", "safety.rescue_std"),
        ("[safety]\nadapt = 1", "adapt"),
        ("[safety]\nmonitor_response = \"panic\"", "panic"),
        ("[stage3]\nfailure_cost_weight = -1", "key `stage3.failure_cost_weight`"),
        ("[stage3]\nviolation_cost = inf", "key `stage3.violation_cost`"),
        ("[stage3]\nbrake_gain = 0.5", "key `stage3.brake_gain` = 0.5: the plant bounds"),
        ("[stage1.mpc]\nbrake_gain = 0", "key `stage1.mpc.brake_gain` = 0: the plant bounds"),
        ("[stage3]\ndelta_per_step = true", "needs `stage3.delta_calibration`"),
        (
            "[stage3]\ndelta_calibration = \"p95\"\n[stage1.eval]\nhorizon = 5",
            "needs `stage1.eval.horizon` >= `stage3.horizon` (5 < 10)",
        ),
        (
            "[stage3]\ndelta_calibration = \"p99\"\n[task]\nepisode_len = 10",
            "needs `task.episode_len` > `stage1.eval.horizon`",
        ),
        (
            "[stage3]\ndelta_per_step = true\ndelta_calibration = \"p95\"\nhorizon = 40\n[stage1.eval]\nhorizon = 40",
            "stage3.horizon (with delta_per_step)",
        ),
    ] {
        let e = err(text);
        assert!(e.contains(needle), "{text:?}: {e}");
        assert!(e.starts_with("test.toml"), "{e}");
    }
}

#[test]
fn per_joint_geometry_and_obstacle_keys_parse_label_and_refuse() {
    // Each new key alone: parsed, listed back, labelled in a file-safe way.
    for (list, label) in [
        ("gear1=0.8", "gear1x0.8"),
        ("gear2=1.2", "gear2x1.2"),
        ("damping1=0.5", "damping1x0.5"),
        ("damping2=2", "damping2x2"),
        ("armature1=1.2", "armature1x1.2"),
        ("armature2=0.9", "armature2x0.9"),
        ("l1=1.01", "l1x1.01"),
        ("radius=1.1", "radius1.1"),
        ("obstacle_dx=-0.002", "obstacle_dx-0.002"),
        ("obstacle_dy=0.01", "obstacle_dy0.01"),
    ] {
        let p = PlantScale::parse(list, "--plant").unwrap();
        assert!(!p.is_nominal(), "{list}");
        assert_eq!(p.list(), list);
        assert_eq!(p.label(), label);
        assert!(label.chars().all(|c| c.is_ascii_alphanumeric() || "._-".contains(c)), "{label}");
        assert_eq!(PlantScale::parse(&p.list(), "x").unwrap(), p);
        p.check().unwrap();
    }
    // The existing keys label as they always did, the new ones after them in a fixed order.
    let p = PlantScale::parse("obstacle_dy=0.003,gear1=0.8,mass=1.2,l2=1.05,radius=1.1", "--plant").unwrap();
    assert_eq!(p.label(), "mass1.2_l21.05_gear1x0.8_radius1.1_obstacle_dy0.003");
    assert_eq!(p.list(), "mass=1.2,l2=1.05,gear1=0.8,radius=1.1,obstacle_dy=0.003");
    assert_eq!(PlantScale::parse("gear=0.8", "x").unwrap().label(), "gear0.8");
    assert_eq!(PlantScale::parse("mass=1.2,gear=0.8", "x").unwrap().label(), "mass1.2_gear0.8");
    // gear = 10.8 and gear1 = 0.8 do not share a label.
    assert_ne!(
        PlantScale::parse("gear=10.8", "x").unwrap().label(),
        PlantScale::parse("gear1=0.8", "x").unwrap().label()
    );
    // An offset of 0 is the default (valid, not in the label); the bounds are ±0.05 m.
    let z = PlantScale::parse("obstacle_dx=0,obstacle_dy=-0.05", "--plant").unwrap();
    assert_eq!(z.label(), "obstacle_dy-0.05");
    assert!(PlantScale::parse("obstacle_dx=0.05", "--plant").is_ok());
    for (list, needle) in [
        ("gear1=0", "--plant: `gear1` must be a finite factor > 0, got 0"),
        ("gear2=-1", "`gear2` must be a finite factor > 0, got -1"),
        ("damping1=nan", "`damping1` must be a finite factor > 0, got NaN"),
        ("damping2=inf", "`damping2` must be a finite factor > 0, got inf"),
        ("armature1=0", "`armature1` must be a finite factor > 0, got 0"),
        ("armature2=-0.5", "`armature2` must be a finite factor > 0, got -0.5"),
        ("l1=0", "`l1` must be a finite factor > 0, got 0"),
        ("radius=-1.1", "`radius` must be a finite factor > 0, got -1.1"),
        (
            "obstacle_dx=0.051",
            "--plant: `obstacle_dx` must be a finite offset in metres with |value| <= 0.05 (0: none), got 0.051",
        ),
        ("obstacle_dy=-0.1", "`obstacle_dy` must be a finite offset in metres with |value| <= 0.05"),
        (
            "obstacle_dx=nan",
            "`obstacle_dx` must be a finite offset in metres with |value| <= 0.05 (0: none), got NaN",
        ),
        ("obstacle_dy=inf", "`obstacle_dy` must be a finite offset"),
        ("l1=long", "`l1`: not a number"),
        ("gear1=0.8,gear1=0.9", "`gear1` given twice"),
    ] {
        let e = format!("{:#}", PlantScale::parse(list, "--plant").unwrap_err());
        assert!(e.contains(needle), "{list}: {e}");
    }
    // The configuration's section takes the same keys, and a run's config.toml reads back.
    let c =
        Config::parse("[plant]\ngear1 = 0.8\nl1 = 1.01\nobstacle_dx = -0.002\nobstacle_dy = 0\n", None, "x")
            .unwrap();
    assert_eq!(c.plant, PlantScale { gear1: 0.8, l1: 1.01, obstacle_dx: -0.002, ..PlantScale::NOMINAL });
    let toml = c.to_toml();
    assert!(
        toml.contains("gear1 = 0.8") && !toml.contains("gear2") && !toml.contains("obstacle_dy"),
        "{toml}"
    );
    assert_eq!(Config::parse(&toml, None, "x").unwrap(), c);
    // A nominal configuration writes none of them (its config.toml is what it always was).
    let n = Config::profile(Profile::Embedded).to_toml();
    for k in &PlantScale::KEYS[5..] {
        assert!(!n.contains(&format!("{k} =")), "{k}: {n}");
    }
    let e = err("[plant]\ngear3 = 1.1");
    assert!(e.contains("unknown key `plant.gear3` (known here: "), "{e}");
    assert!(e.contains("gear1, gear2") && e.contains("obstacle_dy"), "{e}");
}

#[test]
fn per_joint_and_link_1_factors_scale_the_arm() {
    let n = crate::sim::ArmParams::reacher_v5();
    let on = |list: &str| PlantScale::parse(list, "x").unwrap().apply(&n);
    // On top of the both-joint key, joint j only.
    let p = on("gear=0.8,gear1=0.5,damping=2,damping2=1.5,armature=1.2,armature1=1.25");
    assert_eq!(
        (p.gear, p.joint_gear, p.joint_gears()),
        (n.gear * 0.8, [0.5, 1.0], [n.gear * 0.8 * 0.5, n.gear * 0.8])
    );
    assert_eq!(p.damping, [n.damping[0] * 2.0, n.damping[1] * 2.0 * 1.5]);
    assert_eq!(p.armature, [n.armature[0] * 1.2 * 1.25, n.armature[1] * 1.2]);
    assert_eq!((p.m1, p.i1, p.l1, p.l2), (n.m1, n.i1, n.l1, n.l2));
    // Link 1 stretched as l2 stretches link 2: length, centre of mass, inertia by the square.
    let p = on("l1=1.01,mass=1.2");
    assert_eq!((p.l1, p.lc1), (n.l1 * 1.01, n.lc1 * 1.01));
    assert!((p.i1 - n.i1 * 1.2 * 1.01 * 1.01).abs() < 1e-18);
    assert_eq!((p.l2, p.lc2, p.m1), (n.l2, n.lc2, n.m1 * 1.2));
    p.validate().unwrap();
    // radius and the offsets are the ground truth's, not the arm's.
    assert_eq!(on("radius=1.1,obstacle_dx=0.01,obstacle_dy=-0.01"), n);
    let w = PlantScale::parse("radius=1.1,obstacle_dx=0.01,obstacle_dy=-0.01", "x").unwrap().real_world();
    assert_eq!((w.radius_factor, w.obstacle_offset), (1.1, [0.01, -0.01]));
    assert_eq!(PlantScale::NOMINAL.real_world(), crate::task::RealWorld::STATED);
}

#[test]
fn a_per_joint_armature_changes_only_that_joints_inertia() {
    let n = crate::sim::Arm::default();
    let scaled = |list: &str| {
        crate::sim::Arm::new(
            PlantScale::parse(list, "x").unwrap().apply(&crate::sim::ArmParams::reacher_v5()),
        )
    };
    let (one, two) = (scaled("armature1=1.2"), scaled("armature2=1.2"));
    assert_eq!(one.inertia_constants(), n.inertia_constants());
    assert_eq!(two.inertia_constants(), n.inertia_constants());
    for q2 in [-2.5, -1.0, 0.0, 0.4, 3.0] {
        let (m11, m12, m22) = n.mass_matrix(q2);
        // Joint 1's armature 1.0 → 1.2: M11 alone grows by 0.2 kg m².
        let (a11, a12, a22) = one.mass_matrix(q2);
        assert!((a11 - m11 - 0.2).abs() < 1e-12, "{q2}: {a11} vs {m11}");
        assert_eq!((a12, a22), (m12, m22));
        // Joint 2's: M22 alone.
        let (b11, b12, b22) = two.mass_matrix(q2);
        assert!((b22 - m22 - 0.2).abs() < 1e-12, "{q2}: {b22} vs {m22}");
        assert_eq!((b11, b12), (m11, m12));
    }
}

#[test]
fn a_per_joint_gear_drives_only_that_joint_and_the_nominal_arm_is_unchanged() {
    let n = crate::sim::Arm::default();
    let arm = crate::sim::Arm::new(
        PlantScale::parse("gear2=0.5", "x").unwrap().apply(&crate::sim::ArmParams::reacher_v5()),
    );
    assert_eq!(n.torque([1.0, -0.5]), [200.0, -100.0]);
    assert_eq!(arm.torque([1.0, -0.5]), [200.0, -50.0]);
    assert_eq!(arm.torque([2.0, -2.0]), [200.0, -100.0], "clamped first");
    // Every factor at 1 is Reacher-v5 bit for bit, and so is its motion.
    let p = PlantScale::NOMINAL.apply(&crate::sim::ArmParams::reacher_v5());
    assert_eq!(p, crate::sim::ArmParams::reacher_v5());
    let (a, b) = (crate::sim::Arm::new(p), crate::sim::Arm::default());
    let (mut x, mut y) =
        (crate::sim::ArmState::new(0.3, -1.2, 4.0, -7.0), crate::sim::ArmState::new(0.3, -1.2, 4.0, -7.0));
    let mut rng = crate::rng::seeded(4);
    for _ in 0..200 {
        let u = [crate::rng::uniform(&mut rng, -1.0, 1.0), crate::rng::uniform(&mut rng, -1.0, 1.0)];
        a.step(&mut x, u);
        b.step(&mut y, u);
        assert_eq!(x.to_array().map(f64::to_bits), y.to_array().map(f64::to_bits));
    }
}
