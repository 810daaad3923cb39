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
    assert_eq!(p, PlantScale { mass: 1.2, damping: 0.8, gear: 0.8, armature: 1.2, l2: 1.05 });
    assert_eq!(p.label(), "mass1.2_damping0.8_gear0.8_armature1.2_l21.05");
    assert_eq!(PlantScale::parse(&p.list(), "x").unwrap(), p);
    assert_eq!(PlantScale::parse("", "x").unwrap().label(), "nominal");
    assert_eq!(PlantScale::parse("gear=1.25", "x").unwrap().list(), "gear=1.25");
    for (list, needle) in [
        ("inertia=1.1", "--plant: unknown key `inertia` (known: mass, damping, gear, armature, l2)"),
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
    let p = PlantScale { mass: 1.2, damping: 0.8, gear: 0.8, armature: 1.25, l2: 1.05 }.apply(&n);
    assert_eq!((p.m1, p.m2, p.i1), (n.m1 * 1.2, n.m2 * 1.2, n.i1 * 1.2));
    assert!((p.i2 - n.i2 * 1.2 * 1.05 * 1.05).abs() < 1e-18);
    assert_eq!((p.damping, p.gear, p.armature), ([0.8, 0.8], n.gear * 0.8, [1.25, 1.25]));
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
