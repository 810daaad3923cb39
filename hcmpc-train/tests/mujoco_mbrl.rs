//! Alg. 1 on the MuJoCo systems (`hcmpc_train::mbrl`, feature `mujoco`; docs/systems.md): each
//! system's smoke profile end to end, resume and seed reproducibility bit for bit, learning on
//! InvertedPendulum, the MPC's cost against the env's reward, a refused state typed.
#![cfg(feature = "mujoco")]

use hcmpc_core::error::StepError;
use hcmpc_core::rng::{ControlRng, SeedableRng, uniform};
use hcmpc_core::system::StageCost;
use hcmpc_train::engine::systems::Env;
use hcmpc_train::mbrl::alg1::{self, COLUMNS, State, collect_random, initial_state};
use hcmpc_train::mbrl::{Options, Profile, ProfileName, RewardCost, Spec, SystemName, spec};
use hcmpc_train::run::Stopped;
use std::path::PathBuf;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("hcmpc-train-mbrl-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn options(system: SystemName, profile: Profile, seed: u64, dir: PathBuf) -> Options {
    Options { system, profile_name: ProfileName::Smoke, profile, seed, dir, verbose: false, stop_after: None }
}

fn read(dir: &std::path::Path, rel: &str) -> String {
    std::fs::read_to_string(dir.join(rel)).unwrap_or_else(|e| panic!("{}: {e}", dir.join(rel).display()))
}

