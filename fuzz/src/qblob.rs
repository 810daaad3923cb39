//! Target `qblob`: the int16 dynamics blob (`hcmpc_core::blob::quantized`):
//! `QuantizedView::new_checked` and `load_into` on arbitrary bytes and on mutations of a valid
//! blob, against a valid f32 base blob and a foreign one.
//!
//! # Properties (each a panic when violated)
//! * **Q1 no panic** on any bytes, any mutation.
//! * **Q2 accepted ⇒ round trip**: a blob that `new_checked` accepts and `load_into` loads
//!   is written back by `write` to the same bytes, bit for bit, and the loaded network
//!   predicts without panicking (its output is always finite by construction; that the
//!   integer sums are exact is the overflow proof's, tested against an i64 reference in
//!   `hcmpc-core/src/mlp/fixed/tests.rs`).
//! * **Q3 refused ⇒ untouched**: when `load_into` refuses, the target is unchanged.
//! * **Q4 the base is checked**: against a foreign f32 blob, `load_into` never succeeds.

use std::sync::OnceLock;

use arbitrary::Arbitrary;
use hcmpc_core::arm::ArmState;
use hcmpc_core::blob::quantized::{self, QuantizedView};
use hcmpc_core::blob::{self, BlobView};
use hcmpc_core::controller::Controller;
use hcmpc_core::dynamics::Model;
use hcmpc_core::mlp::Activation;
use hcmpc_core::norm::Normalizer;
use hcmpc_core::qdynamics::QuantizedDynamics;
use hcmpc_core::rng::{ControlRng, Rng, SeedableRng};

use crate::planner::boxed;

#[derive(Arbitrary, Clone, Debug)]
pub enum QBlobInput {
    /// Any bytes.
    Raw(Vec<u8>),
    /// Any bytes behind a valid magic and version.
    Prefixed(Vec<u8>),
    /// The valid int16 blob, edited, resized, CRCs optionally recomputed; loaded against the
    /// base it was quantized from, or (`foreign`) another one.
    Mutate { edits: Vec<(u16, u8)>, cut: Option<u16>, extend: Vec<u8>, fix_crcs: bool, foreign: bool },
}

type Base = Controller<13, 16, 16, 8, 8>;
type Q = QuantizedDynamics<16, 16>;
const HEADER_LEN: usize = quantized::HEADER_LEN;

fn u(rng: &mut ControlRng) -> f32 {
    (rng.next_u32() >> 8) as f32 / 16_777_216.0 * 2.0 - 1.0
}

/// A controller of `seed` whose f32 blob is valid and whose dynamics quantize.
fn base_controller(seed: u64) -> Box<Base> {
    let mut rng = ControlRng::seed_from_u64(seed);
    let mut c = boxed::<Base>();
    c.dynamics.net.l1.weight.as_flattened_mut().iter_mut().for_each(|w| *w = u(&mut rng) * 0.5);
    c.dynamics.net.l2.weight.as_flattened_mut().iter_mut().for_each(|w| *w = u(&mut rng) * 0.3);
    c.dynamics.net.l3.weight.as_flattened_mut().iter_mut().for_each(|w| *w = u(&mut rng) * 0.3);
    c.policy.mean.l1.weight.as_flattened_mut().iter_mut().for_each(|w| *w = u(&mut rng) * 0.3);
    c.policy.mean.l2.weight.as_flattened_mut().iter_mut().for_each(|w| *w = u(&mut rng) * 0.3);
    c.policy.mean.l3.weight.as_flattened_mut().iter_mut().for_each(|w| *w = u(&mut rng) * 0.3);
    c.dynamics.net.hidden = Activation::Relu;
    c.policy.mean.hidden = Activation::Tanh;
    c.policy.mean.output = Activation::Tanh;
    c.dynamics.input = Normalizer::new([0.0; 8], [0.7, 0.7, 0.7, 0.7, 3.0, 3.0, 0.6, 0.6], 1e-8).unwrap();
    c.dynamics.delta = Normalizer::new([0.0; 4], [0.01, 0.01, 0.3, 0.3], 1e-8).unwrap();
    c.policy.obs_norm = Normalizer::new([0.0; 13], [1.0; 13], 1e-8).unwrap();
    c.policy.obs = hcmpc_core::policy::ObservationKind::Reacher13;
    c.policy_std = [0.2, 0.2];
    c.geometry = hcmpc_core::arm::ArmGeometry::REACHER;
    c.bounds = hcmpc_core::policy::ActionBounds::UNIT;
    c.dt = 0.02;
    c
}

