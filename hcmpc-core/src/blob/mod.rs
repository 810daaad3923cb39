//! The weight blob: one trained [`Controller`] as a versioned little-endian byte string.
//! The format is specified byte by byte in `docs/blob-format.md`.
//!
//! Reading follows smoltcp's `new_checked` pattern: [`BlobView::new_checked`] validates the
//! whole blob once (magic, version, flags, lengths, both CRC-32s, the state/action/observation
//! contract, layer shapes, activation codes, every parameter through the core's checked
//! constructors, and the finiteness of every payload value). After that no accessor can fail,
//! and [`BlobView::load_into`] can only refuse a blob whose shapes differ from the const sizes
//! of the target [`Controller`] — checked before anything is written, so a refused load leaves
//! the target untouched. Nothing here allocates, indexes unchecked or panics.
//!
//! Writing ([`write()`], [`encoded_len`]) is allocation-free too: the trainer's export and the
//! tests use it, and `write` followed by `load_into` reproduces a controller bit for bit.
//!
//! ```
//! use hcmpc_core::blob::{self, BlobView};
//! use hcmpc_core::controller::Controller;
//! use hcmpc_core::norm::{EPSILON, Normalizer};
//! use hcmpc_core::policy::ObservationKind;
//!
//! let mut c = Controller::<13, 4, 4, 4, 4>::ZERO;
//! c.dynamics.input = Normalizer::new([0.0; 8], [1.0; 8], EPSILON).unwrap();
//! c.dynamics.delta = Normalizer::new([0.0; 4], [1.0; 4], EPSILON).unwrap();
//! c.policy.obs_norm = Normalizer::new([0.0; 13], [1.0; 13], EPSILON).unwrap();
//! c.policy.obs = ObservationKind::Reacher13;
//!
//! let mut bytes = [0u8; blob::encoded_len::<13, 4, 4, 4, 4>()];
//! let n = blob::write(&c, &mut bytes).unwrap();
//! let view = BlobView::new_checked(&bytes[..n]).unwrap();
//! let mut loaded = Controller::<13, 4, 4, 4, 4>::ZERO;
//! view.load_into(&mut loaded).unwrap();
//! assert_eq!(loaded, c);
//! ```
#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::arm::ActionBounds;
use crate::arm::ArmGeometry;
use crate::controller::Controller;
use crate::dynamics::{ACTION, FEATURES, STATE};
use crate::error::ConfigError;
use crate::mlp::{Activation, Dense, Mlp};
use crate::norm::Normalizer;
use crate::policy::{ObservationKind, PolicyStd};

pub mod quantized;

/// The first eight bytes of every blob.
pub const MAGIC: [u8; 8] = *b"HCMPCBLB";
/// The format version this code reads and writes.
pub const VERSION: u16 = 1;
/// Bytes of the version-1 header, its CRC-32 included.
pub const HEADER_LEN: usize = 132;
/// Bytes of a CRC-32 field.
pub const CRC_LEN: usize = 4;

// Header field offsets (version 1); see docs/blob-format.md.
const OFF_VERSION: usize = 8;
const OFF_FLAGS: usize = 10;
const OFF_STATE_DIM: usize = 12;
const OFF_ACTION_DIM: usize = 14;
const OFF_OBS_KIND: usize = 16;
const OFF_OBS_SIZE: usize = 18;
const OFF_DT: usize = 20;
const OFF_GEOMETRY: usize = 24;
const OFF_LOW: usize = 36;
const OFF_HIGH: usize = 44;
const OFF_STD: usize = 52;
const OFF_EPS: usize = 60;
const OFF_DYNAMICS: usize = 72;
const OFF_POLICY: usize = 100;
const OFF_HEADER_CRC: usize = 128;
/// Bytes of one network descriptor: three `(in, out)` u32 pairs, two u16 activation codes.
const NET_DESC_LEN: usize = 28;

mod bytes;
mod crc;
mod error;
mod shape;
mod view;
mod write;

use bytes::*;
pub use crc::*;
pub use error::*;
pub use shape::*;
pub use view::*;
pub use write::*;

const _: () = assert!(OFF_POLICY + NET_DESC_LEN == OFF_HEADER_CRC);
const _: () = assert!(OFF_DYNAMICS + NET_DESC_LEN == OFF_POLICY);
const _: () = assert!(OFF_HEADER_CRC + CRC_LEN == HEADER_LEN);

#[cfg(test)]
#[allow(
    clippy::indexing_slicing,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::arithmetic_side_effects
)]
pub(crate) mod tests;
