//! The firmware's committed controller and scenario, on the host.
//!
//! The controller (`hcmpc-firmware-controller`, written by `examples/firmware/regenerate.sh`
//! from the trainer's pipeline): the generated source's `CONTROLLER` static, built at compile
//! time by the core's const constructors, is the blob's controller bit for bit, and the
//! exporter still writes exactly that source for that blob. The scenario
//! (`hcmpc-firmware-scenario`, the loops the firmware runs): on the static and on the blob it
//! decides the same, and keeps the contract the firmware's `ci.sh` checks under QEMU.

use hcmpc_core::blob::BlobView;
use hcmpc_core::controller::EmbeddedController;
use hcmpc_core::planner::{Evaluation, Rollouts};
use hcmpc_firmware_controller::{BLOB, CONTROLLER};
use hcmpc_firmware_scenario as scenario;
use hcmpc_tests::{NoProbe, boxed};
use hcmpc_train::config::{Config, Profile};
use hcmpc_train::deploy::export;

/// The generated source, as regenerate.sh committed it.
const SOURCE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/firmware-controller/src/weights.rs");

fn loaded() -> Box<EmbeddedController> {
    let view = BlobView::new_checked(&BLOB).expect("the committed blob passes the checked view");
    let mut c = boxed::<EmbeddedController>();
    *c = EmbeddedController::ZERO;
    view.load_into(&mut c).expect("the committed blob loads");
    c
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Every float of a controller, as slices in a fixed order.
fn fields(c: &EmbeddedController) -> Vec<Vec<f32>> {
    let (d, p) = (&c.dynamics.net, &c.policy.mean);
    vec![
        d.l1.weight.as_flattened().to_vec(),
        d.l1.bias.to_vec(),
        d.l2.weight.as_flattened().to_vec(),
        d.l2.bias.to_vec(),
        d.l3.weight.as_flattened().to_vec(),
        d.l3.bias.to_vec(),
        p.l1.weight.as_flattened().to_vec(),
        p.l1.bias.to_vec(),
        p.l2.weight.as_flattened().to_vec(),
        p.l2.bias.to_vec(),
        p.l3.weight.as_flattened().to_vec(),
        p.l3.bias.to_vec(),
        c.dynamics.input.mean().to_vec(),
        c.dynamics.input.std().to_vec(),
        vec![c.dynamics.input.eps()],
        c.dynamics.delta.mean().to_vec(),
        c.dynamics.delta.std().to_vec(),
        vec![c.dynamics.delta.eps()],
        c.policy.obs_norm.mean().to_vec(),
        c.policy.obs_norm.std().to_vec(),
        vec![c.policy.obs_norm.eps()],
        c.policy_std.to_vec(),
        vec![c.geometry.l1(), c.geometry.l2(), c.geometry.radius()],
        c.bounds.low().to_vec(),
        c.bounds.high().to_vec(),
        vec![c.dt],
    ]
}

#[test]
fn static_controller_is_the_blobs_bit_for_bit() {
    let (s, b): (&EmbeddedController, _) = (&CONTROLLER, loaded());
    s.check().unwrap();
    assert_eq!(*s, *b);
    // Field by field, as bits (== would let -0 pass for +0). The normalizers' 1/(σ+ε) is
    // private; it is finite and > 0, so the `==` above already compares its bits.
    let (x, y) = (fields(s), fields(&b));
    assert_eq!(x.len(), y.len());
    for (i, (x, y)) in x.iter().zip(&y).enumerate() {
        assert_eq!(bits(x), bits(y), "field {i}");
    }
    // And the static encodes to the committed blob byte for byte.
    assert_eq!(export::blob(s).unwrap(), BLOB);
}

#[test]
fn committed_source_is_what_the_exporter_writes_for_the_blob() {
    let cfg = Config::profile(Profile::Embedded);
    let provenance = hcmpc_train::pipeline::stage3::run::hcmpc_provenance(&cfg);
    let generated = export::rust_source(&*loaded(), &provenance);
    // regenerate.sh puts one line naming its command above the exporter's output.
    let source = std::fs::read_to_string(SOURCE).expect("the committed source");
    let (first, rest) = source.split_once('\n').unwrap();
    assert!(first.starts_with("// Committed by examples/firmware/regenerate.sh"), "{first}");
    assert!(rest == generated, "the exporter's output changed: run `bash examples/firmware/regenerate.sh`");
}

#[test]
fn scenario_decides_the_same_on_the_static_and_the_blob_and_keeps_the_contract() {
    let (s, b): (&EmbeddedController, _) = (&CONTROLLER, loaded());
    let mut ws = boxed::<Rollouts<{ scenario::K }, { scenario::H }>>();
    for evaluation in [Evaluation::Full, Evaluation::Lazy] {
        let setup = scenario::Setup::profile(evaluation);
        let x = scenario::run(s, &mut ws, setup, &mut NoProbe);
        let y = scenario::run(&b, &mut ws, setup, &mut NoProbe);
        assert_eq!(x.to_string(), y.to_string(), "{}", scenario::mode_name(evaluation));
        assert_eq!((x.errors, x.violations), (0, 0), "{}: {x}", scenario::mode_name(evaluation));
        assert_eq!(x.safe + x.fallback, scenario::STEPS as u32);
    }
    for sc in scenario::DEPLOYED {
        let x = scenario::run_deployed(s, &mut ws, &sc, &mut NoProbe);
        let y = scenario::run_deployed(&b, &mut ws, &sc, &mut NoProbe);
        assert_eq!(x.to_string(), y.to_string(), "{}", sc.name);
        assert_eq!(x.steps, sc.steps as u32, "{}: {x}", sc.name);
        assert!(x.first_certified.is_some(), "{}: never certified: {x}", sc.name);
        let zero = [
            x.errors,
            x.uncertified_after,
            x.delta_violations,
            x.collisions,
            x.bad_actions,
            x.odd_candidates,
        ];
        assert_eq!(zero, [0; 6], "{}: {x}", sc.name);
        assert!(x.max_candidates() <= scenario::DEPLOY_BUDGET, "{}: {x}", sc.name);
    }
}

/// The preset the firmware ships is the one stage 3's selection judges by and `evaluate`
/// deploys (with the pipeline's layer and `[safety]` keys): one `const`, compared with `==`;
/// and `evaluate --deploy reacher-i16-round` is the firmware's int16 round.
#[test]
fn the_firmware_the_selection_and_evaluate_deploy_the_same_preset() {
    use hcmpc_core::preset;
    use hcmpc_train::deploy::Settings;
    use hcmpc_train::evaluate::{self, Options};
    let cfg = Config::profile(Profile::Embedded);
    let plant = cfg.plant_bounds().unwrap();
    let layer = vec![cfg.stage3.delta];
    let firmware = scenario::deploy_config();
    assert_eq!(firmware, preset::SHIPPED.config);
    assert_eq!(Settings::selection(&cfg, layer.clone()).config(plant).unwrap(), firmware);
    let evaluated = evaluate::deployed_settings(&cfg, &Options::default(), layer.clone());
    assert_eq!(evaluated.preset, Some(preset::SHIPPED.name));
    assert_eq!(evaluated.config(plant).unwrap(), firmware);
    for p in preset::PRESETS {
        let opts = Options { deploy: Some(p.name.to_string()), ..Options::default() };
        let set = evaluate::deployed_settings(&cfg, &opts, layer.clone());
        assert_eq!((set.precision, set.config(plant).unwrap()), (p.precision, p.config), "{}", p.name);
    }
    let round = Options { deploy: Some("reacher-i16-round".into()), ..Options::default() };
    assert_eq!(
        evaluate::deployed_settings(&cfg, &round, layer.clone()).config(plant).unwrap(),
        scenario::round_config()
    );
    // An override is an override: the preset's own field changes and nothing else.
    let no_budget = Options { check_budget: Some(u32::MAX), ..round };
    let c = evaluate::deployed_settings(&cfg, &no_budget, layer).config(plant).unwrap();
    assert_eq!(
        c,
        hcmpc_core::supervisor::DeployConfig { check_budget: u32::MAX, ..scenario::round_config() }
    );
}

/// `evaluate`'s deployed controller (the trainer's `deploy::supervisor` of the shipped
/// settings, its workspace sized for every run) with f_θ as the plant, from the firmware
/// loops' starts with their seed, makes the firmware reference's decisions bit for bit.
#[test]
fn evaluate_with_the_model_as_plant_gives_the_firmware_checksums() {
    use hcmpc_core::arm::{ArmGeometry, ArmState};
    use hcmpc_core::policy::Task;
    use hcmpc_core::rng::{ControlRng, SeedableRng};
    use hcmpc_train::deploy;
    use hcmpc_train::evaluate::{self, Options};
    let cfg = Config::profile(Profile::Embedded);
    let set = evaluate::deployed_settings(&cfg, &Options::default(), vec![cfg.stage3.delta]);
    let c: &EmbeddedController = &CONTROLLER;
    let obstacles = scenario::obstacles().unwrap();
    let task = Task { goal: scenario::GOAL, obstacles: &obstacles };
    let mut fw_ws = boxed::<Rollouts<{ scenario::K }, { scenario::H }>>();
    let mut ws = boxed::<hcmpc_train::deploy::episodes::Workspace>();
    for sc in scenario::DEPLOYED {
        let reference = scenario::run_deployed(c, &mut fw_ws, &sc, &mut NoProbe);
        let mut sup = deploy::supervisor(cfg.plant_bounds().unwrap(), &set, ArmGeometry::REACHER).unwrap();
        let mut rng = ControlRng::seed_from_u64(scenario::PLANNER_SEED);
        let mut state = ArmState::from_array(sc.start);
        let mut hash = scenario::Checksum::NEW;
        for _ in 0..sc.steps {
            let d = sup.step_rng(c, &state, &task, &mut rng, &mut *ws).unwrap();
            hash.supervised(&d);
            state = c.dynamics.predict(&state, &d.action);
            for v in state.to_array() {
                hash.word(v.to_bits());
            }
        }
        assert_eq!(hash.0, reference.checksum, "{}", sc.name);
    }
}
