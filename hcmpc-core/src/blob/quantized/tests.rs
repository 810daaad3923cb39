#![allow(clippy::indexing_slicing, clippy::unwrap_used, clippy::panic, clippy::arithmetic_side_effects)]
extern crate std;

use super::*;
use crate::arm::ArmState;
use crate::blob::crc32;
use crate::blob::tests::{SMALL_LEN, Small, random};
use crate::dynamics::Model;
use crate::mlp::fixed::QuantError;
use rand_core::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::vec::Vec;

const LEN: usize = encoded_len::<16, 16>();
const OFF_VERSION: usize = 8;

fn u(rng: &mut Xoshiro256PlusPlus) -> f32 {
    (rng.next_u32() >> 8) as f32 / 16_777_216.0 * 2.0 - 1.0
}

/// The small test controller's f32 blob, its dynamics quantized on random state-action
/// pairs, and that network's int16 blob.
fn blobs() -> (Small, [u8; SMALL_LEN], QuantizedDynamics<16, 16>, [u8; LEN]) {
    // The blob tests' controller, with an input normalizer whose every feature varies (theirs
    // has a constant one, which normalizes to ±1/ε: no int16 scale holds that).
    let mut c = Small::ZERO;
    random(7, &mut c);
    c.dynamics.input = Normalizer::new([0.0; 8], [0.7, 0.7, 0.7, 0.7, 3.0, 3.0, 0.6, 0.6], 1e-8).unwrap();
    let mut f32_blob = [0u8; SMALL_LEN];
    crate::blob::write(&c, &mut f32_blob).unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
    let calib: Vec<_> = (0..400)
        .map(|_| {
            let s = ArmState::from_array([
                u(&mut rng) * 3.0,
                u(&mut rng) * 3.0,
                u(&mut rng) * 5.0,
                u(&mut rng) * 5.0,
            ]);
            QuantizedDynamics::calibration_input(&c.dynamics, &s, &[u(&mut rng), u(&mut rng)])
        })
        .collect();
    let q = QuantizedDynamics::quantize(&c.dynamics, &calib).unwrap();
    let base = BlobView::new_checked(&f32_blob).unwrap();
    let mut buf = [0u8; LEN];
    assert_eq!(write(&q, base.payload_crc(), &mut buf), Ok(LEN));
    (c, f32_blob, q, buf)
}

fn fix_header_crc(b: &mut [u8]) {
    let crc = crc32(&b[..OFF_HEADER_CRC]);
    b[OFF_HEADER_CRC..HEADER_LEN].copy_from_slice(&crc.to_le_bytes());
}
fn fix_payload_crc(b: &mut [u8]) {
    let n = b.len();
    let crc = crc32(&b[HEADER_LEN..n - CRC_LEN]);
    b[n - CRC_LEN..].copy_from_slice(&crc.to_le_bytes());
}

fn load(q: &[u8], base: &[u8]) -> Result<QuantizedDynamics<16, 16>, BlobError> {
    let base = BlobView::new_checked(base).unwrap();
    let mut out = QuantizedDynamics::<16, 16>::ZERO;
    QuantizedView::new_checked(q)?.load_into(&base, &mut out)?;
    Ok(out)
}

#[test]
fn round_trip_is_the_quantized_network_bit_for_bit() {
    let (c, f32_blob, q, buf) = blobs();
    assert_eq!(LEN, 60 + (16 * 8 * 2 + 16 * 4) + (16 * 16 * 2 + 16 * 4) + (4 * 16 * 2 + 4 * 4) + 4);
    let back = load(&buf, &f32_blob).unwrap();
    assert_eq!(back, q);
    // The loaded model predicts what the quantized one does, near the f32 model.
    let s = ArmState::from_array([0.3, -1.2, 2.0, -0.5]);
    let a = [0.4, -0.9];
    assert_eq!(
        back.predict(&s, &a).to_array().map(f32::to_bits),
        q.predict(&s, &a).to_array().map(f32::to_bits)
    );
    let (pf, pq) = (c.dynamics.predict(&s, &a).to_array(), back.predict(&s, &a).to_array());
    assert!(pf.iter().zip(&pq).all(|(x, y)| (x - y).abs() < 1e-2), "{pf:?} vs {pq:?}");
    // Written twice, the same bytes.
    let mut again = [0u8; LEN];
    write(&q, BlobView::new_checked(&f32_blob).unwrap().payload_crc(), &mut again).unwrap();
    assert_eq!(again, buf);
    assert_eq!(write(&q, 0, &mut again[..LEN - 1]), Err(BlobError::Truncated));
}

