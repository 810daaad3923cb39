//! MuJoCo itself through `engine` (feature `mujoco`; install: `scripts/install-mujoco.sh`,
//! docs/mujoco.md): the project's Reacher model (`models/reacher.xml`) stepped by the engine
//! agrees with the closed-form arm at every env step of the parity runs, and with the states
//! gymnasium's own model gave under MuJoCo's Python bindings (`tests/data/mujoco_reacher_v5.csv`);
//! malformed models and misfit inputs are errors.
#![cfg(feature = "mujoco")]

use hcmpc_train::engine::{EngineError, MUJOCO_VERSION, MujocoModel, MujocoSim};
use hcmpc_train::sim::{Arm, ArmState, parity};

const MODEL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models/reacher.xml");
const FRAME_SKIP: usize = 2;
const STEPS: usize = 200;

fn reacher() -> (MujocoModel, MujocoSim) {
    let model = MujocoModel::from_xml_file(MODEL).expect("the Reacher model compiles");
    let sim = MujocoSim::new(&model).expect("data");
    (model, sim)
}

fn state(sim: &MujocoSim) -> ArmState {
    let (q, v) = (sim.qpos(), sim.qvel());
    ArmState::new(q[0], q[1], v[0], v[1])
}

fn start(sim: &mut MujocoSim, s: &ArmState) {
    sim.reset(&s.q, &s.qd).expect("reset");
}

#[test]
fn links_the_binding_version() {
    // The version the binding's structs were generated from, which the library must be.
    assert_eq!(MUJOCO_VERSION, 3_017_000);
    let (model, _) = reacher();
    assert_eq!((model.nq(), model.nv(), model.nu()), (2, 2, 2));
    assert_eq!(model.timestep(), Arm::default().params().timestep);
}

#[test]
fn reacher_matches_the_closed_form_arm_at_every_step() {
    let (_, mut sim) = reacher();
    let arm = Arm::default();
    let (mut max_dq, mut max_dqd) = (0.0f64, 0.0f64);
    let mut runs_hitting_limit = 0;
    let runs = 40;
    for run in 0..runs {
        let (mut s, actions) = parity::case(run, STEPS);
        start(&mut sim, &s);
        let mut hit = false;
        for (k, a) in actions.iter().enumerate() {
            arm.step(&mut s, *a);
            sim.step(a, FRAME_SKIP).unwrap_or_else(|e| panic!("run {run} step {k}: {e}"));
            let m = state(&sim);
            for j in 0..2 {
                max_dq = max_dq.max((m.q[j] - s.q[j]).abs());
                max_dqd = max_dqd.max((m.qd[j] - s.qd[j]).abs());
            }
            hit |= m.q[1].abs() > 3.0;
            assert!(max_dq < 1e-6 && max_dqd < 1e-5, "run {run} step {}: {m:?} vs {s:?}", k + 1);
        }
        runs_hitting_limit += hit as u64;
    }
    println!(
        "{runs} runs x {STEPS} steps: max |dq| {max_dq:e} rad, max |dqd| {max_dqd:e} rad/s, \
         {runs_hitting_limit} runs past the joint-2 limit"
    );
    // Past |q2| = 3 only the soft limit holds the arm: the two constraint models are compared.
    assert!(runs_hitting_limit > runs / 4, "{runs_hitting_limit} of {runs} runs hit the joint-2 limit");
    assert!(max_dq > 0.0, "the two simulators are independent, so they differ somewhat");
}

