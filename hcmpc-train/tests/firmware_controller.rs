//! The firmware's committed controller (`examples/firmware/`, written by its `regenerate.sh`
//! from the trainer's pipeline): the generated source's `CONTROLLER` static, built at compile
//! time by the core's const constructors, is the blob's controller bit for bit, and the
//! exporter still writes exactly that source for that blob.

use hcmpc_core::blob::BlobView;
use hcmpc_core::controller::EmbeddedController;
use hcmpc_train::config::{Config, Profile};
use hcmpc_train::export;
use hcmpc_train::nn::boxed_zeroed;

#[rustfmt::skip]
#[path = "../../examples/firmware/src/controller.rs"]
mod firmware;

const BLOB: &[u8] = include_bytes!("../../examples/firmware/controller.blob");
const SOURCE: &str = include_str!("../../examples/firmware/src/controller.rs");

fn loaded() -> Box<EmbeddedController> {
    let view = BlobView::new_checked(BLOB).expect("the committed blob passes the checked view");
    let mut c = boxed_zeroed::<EmbeddedController>();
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
    let (s, b): (&EmbeddedController, _) = (&firmware::CONTROLLER, loaded());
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
    let (first, rest) = SOURCE.split_once('\n').unwrap();
    assert!(first.starts_with("// Committed by examples/firmware/regenerate.sh"), "{first}");
    assert!(rest == generated, "the exporter's output changed: run `bash examples/firmware/regenerate.sh`");
}
