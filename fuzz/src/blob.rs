//! Target `blob`: `BlobView::new_checked`, `load_into` and `write` on arbitrary bytes,
//! mutations of valid blobs, and arbitrary (also invalid) controllers.
//!
//! # Properties (each a panic when violated)
//! * **B1 no panic** on any bytes, any mutation, any controller.
//! * **B2 accepted ⇒ round trip**: for an accepted blob, the accessors agree with the header;
//!   `load_into` succeeds exactly for the target whose const sizes equal the blob's shapes
//!   (`ShapeMismatch` for the others, which are left unchanged); the loaded controller has
//!   **finite weights and statistics of the stated shapes**, passes `Controller::check`, and
//!   `write` gives back the same bytes, bit for bit.
//! * **B3 document conformance (differential)**: `new_checked` accepts exactly what the
//!   independent reading of `docs/blob-format.md` (`blob_ref::validate`) accepts, and refuses
//!   with the error the document's validation order gives.
//! * **B4 the writer refuses what the reader would**: for any controller, `write` succeeds iff
//!   the reference encoding of its fields is accepted, and then writes exactly those bytes;
//!   a buffer one byte short gives `Truncated`.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, Ordering};

use arbitrary::Arbitrary;
use hcmpc_core::arm::ArmGeometry;
use hcmpc_core::blob::{self, BlobError, BlobView};
use hcmpc_core::controller::Controller;
use hcmpc_core::mlp::{Activation, Mlp};
use hcmpc_core::norm::Normalizer;
use hcmpc_core::policy::{ActionBounds, ObservationKind};
use hcmpc_core::rng::{ControlRng, Rng, SeedableRng};

use crate::blob_ref::{self, Order};
use crate::planner::boxed;
use crate::values::Wild;

#[derive(Arbitrary, Clone, Debug)]
pub enum BlobInput {
    /// Any bytes.
    Raw(Vec<u8>),
    /// Any bytes behind a valid magic and version.
    Prefixed(Vec<u8>),
    /// A valid blob of base `base % 4`, edited, resized, CRCs optionally recomputed.
    Mutate {
        base: u8,
        seed: u64,
        edits: Vec<Edit>,
        resize: Resize,
        fix_header_crc: bool,
        fix_payload_crc: bool,
    },
    /// A controller of base `base % 4` with faults, through `write` and the reference encoder.
    Encode { base: u8, seed: u64, faults: Vec<Fault> },
}

#[derive(Arbitrary, Clone, Debug)]
pub enum Edit {
    Byte {
        at: u16,
        value: u8,
    },
    Xor {
        at: u16,
        mask: u8,
    },
    /// One of the header's u16 fields (offsets 8..20, 96..100, 124..128).
    HeaderU16 {
        field: u8,
        value: u16,
    },
    /// One of the twelve layer sizes (offsets 72.., 100..).
    LayerSize {
        field: u8,
        value: u32,
    },
    /// A header f32 (offsets 20..72) or a payload value.
    HeaderF32 {
        field: u8,
        value: Wild,
    },
    PayloadF32 {
        index: u16,
        value: Wild,
    },
}

#[derive(Arbitrary, Clone, Debug)]
pub enum Resize {
    Keep,
    Truncate(u16),
    Extend(Vec<u8>),
    /// Shorten or lengthen the payload by 4·n bytes, keeping the CRC last.
    Values(i8),
}

#[derive(Arbitrary, Clone, Debug)]
pub enum Fault {
    Weight {
        index: u16,
        value: Wild,
    },
    PolicyStd(u8, Wild),
    Dt(Wild),
    ObservationKind,
    Geometry([Wild; 3]),
    ZeroGeometry,
    Bounds([Wild; 2], [Wild; 2]),
    ZeroBounds,
    /// Zero-filled normalizer storage (ε = 0): 0 input, 1 delta, 2 observation.
    ZeroNormalizer(u8),
    Activation(u8, u8),
}

static STRICT_OVERRIDE: AtomicBool = AtomicBool::new(false);

/// Tolerate no reported finding (as `HCMPC_FUZZ_STRICT=1` does); the replay test uses it for
/// `regressions/`.
pub fn set_strict(on: bool) {
    STRICT_OVERRIDE.store(on, Ordering::Relaxed);
}

pub fn strict() -> bool {
    static STRICT: OnceLock<bool> = OnceLock::new();
    STRICT_OVERRIDE.load(Ordering::Relaxed)
        || *STRICT.get_or_init(|| std::env::var_os("HCMPC_FUZZ_STRICT").is_some_and(|v| v == "1"))
}