/// The project's model and gymnasium's (with its target body) run through MuJoCo by different
/// bindings give the same states: the model file is the Reacher's physics.
#[test]
fn reacher_matches_the_stored_mujoco_reference() {
    let reference = parity::parse_reference(include_str!("data/mujoco_reacher_v5.csv")).expect("parses");
    let (_, mut sim) = reacher();
    let mut max = 0.0f64;
    let (mut run, mut k, mut actions) = (u64::MAX, 0, Vec::new());
    for row in &reference {
        if row.run != run {
            let (s, a) = parity::case(row.run, STEPS);
            (run, k, actions) = (row.run, 0, a);
            start(&mut sim, &s);
        }
        while k < row.step {
            sim.step(&actions[k], FRAME_SKIP).expect("step");
            k += 1;
        }
        let m = state(&sim).to_array();
        let r = row.state.to_array();
        max = m.iter().zip(r).fold(max, |acc, (a, b)| acc.max((a - b).abs()));
    }
    println!("{} rows: max |difference| {max:e}", reference.len());
    // Measured 0: the same engine on the same numbers. The margin is for the platform's libm.
    assert!(max < 1e-9, "max |difference| {max:e}");
}

#[test]
fn malformed_models_are_errors_naming_the_source() {
    let broken = "<mujoco><worldbody><body><joint type=\"hinge\"/></worldbody></mujoco>";
    match MujocoModel::from_xml_str(broken) {
        Err(EngineError::Load { source, message }) => {
            assert_eq!(source, "<string>");
            assert!(!message.is_empty());
        }
        other => panic!("{other:?}"),
    }
    // Well-formed XML, but an actuator on a joint that does not exist.
    let unknown = "<mujoco><worldbody/><actuator><motor joint=\"nowhere\"/></actuator></mujoco>";
    match MujocoModel::from_xml_str(unknown) {
        Err(EngineError::Load { message, .. }) => assert!(message.contains("nowhere"), "{message}"),
        other => panic!("{other:?}"),
    }
    let dir = std::env::temp_dir().join(format!("hcmpc-engine-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("broken.xml");
    std::fs::write(&file, broken).unwrap();
    let err = MujocoModel::from_xml_file(&file).unwrap_err();
    assert!(err.to_string().starts_with(&file.display().to_string()), "{err}");
    let missing = dir.join("missing.xml");
    match MujocoModel::from_xml_file(&missing) {
        Err(EngineError::Load { source, .. }) => assert_eq!(source, missing.display().to_string()),
        other => panic!("{other:?}"),
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn misfit_inputs_are_refused_and_leave_the_state() {
    let (_, mut sim) = reacher();
    sim.reset(&[0.5, -1.0], &[0.1, 0.2]).unwrap();
    let before = state(&sim);
    assert_eq!(sim.step(&[0.1], 1), Err(EngineError::Length { field: "ctrl", expected: 2, got: 1 }));
    assert_eq!(
        sim.step(&[0.1, 0.2, 0.3], 1),
        Err(EngineError::Length { field: "ctrl", expected: 2, got: 3 })
    );
    assert_eq!(sim.step(&[0.0, f64::NAN], 1), Err(EngineError::NonFinite { field: "ctrl", index: 1 }));
    assert_eq!(sim.step(&[0.0, 0.0], 0), Err(EngineError::FrameSkip));
    assert_eq!(
        sim.reset(&[0.0, 0.0, 0.0], &[0.0, 0.0]),
        Err(EngineError::Length { field: "qpos", expected: 2, got: 3 })
    );
    assert_eq!(
        sim.reset(&[0.0, 0.0], &[f64::INFINITY, 0.0]),
        Err(EngineError::NonFinite { field: "qvel", index: 0 })
    );
    assert_eq!(state(&sim), before);
    assert_eq!(sim.time(), 0.0);
}

#[test]
fn a_diverging_state_is_reported() {
    let (_, mut sim) = reacher();
    // Finite, but past MuJoCo's bound on a state (1e10): it would reset the arm silently.
    sim.reset(&[0.0, 0.0], &[1e12, 0.0]).unwrap();
    assert_eq!(sim.step(&[0.0, 0.0], 2), Err(EngineError::Unstable { substep: 0, what: "qvel" }));
    // A reset makes it usable again: at rest, without torque, it stays at rest.
    sim.reset(&[0.0, 0.0], &[0.0, 0.0]).unwrap();
    sim.step(&[0.0, 0.0], 1).unwrap();
    assert_eq!(state(&sim), ArmState::new(0.0, 0.0, 0.0, 0.0));
    assert!((sim.time() - 0.01).abs() < 1e-15);
}
