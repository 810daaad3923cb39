//! Alg. 1 on the constrained swing-up (`pipeline --system cart-pole-swingup-rail`): every action
//! the cart gets, random or planned, passes the rail shield, the planner keeps its plans in the
//! rail's set, and the simulated cart is counted against the rail at every env step.
#![cfg(feature = "mujoco")]

use hcmpc_train::mbrl::alg1::{EPISODE_COLUMNS, VIOLATION_COLUMNS};
use hcmpc_train::mbrl::{Options, Profile, ProfileName, SystemName, spec};
use std::path::PathBuf;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("hcmpc-train-rail-alg1-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Small, but long enough episodes for the cart to reach the rail's ends: 10 s random
/// rollouts, 5 s MPC episodes.
fn profile() -> Profile {
    Profile {
        rand_rollouts: 4,
        rand_steps: 1000,
        candidates: 64,
        horizon: 20,
        mpc_steps: 500,
        random_episodes: 2,
        ..Profile::of(SystemName::CartPoleSwingupRail, ProfileName::Smoke)
    }
}

fn options(system: SystemName, dir: PathBuf) -> Options {
    Options {
        system,
        profile_name: ProfileName::Smoke,
        profile: profile(),
        seed: 3,
        dir,
        verbose: false,
        stop_after: None,
    }
}

#[test]
fn every_stage_of_alg1_keeps_the_cart_on_its_rail() {
    let dir = scratch("rail");
    let out = hcmpc_train::mbrl::run(&options(SystemName::CartPoleSwingupRail, dir.clone())).unwrap();
    let csv = std::fs::read_to_string(dir.join("metrics/violations.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(VIOLATION_COLUMNS.join(",").as_str()));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    // D_RAND, then each iteration's MPC and π_RAND episodes.
    assert_eq!(rows.len(), 1 + 2 * profile().iterations);
    let (mut steps, mut brakes) = (0usize, 0usize);
    for r in &rows {
        let n = |c: &str| r[VIOLATION_COLUMNS.iter().position(|x| *x == c).unwrap()];
        assert_eq!(n("violations"), "0", "{r:?}");
        assert_eq!(n("uncertified"), "0", "{r:?}");
        let worst: f64 = n("worst_excess_m").parse().unwrap();
        assert!(worst <= 0.0, "{r:?}");
        steps += n("steps").parse::<usize>().unwrap();
        brakes += n("brakes").parse::<usize>().unwrap();
    }
    assert!(steps >= 4000 + 2 * 500, "{steps}");
    // The shield had work: random actions drive the cart to the rail's ends.
    assert!(brakes > 0, "the shield never braked");
    assert_eq!(rows[0][0], "d_rand");
    assert!(rows[0][6].parse::<usize>().unwrap() > 0, "D_RAND was never braked: {:?}", rows[0]);
    // The episodes' own columns agree.
    let col = |c: &str| EPISODE_COLUMNS.iter().position(|x| *x == c).unwrap();
    assert!(
        out.episodes.iter().all(|e| e[col("rail_violations")] == 0.0 && e[col("rail_worst_excess")] <= 0.0)
    );
    let kept = spec::SWINGUP_RAIL - 0.02;
    assert!(out.episodes.iter().all(|e| e[col("max_abs_x")] <= kept), "{kept}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn without_the_rail_the_same_run_leaves_it() {
    // The same profile on the unconstrained swing-up: its episodes pass the constrained run's
    // rail, and it writes no violations file.
    let dir = scratch("free");
    let out = hcmpc_train::mbrl::run(&options(SystemName::CartPoleSwingup, dir.clone())).unwrap();
    let col = EPISODE_COLUMNS.iter().position(|x| *x == "max_abs_x").unwrap();
    let farthest = out.episodes.iter().map(|e| e[col]).fold(f64::NAN, f64::max);
    assert!(farthest > spec::SWINGUP_RAIL - 0.02, "{farthest}");
    assert!(!dir.join("metrics/violations.csv").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