// ------------------------------------------------------------------------------------------
// Base controllers.

fn fill(rng: &mut ControlRng, xs: &mut [f32], scale: f32) {
    for x in xs {
        *x = ((rng.next_u32() >> 8) as f32 / 16_777_216.0 * 2.0 - 1.0) * scale;
    }
}

fn random_mlp<const I: usize, const A: usize, const B: usize, const O: usize>(
    rng: &mut ControlRng,
    m: &mut Mlp<I, A, B, O>,
) {
    fill(rng, m.l1.weight.as_flattened_mut(), 0.5);
    fill(rng, &mut m.l1.bias, 0.1);
    fill(rng, m.l2.weight.as_flattened_mut(), 0.5);
    fill(rng, &mut m.l2.bias, 0.1);
    fill(rng, m.l3.weight.as_flattened_mut(), 0.5);
    fill(rng, &mut m.l3.bias, 0.1);
    m.l1.weight[0][0] = -0.0;
}

fn random_normalizer<const N: usize>(rng: &mut ControlRng, eps: f32) -> Normalizer<N> {
    let mut mean = [0.0; N];
    let mut std = [0.0; N];
    fill(rng, &mut mean, 3.0);
    fill(rng, &mut std, 2.0);
    std.iter_mut().for_each(|s| *s = s.abs());
    std[N - 1] = 0.0;
    Normalizer::new(mean, std, eps).expect("valid")
}

/// A valid controller with random weights.
pub fn random_controller<
    const O: usize,
    const H1: usize,
    const H2: usize,
    const P1: usize,
    const P2: usize,
>(
    seed: u64,
) -> Box<Controller<O, H1, H2, P1, P2>> {
    let mut c = boxed::<Controller<O, H1, H2, P1, P2>>();
    *c = Controller::ZERO;
    let mut rng = ControlRng::seed_from_u64(seed);
    random_mlp(&mut rng, &mut c.dynamics.net);
    random_mlp(&mut rng, &mut c.policy.mean);
    let acts = [Activation::Identity, Activation::Relu, Activation::Tanh];
    let r = rng.next_u32() as usize;
    c.dynamics.net.hidden = acts[r % 3];
    c.dynamics.net.output = acts[r / 3 % 3];
    c.policy.mean.hidden = acts[r / 9 % 3];
    c.policy.mean.output = acts[r / 27 % 3];
    c.dynamics.input = random_normalizer(&mut rng, 1e-8);
    c.dynamics.delta = random_normalizer(&mut rng, 1e-6);
    c.policy.obs_norm = random_normalizer(&mut rng, 1e-5);
    c.policy.obs = if O == 13 { ObservationKind::Reacher13 } else { ObservationKind::Reacher10 };
    c.policy_std = [0.7, 1.3];
    c.geometry = ArmGeometry::new(0.1, 0.11, 0.01).expect("valid");
    c.bounds = ActionBounds::new([-1.0, -2.0], [1.0, 0.5]).expect("valid");
    c.dt = 0.02;
    c
}

/// The four base shapes (observation, dynamics hidden, policy hidden).
macro_rules! with_base {
    ($base:expr, $f:ident $(, $arg:expr)*) => {
        match $base % 4 {
            0 => $f::<13, 16, 16, 8, 8>($($arg),*),
            1 => $f::<10, 2, 3, 2, 1>($($arg),*),
            2 => $f::<13, 4, 4, 4, 4>($($arg),*),
            _ => $f::<10, 1, 1, 1, 1>($($arg),*),
        }
    };
}

fn base_bytes<const O: usize, const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    seed: u64,
) -> Vec<u8> {
    let c = random_controller::<O, H1, H2, P1, P2>(seed);
    let mut out = vec![0u8; blob::encoded_len::<O, H1, H2, P1, P2>()];
    let n = blob::write(&*c, &mut out).expect("a valid controller is written");
    assert_eq!(n, out.len());
    out
}

/// A valid blob of one of the base shapes (also used to make the seed corpus).
pub fn valid_blob(base: u8, seed: u64) -> Vec<u8> {
    with_base!(base, base_bytes, seed)
}

// ------------------------------------------------------------------------------------------

