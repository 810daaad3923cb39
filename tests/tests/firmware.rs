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
use hcmpc_train::export;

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
    let provenance = hcmpc_train::stage3::run::hcmpc_provenance(&cfg);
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
