//! Alg. 1 on the constrained swing-up (`pipeline --system cart-pole-swingup-rail`): every action
//! the cart gets, random or planned, passes the rail shield, the planner keeps its plans in the
//! rail's set, and the simulated cart is counted against the rail at every env step.
#![cfg(feature = "mujoco")]

use hcmpc_train::mbrl::alg1::{EPISODE_COLUMNS, VIOLATION_COLUMNS};
use hcmpc_train::mbrl::hybrid::{EVAL_COLUMNS, STAGE3_COLUMNS};
use hcmpc_train::mbrl::{HybridProfile, Options, Profile, ProfileName, SystemName, spec};
use std::path::PathBuf;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("hcmpc-train-rail-alg1-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Small, but long enough episodes for the cart to reach the rail's ends: 10 s random
/// rollouts, 5 s MPC episodes; stages 2-3 with 3 s episodes and a wide Σ.
fn profile() -> Profile {
    let smoke = Profile::of(SystemName::CartPoleSwingupRail, ProfileName::Smoke);
    let hybrid = smoke.hybrid.clone().map(|h| HybridProfile {
        steps: 300,
        std: 0.8,
        eval_episodes: 2,
        eval_mpc_episodes: 1,
        ..h
    });
    Profile {
        rand_rollouts: 4,
        rand_steps: 1000,
        candidates: 64,
        horizon: 20,
        mpc_steps: 500,
        random_episodes: 2,
        hybrid,
        ..smoke
    }
}

/// `violations.csv`'s rows after its header (which it checks).
fn violation_rows(dir: &std::path::Path) -> Vec<Vec<String>> {
    let csv = std::fs::read_to_string(dir.join("metrics/violations.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(VIOLATION_COLUMNS.join(",").as_str()));
    lines.map(|l| l.split(',').map(String::from).collect()).collect()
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
    let rows = violation_rows(&dir);
    // D_RAND, each iteration's MPC and π_RAND episodes, then stage 2's expert, DAgger learner
    // and policy episodes, each stage-3 iteration, and the three controllers' evaluation.
    let h = profile().hybrid.unwrap();
    assert_eq!(rows.len(), 1 + 2 * profile().iterations + 3 + h.iterations + 3);
    let phases: Vec<&str> = rows.iter().map(|r| r[0].as_str()).collect();
    for p in [
        "stage2_expert",
        "stage2_dagger",
        "stage2_policy",
        "stage3_hcmpc",
        "eval_mpc",
        "eval_imitation",
        "eval_hcmpc",
    ] {
        assert!(phases.contains(&p), "{p} missing: {phases:?}");
    }
    let (mut steps, mut brakes) = (0usize, 0usize);
    for r in &rows {
        let n = |c: &str| r[VIOLATION_COLUMNS.iter().position(|x| *x == c).unwrap()].as_str();
        assert_eq!(n("violations"), "0", "{r:?}");
        assert_eq!(n("uncertified"), "0", "{r:?}");
        let worst: f64 = n("worst_excess_m").parse().unwrap();
        assert!(worst <= 0.0, "{r:?}");
        steps += n("steps").parse::<usize>().unwrap();
        brakes += n("brakes").parse::<usize>().unwrap();
    }
    assert!(steps >= 4000 + 2 * 500 + 3 * 2 * 300, "{steps}");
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

/// Stages 2-3 resume where they were killed and give the same files, whatever the thread
/// count; the evaluation has every controller on every held-out episode.
#[test]
fn stages_two_and_three_resume_and_do_not_depend_on_the_threads() {
    let a = scratch("threads2");
    hcmpc_train::mbrl::run(&options(SystemName::CartPoleSwingupRail, a.clone())).unwrap();
    let read = |d: &std::path::Path, f: &str| std::fs::read_to_string(d.join("metrics").join(f)).unwrap();
    let files = ["stage2.csv", "stage3.csv", "evaluation.csv", "violations.csv"];
    let want: Vec<String> = files.iter().map(|f| read(&a, f)).collect();
    let h = profile().hybrid.unwrap();
    let eval: Vec<&str> = want[2].lines().collect();
    assert_eq!(eval[0], EVAL_COLUMNS.join(","));
    assert_eq!(eval.len(), 1 + h.eval_mpc_episodes + 2 * h.eval_episodes);
    // The expert on the first held-out episodes, each policy on all of them.
    let controllers: Vec<&str> = eval[1..].iter().map(|l| &l[..l.find(',').unwrap()]).collect();
    assert_eq!(controllers, ["0", "1", "1", "2", "2"]);
    assert_eq!(want[1].lines().next(), Some(STAGE3_COLUMNS.join(",").as_str()));
    assert_eq!(want[1].lines().count(), 1 + h.iterations);
    // Killed after stage 3's first iteration: its last checkpoint and every output of the
    // stages gone.
    let last = a.join(format!("checkpoints/hybrid_iter{:03}.ckpt", h.iterations));
    std::fs::remove_file(&last).unwrap();
    for f in &files[..3] {
        std::fs::remove_file(a.join("metrics").join(f)).unwrap();
    }
    hcmpc_train::mbrl::run(&options(SystemName::CartPoleSwingupRail, a.clone())).unwrap();
    for (f, w) in files.iter().zip(&want) {
        assert_eq!(&read(&a, f), w, "{f} after the resume");
    }
    // One thread.
    let b = scratch("threads1");
    let mut o = options(SystemName::CartPoleSwingupRail, b.clone());
    o.profile.threads = 1;
    hcmpc_train::mbrl::run(&o).unwrap();
    for (f, w) in files.iter().zip(&want) {
        assert_eq!(&read(&b, f), w, "{f} on one thread");
    }
    // Other stage 2-3 settings on the same directory are refused, naming the first change.
    if let Some(h) = o.profile.hybrid.as_mut() {
        h.std = 0.5;
    }
    let err = hcmpc_train::mbrl::run(&o).unwrap_err().to_string();
    assert!(err.contains("hybrid.toml") && err.contains("std = 0.5"), "{err}");
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}
