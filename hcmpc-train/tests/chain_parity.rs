//! The N-link chain against MuJoCo 3.17.0's `mj_step`, without Python: `tests/data/mujoco_arm3.csv`
//! and `mujoco_arm4.csv` hold MuJoCo's states every 10th of 200 env steps for 20 runs of
//! `scripts/parity/mujoco_chain.py` on the committed `examples/arms/arm{3,4}.xml` (which see
//! for regenerating them; `docs/arm-description.md`).

use hcmpc_train::chain::{ArmDescription, Chain, mjcf, parity};

const ARM3_TOML: &str = include_str!("../../examples/arms/arm3.toml");
const ARM4_TOML: &str = include_str!("../../examples/arms/arm4.toml");

fn check(toml: &str, csv: &str) -> parity::ParityReport {
    let chain = Chain::new(ArmDescription::from_toml_str(toml).expect("arm parses")).expect("arm compiles");
    let reference = parity::parse_reference(csv, chain.len()).expect("reference parses");
    let rep = parity::compare(&chain, &reference).expect("compare");
    println!("{} links: {rep:?}", chain.len());
    assert_eq!(rep.runs, 20);
    assert_eq!(rep.rows, 20 * 21);
    assert!(rep.max_dq < 1e-6, "max |dq| = {}", rep.max_dq);
    assert!(rep.max_dqd < 1e-5, "max |dqd| = {}", rep.max_dqd);
    rep
}

#[test]
fn arm3_matches_mujoco_over_200_steps() {
    let rep = check(ARM3_TOML, include_str!("data/mujoco_arm3.csv"));
    // The limits are exercised, so this also checks the constraint model.
    assert!(rep.runs_hitting_limit >= 5, "{rep:?}");
}

#[test]
fn arm4_matches_mujoco_over_200_steps() {
    let rep = check(ARM4_TOML, include_str!("data/mujoco_arm4.csv"));
    assert!(rep.runs_hitting_limit >= 5, "{rep:?}");
    // Two limits at once in some stored rows: the coupled constraint solution is checked.
    assert!(rep.rows_multiple_limits >= 1, "{rep:?}");
}

#[test]
fn reacher_preset_matches_the_reacher_reference() {
    // The same stored MuJoCo states the closed-form `sim` is checked against.
    let chain = Chain::new(ArmDescription::reacher()).expect("preset");
    let reference =
        parity::parse_reference(include_str!("data/mujoco_reacher_v5.csv"), 2).expect("reference parses");
    let rep = parity::compare(&chain, &reference).expect("compare");
    println!("reacher: {rep:?}");
    assert_eq!(rep.runs, 100);
    assert!(rep.runs_hitting_limit > 20, "{rep:?}");
    assert!(rep.max_dq < 1e-6 && rep.max_dqd < 1e-5, "{rep:?}");
}

#[test]
fn committed_models_are_the_descriptions_mjcf() {
    for (toml, xml) in [
        (ARM3_TOML, include_str!("../../examples/arms/arm3.xml")),
        (ARM4_TOML, include_str!("../../examples/arms/arm4.xml")),
    ] {
        let desc = ArmDescription::from_toml_str(toml).expect("arm parses");
        assert_eq!(
            mjcf::to_mjcf(&desc),
            xml,
            "regenerate: cargo run -p hcmpc-train --example arm_mjcf -- examples/arms/{0}.toml > examples/arms/{0}.xml",
            desc.name
        );
    }
}
