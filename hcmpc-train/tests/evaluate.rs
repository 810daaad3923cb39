//! `hcmpc-train evaluate` on a tiny run, as a user runs it: the table and the JSON summary,
//! the files, a mismatched arm, pictures, and bad input refused before anything is written.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const TINY: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/tiny.toml");

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("hcmpc-train-evaluate-{}-{name}", std::process::id()));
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

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Every file under `dir` (relative paths, sorted).
fn listing(dir: &Path) -> Vec<String> {
    fn walk(root: &Path, d: &Path, out: &mut Vec<String>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                out.push(p.strip_prefix(root).unwrap().to_string_lossy().into_owned());
            }
        }
    }
    let mut v = Vec::new();
    walk(dir, dir, &mut v);
    v.sort();
    v
}

/// The value of `"key": value` in a one-line JSON object.
fn field<'a>(json: &'a str, key: &str) -> &'a str {
    let pat = format!("\"{key}\": ");
    let start = json.find(&pat).unwrap_or_else(|| panic!("no {key} in {json}")) + pat.len();
    let rest = &json[start..];
    if let Some(text) = rest.strip_prefix('"') {
        return &text[..text.find('"').unwrap()];
    }
    rest[..rest.find([',', '}']).unwrap()].trim()
}

#[test]
#[ignore = "slow tier: cargo test --release -- --ignored"]
fn evaluate_reports_every_controller_writes_its_files_and_refuses_bad_input() {
    let runs = scratch("e");
    let rd = runs.to_str().unwrap();
    let o = run(&["pipeline", "--config", TINY, "--runs-dir", rd, "--name", "r", "-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = runs.join("r");
    let rs = r.to_str().unwrap();

    // Every controller, JSON summaries.
    let o = run(&[
        "evaluate",
        "--run",
        rs,
        "--controller",
        "hcmpc,imitation,safe-mpc",
        "--episodes",
        "3",
        "--candidates",
        "64",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), 5, "{out}");
    let names: Vec<&str> = lines.iter().map(|l| field(l, "controller")).collect();
    assert_eq!(names, ["hcmpc", "hcmpc-mean", "imitation", "imitation-filtered", "safe-mpc"]);
    for l in &lines {
        for key in [
            "controller",
            "plant",
            "episodes",
            "return_mean",
            "return_std",
            "success_rate",
            "final_distance_mm_mean",
            "actual_violations",
            "boundary_violations",
            "backup_steps",
            "brake_steps",
            "min_clearance_mm",
            "us_per_step",
        ] {
            field(l, key);
        }
        assert_eq!(field(l, "episodes"), "3");
        assert_eq!(field(l, "plant"), "nominal");
        let sr: f64 = field(l, "success_rate").parse().unwrap();
        assert!((0.0..=1.0).contains(&sr));
    }
    // The unfiltered policy never falls back; the deployed ones report their modes. (The
    // tiny run's model is far too poor for the certificate to carry over to the arm: its
    // violations are reported, not asserted away; the default profile's are measured in
    // docs/results/.)
    for unfiltered in [lines[1], lines[2]] {
        assert_eq!((field(unfiltered, "backup_steps"), field(unfiltered, "brake_steps")), ("0", "0"));
    }
    for l in &lines {
        let (a, b): (usize, usize) = (
            field(l, "actual_violations").parse().unwrap(),
            field(l, "boundary_violations").parse().unwrap(),
        );
        assert!(a <= b, "{l}");
    }
    let files = listing(&r.join("evaluation"));
    for c in ["hcmpc", "hcmpc-mean", "imitation", "imitation-filtered", "safe-mpc"] {
        let csv = format!("{c}_nominal_fixed.csv");
        assert!(files.contains(&csv), "{files:?}");
        assert!(files.contains(&format!("{c}_nominal_fixed.json")), "{files:?}");
        let text = std::fs::read_to_string(r.join("evaluation").join(&csv)).unwrap();
        assert!(
            text.starts_with("episode,env_seed,return,final_distance_m,success,actual_violations"),
            "{text}"
        );
        assert_eq!(text.lines().count(), 4, "{text}");
    }
    // f_θ* in int16: the exported blob, deployed; a corrupt one is refused, naming it.
    let i16_blob = r.join("export/hcmpc_i16.blob");
    let bytes = std::fs::read(&i16_blob).unwrap();
    assert_eq!(&bytes[..8], b"HCMPCQ16");
    let o = run(&["evaluate", "--run", rs, "--controller", "hcmpc-i16", "--episodes", "2", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert_eq!(field(out.lines().next().unwrap(), "controller"), "hcmpc-i16", "{out}");
    assert_eq!(field(out.lines().next().unwrap(), "episodes"), "2", "{out}");
    let mut bad = bytes.clone();
    let n = bad.len();
    bad[n - 10] ^= 1;
    std::fs::write(&i16_blob, &bad).unwrap();
    let o = run(&["evaluate", "--run", rs, "--controller", "hcmpc-i16", "--episodes", "2"]);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(err.contains("hcmpc_i16.blob") && err.contains("payload CRC-32 mismatch"), "{err}");
    // Another controller's network (its base CRC differs, the header CRC made right): refused.
    let mut other = bytes.clone();
    other[12] ^= 0x5a;
    let crc = hcmpc_core::blob::crc32(&other[..56]);
    other[56..60].copy_from_slice(&crc.to_le_bytes());
    std::fs::write(&i16_blob, &other).unwrap();
    let o = run(&["evaluate", "--run", rs, "--controller", "hcmpc-i16", "--episodes", "2"]);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(err.contains("hcmpc_i16.blob") && err.contains("another controller"), "{err}");
    // A run exported before the int16 blob: quantized in memory, said so, nothing written;
    // the same bits as the export's (the same numbers as with the blob).
    std::fs::remove_file(&i16_blob).unwrap();
    let o = run(&["evaluate", "--run", rs, "--controller", "hcmpc-i16", "--episodes", "2", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("not saved"), "{}", stderr(&o));
    assert!(!i16_blob.exists(), "evaluate wrote into export/");
    std::fs::write(&i16_blob, &bytes).unwrap();
    let with_blob = run(&["evaluate", "--run", rs, "--controller", "hcmpc-i16", "--episodes", "2", "--json"]);
    let strip = |s: String| {
        s.lines().map(|l| l.split("\"us_per_step\"").next().unwrap().to_string()).collect::<Vec<_>>()
    };
    assert_eq!(strip(stdout(&o)), strip(stdout(&with_blob)));

    // Same seeds, same numbers (wall times aside).
    let again = run(&[
        "evaluate",
        "--run",
        rs,
        "--controller",
        "safe-mpc",
        "--episodes",
        "3",
        "--candidates",
        "64",
        "--json",
    ]);
    assert!(again.status.success(), "{}", stderr(&again));
    let a = stdout(&again);
    for key in ["return_mean", "actual_violations", "backup_steps", "min_clearance_mm"] {
        assert_eq!(field(&a, key), field(lines[4], key), "{key}");
    }

    // A mismatched arm, a table, pictures.
    let o = run(&[
        "evaluate",
        "--run",
        rs,
        "--plant",
        "gear=0.8,armature=1.2",
        "--episodes",
        "2",
        "--render",
        "1",
        "--scenario",
        "random",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = stdout(&o);
    assert!(
        table.contains("| controller | plant |") && table.contains("| hcmpc | gear=0.8,armature=1.2 |"),
        "{table}"
    );
    let png = r.join("evaluation/hcmpc_gear0.8_armature1.2_random_ep000.png");
    assert_eq!(&std::fs::read(&png).unwrap()[..8], b"\x89PNG\r\n\x1a\n");
    let json = std::fs::read_to_string(r.join("evaluation/hcmpc_gear0.8_armature1.2_random.json")).unwrap();
    assert_eq!(field(&json, "plant"), "gear=0.8,armature=1.2");

    // The per-joint, link-1, capsule and obstacle-offset keys: their label and list.
    let o = run(&[
        "evaluate",
        "--run",
        rs,
        "--plant",
        "obstacle_dx=-0.002,gear1=0.8,l1=1.01,radius=1.1",
        "--episodes",
        "2",
        "--render",
        "1",
        "-q",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stem = "evaluation/hcmpc_gear1x0.8_l1x1.01_radius1.1_obstacle_dx-0.002_fixed";
    let json = std::fs::read_to_string(r.join(format!("{stem}.json"))).unwrap();
    assert_eq!(field(&json, "plant"), "gear1=0.8,l1=1.01,radius=1.1,obstacle_dx=-0.002");
    assert!(r.join(format!("{stem}_ep000.png")).exists());

    // Bad input: named, nothing written.
    let before = listing(&r);
    for (args, needle) in [
        (vec!["--plant", "mass=0"], "--plant: `mass` must be a finite factor > 0, got 0"),
        (vec!["--plant", "damping=-1"], "`damping` must be a finite factor > 0, got -1"),
        (vec!["--plant", "gear=NaN"], "`gear` must be a finite factor > 0, got NaN"),
        (vec!["--plant", "armature=inf"], "`armature` must be a finite factor > 0, got inf"),
        (vec!["--plant", "stiffness=1.1"], "--plant: unknown key `stiffness`"),
        (vec!["--plant", "gear2=0"], "--plant: `gear2` must be a finite factor > 0, got 0"),
        (vec!["--plant", "radius=-1"], "`radius` must be a finite factor > 0, got -1"),
        (
            vec!["--plant", "obstacle_dy=0.1"],
            "--plant: `obstacle_dy` must be a finite offset in metres with |value| <= 0.05 (0: none), got 0.1",
        ),
        (vec!["--episodes", "0"], "--episodes must be >= 1"),
        (vec!["--budget", "40"], "--budget must be a positive multiple of 32"),
        (vec!["--std", "0"], "--std must be finite and > 0"),
        (vec!["--controller", "safe-mpc", "--candidates", "100", "--budget", "64"], "--budget 64 is below"),
        (vec!["--label", "../x"], "--label"),
    ] {
        let mut a = vec!["evaluate", "--run", rs];
        a.extend(args.iter());
        let o = run(&a);
        assert!(!o.status.success(), "{args:?} succeeded");
        assert!(stderr(&o).contains(needle), "{args:?}: {}", stderr(&o));
        assert_eq!(listing(&r), before, "{args:?} wrote something");
    }

    // A run without stage 3 asked for the final controller.
    let o = run(&["model", "--config", TINY, "--runs-dir", rd, "--name", "m", "-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run(&["imitate", "--run", runs.join("m").to_str().unwrap(), "-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let m = runs.join("m");
    let before = listing(&m);
    let o = run(&["evaluate", "--run", m.to_str().unwrap(), "--controller", "hcmpc"]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("stage 3 has not run") && e.contains("--controller hcmpc"), "{e}");
    assert_eq!(listing(&m), before, "nothing written");
    assert!(!m.join("evaluation").exists());
    // The controllers it has work.
    let o = run(&[
        "evaluate",
        "--run",
        m.to_str().unwrap(),
        "--controller",
        "imitation",
        "--episodes",
        "1",
        "-q",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run(&["evaluate", "--run", runs.join("nothing").to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("no such run directory"), "{}", stderr(&o));
    let _ = std::fs::remove_dir_all(&runs);
}