#[test]
fn smoke_profile_of_every_system_runs_end_to_end() {
    for system in [SystemName::CartPole, SystemName::HalfCheetah, SystemName::CartPoleSwingup] {
        let dir = scratch(&format!("smoke-{}", system.name()));
        let p = Profile::of(system, ProfileName::Smoke);
        let out = hcmpc_train::mbrl::run(&options(system, p.clone(), 1, dir.clone())).unwrap();
        assert_eq!(out.rows.len(), p.iterations, "{}", system.name());
        let csv = read(&dir, "metrics/alg1.csv");
        assert_eq!(csv.lines().next(), Some(COLUMNS.join(",").as_str()));
        assert_eq!(csv.lines().count(), 1 + p.iterations);
        for r in &out.rows {
            let v = |c: &str| r[COLUMNS.iter().position(|x| *x == c).unwrap()];
            assert!(v("train_loss").is_finite() && v("val_loss").is_finite(), "{}: {r:?}", system.name());
            assert!(v("samples") > v("samples_fit") && v("mpc_steps_mean") >= 1.0, "{r:?}");
            assert_eq!(v("mpc_max_abs_x_max").is_finite(), system != SystemName::HalfCheetah, "{r:?}");
        }
        // The samples grow by the aggregated MPC episodes.
        assert_eq!(out.rows[1][1], out.rows[0][2]);
        assert_eq!(out.episodes.len(), p.iterations * (p.mpc_episodes + p.random_episodes));
        assert!(dir.join("plots/alg1_return.png").metadata().unwrap().len() > 1000);
        assert!(read(&dir, "report.md").contains(&format!("# Alg. 1 on {}", system.name())));
        assert!(dir.join(format!("checkpoints/{}002.ckpt", alg1::CKPT_PREFIX)).exists());
        // A finished run re-opened does nothing more and gives the same rows.
        let again = hcmpc_train::mbrl::run(&options(system, p.clone(), 1, dir.clone())).unwrap();
        assert_eq!(format!("{:?}", again.rows), format!("{:?}", out.rows), "NaN included");
        // Another profile on the same directory is refused, naming the difference.
        let other = Profile { horizon: p.horizon + 1, ..p };
        let e = hcmpc_train::mbrl::run(&options(system, other, 1, dir.clone())).unwrap_err();
        assert!(format!("{e:#}").contains("horizon"), "{e:#}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn resume_equals_an_uninterrupted_run_and_the_seed_fixes_every_csv() {
    let system = SystemName::CartPole;
    let p = Profile::of(system, ProfileName::Smoke);
    let files = ["metrics/alg1.csv", "metrics/alg1_episodes.csv", "metrics/alg1_epochs.csv"];
    let whole = scratch("whole");
    hcmpc_train::mbrl::run(&options(system, p.clone(), 5, whole.clone())).unwrap();
    // Killed after the first checkpoint, then resumed.
    let cut = scratch("cut");
    let mut o = options(system, p.clone(), 5, cut.clone());
    o.stop_after = Some(1);
    let e = hcmpc_train::mbrl::run(&o).unwrap_err();
    assert!(e.is::<Stopped>(), "{e:#}");
    assert_eq!(read(&cut, "metrics/alg1.csv").lines().count(), 2);
    o.stop_after = None;
    hcmpc_train::mbrl::run(&o).unwrap();
    // The same seed again, on one thread.
    let one = scratch("one-thread");
    hcmpc_train::mbrl::run(&options(system, Profile { threads: 1, ..p.clone() }, 5, one.clone())).unwrap();
    for f in files {
        let w = read(&whole, f);
        assert_eq!(w, read(&cut, f), "{f}: resumed");
        assert_eq!(w, read(&one, f), "{f}: one thread");
    }
    // Another seed, other numbers.
    let other = scratch("other-seed");
    hcmpc_train::mbrl::run(&options(system, p, 6, other.clone())).unwrap();
    assert_ne!(read(&whole, files[0]), read(&other, files[0]));
    for d in [whole, cut, one, other] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn mpc_balances_the_inverted_pendulum_far_longer_than_random_actions() {
    // Measured (seed 0): MPC 36, 58, 98, 128 mean alive steps over iterations 1-4, π_RAND 3 to
    // 6; about 4 s.
    let p = Profile {
        iterations: 4,
        mpc_steps: 300,
        random_episodes: 4,
        ..Profile::of(SystemName::CartPole, ProfileName::Default)
    };
    let dir = scratch("learn");
    let out = hcmpc_train::mbrl::run(&options(SystemName::CartPole, p, 0, dir.clone())).unwrap();
    let col = |c: &str| COLUMNS.iter().position(|x| *x == c).unwrap();
    let mean = |rows: &[Vec<f64>], c: &str| rows.iter().map(|r| r[col(c)]).sum::<f64>() / rows.len() as f64;
    let (mpc, random) = (mean(&out.rows[2..], "mpc_steps_mean"), mean(&out.rows, "random_steps_mean"));
    // InvertedPendulum's return is its alive steps (the terminating one scores 0).
    for r in &out.rows {
        let (ret, steps) = (r[col("mpc_return_mean")], r[col("mpc_steps_mean")]);
        assert!(ret >= steps - 1.0 && ret <= steps, "{r:?}");
    }
    assert!(mpc >= 8.0 * random && mpc >= 50.0, "MPC {mpc} alive steps (iterations 3-4), π_RAND {random}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Random-action transitions of a system's env, fed as (s, a, s') into the stage cost: equal to
/// the env's reward within `1e-6 · max(|r|, 1)` plus `slack(s, s')`, the f32 rounding of the
/// model's state.
fn cost_matches_reward<const S: usize, const A: usize, const F: usize>(
    spec: &Spec<S, A, F>,
    slack: impl Fn(&[f32; S], &[f32; S]) -> f64,
) {
    let mut env = Env::new(spec.system.clone()).unwrap();
    let cost = RewardCost::new(&spec.system, env.dt());
    let (low, high) = spec.bounds();
    let mut rng = ControlRng::seed_from_u64(3);
    let mut checked = 0;
    for ep in 0..3 {
        env.reset(ep).unwrap();
        loop {
            let s = spec.state(env.qpos(), env.qvel());
            let a: [f32; A] = core::array::from_fn(|i| uniform(&mut rng, low[i], high[i]));
            let step = env.step(&a.map(|x| x as f64)).unwrap();
            let next = spec.state(env.qpos(), env.qvel());
            let c = cost.stage(&s, &a, &next) as f64;
            let tol = 1e-6 * step.reward.abs().max(1.0) + slack(&s, &next);
            assert!(
                (c + step.reward).abs() <= tol,
                "{}: cost {c} vs reward {}",
                spec.system.name,
                step.reward
            );
            assert_eq!(StageCost::<S, A>::terminal(&cost, &next), step.terminated);
            checked += 1;
            if step.terminated || step.truncated || env.steps() >= 200 {
                break;
            }
        }
    }
    assert!(checked >= 10, "{}: {checked} transitions", spec.system.name);
}

#[test]
fn the_cost_is_minus_the_env_reward_on_true_transitions() {
    cost_matches_reward(&spec::pendulum().unwrap(), |_, _| 0.0);
    cost_matches_reward(&spec::swingup().unwrap(), |_, _| 0.0);
    // The cheetah's forward speed is (x' − x) / dt: the f32 state's x is off by up to half an
    // ulp at either end, 50 ms apart.
    let half_ulp = |x: f32| 0.5 * ((x.abs().next_up() - x.abs()) as f64);
    cost_matches_reward(&spec::cheetah().unwrap(), |s, n| (half_ulp(s[0]) + half_ulp(n[0])) / 0.05);
}

#[test]
fn a_non_finite_state_is_a_typed_error() {
    let sp = spec::pendulum().unwrap();
    let p = Profile::of(SystemName::CartPole, ProfileName::Smoke);
    let d = collect_random(&sp, &p, 0).unwrap();
    let st: State<4, 1, 6> = initial_state(&sp, &p, 0, &d).unwrap();
    let model = st.model::<16, 16>(&sp).unwrap();
    let planner = alg1::planner(&sp, &p).unwrap();
    let cost = RewardCost::new(&sp.system, 0.04);
    let mut rng = ControlRng::seed_from_u64(0);
    let ok = alg1::mpc_action(&planner, &*model, &cost, &[0.0; 4], &mut rng).unwrap();
    assert!(ok.0[0].abs() <= 3.0);
    for bad in [f32::NAN, f32::INFINITY] {
        let r = alg1::mpc_action(&planner, &*model, &cost, &[0.0, bad, 0.0, 0.0], &mut rng);
        assert_eq!(r, Err(StepError::NonFiniteState));
    }
    // Hidden sizes off the menu are refused by name, before anything runs.
    let dir = scratch("menu");
    let e = hcmpc_train::mbrl::run(&options(
        SystemName::CartPole,
        Profile { hidden: [20, 20], ..p },
        0,
        dir.clone(),
    ))
    .unwrap_err();
    assert!(format!("{e:#}").contains("[20, 20]"), "{e:#}");
    assert!(!dir.exists());
}

#[test]
fn the_command_line_runs_a_system_into_its_run_directory() {
    let runs = scratch("cli");
    let cmd = |extra: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_hcmpc-train"))
            .args(["pipeline", "--system", "cart-pole", "-q", "--runs-dir"])
            .arg(&runs)
            .args(extra)
            .output()
            .unwrap()
    };
    // Killed after the first checkpoint (exit 3), then resumed to the end.
    let out = cmd(&["--profile", "smoke", "--seed", "4", "--stop-after", "1"]);
    assert_eq!(out.status.code(), Some(3), "{}", String::from_utf8_lossy(&out.stderr));
    let out = cmd(&["--profile", "smoke", "--seed", "4"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let dir = runs.join("cart-pole-smoke-s4");
    assert_eq!(read(&dir, "metrics/alg1.csv").lines().count(), 3);
    assert!(read(&dir, "alg1.toml").starts_with("system = \"cart-pole\"\nprofile = \"smoke\"\nseed = 4\n"));
    // An arm profile, or an arm option, with `--system`: refused by name.
    let out = cmd(&["--profile", "thesis"]);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("arm profile"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = cmd(&["--scenario", "random"]);
    assert!(!out.status.success());
    let _ = std::fs::remove_dir_all(&runs);
}
