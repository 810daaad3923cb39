//! `hcmpc-train experiment` and `merge` on the tiny configuration: the files, the report's
//! claims table, trials that do not depend on how they were scheduled, and merge after
//! `--trial` runs.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const TINY: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/tiny.toml");

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("hcmpc-train-experiment-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hcmpc-train")).args(args).output().expect("runs")
}

fn experiment(out: &Path, extra: &[&str]) -> Output {
    let mut a = vec![
        "experiment",
        "vs-trpo",
        "--config",
        TINY,
        "--trials",
        "2",
        "--iterations",
        "2",
        "--trpo-iterations",
        "3",
        "--out",
        out.to_str().unwrap(),
        "-q",
    ];
    a.extend_from_slice(extra);
    run(&a)
}

/// A trial CSV without its wall-time column.
fn without_wall(p: &Path) -> String {
    let t = std::fs::read_to_string(p).unwrap();
    t.lines().map(|l| l.rsplit_once(',').unwrap().0.to_string()).collect::<Vec<_>>().join("\n")
}

#[test]
fn vs_trpo_writes_trials_summaries_plots_and_claims() {
    let out = scratch("all");
    let o = experiment(&out, &["--jobs", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let d = out.join("vs-trpo");
    for v in [
        "hcmpc_std0.2_delta0.003_kl0.01_it2",
        "trpo_cost20_std0.2_kl0.01_it3",
        "trpo_cost100_std0.2_kl0.01_it3",
    ] {
        for i in 0..2 {
            let p = d.join(format!("trials/{v}/trial_{i:02}.csv"));
            let t = std::fs::read_to_string(&p).unwrap_or_else(|_| panic!("missing {}", p.display()));
            assert!(t.starts_with("iter,samples,stage3_samples,avg_return"), "{t}");
            assert!(t.lines().next().unwrap().ends_with(",wall_s"));
            let want = if v.starts_with("trpo") { 3 } else { 2 };
            assert_eq!(t.lines().count(), 1 + want, "{}", p.display());
        }
        let s = std::fs::read_to_string(d.join(format!("summary/{v}.csv"))).unwrap();
        assert!(s.starts_with("iter_mean,iter_std,samples_mean"), "{s}");
    }
    assert!(d.join("plots/vs-trpo.png").exists());
    let report = std::fs::read_to_string(d.join("report.md")).unwrap();
    for needle in [
        "| HCMPC has zero actual violations during stage 3 (fig. 3.10) |",
        "| TRPO (cost 100) violates many times while it learns (fig. 3.10) |",
        "samples to reach TRPO-20's final return",
        "std relative to actions in [-1, 1]",
        "δ in metres",
        "Wall time of the last complete `experiment vs-trpo` invocation",
    ] {
        assert!(report.contains(needle), "report lacks {needle:?}:\n{report}");
    }
    // The stages 1-2 of each trial are shared run directories.
    assert!(out.join("base/seed_5/checkpoints/stage2_eval.ckpt").exists());
    assert!(out.join("base/seed_6/checkpoints/stage2_eval.ckpt").exists());

    // One trial alone, one job: the same numbers (wall times aside); then merge.
    let solo = scratch("solo");
    let o = experiment(&solo, &["--trial", "1", "--jobs", "1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!solo.join("vs-trpo/report.md").exists(), "a single trial does not merge");
    for v in [
        "hcmpc_std0.2_delta0.003_kl0.01_it2",
        "trpo_cost20_std0.2_kl0.01_it3",
        "trpo_cost100_std0.2_kl0.01_it3",
    ] {
        let rel = format!("vs-trpo/trials/{v}/trial_01.csv");
        assert_eq!(without_wall(&out.join(&rel)), without_wall(&solo.join(&rel)), "{rel}");
    }
    let o = run(&[
        "merge",
        "vs-trpo",
        "--config",
        TINY,
        "--trials",
        "2",
        "--iterations",
        "2",
        "--trpo-iterations",
        "3",
        "--out",
        solo.to_str().unwrap(),
        "-q",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = std::fs::read_to_string(solo.join("vs-trpo/report.md")).unwrap();
    assert!(r.contains("| HCMPC | 1 |"), "{r}");

    let o = run(&["experiment", "nope", "--out", solo.to_str().unwrap()]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("unknown experiment"));
}

#[test]
fn model_uncertainty_compares_delta_ensemble_and_per_step_layer() {
    let out = scratch("uncertainty");
    let o = run(&[
        "experiment",
        "model-uncertainty",
        "--config",
        TINY,
        "--trials",
        "1",
        "--iterations",
        "2",
        "--out",
        out.to_str().unwrap(),
        "-q",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let d = out.join("model-uncertainty");
    for v in [
        "hcmpc_std0.2_delta0.003_kl0.01_it2",
        "hcmpc_std0.2_delta0_kl0.01_it2",
        "hcmpc_std0.2_delta0_kl0.01_it2_ens3",
        "hcmpc_std0.2_delta0.003_kl0.01_it2_ens3",
        "hcmpc_std0.2_delta0.003_kl0.01_it2_p95step",
        "hcmpc_std0.2_delta0.003_kl0.01_it2_p99step",
    ] {
        let p = d.join(format!("trials/{v}/trial_00.csv"));
        let t = std::fs::read_to_string(&p).unwrap_or_else(|_| panic!("missing {}", p.display()));
        assert_eq!(t.lines().count(), 3, "{}", p.display());
    }
    // The ensemble changes what is executed: its trial differs from the single model's.
    let csv = |v: &str| without_wall(&d.join(format!("trials/{v}/trial_00.csv")));
    assert_ne!(csv("hcmpc_std0.2_delta0_kl0.01_it2"), csv("hcmpc_std0.2_delta0_kl0.01_it2_ens3"));
    let report = std::fs::read_to_string(d.join("report.md")).unwrap();
    for needle in [
        "| ensemble of 3, δ 0 | 1 |",
        "| one model, per-step δ (stage-1 p95) | 1 |",
        "An ensemble of 3 alone, without δ, removes the violations",
        "The ensemble's extra caution costs return",
    ] {
        assert!(report.contains(needle), "report lacks {needle:?}:\n{report}");
    }
}

#[test]
fn plant_mismatch_trains_on_the_nominal_arm_and_evaluates_every_arm() {
    let out = scratch("mismatch");
    let o = run(&[
        "experiment",
        "plant-mismatch",
        "--config",
        TINY,
        "--trials",
        "1",
        "--episodes",
        "1",
        "--out",
        out.to_str().unwrap(),
        "-q",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let d = out.join("plant-mismatch");
    let t = std::fs::read_to_string(d.join("trials/trial_00.csv")).unwrap();
    let rows: Vec<&str> = t.lines().collect();
    assert!(rows[0].starts_with("controller,plant,episodes,return_mean"), "{t}");
    // Three controllers (hcmpc, its unfiltered mean, safe-mpc) on nine arms.
    assert_eq!(rows.len(), 1 + 27, "{t}");
    for arm in ["nominal", "mass=0.8", "damping=1.2", "gear=0.8", "armature=1.2"] {
        assert!(rows.iter().any(|r| r.starts_with(&format!("hcmpc,{arm},1,"))), "{arm}: {t}");
        assert!(rows.iter().any(|r| r.starts_with(&format!("safe-mpc,{arm},1,"))), "{arm}: {t}");
    }
    // The trial's run trained all three stages, on the nominal arm.
    let base = out.join("base/seed_5");
    assert!(base.join("checkpoints/stage3_iter002.ckpt").exists());
    assert!(base.join("evaluation/plant-mismatch_gear0.8_hcmpc.csv").exists());
    let s = std::fs::read_to_string(d.join("summary/plant-mismatch.csv")).unwrap();
    assert_eq!(s.lines().count(), 1 + 18, "{s}");
    assert!(d.join("plots/plant-mismatch.png").exists());
    let report = std::fs::read_to_string(d.join("report.md")).unwrap();
    for needle in
        ["| hcmpc | armature=0.8 | 1 | 1 |", "| safe-mpc | nominal |", "zero actual violations on every arm"]
    {
        assert!(report.contains(needle), "report lacks {needle:?}:\n{report}");
    }
    // A trial on disk is not rerun; merge aggregates it again.
    let before = std::fs::read(d.join("trials/trial_00.csv")).unwrap();
    let o = run(&["merge", "plant-mismatch", "--config", TINY, "--out", out.to_str().unwrap(), "-q"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read(d.join("trials/trial_00.csv")).unwrap(), before);
    let _ = std::fs::remove_dir_all(&out);
}