pub fn run(input: &BlobInput) {
    match input {
        BlobInput::Raw(b) => check_bytes(b),
        BlobInput::Prefixed(b) => {
            let mut v = b"HCMPCBLB\x01\x00".to_vec();
            v.extend_from_slice(b);
            check_bytes(&v)
        }
        BlobInput::Mutate { base, seed, edits, resize, fix_header_crc, fix_payload_crc } => {
            let mut b = valid_blob(*base, *seed);
            mutate(&mut b, edits, resize, *fix_header_crc, *fix_payload_crc);
            check_bytes(&b)
        }
        BlobInput::Encode { base, seed, faults } => with_base!(*base, check_encode, *seed, faults),
    }
}

fn mutate(b: &mut Vec<u8>, edits: &[Edit], resize: &Resize, fix_header: bool, fix_payload: bool) {
    const U16_FIELDS: [usize; 10] = [8, 10, 12, 14, 16, 18, 96, 98, 124, 126];
    for e in edits.iter().take(16) {
        let n = b.len();
        match *e {
            Edit::Byte { at, value } => b[at as usize % n] = value,
            Edit::Xor { at, mask } => b[at as usize % n] ^= mask,
            Edit::HeaderU16 { field, value } => {
                let o = U16_FIELDS[field as usize % U16_FIELDS.len()];
                b[o..o + 2].copy_from_slice(&value.to_le_bytes());
            }
            Edit::LayerSize { field, value } => {
                let k = field as usize % 12;
                let o = if k < 6 { 72 + 4 * k } else { 100 + 4 * (k - 6) };
                b[o..o + 4].copy_from_slice(&value.to_le_bytes());
            }
            Edit::HeaderF32 { field, value } => {
                let o = 20 + 4 * (field as usize % 13);
                b[o..o + 4].copy_from_slice(&value.value().to_le_bytes());
            }
            Edit::PayloadF32 { index, value } => {
                let words = (n - 136) / 4;
                let o = 132 + 4 * (index as usize % words);
                b[o..o + 4].copy_from_slice(&value.value().to_le_bytes());
            }
        }
    }
    match resize {
        Resize::Keep => {}
        Resize::Truncate(n) => b.truncate(*n as usize % (b.len() + 1)),
        Resize::Extend(x) => b.extend_from_slice(&x[..x.len().min(64)]),
        Resize::Values(k) => {
            let crc: Vec<u8> = b[b.len() - 4..].to_vec();
            b.truncate(b.len() - 4);
            if *k < 0 {
                let cut = (4 * usize::from(k.unsigned_abs())).min(b.len() - 132);
                b.truncate(b.len() - cut);
            } else {
                b.extend(std::iter::repeat_n(0u8, 4 * *k as usize));
            }
            b.extend_from_slice(&crc);
        }
    }
    if fix_header && b.len() >= 132 {
        let crc = blob_ref::crc32(&b[..128]);
        b[128..132].copy_from_slice(&crc.to_le_bytes());
    }
    if fix_payload && b.len() >= 136 {
        let n = b.len();
        let crc = blob_ref::crc32(&b[132..n - 4]);
        b[n - 4..].copy_from_slice(&crc.to_le_bytes());
    }
}

/// B2 and B3 on one byte string.
pub fn check_bytes(b: &[u8]) {
    let got = BlobView::new_checked(b);
    let doc = blob_ref::validate(b, Order::DOCUMENT);
    let got_err = got.as_ref().err().copied();
    let doc_err = doc.as_ref().err().cloned();
    // Activation codes checked before shapes (fuzz/FINDINGS.md, finding 1) is fixed in
    // hcmpc-core; no departure is tolerated any more, with or without HCMPC_FUZZ_STRICT=1.
    let _ = strict();
    assert!(
        got_err == doc_err,
        "B3: new_checked = {got_err:?}, docs/blob-format.md says {doc_err:?} (len {})",
        b.len()
    );
    let (Ok(view), Ok(parsed)) = (got, doc) else { return };
    check_view(&view, &parsed, b);
}

