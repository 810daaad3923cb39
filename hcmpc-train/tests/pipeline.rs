//! The training pipeline end to end on a tiny configuration: outputs, determinism, resume
//! after a simulated kill, the exported controller against the trainer's, and bad input.

use hcmpc_core::arm::ArmState;
use hcmpc_core::blob::BlobView;
use hcmpc_core::controller::Controller;
use hcmpc_core::planner::{RandomShooting, RandomShootingConfig, ReacherCost, Rollouts};
use hcmpc_core::policy::{ActionBounds, Task};
use hcmpc_core::rng::{ControlRng, SeedableRng, uniform};
use hcmpc_train::config::Config;
use hcmpc_train::deploy::export;
use hcmpc_train::learn::nn::boxed_zeroed;
use hcmpc_train::pipeline::{stage1, stage2};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const TINY: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/tiny.toml");
type Tiny = Controller<13, 16, 16, 16, 16>;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("hcmpc-train-pipeline-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hcmpc-train")).args(args).output().expect("runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn pipeline(runs: &Path, name: &str, extra: &[&str]) -> Output {
    let mut a =
        vec!["pipeline", "--config", TINY, "--runs-dir", runs.to_str().unwrap(), "--name", name, "-q"];
    a.extend_from_slice(extra);
    run(&a)
}

/// Every file of a run (relative path -> bytes), wall times excluded.
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    fn walk(root: &Path, d: &Path, out: &mut BTreeMap<String, Vec<u8>>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                let rel = p.strip_prefix(root).unwrap().to_string_lossy().into_owned();
                if rel != "timing.csv" {
                    out.insert(rel, std::fs::read(&p).unwrap());
                }
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

fn assert_same(a: &BTreeMap<String, Vec<u8>>, b: &BTreeMap<String, Vec<u8>>, what: &str) {
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>(), "{what}: file lists differ");
    for (k, v) in a {
        assert!(v == &b[k], "{what}: {k} differs");
    }
}