#[test]
fn another_controller_is_refused() {
    let (_, _, _, buf) = blobs();
    let mut other = Small::ZERO;
    random(8, &mut other);
    let mut other_blob = [0u8; SMALL_LEN];
    crate::blob::write(&other, &mut other_blob).unwrap();
    assert_eq!(load(&buf, &other_blob), Err(BlobError::BaseMismatch));
}

#[test]
fn every_truncation_corruption_and_trailing_byte_is_refused() {
    let (_, f32_blob, _, buf) = blobs();
    for n in 0..LEN {
        assert!(QuantizedView::new_checked(&buf[..n]).is_err(), "truncated to {n}");
    }
    let mut long = buf.to_vec();
    long.push(0);
    assert_eq!(QuantizedView::new_checked(&long).err(), Some(BlobError::TrailingBytes));
    // A flipped bit anywhere: refused by a CRC (or the magic), never loaded.
    for i in 0..LEN {
        let mut b = buf;
        b[i] ^= 0x10;
        assert!(load(&b, &f32_blob).is_err(), "bit flip at byte {i} was loaded");
    }
    let mut b = buf;
    b[0] = b'X';
    assert_eq!(QuantizedView::new_checked(&b).err(), Some(BlobError::BadMagic));
    let mut b = buf;
    b[OFF_VERSION] = 2;
    assert_eq!(QuantizedView::new_checked(&b).err(), Some(BlobError::UnsupportedVersion(2)));
    let mut b = buf;
    b[OFF_FLAGS] = 1;
    fix_header_crc(&mut b);
    assert_eq!(QuantizedView::new_checked(&b).err(), Some(BlobError::UnsupportedFlags(1)));
    let mut b = buf;
    b[OFF_FRACS + 3] = 7; // a reserved byte
    fix_header_crc(&mut b);
    assert_eq!(QuantizedView::new_checked(&b).err(), Some(BlobError::UnsupportedFlags(7)));
    // The f32 blob itself is not an int16 one.
    assert_eq!(QuantizedView::new_checked(&f32_blob).err(), Some(BlobError::BadMagic));
}

#[test]
fn shapes_scales_and_overflow_are_the_loaders_to_refuse() {
    let (_, f32_blob, _, buf) = blobs();
    let base = BlobView::new_checked(&f32_blob).unwrap();
    let view = QuantizedView::new_checked(&buf).unwrap();
    // Other const sizes.
    let mut wide = QuantizedDynamics::<16, 32>::ZERO;
    assert!(matches!(view.load_into(&base, &mut wide), Err(BlobError::ShapeMismatch { .. })));
    // A hidden layer that does not chain (header edited, CRC fixed).
    let mut b = buf;
    b[OFF_NET + 8..OFF_NET + 12].copy_from_slice(&17u32.to_le_bytes());
    fix_header_crc(&mut b);
    assert!(matches!(QuantizedView::new_checked(&b), Err(BlobError::ShapeMismatch { .. })));
    // Scales that do not chain: layer 1's in_frac is not layer 0's out_frac.
    let mut b = buf;
    b[OFF_FRACS + 4] = b[OFF_FRACS + 2].wrapping_add(1);
    fix_header_crc(&mut b);
    assert_eq!(load(&b, &f32_blob), Err(BlobError::Quantized(QuantError::Scale { layer: 1 })));
    // Every weight and bias of layer 0 at its extreme: the accumulators could overflow.
    let mut b = buf;
    let weights = HEADER_LEN..HEADER_LEN + 16 * 8 * 2;
    for w in b[weights.clone()].chunks_mut(2) {
        w.copy_from_slice(&i16::MAX.to_le_bytes());
    }
    for x in b[weights.end..weights.end + 16 * 4].chunks_mut(4) {
        x.copy_from_slice(&(i32::MAX / 2).to_le_bytes());
    }
    fix_payload_crc(&mut b);
    assert!(matches!(load(&b, &f32_blob), Err(BlobError::Quantized(QuantError::Overflow { layer: 0, .. }))));
    // On error the target is unchanged.
    let mut out = QuantizedDynamics::<16, 16>::ZERO;
    let _ = QuantizedView::new_checked(&b).unwrap().load_into(&base, &mut out);
    assert_eq!(out, QuantizedDynamics::<16, 16>::ZERO);
}
