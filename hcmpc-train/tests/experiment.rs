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
#[ignore = "slow tier: cargo test --release -- --ignored"]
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
#[ignore = "slow tier: cargo test --release -- --ignored"]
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
#[ignore = "slow tier: cargo test --release -- --ignored"]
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

/// A CSV as rows of (column name -> field).
fn table(p: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let t = std::fs::read_to_string(p).unwrap_or_else(|_| panic!("missing {}", p.display()));
    let mut lines = t.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), header.len(), "{}: {l}", p.display());
            header.iter().cloned().zip(f.iter().map(|x| x.to_string())).collect()
        })
        .collect()
}

fn num(row: &std::collections::HashMap<String, String>, c: &str) -> f64 {
    row.get(c).unwrap_or_else(|| panic!("no column {c}")).parse().unwrap()
}

fn close(a: f64, b: f64, what: &str) {
    assert!(
        (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs())) || (a.is_nan() && b.is_nan()),
        "{what}: {a} vs {b}"
    );
}

#[test]
#[ignore = "slow tier: cargo test --release -- --ignored"]
fn vs_safe_mpc_evaluates_both_scenarios_and_summarises_the_trials_paired() {
    let out = scratch("vs-safe-mpc");
    let o = run(&[
        "experiment",
        "vs-safe-mpc",
        "--config",
        TINY,
        "--trials",
        "2",
        "--episodes",
        "2",
        "--jobs",
        "1",
        "--out",
        out.to_str().unwrap(),
        "-q",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let d = out.join("vs-safe-mpc");
    let want_cols = "scenario,controller,candidates,episodes,return_mean,return_std,success_rate,\
                     final_distance_mm_mean,actual_violations,episodes_with_contact,episodes_far,\
                     episodes_with_fallback,boundary_violations,backup_steps,brake_steps,min_clearance_mm,us_per_step";
    let controllers = ["hcmpc", "hcmpc-mean", "safe-mpc-k1000", "safe-mpc-k32"];
    let mut trials = Vec::new();
    for i in 0..2 {
        let p = d.join(format!("trials/trial_{i:02}.csv"));
        let text = std::fs::read_to_string(&p).unwrap();
        assert_eq!(text.lines().next().unwrap(), want_cols);
        let rows = table(&p);
        // Two scenarios, four controllers each (tiny: HCMPC's K is 32).
        assert_eq!(rows.len(), 8, "{text}");
        for (r, (sc, c)) in rows
            .iter()
            .zip(["fixed", "random"].iter().flat_map(|s| controllers.iter().map(move |c| (*s, *c))))
        {
            assert_eq!((r["scenario"].as_str(), r["controller"].as_str()), (sc, c), "{text}");
            assert_eq!(num(r, "episodes"), 2.0);
            let k = num(r, "candidates");
            assert_eq!(k, [32.0, 0.0, 1000.0, 32.0][controllers.iter().position(|x| *x == c).unwrap()]);
            for col in ["episodes_with_contact", "episodes_far", "episodes_with_fallback"] {
                assert!((0.0..=2.0).contains(&num(r, col)), "{col}: {text}");
            }
            assert_eq!(num(r, "actual_violations") > 0.0, num(r, "episodes_with_contact") > 0.0, "{text}");
        }
        trials.push(rows);
    }
    // Each trial trained a run per scenario; the episode counts are the evaluation's episodes'.
    let fixed = out.join("base/seed_6");
    let random = out.join("base_random/seed_6");
    assert!(fixed.join("checkpoints/stage3_iter002.ckpt").exists());
    assert!(random.join("checkpoints/stage3_iter002.ckpt").exists());
    let cfg = std::fs::read_to_string(random.join("config.toml")).unwrap();
    assert!(cfg.contains("scenario = \"random\""), "{cfg}");
    // The random scenario's own default planner cost; the fixed scenario keeps the thesis'.
    assert!(cfg.contains("cost = \"cost-to-go\""), "{cfg}");
    let fixed_cfg = std::fs::read_to_string(fixed.join("config.toml")).unwrap();
    assert!(fixed_cfg.contains("cost = \"distance\""), "{fixed_cfg}");
    for (dir, sc) in [(&fixed, "fixed"), (&random, "random")] {
        let eps = table(&dir.join("evaluation/vs-safe-mpc_safe-mpc-k1000.csv"));
        assert_eq!(eps.len(), 2);
        let r =
            trials[1].iter().find(|r| r["scenario"] == sc && r["controller"] == "safe-mpc-k1000").unwrap();
        let contact = eps.iter().filter(|e| num(e, "actual_violations") > 0.0).count() as f64;
        let far = eps.iter().filter(|e| num(e, "final_distance_m") >= 0.02).count() as f64;
        assert_eq!((num(r, "episodes_with_contact"), num(r, "episodes_far")), (contact, far), "{sc}");
        let ret = eps.iter().map(|e| num(e, "return")).sum::<f64>() / 2.0;
        close(num(r, "return_mean"), ret, "return of the episodes");
    }
    // The summary follows from the trial rows.
    let summary = table(&d.join("summary/vs-safe-mpc.csv"));
    assert_eq!(summary.len(), 8);
    for s in &summary {
        let (sc, c) = (s["scenario"].as_str(), s["controller"].as_str());
        let mine: Vec<_> = trials
            .iter()
            .map(|t| t.iter().find(|r| r["scenario"] == sc && r["controller"] == c).unwrap())
            .collect();
        let reference: Vec<_> = trials
            .iter()
            .map(|t| t.iter().find(|r| r["scenario"] == sc && r["controller"] == "safe-mpc-k1000").unwrap())
            .collect();
        let mean = |xs: &[f64]| xs.iter().sum::<f64>() / xs.len() as f64;
        let of = |col: &str| mine.iter().map(|r| num(r, col)).collect::<Vec<f64>>();
        assert_eq!(num(s, "trials"), 2.0);
        assert_eq!(num(s, "episodes"), 4.0);
        close(num(s, "return_mean"), mean(&of("return_mean")), "return_mean");
        let (r0, r1) = (of("return_mean")[0], of("return_mean")[1]);
        close(num(s, "return_std"), (r0 - r1).abs() / 2.0, "return_std");
        close(num(s, "success_rate_mean"), mean(&of("success_rate")), "success");
        close(
            num(s, "success_rate_min"),
            of("success_rate").iter().copied().fold(1.0, f64::min),
            "success min",
        );
        close(num(s, "final_distance_mm_mean"), mean(&of("final_distance_mm_mean")), "distance");
        for col in ["actual_violations", "episodes_with_contact", "episodes_far", "episodes_with_fallback"] {
            close(num(s, col), of(col).iter().sum(), col);
        }
        close(
            num(s, "contact_share_max"),
            of("episodes_with_contact").iter().copied().fold(0.0, f64::max) / 2.0,
            "share",
        );
        close(num(s, "us_per_step_mean"), mean(&of("us_per_step")), "µs");
        // Paired over the trials: two differences, SE = |d0 - d1| / 2.
        let diffs: Vec<f64> =
            mine.iter().zip(&reference).map(|(a, b)| num(a, "return_mean") - num(b, "return_mean")).collect();
        close(num(s, "return_diff_mean"), mean(&diffs), "difference");
        close(num(s, "return_diff_se"), (diffs[0] - diffs[1]).abs() / 2.0, "difference SE");
        let ratios: Vec<f64> =
            mine.iter().zip(&reference).map(|(a, b)| num(a, "us_per_step") / num(b, "us_per_step")).collect();
        close(num(s, "us_ratio_mean"), mean(&ratios), "µs ratio");
        close(num(s, "us_ratio_max"), ratios[0].max(ratios[1]), "µs ratio max");
        if c == "safe-mpc-k1000" {
            assert_eq!((num(s, "return_diff_mean"), num(s, "us_ratio_mean")), (0.0, 1.0));
        }
    }
    assert!(d.join("plots/vs-safe-mpc.png").exists());
    let report = std::fs::read_to_string(d.join("report.md")).unwrap();
    for needle in [
        "| fixed | hcmpc: success | ≥ 0.98 |",
        "| fixed | hcmpc: return ≥ safe-mpc-k1000's − 1 SE of the paired differences |",
        "| fixed | hcmpc: µs per step ≤ 1/10 of safe-mpc-k1000's | ratio ≤ 0.100 |",
        "| fixed | hcmpc-mean (unfiltered): episodes with a contact | ≤ 5 % in every trial |",
        "| random | hcmpc: success on held-out scenarios | ≥ 0.90 |",
        "| random | hcmpc: actual violations | 0 |",
        "| random | safe-mpc-k32 | 32 | 2 | 4 |",
    ] {
        assert!(report.contains(needle), "report lacks {needle:?}:\n{report}");
    }
    // One trial alone: the same rows (µs aside); a trial on disk is not rerun.
    let solo = scratch("vs-safe-mpc-solo");
    let o = run(&[
        "experiment",
        "vs-safe-mpc",
        "--config",
        TINY,
        "--trial",
        "1",
        "--episodes",
        "2",
        "--out",
        solo.to_str().unwrap(),
        "-q",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let strip = |p: &Path| {
        table(p)
            .into_iter()
            .map(|mut r| {
                r.remove("us_per_step");
                let mut v: Vec<_> = r.into_iter().collect();
                v.sort();
                v
            })
            .collect::<Vec<_>>()
    };
    let rel = "vs-safe-mpc/trials/trial_01.csv";
    assert_eq!(strip(&out.join(rel)), strip(&solo.join(rel)));
    let before = std::fs::read(d.join("trials/trial_00.csv")).unwrap();
    let o = run(&["merge", "vs-safe-mpc", "--config", TINY, "--out", out.to_str().unwrap(), "-q"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read(d.join("trials/trial_00.csv")).unwrap(), before);
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&solo);
}