struct Fixture {
    base: Vec<u8>,
    foreign: Vec<u8>,
    qblob: Vec<u8>,
}

fn f32_blob(c: &Base) -> Vec<u8> {
    let mut out = vec![0u8; blob::encoded_len::<13, 16, 16, 8, 8>()];
    blob::write(c, &mut out).expect("the fixture's controller is valid");
    out
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let c = base_controller(1);
        let mut rng = ControlRng::seed_from_u64(2);
        let calib: Vec<[f32; 8]> = (0..256)
            .map(|_| {
                let s = ArmState::from_array([
                    u(&mut rng) * 3.0,
                    u(&mut rng) * 3.0,
                    u(&mut rng) * 5.0,
                    u(&mut rng) * 5.0,
                ]);
                Q::calibration_input(&c.dynamics, &s, &[u(&mut rng), u(&mut rng)])
            })
            .collect();
        let q = Q::quantize(&c.dynamics, &calib).expect("the fixture quantizes");
        let base = f32_blob(&c);
        let crc = BlobView::new_checked(&base).unwrap().payload_crc();
        let mut qblob = vec![0u8; quantized::encoded_len::<16, 16>()];
        quantized::write(&q, crc, &mut qblob).unwrap();
        Fixture { base, foreign: f32_blob(&base_controller(3)), qblob }
    })
}

fn fix_crcs(b: &mut [u8]) {
    if b.len() < HEADER_LEN + 4 {
        return;
    }
    let crc = blob::crc32(&b[..HEADER_LEN - 4]);
    b[HEADER_LEN - 4..HEADER_LEN].copy_from_slice(&crc.to_le_bytes());
    let n = b.len();
    let crc = blob::crc32(&b[HEADER_LEN..n - 4]);
    b[n - 4..].copy_from_slice(&crc.to_le_bytes());
}

fn check(bytes: &[u8], foreign: bool) {
    let fx = fixture();
    let base_bytes = if foreign { &fx.foreign } else { &fx.base };
    let base = BlobView::new_checked(base_bytes).expect("the fixture's base is valid");
    let Ok(view) = QuantizedView::new_checked(bytes) else { return };
    // A sentinel target: any change on a refusal shows.
    let mut q = boxed::<Q>();
    let sentinel = boxed::<Q>();
    match view.load_into(&base, &mut q) {
        Err(e) => {
            assert!(*q == *sentinel, "Q3: load_into refused ({e}) but changed the target");
        }
        Ok(()) => {
            assert!(!foreign, "Q4: loaded against a foreign base");
            let mut back = vec![0u8; quantized::encoded_len::<16, 16>()];
            let n = quantized::write(&q, view.base_crc(), &mut back).expect("Q2: a loaded network writes");
            assert_eq!(&back[..n], bytes, "Q2: write(load(b)) != b");
            let s = ArmState::from_array([1.0, -2.0, 4.0, -3.0]);
            let p = q.predict(&s, &[1.0, -1.0]);
            assert!(p.is_finite(), "Q2: a loaded network predicts {p:?}");
        }
    }
    // Other const sizes are refused, never loaded.
    let mut wide = boxed::<QuantizedDynamics<16, 32>>();
    assert!(!matches!(view.load_into(&base, &mut wide), Ok(())), "Q2: a 16x16 network loaded as 16x32");
}

pub fn run(input: &QBlobInput) {
    match input {
        QBlobInput::Raw(b) => check(b, false),
        QBlobInput::Prefixed(b) => {
            let mut v = b"HCMPCQ16\x01\x00".to_vec();
            v.extend_from_slice(b);
            check(&v, false)
        }
        QBlobInput::Mutate { edits, cut, extend, fix_crcs: fix, foreign } => {
            let mut b = fixture().qblob.clone();
            for &(at, x) in edits.iter().take(16) {
                let n = b.len();
                b[at as usize % n] ^= x;
            }
            if let Some(c) = cut {
                b.truncate(*c as usize % (b.len() + 1));
            }
            b.extend_from_slice(&extend[..extend.len().min(64)]);
            if *fix {
                fix_crcs(&mut b);
            }
            check(&b, *foreign)
        }
    }
}
