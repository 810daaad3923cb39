//! What a refused blob says: the network, the contract field or the check that failed.

use super::*;

/// Which of the two networks an error is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Network {
    /// f_θ, `8 -> H1 -> H2 -> 4`.
    Dynamics,
    /// μ_φ, `O -> P1 -> P2 -> 2`.
    Policy,
}

/// Which part of the state/action/observation contract a blob breaks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ContractField {
    /// The state dimension is not [`STATE`] (4: q1, q2, qd1, qd2).
    StateDim,
    /// The action dimension is not [`ACTION`] (2).
    ActionDim,
    /// The observation kind code is not an [`ObservationKind`].
    ObservationKind,
    /// The observation size is not the kind's [`ObservationKind::dim`].
    ObservationSize,
    /// The control period dt is not finite and positive.
    ControlPeriod,
}

/// Why a blob was refused (or could not be written).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum BlobError {
    /// The bytes end before the length the header implies (or the output buffer is too short).
    Truncated,
    /// The first eight bytes are not [`MAGIC`].
    BadMagic,
    /// A format version this code does not read.
    UnsupportedVersion(u16),
    /// Flag bits this version does not define (version 1 defines none).
    UnsupportedFlags(u16),
    /// The header's CRC-32 does not match.
    HeaderCrc,
    /// The payload's CRC-32 does not match.
    PayloadCrc,
    /// A layer's `[inputs, outputs]` differ from what is expected: from the contract's fixed
    /// sizes, from the previous layer's outputs, or from the const sizes of the target.
    ShapeMismatch {
        /// The network.
        network: Network,
        /// Layer 0, 1 or 2 (input to output).
        layer: u8,
        /// `[inputs, outputs]` required.
        expected: [u32; 2],
        /// `[inputs, outputs]` in the blob.
        found: [u32; 2],
    },
    /// The state/action/observation contract or dt is not the one this code implements.
    BadContract(ContractField),
    /// An activation code that is not an [`Activation`].
    BadActivation {
        /// The network.
        network: Network,
        /// The code found.
        code: u16,
    },
    /// A payload value (statistic, weight or bias) is NaN or infinite.
    NonFiniteWeight {
        /// Byte offset of the value in the blob.
        offset: u32,
    },
    /// A normalizer, the geometry, the actuator range or the policy std was refused by the
    /// core's checked constructor (or, on writing, by [`Controller::check`]).
    BadParameter(ConfigError),
    /// Bytes follow the payload CRC.
    TrailingBytes,
    /// An int16 dynamics blob ([`quantized`]) loaded against an f32 blob other than the one
    /// it was quantized from (their payload CRCs differ).
    BaseMismatch,
    /// The int16 network was refused by the fixed-point loader (inconsistent scales, or an
    /// accumulator that could overflow).
    Quantized(crate::mlp::fixed::QuantError),
}

impl From<ConfigError> for BlobError {
    fn from(e: ConfigError) -> Self {
        BlobError::BadParameter(e)
    }
}

impl core::fmt::Display for Network {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Network::Dynamics => "dynamics",
            Network::Policy => "policy",
        })
    }
}

impl core::fmt::Display for ContractField {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            ContractField::StateDim => "state dimension is not 4",
            ContractField::ActionDim => "action dimension is not 2",
            ContractField::ObservationKind => "unknown observation kind code",
            ContractField::ObservationSize => "observation size differs from its kind's",
            ContractField::ControlPeriod => "control period dt is not finite and positive",
        })
    }
}

impl core::fmt::Display for BlobError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            BlobError::Truncated => f.write_str("blob truncated (or output buffer too short)"),
            BlobError::BadMagic => f.write_str("not a weight blob (bad magic)"),
            BlobError::UnsupportedVersion(v) => write!(f, "unsupported blob version {v}"),
            BlobError::UnsupportedFlags(x) => write!(f, "unsupported blob flags {x:#06x}"),
            BlobError::HeaderCrc => f.write_str("header CRC-32 mismatch"),
            BlobError::PayloadCrc => f.write_str("payload CRC-32 mismatch"),
            BlobError::ShapeMismatch { network, layer, expected, found } => write!(
                f,
                "{network} layer {layer} is {}x{} (in x out), expected {}x{}",
                found[0], found[1], expected[0], expected[1]
            ),
            BlobError::BadContract(c) => write!(f, "contract mismatch: {c}"),
            BlobError::BadActivation { network, code } => {
                write!(f, "{network} network: unknown activation code {code}")
            }
            BlobError::NonFiniteWeight { offset } => {
                write!(f, "non-finite payload value at byte {offset}")
            }
            BlobError::BadParameter(e) => write!(f, "parameter refused: {e}"),
            BlobError::TrailingBytes => f.write_str("bytes after the payload CRC"),
            BlobError::BaseMismatch => {
                f.write_str("int16 dynamics blob belongs to another controller (base payload CRC differs)")
            }
            BlobError::Quantized(e) => write!(f, "int16 network refused: {e}"),
        }
    }
}

impl core::error::Error for BlobError {
    fn source(&self) -> Option<&(dyn core::error::Error + 'static)> {
        match self {
            BlobError::BadParameter(e) => Some(e),
            BlobError::Quantized(e) => Some(e),
            _ => None,
        }
    }
}
