//! The firmware's trained controller, both forms of one export (`examples/firmware/regenerate.sh`
//! writes them from a pipeline run of the embedded profile; `ci.sh` checks they are what the
//! trainer exports): the Rust source's [`CONTROLLER`], a `static` built at compile time (flash),
//! and the weight [`BLOB`] (`docs/blob-format.md`). The firmware runs on the first and checks
//! it against the second; `tests/tests/firmware.rs` checks both on the host.
#![no_std]

use hcmpc_core::blob;

#[rustfmt::skip]
mod weights;
pub use weights::*;

/// Bytes of a blob of [`ExportedController`] (`Controller<13, 64, 64, 32, 32>`).
pub const BLOB_LEN: usize = blob::encoded_len::<13, 64, 64, 32, 32>();

/// The weight blob. A blob of another size does not compile.
pub static BLOB: [u8; BLOB_LEN] = *include_bytes!("../controller.blob");

/// The repository README's firmware snippet, compiled and run as a doctest of the crate that
/// holds the trained blob it loads.
#[cfg(doctest)]
#[doc = include_str!("../../../README.md")]
pub struct ReadmeSnippet;