fn check_view(view: &BlobView<'_>, p: &blob_ref::Parsed, b: &[u8]) {
    assert_eq!(view.as_bytes().len(), b.len());
    assert_eq!(view.version(), 1);
    assert_eq!(view.observation_kind() as u16, p.observation_code);
    assert_eq!(view.observation_size(), usize::from(p.obs_size));
    assert_eq!(view.dt().to_bits(), p.dt.to_bits());
    let g = view.geometry();
    assert_eq!([g.l1(), g.l2(), g.radius()].map(f32::to_bits), p.geometry.map(f32::to_bits));
    assert_eq!(view.bounds().low().map(f32::to_bits), p.low.map(f32::to_bits));
    assert_eq!(view.bounds().high().map(f32::to_bits), p.high.map(f32::to_bits));
    assert_eq!(view.policy_std().get().map(f32::to_bits), p.std.map(f32::to_bits));
    assert_eq!(view.eps().map(f32::to_bits), p.eps.map(f32::to_bits));
    let shape = |s: blob::NetShape| s.layers.map(|l| [l.inputs, l.outputs]);
    assert_eq!(shape(view.dynamics_shape()), p.dynamics);
    assert_eq!(shape(view.policy_shape()), p.policy);
    let d = view.dynamics_shape();
    assert_eq!((d.hidden as u16, d.output as u16), p.dynamics_acts);
    let q = view.policy_shape();
    assert_eq!((q.hidden as u16, q.output as u16), p.policy_acts);
    assert_eq!(view.payload_crc(), p.payload_crc);
    // B2 for each known target type: exactly the matching one loads.
    let mut loaded = 0;
    loaded += load_and_round_trip::<13, 16, 16, 8, 8>(view, b);
    loaded += load_and_round_trip::<10, 2, 3, 2, 1>(view, b);
    loaded += load_and_round_trip::<13, 4, 4, 4, 4>(view, b);
    loaded += load_and_round_trip::<10, 1, 1, 1, 1>(view, b);
    loaded += load_and_round_trip::<10, 16, 16, 8, 8>(view, b);
    loaded += load_and_round_trip::<13, 2, 3, 2, 1>(view, b);
    assert!(loaded <= 1);
}

fn finite_stats<const N: usize>(n: &Normalizer<N>) -> bool {
    n.mean().iter().all(|m| m.is_finite())
        && n.std().iter().all(|s| s.is_finite() && *s >= 0.0)
        && n.eps().is_finite()
        && n.eps() > 0.0
}

fn load_and_round_trip<const O: usize, const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    view: &BlobView<'_>,
    b: &[u8],
) -> usize {
    let matches = view.dynamics_shape().layers.map(|l| [l.inputs as usize, l.outputs as usize])
        == [[8, H1], [H1, H2], [H2, 4]]
        && view.policy_shape().layers.map(|l| [l.inputs as usize, l.outputs as usize])
            == [[O, P1], [P1, P2], [P2, 2]];
    let mut c = random_controller::<O, H1, H2, P1, P2>(99);
    let before = c.clone();
    let r = view.load_into(&mut *c);
    if !matches {
        assert!(matches!(r, Err(BlobError::ShapeMismatch { .. })), "B2: load into a different shape: {r:?}");
        assert!(*c == *before, "B2: a refused load changed the target");
        return 0;
    }
    assert_eq!(r, Ok(()), "B2: a checked blob of matching shapes failed to load");
    assert_eq!(view.check_shapes::<O, H1, H2, P1, P2>(), Ok(()));
    // Finite weights and statistics of the stated shapes.
    assert!(c.dynamics.net.is_finite() && c.policy.mean.is_finite(), "B2: loaded weights not finite");
    assert!(
        finite_stats(&c.dynamics.input)
            && finite_stats(&c.dynamics.delta)
            && finite_stats(&c.policy.obs_norm)
    );
    assert!(c.policy_std.iter().all(|s| s.is_finite() && *s > 0.0) && c.dt.is_finite() && c.dt > 0.0);
    assert_eq!(c.check(), Ok(()), "B2: loaded controller fails Controller::check");
    assert_eq!(c.policy.obs.dim(), O);
    assert_eq!(
        (c.dynamics.net.hidden, c.dynamics.net.output),
        (view.dynamics_shape().hidden, view.dynamics_shape().output)
    );
    assert_eq!(
        (c.policy.mean.hidden, c.policy.mean.output),
        (view.policy_shape().hidden, view.policy_shape().output)
    );
    // Round trip, bit for bit.
    let mut out = vec![0u8; b.len()];
    assert_eq!(blob::write(&*c, &mut out), Ok(b.len()), "B2: writing a loaded controller failed");
    assert!(out == b, "B2: write(load(blob)) differs from the blob");
    assert_eq!(blob_ref::encode(&*c), b, "B2: the loaded fields do not lay out as the blob");
    1
}

