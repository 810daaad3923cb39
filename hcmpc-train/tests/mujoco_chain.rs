//! N-link arms through MuJoCo itself (feature `mujoco`; install: `scripts/install-mujoco.sh`):
//! the MJCF that `chain::mjcf::to_mjcf` writes for an arm description, stepped by the engine,
//! agrees with the chain simulator at every env step of the parity runs, in process: the same
//! comparison as the stored references (`tests/chain_parity.rs`), at every step instead of
//! every 10th, and for any description rather than only the committed ones.
#![cfg(feature = "mujoco")]

use hcmpc_train::chain::{ArmDescription, Chain, mjcf, parity};
use hcmpc_train::engine::{MujocoModel, MujocoSim};

const STEPS: usize = 200;
const RUNS: u64 = 20;

struct Report {
    max_dq: f64,
    max_dqd: f64,
    /// Runs whose MuJoCo state went past a joint's limit range at some step.
    runs_past_limit: u64,
}

fn compare(desc: ArmDescription) -> Report {
    let xml = mjcf::to_mjcf(&desc);
    let model = MujocoModel::from_xml_str(&xml).expect("the description's MJCF compiles");
    let mut sim = MujocoSim::new(&model).expect("data");
    let chain = Chain::new(desc).expect("the description is valid");
    let desc = chain.description().clone();
    let n = chain.len();
    assert_eq!((model.nq(), model.nv(), model.nu()), (n, n, n));
    assert_eq!(model.timestep(), desc.timestep);
    let ranges: Vec<Option<[f64; 2]>> =
        desc.joints.iter().map(|j| j.limit.soft(desc.timestep).map(|s| s.range)).collect();
    let mut rep = Report { max_dq: 0.0, max_dqd: 0.0, runs_past_limit: 0 };
    for run in 0..RUNS {
        let (mut s, actions) = parity::case(&chain, run, STEPS);
        sim.reset(&s.q, &s.qd).expect("reset");
        let mut past = false;
        for (k, a) in actions.iter().enumerate() {
            chain.step(&mut s, a).expect("chain step");
            sim.step(a, desc.frame_skip).unwrap_or_else(|e| panic!("run {run} step {k}: {e}"));
            let (q, qd) = (sim.qpos(), sim.qvel());
            for j in 0..n {
                rep.max_dq = rep.max_dq.max((q[j] - s.q[j]).abs());
                rep.max_dqd = rep.max_dqd.max((qd[j] - s.qd[j]).abs());
                past |= ranges[j].is_some_and(|[lo, hi]| q[j] < lo || q[j] > hi);
            }
            assert!(
                rep.max_dq < 1e-6 && rep.max_dqd < 1e-5,
                "run {run} step {}: MuJoCo {q:?} {qd:?} vs chain {:?} {:?}",
                k + 1,
                s.q,
                s.qd
            );
        }
        rep.runs_past_limit += past as u64;
    }
    println!(
        "{n} links, {RUNS} runs x {STEPS} steps: max |dq| {:e} rad, max |dqd| {:e} rad/s, {} runs past a limit",
        rep.max_dq, rep.max_dqd, rep.runs_past_limit
    );
    rep
}

fn arm(toml: &str) -> ArmDescription {
    ArmDescription::from_toml_str(toml).expect("arm parses")
}

#[test]
fn arm3_through_mujoco_matches_the_chain_at_every_step() {
    let rep = compare(arm(include_str!("../../examples/arms/arm3.toml")));
    // Past a range only the soft limit holds the joint: the constraint models are compared.
    assert!(rep.runs_past_limit >= 5, "{} runs past a limit", rep.runs_past_limit);
}

#[test]
fn arm4_through_mujoco_matches_the_chain_at_every_step() {
    let rep = compare(arm(include_str!("../../examples/arms/arm4.toml")));
    assert!(rep.runs_past_limit >= 5, "{} runs past a limit", rep.runs_past_limit);
}

#[test]
fn the_reacher_preset_through_mujoco_matches_the_chain_at_every_step() {
    let rep = compare(ArmDescription::reacher());
    assert!(rep.runs_past_limit >= 5, "{} runs past a limit", rep.runs_past_limit);
}
