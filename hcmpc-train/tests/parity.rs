//! Parity with MuJoCo 3.17.0's `mj_step` (4.0.1's is the same) without Python:
//! `tests/data/mujoco_reacher_v5.csv` holds MuJoCo's states every 10th of 200 env steps for the
//! 100 runs of `scripts/parity/mujoco_reference.py` (which see for regenerating it; the full
//! per-step comparison is `cargo run --release -p hcmpc-train --example parity -- FILE`).

use hcmpc_train::sim::{Arm, parity};

#[test]
fn matches_mujoco_over_200_steps() {
    let text = include_str!("data/mujoco_reacher_v5.csv");
    let reference = parity::parse_reference(text).expect("reference parses");
    let rep = parity::compare(&Arm::default(), &reference).expect("compare");
    println!("{rep:?}");
    assert_eq!(rep.runs, 100);
    assert_eq!(rep.rows, 100 * 21);
    // The limit is exercised, so this also checks the constraint model.
    assert!(rep.runs_hitting_limit > 20, "{rep:?}");
    assert!(rep.max_dq < 1e-6, "max |dq| = {}", rep.max_dq);
    assert!(rep.max_dqd < 1e-5, "max |dqd| = {}", rep.max_dqd);
}