fn check_encode<const O: usize, const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    seed: u64,
    faults: &[Fault],
) {
    let mut c = random_controller::<O, H1, H2, P1, P2>(seed);
    for f in faults.iter().take(8) {
        apply_fault(&mut c, f);
    }
    let reference = blob_ref::encode(&*c);
    let n = blob::encoded_len::<O, H1, H2, P1, P2>();
    assert_eq!(reference.len(), n);
    let mut out = vec![0u8; n];
    let w = blob::write(&*c, &mut out);
    let doc = blob_ref::validate(&reference, Order::DOCUMENT);
    let code = BlobView::new_checked(&reference);
    match w {
        Ok(len) => {
            assert_eq!(len, n);
            assert!(out == reference, "B4: write's bytes differ from the documented layout");
            assert!(
                doc.is_ok() && code.is_ok(),
                "B4: write accepted what the reader refuses: {doc:?} / {:?}",
                code.err()
            );
            let mut short = vec![0u8; n - 1];
            assert_eq!(blob::write(&*c, &mut short), Err(BlobError::Truncated), "B4: short buffer");
            check_bytes(&out);
        }
        Err(e) => {
            assert!(out.iter().all(|x| *x == 0), "B4: write refused ({e:?}) but wrote bytes");
            assert!(code.is_err(), "B4: write refused ({e:?}) a controller whose bytes the reader accepts");
            check_bytes(&reference);
        }
    }
}

fn apply_fault<const O: usize, const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    c: &mut Controller<O, H1, H2, P1, P2>,
    f: &Fault,
) {
    match *f {
        Fault::Weight { index, value } => {
            let d = &mut c.dynamics.net;
            let p = &mut c.policy.mean;
            let all: Vec<&mut f32> =
                d.l1.weight
                    .as_flattened_mut()
                    .iter_mut()
                    .chain(d.l1.bias.iter_mut())
                    .chain(d.l2.weight.as_flattened_mut())
                    .chain(d.l2.bias.iter_mut())
                    .chain(d.l3.weight.as_flattened_mut())
                    .chain(d.l3.bias.iter_mut())
                    .chain(p.l1.weight.as_flattened_mut())
                    .chain(p.l1.bias.iter_mut())
                    .chain(p.l2.weight.as_flattened_mut())
                    .chain(p.l2.bias.iter_mut())
                    .chain(p.l3.weight.as_flattened_mut())
                    .chain(p.l3.bias.iter_mut())
                    .collect();
            let n = all.len();
            if let Some(x) = all.into_iter().nth(index as usize % n) {
                *x = value.value();
            }
        }
        Fault::PolicyStd(i, v) => c.policy_std[i as usize % 2] = v.value(),
        Fault::Dt(v) => c.dt = v.value(),
        Fault::ObservationKind => {
            c.policy.obs = match c.policy.obs {
                ObservationKind::Reacher10 => ObservationKind::Reacher13,
                ObservationKind::Reacher13 => ObservationKind::Reacher10,
            }
        }
        Fault::Geometry(g) => {
            if let Ok(x) = ArmGeometry::new(g[0].value(), g[1].value(), g[2].value()) {
                c.geometry = x;
            }
        }
        // SAFETY (both): plain f32 fields (`#[repr(C)]`); all-zero is a valid value, and
        // exactly what a `Zeroable` heap allocation of a controller holds before it is set.
        Fault::ZeroGeometry => c.geometry = unsafe { core::mem::zeroed() },
        Fault::Bounds(l, h) => {
            if let Ok(b) = ActionBounds::new([l[0].value(), l[1].value()], [h[0].value(), h[1].value()]) {
                c.bounds = b;
            }
        }
        Fault::ZeroBounds => c.bounds = unsafe { core::mem::zeroed() },
        // SAFETY: Normalizer is Zeroable (f32 arrays).
        Fault::ZeroNormalizer(k) => match k % 3 {
            0 => c.dynamics.input = unsafe { core::mem::zeroed() },
            1 => c.dynamics.delta = unsafe { core::mem::zeroed() },
            _ => c.policy.obs_norm = unsafe { core::mem::zeroed() },
        },
        Fault::Activation(net, code) => {
            let a = match code % 3 {
                0 => Activation::Identity,
                1 => Activation::Relu,
                _ => Activation::Tanh,
            };
            match net % 4 {
                0 => c.dynamics.net.hidden = a,
                1 => c.dynamics.net.output = a,
                2 => c.policy.mean.hidden = a,
                _ => c.policy.mean.output = a,
            }
        }
    }
}
