//! The `hcmpc-train simulate` and `render` commands as a user runs them.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_hcmpc-train"))
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("runs")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("hcmpc-train-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn entries(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .expect("dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn simulate_prints_the_trajectory_and_replays_it() {
    let dir = scratch("sim");
    let acts = dir.join("a.csv");
    std::fs::write(&acts, "a1,a2\n1,0\n0.5,-0.5\n").unwrap();
    let o = run(&["simulate", "--start", "0.1,-0.2,0,0", "--actions", acts.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "t,q1,q2,qd1,qd2,a1,a2");
    assert_eq!(lines.len(), 4);
    assert!(lines[1].starts_with("0,0.1,-0.2,0,0,1,0"));
    assert!(lines[3].starts_with("0.04,") && lines[3].ends_with(",0,0"));
    // Its own output as the action file, no --start: the same trajectory.
    let traj = dir.join("t.csv");
    std::fs::write(&traj, &text).unwrap();
    let o2 = run(&["simulate", "--actions", traj.to_str().unwrap()]);
    assert!(o2.status.success(), "{}", stderr(&o2));
    assert_eq!(String::from_utf8(o2.stdout).unwrap(), text);
}

#[test]
fn bad_input_fails_naming_the_line_and_writes_nothing() {
    let dir = scratch("bad");
    let out = dir.join("out.csv");
    for (content, needle) in [
        ("a1,a2\n1,0\n0.5\n", "line 3: expected 2 columns"),
        ("a1,a2\n1,0\n0.5,nan\n", "line 3: column a2: non-finite"),
        ("a1,a2\n1,x\n", "line 2: column a2: not a number"),
        ("t,q1,q2,qd1,qd2,a1,a2\n0,0,0,0,0,1,0\n0.02,0,0,0,1,0\n", "line 3: expected 7 columns"),
    ] {
        let acts = dir.join("a.csv");
        std::fs::write(&acts, content).unwrap();
        let o = run(&[
            "simulate",
            "--start",
            "0,0,0,0",
            "--actions",
            acts.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ]);
        assert!(!o.status.success());
        assert!(stderr(&o).contains(needle), "{needle:?} not in {}", stderr(&o));
        assert!(stderr(&o).contains("a.csv"), "names the file: {}", stderr(&o));
        assert!(o.stdout.is_empty());
        assert_eq!(entries(&dir), vec!["a.csv"], "nothing written");
    }
    let acts = dir.join("a.csv");
    std::fs::write(&acts, "1,0\n").unwrap();
    let o = run(&["simulate", "--start", "0,0,inf,0", "--actions", acts.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("non-finite"), "{}", stderr(&o));
    let o = run(&["simulate", "--actions", acts.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("no start state"), "{}", stderr(&o));
    let o = run(&["simulate", "--start", "0,0,0,0", "--actions", dir.join("missing.csv").to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("missing.csv"), "{}", stderr(&o));
}

#[test]
fn render_writes_png_and_svg() {
    let dir = scratch("render");
    let acts = dir.join("a.csv");
    let rows: String = (0..25).map(|k| if k < 12 { "0.3,0\n" } else { "0,0\n" }).collect();
    std::fs::write(&acts, rows).unwrap();
    let (png, svg) = (dir.join("p.png"), dir.join("p.svg"));
    let o = run(&[
        "render",
        "--actions",
        acts.to_str().unwrap(),
        "--start",
        "0,0,0,0",
        "-o",
        png.to_str().unwrap(),
        "-o",
        svg.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("25 step(s): 3 violation(s)"), "{}", stderr(&o));
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg") && text.contains("<polygon"));
    assert_eq!(entries(&dir), vec!["a.csv", "p.png", "p.svg"], "no temporaries left");

    // A bad output name fails before anything is written.
    let o = run(&[
        "render",
        "-o",
        dir.join("x.svg").to_str().unwrap(),
        "-o",
        dir.join("x.jpg").to_str().unwrap(),
    ]);
    assert!(!o.status.success() && stderr(&o).contains("x.jpg: output must end in .png or .svg"));
    // As does a malformed trajectory.
    std::fs::write(&acts, "t,q1,q2,qd1,qd2,a1,a2\n0,0,0,0,0,0,zzz\n").unwrap();
    let o =
        run(&["render", "--trajectory", acts.to_str().unwrap(), "-o", dir.join("y.png").to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("line 2: column a2"), "{}", stderr(&o));
    assert_eq!(entries(&dir), vec!["a.csv", "p.png", "p.svg"]);
}