#[test]
fn tiny_pipeline_runs_end_to_end_deterministically_and_resumes_after_a_kill() {
    let runs = scratch("e2e");
    let o = pipeline(&runs, "a", &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let a = files(&runs.join("a"));
    for f in [
        "config.toml",
        "datasets/d_rand.bin",
        "datasets/d_rl.bin",
        "datasets/d_star.bin",
        "checkpoints/stage1_iter003.ckpt",
        "checkpoints/stage2_round001.ckpt",
        "checkpoints/stage2_eval.ckpt",
        "checkpoints/stage3_iter002.ckpt",
        "metrics/stage3.csv",
        "plots/stage3.png",
        "export/hcmpc.blob",
        "export/hcmpc.rs",
        "export/hcmpc_i16.blob",
        "metrics/stage1.csv",
        "metrics/stage1_epochs.csv",
        "metrics/model_error.csv",
        "metrics/model_error_mpc.csv",
        "metrics/one_step_error.json",
        "metrics/stage2.csv",
        "metrics/returns.csv",
        "metrics/violations.csv",
        "plots/losses.png",
        "plots/model_error.png",
        "plots/open_loop.png",
        "plots/returns.png",
        "export/controller.blob",
        "export/controller.rs",
        "report.md",
    ] {
        assert!(a.contains_key(f), "missing {f}: {:?}", a.keys());
    }
    let report = String::from_utf8(a["report.md"].clone()).unwrap();
    assert!(
        report.contains("![open loop](plots/open_loop.png)")
            && report.contains("| imitation μ_φ, filtered |")
    );
    // The safety table is the report's first, with its one-line verdict.
    let first = report.find("\n| ").unwrap();
    assert!(report[..first].contains("## Safety in every stage"), "{report}");
    assert!(report.contains("**Safe in every stage: "), "{report}");
    let v = String::from_utf8(a["metrics/violations.csv"].clone()).unwrap();
    let phases: Vec<String> =
        v.lines().skip(1).map(|l| l.split(',').take(2).collect::<Vec<_>>().join("/")).collect();
    assert_eq!(
        phases,
        [
            "stage1/d_rand",
            "stage1/stage1_mpc",
            "stage1/stage1_random",
            "stage2/stage2_expert",
            "stage2/stage2_dagger",
            "stage2/stage2_policy",
            "stage2/stage2_eval",
            "stage3/stage3"
        ],
        "{v}"
    );
    assert!(v.starts_with("stage,phase,episodes,steps,actual_violations,boundary_violations,backup_steps,brake_steps,min_clearance_m\n"));
    // Every row counts whole episodes of the tiny profile: D_RAND 10 x 20 steps, ...
    let d_rand: Vec<&str> = v.lines().nth(1).unwrap().split(',').collect();
    assert_eq!((d_rand[2], d_rand[3]), ("10", "200"), "{v}");
    assert!(report.contains("## Stage 3: HCMPC (Alg. 2)"), "{report}");
    let s3 = String::from_utf8(a["metrics/stage3.csv"].clone()).unwrap();
    assert_eq!(s3.lines().count(), 3, "{s3}");
    // Every iteration's deployed evaluation joined in (`stage3.select_every` = 1).
    let header: Vec<&str> = s3.lines().next().unwrap().split(',').collect();
    let at = header.iter().position(|c| *c == "deployed_return").expect("deployed columns");
    assert_eq!(
        &header[at..],
        ["deployed_return", "deployed_goal_rate", "deployed_violations", "deployed_mean_alone_contacts"]
    );
    for row in s3.lines().skip(1) {
        let f: Vec<f64> = row.split(',').map(|v| v.parse().unwrap()).collect();
        assert!(f[at].is_finite() && f[at] < 0.0 && (0.0..=1.0).contains(&f[at + 1]), "{row}");
    }
    let s1 = String::from_utf8(a["metrics/stage1.csv"].clone()).unwrap();
    assert_eq!(s1.lines().count(), 4, "{s1}");
    // ε of the final model, in its file and one line of the report.
    let eps = String::from_utf8(a["metrics/one_step_error.json"].clone()).unwrap();
    assert!(
        eps.starts_with("{\"model\": ") && eps.contains("\"iter\": 3, \"held_out\": {\"transitions\": "),
        "{eps}"
    );
    // (A source without a transition, here the validation episodes of D_RL, has null figures.)
    let all = eps.split("\"by_source\"").next().unwrap();
    assert!(eps.contains("\"final_mpc_episodes\": {\"transitions\": 40,") && !all.contains("null"), "{eps}");
    assert!(
        report.contains("One-step error ε of the final model") && report.contains("|Δq| max "),
        "{report}"
    );
    let errs = String::from_utf8(a["metrics/model_error.csv"].clone()).unwrap();
    assert_eq!(errs.lines().count(), 1 + 3 * 5, "{errs}");
    assert!(runs.join("a/timing.csv").exists());

    // Same configuration and seed: the same bytes.
    let o = pipeline(&runs, "b", &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_same(&a, &files(&runs.join("b")), "second run");

    // Killed after k checkpoints (stage 1, stage 2, evaluation), then the same command again.
    for k in ["1", "4", "6", "7"] {
        let name = format!("kill{k}");
        let o = pipeline(&runs, &name, &["--stop-after", k]);
        assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
        assert!(!runs.join(&name).join("report.md").exists());
        let o = pipeline(&runs, &name, &[]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert_same(&a, &files(&runs.join(&name)), &format!("resumed after {k} checkpoints"));
    }

    // A real SIGKILL wherever it lands (mid-training, mid-write): the rerun still ends with
    // the same bytes.
    for (i, ms) in [5u64, 20, 45, 80].into_iter().enumerate() {
        let name = format!("sigkill{i}");
        let mut child = Command::new(env!("CARGO_BIN_EXE_hcmpc-train"))
            .args(["pipeline", "--config", TINY, "--runs-dir", runs.to_str().unwrap(), "--name", &name, "-q"])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("spawns");
        std::thread::sleep(std::time::Duration::from_millis(ms));
        let _ = child.kill();
        let _ = child.wait();
        let o = pipeline(&runs, &name, &[]);
        assert!(o.status.success(), "after SIGKILL at {ms} ms: {}", stderr(&o));
        assert_same(&a, &files(&runs.join(&name)), &format!("resumed after SIGKILL at {ms} ms"));
    }

    // Running a finished run again changes nothing.
    let o = pipeline(&runs, "a", &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_same(&a, &files(&runs.join("a")), "rerun of a finished run");

    // Aggregation: iteration k trains on D_RAND ∪ D_RL of iterations < k.
    let cfg = Config::load(&runs.join("a/config.toml"), None).unwrap();
    let st = stage1::State::decode(&a["checkpoints/stage1_iter003.ckpt"]).unwrap();
    assert_eq!(st.d_rl.len(), 3 * cfg.stage1.episodes_per_iter);
    let d_rand = hcmpc_train::learn::data::decode_trajs(&a["datasets/d_rand.bin"]).unwrap();
    let train_steps =
        |t: &[hcmpc_train::learn::data::Traj]| t.iter().filter(|t| !t.val).map(|t| t.len()).sum::<usize>();
    for (k, row) in st.rows.iter().enumerate() {
        let expect = train_steps(&d_rand) + train_steps(&st.d_rl[..k * cfg.stage1.episodes_per_iter]);
        assert_eq!(row[1] as usize, expect, "iteration {}", k + 1);
    }
    assert_eq!(hcmpc_train::learn::data::decode_trajs(&a["datasets/d_rl.bin"]).unwrap(), st.d_rl);

    // The exported blob, loaded through the firmware's checked path, decides like the trainer.
    let view = BlobView::new_checked(&a["export/controller.blob"]).expect("blob");
    let mut loaded = boxed_zeroed::<Tiny>();
    *loaded = Tiny::ZERO;
    view.load_into(&mut loaded).expect("loads");
    let model = st.model::<16, 16>().unwrap();
    let s2 = stage2::State::decode(&a["checkpoints/stage2_round001.ckpt"]).unwrap();
    let policy = s2.policy::<16, 16>().unwrap();
    let trainer = export::controller::<13, 16, 16, 16, 16>(&cfg, &model, &policy).unwrap();
    assert!(*loaded == *trainer, "blob controller differs from the trainer's");
    let planner =
        RandomShooting::new(RandomShootingConfig { candidates: 64, horizon: 5, brake_gain: 0.25 }).unwrap();
    let goal = [0.02f32, 0.18];
    let cost = ReacherCost::new(loaded.geometry, goal, 0.0).unwrap();
    let mut ws_a = boxed_zeroed::<Rollouts<64, 5>>();
    let mut ws_b = boxed_zeroed::<Rollouts<64, 5>>();
    let mut r = ControlRng::seed_from_u64(1);
    let obstacles = [hcmpc_core::arm::Obstacle::new([0.115, 0.09], 0.025).unwrap()];
    let task = Task { goal, obstacles: &obstacles };
    for i in 0..50 {
        let s = ArmState::from_array([
            uniform(&mut r, -3.0, 3.0),
            uniform(&mut r, -2.5, 2.5),
            uniform(&mut r, -5.0, 5.0),
            uniform(&mut r, -5.0, 5.0),
        ]);
        let (mut ra, mut rb) = (ControlRng::seed_from_u64(i), ControlRng::seed_from_u64(i));
        let da = planner.step(&loaded.dynamics, &ActionBounds::UNIT, &cost, &s, &mut ra, &mut ws_a).unwrap();
        let db = planner.step(&model, &ActionBounds::UNIT, &cost, &s, &mut rb, &mut ws_b).unwrap();
        assert_eq!(format!("{da:?}"), format!("{db:?}"));
        assert_eq!(da.action.map(f32::to_bits), db.action.map(f32::to_bits));
        let (ma, mb) = (
            loaded.policy.mean_action(&loaded.geometry, &s, &task),
            policy.mean_action(&loaded.geometry, &s, &task),
        );
        assert_eq!(ma.map(f32::to_bits), mb.map(f32::to_bits));
    }

    // Stage commands on the finished run: nothing to do, nothing changes.
    for cmd in ["model", "imitate", "export"] {
        let o = run(&[cmd, "--run", runs.join("a").to_str().unwrap(), "-q"]);
        assert!(o.status.success(), "{cmd}: {}", stderr(&o));
    }
    assert_same(&a, &files(&runs.join("a")), "stage commands on a finished run");
    let _ = std::fs::remove_dir_all(&runs);
}

#[test]
#[ignore = "slow tier: cargo test --release -- --ignored"]
fn stage_commands_run_one_stage_each() {
    let runs = scratch("stages");
    let r = runs.join("s");
    let rs = r.to_str().unwrap();
    let o = run(&["imitate", "--run", rs]);
    assert!(!o.status.success() && stderr(&o).contains("no such run directory"), "{}", stderr(&o));
    let o = run(&["model", "--config", TINY, "--runs-dir", runs.to_str().unwrap(), "--name", "s", "-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        r.join("checkpoints/stage1_iter003.ckpt").exists()
            && !r.join("checkpoints/stage2_round000.ckpt").exists()
    );
    let o = run(&["export", "--run", rs]);
    assert!(!o.status.success() && stderr(&o).contains("stage 2 is incomplete"), "{}", stderr(&o));
    let o = run(&["imitate", "--run", rs, "-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(r.join("checkpoints/stage2_eval.ckpt").exists() && !r.join("export/controller.blob").exists());
    let o = run(&["export", "--run", rs, "-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!r.join("checkpoints/stage3_iter001.ckpt").exists());
    let o = run(&["hcmpc", "--run", rs, "-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The same files as the pipeline in one go.
    let o = pipeline(&runs, "p", &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_same(&files(&runs.join("p")), &files(&r), "stage by stage vs pipeline");
    // Stage 2 of another stage-1 model is refused, not mixed.
    let o = run(&[
        "model",
        "--config",
        TINY,
        "--seed",
        "6",
        "--runs-dir",
        runs.to_str().unwrap(),
        "--name",
        "q",
        "-q",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let ck = "checkpoints/stage1_iter003.ckpt";
    std::fs::copy(runs.join("q").join(ck), r.join(ck)).unwrap();
    let before = files(&r);
    for cmd in ["export", "imitate"] {
        let o = run(&[cmd, "--run", rs]);
        assert!(!o.status.success() && stderr(&o).contains("another stage-1 model"), "{cmd}: {}", stderr(&o));
    }
    assert_same(&before, &files(&r), "refused stage 2");
    let _ = std::fs::remove_dir_all(&runs);
}

#[test]
fn bad_input_fails_naming_the_key_or_file_and_damages_nothing() {
    let runs = scratch("bad");
    let rd = runs.to_str().unwrap();
    for (text, needle) in [
        ("[stage1]\nmaxiters = 2\n", "unknown key `stage1.maxiters`"),
        ("[stage3]\ncandidates = 0\n", "key `stage3.candidates`"),
        ("[policy]\nstd = [-1.0, 1.0]\n", "key `policy.std[0]`"),
        ("[stage3]\ndelta = -0.5\n", "key `stage3.delta`"),
    ] {
        let f = runs.join("bad.toml");
        std::fs::write(&f, text).unwrap();
        let o = run(&["pipeline", "--config", f.to_str().unwrap(), "--runs-dir", rd, "--name", "x"]);
        assert!(!o.status.success(), "{text}");
        let e = stderr(&o);
        assert!(e.contains(needle) && e.contains("bad.toml"), "{text}: {e}");
        assert!(!runs.join("x").exists(), "nothing is created for a bad configuration");
    }
    // A bad --plant list (and a bad [plant] key) names the key; nothing is created.
    for (list, needle) in [
        ("mass=0", "--plant: `mass` must be a finite factor > 0, got 0"),
        ("gear=nan", "--plant: `gear` must be a finite factor > 0, got NaN"),
        ("inertia=1.2", "--plant: unknown key `inertia`"),
    ] {
        let o = run(&["pipeline", "--config", TINY, "--plant", list, "--runs-dir", rd, "--name", "x"]);
        assert!(!o.status.success() && stderr(&o).contains(needle), "{list}: {}", stderr(&o));
        assert!(!runs.join("x").exists(), "nothing is created for a bad --plant");
    }
    let f = runs.join("bad.toml");
    std::fs::write(&f, "[plant]\nmass = -1.0\n").unwrap();
    let o = run(&["pipeline", "--config", f.to_str().unwrap(), "--runs-dir", rd, "--name", "x"]);
    assert!(!o.status.success() && stderr(&o).contains("key `plant.mass`"), "{}", stderr(&o));
    assert!(!runs.join("x").exists());
    let o = run(&["pipeline", "--config", "/nonexistent.toml", "--runs-dir", rd]);
    assert!(!o.status.success() && stderr(&o).contains("/nonexistent.toml"));

    // A run to damage.
    let o = run(&["model", "--config", TINY, "--runs-dir", rd, "--name", "r", "-q", "--stop-after", "2"]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    let r = runs.join("r");
    let before = files(&r);
    // Another configuration under the same name is refused, naming the key.
    let o = run(&["pipeline", "--config", TINY, "--seed", "6", "--runs-dir", rd, "--name", "r"]);
    assert!(!o.status.success() && stderr(&o).contains("seed"), "{}", stderr(&o));
    assert_same(&before, &files(&r), "refused configuration");
    // A corrupt checkpoint is named and nothing else is touched.
    let ck = r.join("checkpoints/stage1_iter002.ckpt");
    let mut bytes = std::fs::read(&ck).unwrap();
    let n = bytes.len();
    bytes[n / 2] ^= 0x40;
    std::fs::write(&ck, &bytes).unwrap();
    let before = files(&r);
    let o = run(&["model", "--run", r.to_str().unwrap()]);
    let e = stderr(&o);
    assert!(!o.status.success() && e.contains("stage1_iter002.ckpt") && e.contains("CRC"), "{e}");
    assert_same(&before, &files(&r), "corrupt checkpoint");
    // A corrupt config.toml is named.
    std::fs::write(r.join("config.toml"), "seed = \"x\"\n").unwrap();
    let o = run(&["model", "--run", r.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("config.toml"), "{}", stderr(&o));
    let _ = std::fs::remove_dir_all(&runs);
}

#[test]
#[ignore = "slow tier: cargo test --release -- --ignored"]
fn baseline_command_needs_no_stages_resumes_and_keeps_costs_apart() {
    let runs = scratch("baseline");
    let base = |name: &str, extra: &[&str]| {
        let mut a =
            vec!["baseline", "--config", TINY, "--runs-dir", runs.to_str().unwrap(), "--name", name, "-q"];
        a.extend_from_slice(extra);
        run(&a)
    };
    let o = base("a", &["--violation-cost", "100"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = base("a", &[]); // the configuration's cost, 20, beside it
    assert!(o.status.success(), "{}", stderr(&o));
    let a = files(&runs.join("a"));
    for f in [
        "checkpoints/baseline_c100_iter008.ckpt",
        "checkpoints/baseline_c20_iter008.ckpt",
        "metrics/baseline_c100.csv",
        "metrics/baseline_c20.csv",
        "plots/baseline_c100.png",
        "export/baseline_c100.blob",
        "export/baseline_c20.blob",
    ] {
        assert!(a.contains_key(f), "missing {f}: {:?}", a.keys());
    }
    assert!(!a.keys().any(|k| k.starts_with("checkpoints/stage")), "the baseline ran a stage");
    // The learner's return is the task return minus the cost of each violating step.
    let csv = |k: &str| -> Vec<Vec<f64>> {
        String::from_utf8(a[k].clone())
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect()
    };
    for (k, cost) in [("metrics/baseline_c100.csv", 100.0), ("metrics/baseline_c20.csv", 20.0)] {
        let rows = csv(k);
        assert_eq!(rows.len(), 8, "4 x stage3.iterations by default");
        for r in rows {
            // 2 episodes per iteration (tiny.toml).
            assert!((r[4] - r[3] - cost * r[5] / 2.0).abs() < 1e-9, "{k}: {r:?}");
        }
    }
    // The baselines have their own rows of the run's safety accounting, outside the claim.
    let v = String::from_utf8(a["metrics/violations.csv"].clone()).unwrap();
    let rows: Vec<&str> = v.lines().skip(1).collect();
    assert_eq!(rows.len(), 2, "{v}");
    assert!(
        rows[0].starts_with("baseline_c100,trpo,16,") && rows[1].starts_with("baseline_c20,trpo,16,"),
        "{v}"
    );
    let blob = &a["export/baseline_c100.blob"];
    let mut c = boxed_zeroed::<Controller<13, 16, 16, 16, 16>>();
    *c = Controller::ZERO;
    BlobView::new_checked(blob).unwrap().load_into(&mut c).unwrap();
    // Killed after one checkpoint, then the same command: the same bytes as uninterrupted.
    let o = base("k", &["--violation-cost", "100", "--stop-after", "1"]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    let o = base("k", &["--violation-cost", "100"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let k = files(&runs.join("k"));
    for f in
        ["metrics/baseline_c100.csv", "checkpoints/baseline_c100_iter002.ckpt", "export/baseline_c100.blob"]
    {
        assert!(k[f] == a[f], "resumed baseline: {f} differs");
    }
    for bad in ["--violation-cost=-1", "--violation-cost=nan"] {
        let o = base("a", &[bad]);
        assert!(!o.status.success());
        assert!(stderr(&o).contains("--violation-cost"), "{}", stderr(&o));
    }
    // Fewer iterations than the run has is refused; more continue it.
    let o = base("a", &["--iterations", "3"]);
    assert!(!o.status.success() && stderr(&o).contains("more than --iterations 3"), "{}", stderr(&o));
    assert_same(&a, &files(&runs.join("a")), "refused commands");
    let o = base("a", &["--iterations", "9"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(runs.join("a/checkpoints/baseline_c20_iter009.ckpt").exists());
    let _ = std::fs::remove_dir_all(&runs);
}

#[test]
#[ignore = "slow tier: cargo test --release -- --ignored"]
fn stage3_options_ensemble_per_step_delta_and_failure_weight_run_end_to_end() {
    let runs = scratch("options");
    let cfg = runs.join("options.toml");
    let tiny = std::fs::read_to_string(TINY).unwrap();
    std::fs::write(
        &cfg,
        tiny.replace(
            "[stage3]\n",
            "[stage3]\nensemble = 3\ndelta_calibration = \"p95\"\ndelta_per_step = true\nfailure_cost_weight = 2.0\n",
        ),
    )
    .unwrap();
    let go = |name: &str| {
        run(&[
            "pipeline",
            "--config",
            cfg.to_str().unwrap(),
            "--runs-dir",
            runs.to_str().unwrap(),
            "--name",
            name,
        ])
    };
    let o = go("a");
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    // The schedule has one δ per horizon step (H = 5), never decreasing.
    let line = out.lines().find(|l| l.starts_with("stage 3 (HCMPC)")).expect("stage-3 line");
    assert!(line.contains("ensemble of 3"), "{line}");
    let inner = &line[line.find('[').unwrap() + 1..line.find(']').unwrap()];
    let layer: Vec<f64> = inner.split(',').map(|v| v.trim().parse().unwrap()).collect();
    assert_eq!(layer.len(), 5, "{line}");
    assert!(layer.windows(2).all(|w| w[0] <= w[1]) && layer[0] > 0.0, "{line}");
    let config = std::fs::read_to_string(runs.join("a/config.toml")).unwrap();
    assert!(config.contains("ensemble = 3") && config.contains("failure_cost_weight = 2.0"), "{config}");
    // Deterministic with the ensemble too.
    let o = go("b");
    assert!(o.status.success(), "{}", stderr(&o));
    assert_same(&files(&runs.join("a")), &files(&runs.join("b")), "second run with an ensemble");
    let _ = std::fs::remove_dir_all(&runs);
}

#[test]
fn scenario_random_is_a_flag_with_a_run_of_its_own() {
    let runs = scratch("random");
    let rd = runs.to_str().unwrap();
    // Without --name a random run does not land on the fixed run's directory.
    let o = run(&["model", "--config", TINY, "--scenario", "random", "--runs-dir", rd, "-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let cfg = std::fs::read_to_string(runs.join("embedded-random/config.toml")).unwrap();
    assert!(cfg.contains("scenario = \"random\""), "{cfg}");
    assert!(runs.join("embedded-random/checkpoints/stage1_iter003.ckpt").exists());
    assert!(!runs.join("embedded").exists());
    let a = Config::load(&runs.join("embedded-random/config.toml"), None).unwrap();
    assert_eq!(a.task.scenario, hcmpc_train::config::Scenario::Random);
    let o = run(&["model", "--run", runs.join("embedded-random").to_str().unwrap(), "--scenario", "fixed"]);
    assert!(!o.status.success() && stderr(&o).contains("cannot be used with"), "{}", stderr(&o));
    let _ = std::fs::remove_dir_all(&runs);
}

/// `stage3.precision = "i16"`: stage 3 rolls its candidates out through f_θ* in int16 (the
/// exported `hcmpc_i16.blob`'s network) and its selection deploys it; the run differs from the
/// f32 one only from stage 3 on, and a precision the key does not know is refused by name.
#[test]
#[ignore = "slow tier: cargo test --release -- --ignored"]
fn stage3_runs_on_the_int16_model_when_asked() {
    let runs = scratch("i16");
    let tiny = std::fs::read_to_string(TINY).unwrap();
    let cfg = runs.join("i16.toml");
    std::fs::write(&cfg, tiny.replace("[stage3]\n", "[stage3]\nprecision = \"i16\"\n")).unwrap();
    let rd = runs.to_str().unwrap();
    let o = run(&["pipeline", "--config", cfg.to_str().unwrap(), "--runs-dir", rd, "--name", "q", "-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = pipeline(&runs, "f", &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (q, f) = (files(&runs.join("q")), files(&runs.join("f")));
    assert!(String::from_utf8_lossy(&q["config.toml"]).contains("precision = \"i16\""));
    assert!(String::from_utf8_lossy(&f["config.toml"]).contains("precision = \"f32\""));
    // Stages 1 and 2 are the same; stage 3's episodes are not.
    assert_eq!(q["export/controller.blob"], f["export/controller.blob"]);
    assert_ne!(q["metrics/stage3.csv"], f["metrics/stage3.csv"], "the int16 rollouts changed nothing");
    assert!(q.contains_key("export/hcmpc_i16.blob") && q.contains_key("metrics/model_error_i16.csv"));
    // The int16 network stage 3 rolled out is the exported file's: the export writes the
    // trainer's own network (`Trainer::take_quantized`), which is f_θ* (stage 2's
    // controller's, which stage 3 does not change) quantized on D_RAND; the file, loaded
    // against the final blob, is that network bit for bit (and a run resumed after its last
    // iteration, which quantizes again, gets the same).
    let (f2, f3) = (
        BlobView::new_checked(&q["export/controller.blob"]).unwrap(),
        BlobView::new_checked(&q["export/hcmpc.blob"]).unwrap(),
    );
    let (mut c2, mut c3) = (boxed_zeroed::<Tiny>(), boxed_zeroed::<Tiny>());
    f2.load_into(&mut c2).unwrap();
    f3.load_into(&mut c3).unwrap();
    assert_eq!(c2.dynamics, c3.dynamics, "stage 3 exported another f_θ than it started from");
    let d_rand = hcmpc_train::learn::data::decode_trajs(&q["datasets/d_rand.bin"]).unwrap();
    let in_memory = export::quantized(&c2.dynamics, &d_rand).unwrap();
    let mut loaded = boxed_zeroed::<hcmpc_core::qdynamics::QuantizedDynamics<16, 16>>();
    hcmpc_core::blob::quantized::QuantizedView::new_checked(&q["export/hcmpc_i16.blob"])
        .and_then(|v| v.load_into(&f3, &mut loaded))
        .unwrap();
    assert!(*in_memory == *loaded, "export/hcmpc_i16.blob is not the network stage 3 rolled out");
    // And it predicts as that network does (the same states, bit for bit).
    let s = ArmState::from_array([0.3, -0.7, 1.5, -2.0]);
    use hcmpc_core::dynamics::Model;
    assert_eq!(in_memory.predict(&s, &[0.4, -0.9]), loaded.predict(&s, &[0.4, -0.9]));
    let report = String::from_utf8_lossy(&q["report.md"]).to_string();
    assert!(report.contains("### f_θ* in int16") && report.contains("p95 ratio"), "{report}");
    std::fs::write(&cfg, tiny.replace("[stage3]\n", "[stage3]\nprecision = \"i8\"\n")).unwrap();
    let o = run(&["pipeline", "--config", cfg.to_str().unwrap(), "--runs-dir", rd, "--name", "bad", "-q"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("precision"), "{}", stderr(&o));
    assert!(!runs.join("bad").exists(), "a refused configuration wrote a run");
}
