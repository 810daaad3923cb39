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

// ---------------------------------------------------------------------------------------------
// CRC-32 (IEEE 802.3): reflected, polynomial 0xEDB88320, init and xorout 0xFFFFFFFF.

const CRC_TABLE: [u32; 256] = crc_table();

// Evaluated at compile time only: an out-of-range index or an overflow would be a build
// error, not a run-time panic.
#[allow(clippy::indexing_slicing, clippy::arithmetic_side_effects)]
const fn crc_table() -> [u32; 256] {
    let mut table = [0u32; 256];
    let mut n = 0;
    while n < 256 {
        let mut c = n as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
            k += 1;
        }
        table[n] = c;
        n += 1;
    }
    table
}

/// Running CRC-32 state.
#[derive(Clone, Copy)]
struct Crc32(u32);

impl Crc32 {
    const fn new() -> Self {
        Self(0xFFFF_FFFF)
    }
    fn update(&mut self, bytes: &[u8]) {
        let mut c = self.0;
        for b in bytes {
            let i = usize::from((c as u8) ^ b);
            // i < 256: the lookup always hits.
            c = CRC_TABLE.get(i).copied().unwrap_or(0) ^ (c >> 8);
        }
        self.0 = c;
    }
    const fn finish(self) -> u32 {
        self.0 ^ 0xFFFF_FFFF
    }
}

/// CRC-32 (IEEE 802.3, the zlib/PNG/Ethernet one) of `bytes`: `crc32(b"123456789") ==
/// 0xCBF43926`.
pub fn crc32(bytes: &[u8]) -> u32 {
    let mut c = Crc32::new();
    c.update(bytes);
    c.finish()
}

// ---------------------------------------------------------------------------------------------
// Shapes and lengths.

/// One dense layer's size.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct LayerShape {
    /// Inputs per output.
    pub inputs: u32,
    /// Outputs.
    pub outputs: u32,
}

impl LayerShape {
    /// f32 values the layer stores: `outputs x inputs` weights and `outputs` biases.
    fn values(self) -> Option<u64> {
        let o = u64::from(self.outputs);
        o.checked_mul(u64::from(self.inputs))?.checked_add(o)
    }
    fn pair(self) -> [u32; 2] {
        [self.inputs, self.outputs]
    }
}

/// A network's three layer shapes (input to output) and activations.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct NetShape {
    /// Input to first hidden, first to second hidden, second hidden to output.
    pub layers: [LayerShape; 3],
    /// Activation of both hidden layers.
    pub hidden: Activation,
    /// Activation of the output layer.
    pub output: Activation,
}

/// A shape as u32, saturating (a size above u32::MAX can never match a blob's).
fn size32(n: usize) -> u32 {
    u32::try_from(n).unwrap_or(u32::MAX)
}

const fn layer_len(inputs: usize, outputs: usize) -> usize {
    outputs.saturating_mul(inputs).saturating_add(outputs)
}

const fn payload_len<const O: usize, const H1: usize, const H2: usize, const P1: usize, const P2: usize>()
-> usize {
    let stats = (2 * FEATURES + 2 * STATE).saturating_add(O.saturating_mul(2));
    let dynamics =
        layer_len(FEATURES, H1).saturating_add(layer_len(H1, H2)).saturating_add(layer_len(H2, STATE));
    let policy = layer_len(O, P1).saturating_add(layer_len(P1, P2)).saturating_add(layer_len(P2, ACTION));
    stats.saturating_add(dynamics).saturating_add(policy).saturating_mul(4)
}

/// Bytes of the blob of a `Controller<O, H1, H2, P1, P2>`: header, payload and payload CRC.
/// `EmbeddedController` (`<13, 64, 64, 32, 32>`): 26 600 bytes.
pub const fn encoded_len<
    const O: usize,
    const H1: usize,
    const H2: usize,
    const P1: usize,
    const P2: usize,
>() -> usize {
    HEADER_LEN.saturating_add(payload_len::<O, H1, H2, P1, P2>()).saturating_add(CRC_LEN)
}

// ---------------------------------------------------------------------------------------------
// Little-endian field access that cannot panic.

fn le_u16(b: &[u8], off: usize) -> Option<u16> {
    b.get(off..)?.first_chunk::<2>().map(|c| u16::from_le_bytes(*c))
}
fn le_u32(b: &[u8], off: usize) -> Option<u32> {
    b.get(off..)?.first_chunk::<4>().map(|c| u32::from_le_bytes(*c))
}
fn le_f32(b: &[u8], off: usize) -> Option<f32> {
    b.get(off..)?.first_chunk::<4>().map(|c| f32::from_le_bytes(*c))
}
fn le_f32x2(b: &[u8], off: usize) -> Option<[f32; 2]> {
    Some([le_f32(b, off)?, le_f32(b, off.checked_add(4)?)?])
}

/// Sequential f32 reader over the payload.
struct Reader<'a> {
    rest: &'a [u8],
}

impl Reader<'_> {
    fn fill(&mut self, out: &mut [f32]) -> Result<(), BlobError> {
        let n = out.len().checked_mul(4).ok_or(BlobError::Truncated)?;
        let (head, tail) = self.rest.split_at_checked(n).ok_or(BlobError::Truncated)?;
        let (words, _) = head.as_chunks::<4>();
        for (o, w) in out.iter_mut().zip(words) {
            *o = f32::from_le_bytes(*w);
        }
        self.rest = tail;
        Ok(())
    }
    fn array<const N: usize>(&mut self) -> Result<[f32; N], BlobError> {
        let mut a = [0.0; N];
        self.fill(&mut a)?;
        Ok(a)
    }
    fn dense<const I: usize, const O: usize>(&mut self, d: &mut Dense<I, O>) -> Result<(), BlobError> {
        self.fill(d.weight.as_flattened_mut())?;
        self.fill(&mut d.bias)
    }
    fn mlp<const I: usize, const H1: usize, const H2: usize, const O: usize>(
        &mut self,
        m: &mut Mlp<I, H1, H2, O>,
    ) -> Result<(), BlobError> {
        self.dense(&mut m.l1)?;
        self.dense(&mut m.l2)?;
        self.dense(&mut m.l3)
    }
}

/// Sequential writer with a running CRC-32.
struct Writer<'b> {
    rest: &'b mut [u8],
    crc: Crc32,
}

impl<'b> Writer<'b> {
    fn new(out: &'b mut [u8]) -> Self {
        Self { rest: out, crc: Crc32::new() }
    }
    fn put(&mut self, bytes: &[u8]) -> Result<(), BlobError> {
        let (head, tail) =
            core::mem::take(&mut self.rest).split_at_mut_checked(bytes.len()).ok_or(BlobError::Truncated)?;
        head.iter_mut().zip(bytes).for_each(|(d, s)| *d = *s);
        self.crc.update(bytes);
        self.rest = tail;
        Ok(())
    }
    fn u16(&mut self, v: u16) -> Result<(), BlobError> {
        self.put(&v.to_le_bytes())
    }
    fn u32(&mut self, v: u32) -> Result<(), BlobError> {
        self.put(&v.to_le_bytes())
    }
    fn f32s(&mut self, xs: &[f32]) -> Result<(), BlobError> {
        xs.iter().try_for_each(|x| self.put(&x.to_le_bytes()))
    }
    fn dense<const I: usize, const O: usize>(&mut self, d: &Dense<I, O>) -> Result<(), BlobError> {
        self.f32s(d.weight.as_flattened())?;
        self.f32s(&d.bias)
    }
    fn mlp<const I: usize, const H1: usize, const H2: usize, const O: usize>(
        &mut self,
        m: &Mlp<I, H1, H2, O>,
    ) -> Result<(), BlobError> {
        self.dense(&m.l1)?;
        self.dense(&m.l2)?;
        self.dense(&m.l3)
    }
    fn shape<const I: usize, const H1: usize, const H2: usize, const O: usize>(
        &mut self,
        m: &Mlp<I, H1, H2, O>,
    ) -> Result<(), BlobError> {
        for (i, o) in [(I, H1), (H1, H2), (H2, O)] {
            self.u32(size32(i))?;
            self.u32(size32(o))?;
        }
        self.u16(u16::from(m.hidden as u8))?;
        self.u16(u16::from(m.output as u8))
    }
}

// ---------------------------------------------------------------------------------------------
// The checked view.

/// A validated weight blob borrowed from `bytes` (flash, a `static`, a received buffer).
///
/// Every value an accessor returns was checked by [`new_checked`](Self::new_checked); none
/// of them can fail or panic.
#[derive(Clone, Copy)]
pub struct BlobView<'a> {
    bytes: &'a [u8],
    payload: &'a [u8],
    observation: ObservationKind,
    dt: f32,
    geometry: ArmGeometry,
    bounds: ActionBounds,
    policy_std: PolicyStd,
    eps: [f32; 3],
    dynamics: NetShape,
    policy: NetShape,
    payload_crc: u32,
}

/// Header values only: the payload may be megabytes.
impl core::fmt::Debug for BlobView<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("BlobView")
            .field("len", &self.bytes.len())
            .field("payload_crc", &self.payload_crc)
            .field("observation", &self.observation)
            .field("dt", &self.dt)
            .field("geometry", &self.geometry)
            .field("bounds", &self.bounds)
            .field("policy_std", &self.policy_std)
            .field("eps", &self.eps)
            .field("dynamics", &self.dynamics)
            .field("policy", &self.policy)
            .finish_non_exhaustive()
    }
}

/// Header values only: the payload may be megabytes.
#[cfg(feature = "defmt")]
impl defmt::Format for BlobView<'_> {
    fn format(&self, f: defmt::Formatter<'_>) {
        defmt::write!(
            f,
            "BlobView {{ len: {=usize}, payload_crc: {=u32:#010x}, observation: {}, dt: {=f32}, dynamics: {}, policy: {} }}",
            self.bytes.len(),
            self.payload_crc,
            self.observation,
            self.dt,
            self.dynamics,
            self.policy
        )
    }
}

/// The checks every blob kind starts with, in this order: `magic`, the format version (a u16
/// right after it), the header's length, its CRC-32 (the header's last four bytes, over the
/// rest of it). Returns the header and the bytes after it.
fn checked_header<'a>(
    bytes: &'a [u8],
    magic: &[u8; 8],
    version: u16,
    header_len: usize,
) -> Result<(&'a [u8], &'a [u8]), BlobError> {
    let m = bytes.first_chunk::<8>().ok_or(BlobError::Truncated)?;
    if m != magic {
        return Err(BlobError::BadMagic);
    }
    let v = le_u16(bytes, OFF_VERSION).ok_or(BlobError::Truncated)?;
    if v != version {
        return Err(BlobError::UnsupportedVersion(v));
    }
    let (header, rest) = bytes.split_at_checked(header_len).ok_or(BlobError::Truncated)?;
    let crc_off = header_len.checked_sub(CRC_LEN).ok_or(BlobError::Truncated)?;
    let (covered, _) = header.split_at_checked(crc_off).ok_or(BlobError::Truncated)?;
    if le_u32(header, crc_off) != Some(crc32(covered)) {
        return Err(BlobError::HeaderCrc);
    }
    Ok((header, rest))
}

/// The checks every blob kind ends with: `rest` (the bytes after the header) is a payload of
/// `len` bytes and its CRC-32, nothing more. Returns the payload and its CRC.
fn checked_payload(rest: &[u8], len: usize) -> Result<(&[u8], u32), BlobError> {
    let (payload, tail) = rest.split_at_checked(len).ok_or(BlobError::Truncated)?;
    let (crc, trailing) = tail.split_at_checked(CRC_LEN).ok_or(BlobError::Truncated)?;
    if !trailing.is_empty() {
        return Err(BlobError::TrailingBytes);
    }
    let payload_crc = crc32(payload);
    if le_u32(crc, 0) != Some(payload_crc) {
        return Err(BlobError::PayloadCrc);
    }
    Ok((payload, payload_crc))
}

/// A network descriptor as stored: the layer shapes and the undecoded activation word.
struct RawNet {
    layers: [LayerShape; 3],
    codes: u32,
}

fn parse_net(header: &[u8], off: usize) -> Result<RawNet, BlobError> {
    let desc = header.get(off..).and_then(|d| d.first_chunk::<NET_DESC_LEN>()).ok_or(BlobError::Truncated)?;
    // Seven u32 words: three (inputs, outputs) pairs, then the two u16 activation codes
    // (hidden in the low half, output in the high half of the little-endian word).
    let mut words = desc.as_chunks::<4>().0.iter().map(|w| u32::from_le_bytes(*w));
    let mut next = || words.next().ok_or(BlobError::Truncated);
    let mut layer =
        || -> Result<LayerShape, BlobError> { Ok(LayerShape { inputs: next()?, outputs: next()? }) };
    let layers = [layer()?, layer()?, layer()?];
    Ok(RawNet { layers, codes: next()? })
}

/// Decodes the activation codes (after the shapes were checked: the spec's order).
fn decode_net(raw: &RawNet, network: Network) -> Result<NetShape, BlobError> {
    let act = |code: u16| {
        u8::try_from(code)
            .ok()
            .and_then(Activation::from_code)
            .ok_or(BlobError::BadActivation { network, code })
    };
    Ok(NetShape {
        layers: raw.layers,
        hidden: act(raw.codes as u16)?,
        output: act((raw.codes >> 16) as u16)?,
    })
}

/// The blob's own consistency: the contract's fixed input/output sizes and each layer
/// taking the previous layer's outputs.
fn check_chain(
    layers: &[LayerShape; 3],
    network: Network,
    inputs: u32,
    outputs: u32,
) -> Result<(), BlobError> {
    let [a, b, _] = *layers;
    check_layers(layers, network, [[inputs, a.outputs], [a.outputs, b.outputs], [b.outputs, outputs]])
}

/// The shapes against a target's const sizes. A const size above u32::MAX saturates and is
/// then compared against a u32: it could only "match" a blob layer of u32::MAX, which no
/// real blob can hold.
fn check_target(net: &NetShape, network: Network, sizes: [usize; 4]) -> Result<(), BlobError> {
    let [i, h1, h2, o] = sizes.map(size32);
    check_layers(&net.layers, network, [[i, h1], [h1, h2], [h2, o]])
}

/// Each layer's `[inputs, outputs]` against the expected ones; the first mismatch is named.
fn check_layers(
    layers: &[LayerShape; 3],
    network: Network,
    expected: [[u32; 2]; 3],
) -> Result<(), BlobError> {
    for (layer, (e, l)) in (0u8..).zip(expected.iter().zip(layers)) {
        if *e != l.pair() {
            return Err(BlobError::ShapeMismatch { network, layer, expected: *e, found: l.pair() });
        }
    }
    Ok(())
}

/// Checks statistics component by component through the core's constructor (its checks are
/// per component, so this is the same test as `Normalizer::<N>::new` for any `N`).
fn check_stats(r: &mut Reader<'_>, n: usize, eps: f32) -> Result<(), BlobError> {
    let (mean, rest) =
        r.rest.split_at_checked(n.checked_mul(4).ok_or(BlobError::Truncated)?).ok_or(BlobError::Truncated)?;
    let (std, rest) = rest.split_at_checked(mean.len()).ok_or(BlobError::Truncated)?;
    for (m, s) in mean.as_chunks::<4>().0.iter().zip(std.as_chunks::<4>().0) {
        Normalizer::<1>::new([f32::from_le_bytes(*m)], [f32::from_le_bytes(*s)], eps)?;
    }
    r.rest = rest;
    Ok(())
}

impl<'a> BlobView<'a> {
    /// Validates `bytes` as a complete version-[`VERSION`] blob. Checks, in this order:
    /// magic, version, header length, header CRC, flags, contract (state and action
    /// dimensions, observation kind and size, dt), layer shapes (fixed outer sizes, chaining),
    /// activation codes, geometry / actuator range / policy std / normalizer ε (the core's
    /// checked constructors), total length (short: [`BlobError::Truncated`], long:
    /// [`BlobError::TrailingBytes`]), payload CRC, finiteness of every payload value, and the
    /// normalizer statistics.
    pub fn new_checked(bytes: &'a [u8]) -> Result<Self, BlobError> {
        let (header, rest) = checked_header(bytes, &MAGIC, VERSION, HEADER_LEN)?;
        let h = |off| le_u16(header, off).ok_or(BlobError::Truncated);
        let f = |off| le_f32(header, off).ok_or(BlobError::Truncated);
        let f2 = |off| le_f32x2(header, off).ok_or(BlobError::Truncated);

        let flags = h(OFF_FLAGS)?;
        if flags != 0 {
            return Err(BlobError::UnsupportedFlags(flags));
        }
        if usize::from(h(OFF_STATE_DIM)?) != STATE {
            return Err(BlobError::BadContract(ContractField::StateDim));
        }
        if usize::from(h(OFF_ACTION_DIM)?) != ACTION {
            return Err(BlobError::BadContract(ContractField::ActionDim));
        }
        let observation = u8::try_from(h(OFF_OBS_KIND)?)
            .ok()
            .and_then(ObservationKind::from_code)
            .ok_or(BlobError::BadContract(ContractField::ObservationKind))?;
        let obs_size = h(OFF_OBS_SIZE)?;
        if usize::from(obs_size) != observation.dim() {
            return Err(BlobError::BadContract(ContractField::ObservationSize));
        }
        let dt = f(OFF_DT)?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(BlobError::BadContract(ContractField::ControlPeriod));
        }

        let dynamics = parse_net(header, OFF_DYNAMICS)?;
        let policy = parse_net(header, OFF_POLICY)?;
        // docs/blob-format.md's order: both networks' shapes, then the activation codes.
        check_chain(&dynamics.layers, Network::Dynamics, size32(FEATURES), size32(STATE))?;
        check_chain(&policy.layers, Network::Policy, u32::from(obs_size), size32(ACTION))?;
        let dynamics = decode_net(&dynamics, Network::Dynamics)?;
        let policy = decode_net(&policy, Network::Policy)?;

        let geometry = ArmGeometry::new(f(OFF_GEOMETRY)?, f(OFF_GEOMETRY + 4)?, f(OFF_GEOMETRY + 8)?)?;
        let bounds = ActionBounds::new(f2(OFF_LOW)?, f2(OFF_HIGH)?)?;
        let policy_std = PolicyStd::new(f2(OFF_STD)?)?;
        let eps = [f(OFF_EPS)?, f(OFF_EPS + 4)?, f(OFF_EPS + 8)?];
        for e in eps {
            // The constructor's own test of ε (finite, > 0, 1/ε finite).
            Normalizer::<1>::new([0.0], [0.0], e)?;
        }

        // Payload length from the shapes, in u64 so a hostile header cannot overflow it.
        let stats = u64::from(obs_size).checked_add((FEATURES + STATE) as u64).and_then(|v| v.checked_mul(2));
        let values = dynamics
            .layers
            .iter()
            .chain(&policy.layers)
            .try_fold(stats.ok_or(BlobError::Truncated)?, |acc, l| acc.checked_add(l.values()?))
            .and_then(|v| v.checked_mul(4))
            .and_then(|v| usize::try_from(v).ok())
            .ok_or(BlobError::Truncated)?;
        let (payload, payload_crc) = checked_payload(rest, values)?;

        let (words, _) = payload.as_chunks::<4>();
        for (k, w) in words.iter().enumerate() {
            if !f32::from_le_bytes(*w).is_finite() {
                let offset = k.saturating_mul(4).saturating_add(HEADER_LEN);
                return Err(BlobError::NonFiniteWeight { offset: size32(offset) });
            }
        }
        let mut r = Reader { rest: payload };
        check_stats(&mut r, FEATURES, eps[0])?;
        check_stats(&mut r, STATE, eps[1])?;
        check_stats(&mut r, usize::from(obs_size), eps[2])?;

        Ok(Self {
            bytes,
            payload,
            observation,
            dt,
            geometry,
            bounds,
            policy_std,
            eps,
            dynamics,
            policy,
            payload_crc,
        })
    }

    /// The whole blob.
    pub fn as_bytes(&self) -> &'a [u8] {
        self.bytes
    }
    /// The format version (always [`VERSION`]).
    pub fn version(&self) -> u16 {
        VERSION
    }
    /// The payload's CRC-32: a cheap identity of the trained weights.
    pub fn payload_crc(&self) -> u32 {
        self.payload_crc
    }
    /// The observation layout the policy was trained on.
    pub fn observation_kind(&self) -> ObservationKind {
        self.observation
    }
    /// Values in the observation (`observation_kind().dim()`).
    pub fn observation_size(&self) -> usize {
        self.observation.dim()
    }
    /// Control period (seconds) one model step spans; finite and > 0.
    pub fn dt(&self) -> f32 {
        self.dt
    }
    /// The arm the model was learned on.
    pub fn geometry(&self) -> ArmGeometry {
        self.geometry
    }
    /// Actuator range.
    pub fn bounds(&self) -> ActionBounds {
        self.bounds
    }
    /// The policy's training standard deviation.
    pub fn policy_std(&self) -> PolicyStd {
        self.policy_std
    }
    /// ε of the dynamics input, dynamics delta and policy observation normalizers.
    pub fn eps(&self) -> [f32; 3] {
        self.eps
    }
    /// Shapes and activations of f_θ.
    pub fn dynamics_shape(&self) -> NetShape {
        self.dynamics
    }
    /// Shapes and activations of μ_φ.
    pub fn policy_shape(&self) -> NetShape {
        self.policy
    }

    /// Checks the blob's shapes against the const sizes of `Controller<O, H1, H2, P1, P2>`
    /// (what [`load_into`](Self::load_into) checks first).
    pub fn check_shapes<
        const O: usize,
        const H1: usize,
        const H2: usize,
        const P1: usize,
        const P2: usize,
    >(
        &self,
    ) -> Result<(), BlobError> {
        check_target(&self.dynamics, Network::Dynamics, [FEATURES, H1, H2, STATE])?;
        check_target(&self.policy, Network::Policy, [O, P1, P2, ACTION])?;
        if self.payload.len() != payload_len::<O, H1, H2, P1, P2>() {
            // Equal shapes give equal lengths; kept so a write can never run short.
            return Err(BlobError::Truncated);
        }
        Ok(())
    }

    /// [`load_into`](Self::load_into) for firmware built for one arm: a blob whose geometry
    /// (link lengths, radius) is not bit for bit `expected` is refused with
    /// `BadParameter(GeometryMismatch)` and `c` is left unchanged. The geometry is the
    /// firmware's to fix; a controller trained on another arm must not be used silently.
    pub fn load_into_for<
        const O: usize,
        const H1: usize,
        const H2: usize,
        const P1: usize,
        const P2: usize,
    >(
        &self,
        c: &mut Controller<O, H1, H2, P1, P2>,
        expected: &ArmGeometry,
    ) -> Result<(), BlobError> {
        if self.geometry != *expected {
            return Err(BlobError::BadParameter(ConfigError::GeometryMismatch));
        }
        self.load_into(c)
    }

    /// Loads the blob into `c`, in place (no large temporaries: `c` may be megabytes in
    /// `static` storage). Shapes and parameters are checked before anything is written, so
    /// on error `c` is unchanged; finally [`Controller::check`] runs on the result (it cannot
    /// fail after [`new_checked`](Self::new_checked) and the shape check, but is not skipped).
    pub fn load_into<const O: usize, const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
        &self,
        c: &mut Controller<O, H1, H2, P1, P2>,
    ) -> Result<(), BlobError> {
        self.check_shapes::<O, H1, H2, P1, P2>()?;
        let mut r = Reader { rest: self.payload };
        let input = Normalizer::<FEATURES>::new(r.array()?, r.array()?, self.eps[0])?;
        let delta = Normalizer::<STATE>::new(r.array()?, r.array()?, self.eps[1])?;
        let obs_norm = Normalizer::<O>::new(r.array()?, r.array()?, self.eps[2])?;
        // Everything fallible is behind us: the reads below cannot run short (lengths match).
        c.dynamics.input = input;
        c.dynamics.delta = delta;
        c.policy.obs_norm = obs_norm;
        c.policy.obs = self.observation;
        c.policy_std = self.policy_std.get();
        c.geometry = self.geometry;
        c.bounds = self.bounds;
        c.dt = self.dt;
        c.dynamics.net.hidden = self.dynamics.hidden;
        c.dynamics.net.output = self.dynamics.output;
        c.policy.mean.hidden = self.policy.hidden;
        c.policy.mean.output = self.policy.output;
        r.mlp(&mut c.dynamics.net)?;
        r.mlp(&mut c.policy.mean)?;
        c.check()?;
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Writer.

fn check_normalizer<const N: usize>(n: &Normalizer<N>) -> Result<(), BlobError> {
    Normalizer::<N>::new(*n.mean(), *n.std(), n.eps())?;
    Ok(())
}

/// Writes `c` as a blob into the front of `out` and returns its length
/// ([`encoded_len`]`::<O, H1, H2, P1, P2>()`).
///
/// Refuses (before writing anything) a controller the reader would refuse: non-finite
/// weights, an observation layout of the wrong size or a bad policy std
/// ([`Controller::check`], as [`BlobError::BadParameter`]), geometry, actuator range or
/// normalizer statistics the checked constructors refuse (e.g. zero-filled storage, whose ε
/// is 0), a dt that is not finite and positive; and
/// [`BlobError::Truncated`] if `out` is too short.
pub fn write<const O: usize, const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    c: &Controller<O, H1, H2, P1, P2>,
    out: &mut [u8],
) -> Result<usize, BlobError> {
    c.check()?;
    // Valid by construction, unless the storage was zero-filled (`Zeroable`) and never set.
    ArmGeometry::new(c.geometry.l1(), c.geometry.l2(), c.geometry.radius())?;
    ActionBounds::new(c.bounds.low(), c.bounds.high())?;
    check_normalizer(&c.dynamics.input)?;
    check_normalizer(&c.dynamics.delta)?;
    check_normalizer(&c.policy.obs_norm)?;
    if !(c.dt.is_finite() && c.dt > 0.0) {
        return Err(BlobError::BadContract(ContractField::ControlPeriod));
    }
    let obs_size = u16::try_from(O).map_err(|_| BlobError::BadParameter(ConfigError::ObservationSize))?;
    let total = encoded_len::<O, H1, H2, P1, P2>();
    let out = out.get_mut(..total).ok_or(BlobError::Truncated)?;

    let mut header = [0u8; HEADER_LEN];
    let mut w = Writer::new(&mut header);
    w.put(&MAGIC)?;
    w.u16(VERSION)?;
    w.u16(0)?; // flags
    w.u16(STATE as u16)?;
    w.u16(ACTION as u16)?;
    w.u16(u16::from(c.policy.obs as u8))?;
    w.u16(obs_size)?;
    w.f32s(&[c.dt, c.geometry.l1(), c.geometry.l2(), c.geometry.radius()])?;
    w.f32s(&c.bounds.low())?;
    w.f32s(&c.bounds.high())?;
    w.f32s(&c.policy_std)?;
    w.f32s(&[c.dynamics.input.eps(), c.dynamics.delta.eps(), c.policy.obs_norm.eps()])?;
    w.shape(&c.dynamics.net)?;
    w.shape(&c.policy.mean)?;
    let crc = w.crc.finish();
    w.u32(crc)?;

    let mut w = Writer::new(out);
    w.put(&header)?;
    w.crc = Crc32::new();
    w.f32s(c.dynamics.input.mean())?;
    w.f32s(c.dynamics.input.std())?;
    w.f32s(c.dynamics.delta.mean())?;
    w.f32s(c.dynamics.delta.std())?;
    w.f32s(c.policy.obs_norm.mean())?;
    w.f32s(c.policy.obs_norm.std())?;
    w.mlp(&c.dynamics.net)?;
    w.mlp(&c.policy.mean)?;
    let crc = w.crc.finish();
    w.u32(crc)?;
    Ok(total)
}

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
pub(crate) mod tests {
    use super::*;
    use crate::controller::EmbeddedController;
    use crate::norm::EPSILON;
    use rand_core::{Rng, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    fn fill(rng: &mut Xoshiro256PlusPlus, xs: &mut [f32], scale: f32) {
        for x in xs {
            *x = ((rng.next_u32() >> 8) as f32 / (1u32 << 24) as f32 * 2.0 - 1.0) * scale;
        }
    }

    fn random_normalizer<const N: usize>(rng: &mut Xoshiro256PlusPlus, eps: f32) -> Normalizer<N> {
        let mut mean = [0.0; N];
        let mut std = [0.0; N];
        fill(rng, &mut mean, 3.0);
        fill(rng, &mut std, 2.0);
        std.iter_mut().for_each(|s| *s = s.abs());
        std[N - 1] = 0.0; // a constant feature
        Normalizer::new(mean, std, eps).unwrap()
    }

    fn random_mlp<const I: usize, const H1: usize, const H2: usize, const O: usize>(
        rng: &mut Xoshiro256PlusPlus,
        m: &mut Mlp<I, H1, H2, O>,
    ) {
        fill(rng, m.l1.weight.as_flattened_mut(), 0.5);
        fill(rng, &mut m.l1.bias, 0.1);
        fill(rng, m.l2.weight.as_flattened_mut(), 0.3);
        fill(rng, &mut m.l2.bias, 0.1);
        fill(rng, m.l3.weight.as_flattened_mut(), 0.3);
        fill(rng, &mut m.l3.bias, 0.1);
        m.l1.weight[0][0] = -0.0; // the sign of zero survives
    }

    /// Random weights and statistics; `O` must be 10 or 13.
    pub(crate) fn random<
        const O: usize,
        const H1: usize,
        const H2: usize,
        const P1: usize,
        const P2: usize,
    >(
        seed: u64,
        c: &mut Controller<O, H1, H2, P1, P2>,
    ) {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        random_mlp(&mut rng, &mut c.dynamics.net);
        random_mlp(&mut rng, &mut c.policy.mean);
        c.dynamics.net.hidden = Activation::Relu;
        c.dynamics.net.output = Activation::Identity;
        c.policy.mean.hidden = Activation::Tanh;
        c.policy.mean.output = Activation::Tanh;
        c.dynamics.input = random_normalizer(&mut rng, EPSILON);
        c.dynamics.delta = random_normalizer(&mut rng, 1e-6);
        c.policy.obs_norm = random_normalizer(&mut rng, 1e-5);
        c.policy.obs = if O == 13 { ObservationKind::Reacher13 } else { ObservationKind::Reacher10 };
        c.policy_std = [0.7, 1.3];
        c.geometry = ArmGeometry::new(0.1, 0.11, 0.01).unwrap();
        c.bounds = ActionBounds::new([-1.0, -2.0], [1.0, 0.5]).unwrap();
        c.dt = 0.02;
    }

    fn bits<const I: usize, const H1: usize, const H2: usize, const O: usize>(
        m: &Mlp<I, H1, H2, O>,
    ) -> impl Iterator<Item = u32> + '_ {
        let l1 = m.l1.weight.as_flattened().iter().chain(&m.l1.bias);
        let l2 = m.l2.weight.as_flattened().iter().chain(&m.l2.bias);
        let l3 = m.l3.weight.as_flattened().iter().chain(&m.l3.bias);
        l1.chain(l2).chain(l3).map(|v| v.to_bits())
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
    fn put_u16(b: &mut [u8], off: usize, v: u16) {
        b[off..off + 2].copy_from_slice(&v.to_le_bytes());
    }
    fn put_u32(b: &mut [u8], off: usize, v: u32) {
        b[off..off + 4].copy_from_slice(&v.to_le_bytes());
    }
    fn put_f32(b: &mut [u8], off: usize, v: f32) {
        b[off..off + 4].copy_from_slice(&v.to_le_bytes());
    }
    fn check(b: &[u8]) -> Result<BlobView<'_>, BlobError> {
        BlobView::new_checked(b)
    }

    // The test controller and its blob.
    pub(crate) type Small = Controller<13, 16, 16, 8, 8>;
    pub(crate) const SMALL_LEN: usize = encoded_len::<13, 16, 16, 8, 8>();
    /// Payload offset of the first dynamics weight (after 2x8 + 2x4 + 2x13 statistics).
    const FIRST_WEIGHT: usize = HEADER_LEN + 4 * (16 + 8 + 26);
    /// Payload offset of the observation std (after input and delta stats and obs mean).
    const OBS_STD: usize = HEADER_LEN + 4 * (16 + 8 + 13);

    fn small_blob() -> (Small, [u8; SMALL_LEN]) {
        let mut c = Small::ZERO;
        random(7, &mut c);
        let mut buf = [0u8; SMALL_LEN];
        assert_eq!(write(&c, &mut buf), Ok(SMALL_LEN));
        (c, buf)
    }

    /// Fuzz finding 1 (fuzz/regressions/blob/finding-1-activation-checked-before-shapes): a
    /// blob with both a bad policy layer shape and a bad activation code reports the shape,
    /// as docs/blob-format.md orders the checks.
    #[test]
    fn shapes_are_checked_before_activation_codes() {
        let (_, mut buf) = small_blob();
        put_u16(&mut buf, OFF_POLICY + 26, 35723);
        put_u32(&mut buf, OFF_POLICY + 4, 3_553_866_195);
        fix_header_crc(&mut buf);
        assert_eq!(
            check(&buf).err(),
            Some(BlobError::ShapeMismatch {
                network: Network::Policy,
                layer: 1,
                expected: [3_553_866_195, 8],
                found: [8, 8]
            })
        );
    }

    #[test]
    fn crc32_test_vector() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
        assert_eq!(crc32(b"The quick brown fox jumps over the lazy dog"), 0x414F_A339);
        let mut c = Crc32::new();
        c.update(b"1234");
        c.update(b"56789");
        assert_eq!(c.finish(), 0xCBF4_3926);
    }

    #[test]
    fn round_trip_is_bit_exact() {
        let (c, buf) = small_blob();
        let v = check(&buf).unwrap();
        assert_eq!(v.as_bytes().len(), SMALL_LEN);
        assert_eq!(v.version(), VERSION);
        assert_eq!(v.observation_kind(), ObservationKind::Reacher13);
        assert_eq!(v.observation_size(), 13);
        assert_eq!(v.dt().to_bits(), 0.02f32.to_bits());
        assert_eq!(v.geometry(), c.geometry);
        assert_eq!(v.bounds(), c.bounds);
        assert_eq!(v.policy_std().get(), c.policy_std);
        assert_eq!(v.eps(), [EPSILON, 1e-6, 1e-5]);
        assert_eq!(v.payload_crc(), u32::from_le_bytes(buf[SMALL_LEN - 4..].try_into().unwrap()));
        let d = v.dynamics_shape();
        let ls = |a: u32, b: u32| LayerShape { inputs: a, outputs: b };
        assert_eq!(d.layers, [ls(8, 16), ls(16, 16), ls(16, 4)]);
        assert_eq!((d.hidden, d.output), (Activation::Relu, Activation::Identity));
        let p = v.policy_shape();
        assert_eq!(p.layers, [ls(13, 8), ls(8, 8), ls(8, 2)]);
        assert_eq!((p.hidden, p.output), (Activation::Tanh, Activation::Tanh));

        let mut l = Small::ZERO;
        v.load_into(&mut l).unwrap();
        // Field by field (PartialEq covers the derived 1/(σ+ε) too), then bit by bit.
        assert_eq!(l.dynamics.input, c.dynamics.input);
        assert_eq!(l.dynamics.delta, c.dynamics.delta);
        assert_eq!(l.policy.obs_norm, c.policy.obs_norm);
        assert_eq!(l.policy.obs, c.policy.obs);
        assert_eq!(l.dynamics.net, c.dynamics.net);
        assert_eq!(l.policy.mean, c.policy.mean);
        assert_eq!((l.policy_std, l.geometry, l.bounds, l.dt), (c.policy_std, c.geometry, c.bounds, c.dt));
        assert_eq!(l, c);
        assert!(bits(&l.dynamics.net).eq(bits(&c.dynamics.net)));
        assert!(bits(&l.policy.mean).eq(bits(&c.policy.mean)));
        assert_eq!(l.dynamics.net.l1.weight[0][0].to_bits(), (-0.0f32).to_bits());
        let stats = |c: &Small| {
            let (i, d, o) = (&c.dynamics.input, &c.dynamics.delta, &c.policy.obs_norm);
            let all = i.mean().iter().chain(i.std()).chain(d.mean()).chain(d.std());
            let all = all.chain(o.mean()).chain(o.std()).map(|v| v.to_bits());
            all.fold(0u64, |h, b| h.rotate_left(5) ^ u64::from(b))
        };
        assert_eq!(stats(&l), stats(&c));
        // Writing the loaded controller gives the same bytes.
        let mut again = [0u8; SMALL_LEN];
        assert_eq!(write(&l, &mut again), Ok(SMALL_LEN));
        assert_eq!(again, buf);
        // A larger buffer is fine: write uses its front.
        let mut big = [0xAAu8; SMALL_LEN + 9];
        assert_eq!(write(&c, &mut big), Ok(SMALL_LEN));
        assert_eq!(big[..SMALL_LEN], buf);
    }

    /// The byte positions of docs/blob-format.md, as literal numbers.
    #[test]
    fn layout_matches_the_spec() {
        let (c, b) = small_blob();
        let u16_at = |o: usize| u16::from_le_bytes([b[o], b[o + 1]]);
        let u32_at = |o: usize| u32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
        let f32_at = |o: usize| f32::from_bits(u32_at(o));
        assert_eq!(SMALL_LEN, 3080);
        assert_eq!(&b[..8], b"HCMPCBLB");
        assert_eq!(
            [u16_at(8), u16_at(10), u16_at(12), u16_at(14), u16_at(16), u16_at(18)],
            [1, 0, 4, 2, 1, 13]
        );
        assert_eq!([f32_at(20), f32_at(24), f32_at(28), f32_at(32)], [0.02, 0.1, 0.11, 0.01]);
        assert_eq!([f32_at(36), f32_at(40), f32_at(44), f32_at(48)], [-1.0, -2.0, 1.0, 0.5]);
        assert_eq!([f32_at(52), f32_at(56)], [0.7, 1.3]);
        assert_eq!([f32_at(60), f32_at(64), f32_at(68)], [EPSILON, 1e-6, 1e-5]);
        let dynamics: [u32; 6] = core::array::from_fn(|k| u32_at(72 + 4 * k));
        assert_eq!(dynamics, [8, 16, 16, 16, 16, 4]);
        assert_eq!([u16_at(96), u16_at(98)], [1, 0]); // ReLU, identity
        let policy: [u32; 6] = core::array::from_fn(|k| u32_at(100 + 4 * k));
        assert_eq!(policy, [13, 8, 8, 8, 8, 2]);
        assert_eq!([u16_at(124), u16_at(126)], [2, 2]); // tanh, tanh
        assert_eq!(u32_at(128), crc32(&b[..128]));
        // Payload: statistics, then row-major weights and biases.
        assert_eq!(f32_at(132), c.dynamics.input.mean()[0]);
        assert_eq!(f32_at(132 + 4 * 8), c.dynamics.input.std()[0]);
        assert_eq!(f32_at(132 + 4 * 16), c.dynamics.delta.mean()[0]);
        assert_eq!(f32_at(132 + 4 * 24), c.policy.obs_norm.mean()[0]);
        assert_eq!(f32_at(132 + 4 * 37), c.policy.obs_norm.std()[0]);
        let w = 132 + 4 * 50;
        assert_eq!(f32_at(w + 4), c.dynamics.net.l1.weight[0][1]);
        assert_eq!(f32_at(w + 4 * 8), c.dynamics.net.l1.weight[1][0]);
        assert_eq!(f32_at(w + 4 * 128), c.dynamics.net.l1.bias[0]);
        assert_eq!(f32_at(w + 4 * (144 + 17)), c.dynamics.net.l2.weight[1][1]);
        let p = w + 4 * 484;
        assert_eq!(f32_at(p + 4 * 14), c.policy.mean.l1.weight[1][1]);
        assert_eq!(f32_at(3080 - 8), c.policy.mean.l3.bias[1]);
        assert_eq!(u32_at(3080 - 4), crc32(&b[132..3080 - 4]));
    }

    #[test]
    fn embedded_profile_round_trip_and_length() {
        const N: usize = encoded_len::<13, 64, 64, 32, 32>();
        assert_eq!(N, 26_600);
        let mut c = EmbeddedController::ZERO;
        random(11, &mut c);
        let mut buf = [0u8; N];
        assert_eq!(write(&c, &mut buf), Ok(N));
        let mut l = EmbeddedController::ZERO;
        check(&buf).unwrap().load_into(&mut l).unwrap();
        assert_eq!(l, c);
        assert!(bits(&l.dynamics.net).eq(bits(&c.dynamics.net)));
        assert!(bits(&l.policy.mean).eq(bits(&c.policy.mean)));
    }

    #[test]
    fn truncated_at_every_length() {
        const N: usize = encoded_len::<10, 2, 3, 2, 1>();
        let mut c = Controller::<10, 2, 3, 2, 1>::ZERO;
        random(3, &mut c);
        let mut buf = [0u8; N];
        assert_eq!(write(&c, &mut buf), Ok(N));
        assert!(check(&buf).is_ok());
        for len in 0..N {
            assert_eq!(check(&buf[..len]).err(), Some(BlobError::Truncated), "length {len}");
        }
        // And the writer refuses every too-short buffer.
        for len in 0..N {
            assert_eq!(write(&c, &mut buf[..len]), Err(BlobError::Truncated), "length {len}");
        }
    }

    #[test]
    fn trailing_bytes() {
        let (_, buf) = small_blob();
        let mut longer = [0u8; SMALL_LEN + 1];
        longer[..SMALL_LEN].copy_from_slice(&buf);
        assert_eq!(check(&longer).err(), Some(BlobError::TrailingBytes));
    }

    #[test]
    fn bad_magic() {
        let (_, mut buf) = small_blob();
        buf[0] = b'X';
        assert_eq!(check(&buf).err(), Some(BlobError::BadMagic));
        let (_, mut buf) = small_blob();
        buf[7] ^= 0x20;
        assert_eq!(check(&buf).err(), Some(BlobError::BadMagic));
        assert_eq!(check(b"NOTABLOBATALL").err(), Some(BlobError::BadMagic));
    }

    #[test]
    fn unknown_version() {
        for v in [0u16, 2, 0xFFFF] {
            let (_, mut buf) = small_blob();
            put_u16(&mut buf, OFF_VERSION, v);
            fix_header_crc(&mut buf);
            assert_eq!(check(&buf).err(), Some(BlobError::UnsupportedVersion(v)));
            // Without the rest of the header too: the version is read first.
            assert_eq!(check(&buf[..10]).err(), Some(BlobError::UnsupportedVersion(v)));
        }
    }

    #[test]
    fn unsupported_flags() {
        let (_, mut buf) = small_blob();
        put_u16(&mut buf, OFF_FLAGS, 1);
        fix_header_crc(&mut buf);
        assert_eq!(check(&buf).err(), Some(BlobError::UnsupportedFlags(1)));
    }

    #[test]
    fn header_crc() {
        // Every single-bit flip of the covered header, and of the stored CRC.
        let (_, buf) = small_blob();
        for byte in OFF_FLAGS..HEADER_LEN {
            for bit in 0..8 {
                let mut b = buf;
                b[byte] ^= 1 << bit;
                assert_eq!(check(&b).err(), Some(BlobError::HeaderCrc), "byte {byte} bit {bit}");
            }
        }
    }

    #[test]
    fn payload_crc() {
        let (_, buf) = small_blob();
        for byte in [HEADER_LEN, FIRST_WEIGHT + 1, SMALL_LEN - 5, SMALL_LEN - 4, SMALL_LEN - 1] {
            let mut b = buf;
            b[byte] ^= 0x01;
            assert_eq!(check(&b).err(), Some(BlobError::PayloadCrc), "byte {byte}");
        }
    }

    #[test]
    fn bad_contract() {
        let cases: [(usize, u16, ContractField); 5] = [
            (OFF_STATE_DIM, 5, ContractField::StateDim),
            (OFF_ACTION_DIM, 1, ContractField::ActionDim),
            (OFF_OBS_KIND, 2, ContractField::ObservationKind),
            (OFF_OBS_KIND, 0x0101, ContractField::ObservationKind),
            // Reacher10 with the 13 values of the blob.
            (OFF_OBS_KIND, ObservationKind::Reacher10 as u16, ContractField::ObservationSize),
        ];
        for (off, v, field) in cases {
            let (_, mut buf) = small_blob();
            put_u16(&mut buf, off, v);
            fix_header_crc(&mut buf);
            assert_eq!(check(&buf).err(), Some(BlobError::BadContract(field)));
        }
        for dt in [0.0, -0.02, f32::NAN, f32::INFINITY] {
            let (_, mut buf) = small_blob();
            put_f32(&mut buf, OFF_DT, dt);
            fix_header_crc(&mut buf);
            assert_eq!(check(&buf).err(), Some(BlobError::BadContract(ContractField::ControlPeriod)));
        }
    }

    #[test]
    fn shapes_differ_from_the_target() {
        let (_, buf) = small_blob();
        let v = check(&buf).unwrap();
        let mismatch = |network, layer, expected, found| {
            Err(BlobError::ShapeMismatch { network, layer, expected, found })
        };
        // The target is left untouched.
        let mut a = Controller::<13, 16, 8, 8, 8>::ZERO;
        random(1, &mut a);
        let before = a.clone();
        assert_eq!(v.load_into(&mut a), mismatch(Network::Dynamics, 1, [16, 8], [16, 16]));
        assert_eq!(a, before);
        let mut b = Controller::<13, 8, 16, 8, 8>::ZERO;
        assert_eq!(v.load_into(&mut b), mismatch(Network::Dynamics, 0, [8, 8], [8, 16]));
        assert_eq!(b, Controller::ZERO);
        let mut c = Controller::<13, 16, 16, 8, 4>::ZERO;
        assert_eq!(v.load_into(&mut c), mismatch(Network::Policy, 1, [8, 4], [8, 8]));
        let mut d = Controller::<10, 16, 16, 8, 8>::ZERO;
        assert_eq!(v.load_into(&mut d), mismatch(Network::Policy, 0, [10, 8], [13, 8]));
        let mut e = Controller::<13, 16, 16, 9, 8>::ZERO;
        assert_eq!(v.load_into(&mut e), mismatch(Network::Policy, 0, [13, 9], [13, 8]));
        assert_eq!(v.check_shapes::<13, 16, 16, 8, 8>(), Ok(()));
    }

    #[test]
    fn shapes_inconsistent_within_the_blob() {
        let mismatch = |network, layer, expected, found| {
            Some(BlobError::ShapeMismatch { network, layer, expected, found })
        };
        // (offset, value, expected error)
        let cases = [
            (OFF_DYNAMICS, 9, mismatch(Network::Dynamics, 0, [8, 16], [9, 16])),
            (OFF_DYNAMICS + 8, 15, mismatch(Network::Dynamics, 1, [16, 16], [15, 16])),
            (OFF_DYNAMICS + 20, 5, mismatch(Network::Dynamics, 2, [16, 4], [16, 5])),
            (OFF_POLICY, 10, mismatch(Network::Policy, 0, [13, 8], [10, 8])),
            // A layer's outputs define the next layer's inputs: the mismatch is reported there.
            (OFF_POLICY + 12, u32::MAX, mismatch(Network::Policy, 2, [u32::MAX, 2], [8, 2])),
            (OFF_POLICY + 20, 3, mismatch(Network::Policy, 2, [8, 2], [8, 3])),
        ];
        for (off, v, err) in cases {
            let (_, mut buf) = small_blob();
            put_u32(&mut buf, off, v);
            fix_header_crc(&mut buf);
            assert_eq!(check(&buf).err(), err, "offset {off}");
        }
    }

    #[test]
    fn hostile_shapes_do_not_overflow() {
        // Consistent but enormous shapes: the length arithmetic must not wrap.
        let (_, mut buf) = small_blob();
        for k in [1, 2] {
            put_u32(&mut buf, OFF_DYNAMICS + 8 * k - 4, u32::MAX);
            put_u32(&mut buf, OFF_DYNAMICS + 8 * k, u32::MAX);
        }
        fix_header_crc(&mut buf);
        assert_eq!(check(&buf).err(), Some(BlobError::Truncated));
    }

    #[test]
    fn bad_activation() {
        let cases = [
            (OFF_DYNAMICS + 24, 3, Network::Dynamics),
            (OFF_DYNAMICS + 26, 0x0100, Network::Dynamics),
            (OFF_POLICY + 24, 0xFFFF, Network::Policy),
            (OFF_POLICY + 26, 7, Network::Policy),
        ];
        for (off, code, network) in cases {
            let (_, mut buf) = small_blob();
            put_u16(&mut buf, off, code);
            fix_header_crc(&mut buf);
            assert_eq!(check(&buf).err(), Some(BlobError::BadActivation { network, code }));
        }
    }

    #[test]
    fn non_finite_weight() {
        let last_bias = SMALL_LEN - CRC_LEN - 4;
        for (off, v) in [
            (FIRST_WEIGHT, f32::NAN),
            (FIRST_WEIGHT + 4, f32::from_bits(0xFFC0_0001)), // a NaN with a payload
            (last_bias, f32::INFINITY),
            (HEADER_LEN, f32::NEG_INFINITY), // first statistic
        ] {
            let (_, mut buf) = small_blob();
            put_f32(&mut buf, off, v);
            fix_payload_crc(&mut buf);
            let offset = off as u32;
            assert_eq!(check(&buf).err(), Some(BlobError::NonFiniteWeight { offset }));
        }
    }

    #[test]
    fn bad_normalizer() {
        // A negative std of the observation, of the dynamics input; payload CRC recomputed.
        for off in [OBS_STD + 8, HEADER_LEN + 4 * 8, HEADER_LEN + 4 * (16 + 4)] {
            let (_, mut buf) = small_blob();
            put_f32(&mut buf, off, -0.5);
            fix_payload_crc(&mut buf);
            assert_eq!(check(&buf).err(), Some(BlobError::BadParameter(ConfigError::Normalizer)));
        }
        // A zero or denormal ε in the header.
        for (k, eps) in [(0, 0.0), (1, -1e-8), (2, 1e-45)] {
            let (_, mut buf) = small_blob();
            put_f32(&mut buf, OFF_EPS + 4 * k, eps);
            fix_header_crc(&mut buf);
            assert_eq!(check(&buf).err(), Some(BlobError::BadParameter(ConfigError::Normalizer)));
        }
    }

    #[test]
    fn bad_geometry_bounds_and_std() {
        let cases = [
            (OFF_GEOMETRY, -0.1, ConfigError::Geometry),
            (OFF_GEOMETRY + 8, f32::NAN, ConfigError::Geometry),
            (OFF_LOW, 1.0, ConfigError::ActionBounds), // low == high
            (OFF_HIGH + 4, f32::INFINITY, ConfigError::ActionBounds),
            (OFF_STD, 0.0, ConfigError::PolicyStd),
            (OFF_STD + 4, -1.0, ConfigError::PolicyStd),
        ];
        for (off, v, e) in cases {
            let (_, mut buf) = small_blob();
            put_f32(&mut buf, off, v);
            fix_header_crc(&mut buf);
            assert_eq!(check(&buf).err(), Some(BlobError::BadParameter(e)), "offset {off}");
        }
    }

    #[test]
    fn writer_refuses_what_the_reader_would() {
        let mut buf = [0u8; SMALL_LEN];
        // A zero controller (identity normalizers, Reacher contract) is a valid export; only
        // its observation layout must match O.
        let mut z = Small::ZERO;
        assert_eq!(write(&z, &mut buf), Err(BlobError::BadParameter(ConfigError::ObservationSize)));
        z.policy.obs = ObservationKind::Reacher13;
        let mut ok = [0u8; SMALL_LEN];
        assert_eq!(write(&z, &mut ok), Ok(SMALL_LEN));
        assert!(BlobView::new_checked(&ok).is_ok());
        let (c, _) = small_blob();
        let mut bad = c.clone();
        bad.policy.mean.l2.weight[3][4] = f32::NAN;
        assert_eq!(write(&bad, &mut buf), Err(BlobError::BadParameter(ConfigError::Weights)));
        let mut bad = c.clone();
        bad.policy.obs = ObservationKind::Reacher10;
        assert_eq!(write(&bad, &mut buf), Err(BlobError::BadParameter(ConfigError::ObservationSize)));
        let mut bad = c.clone();
        bad.policy_std = [1.0, 0.0];
        assert_eq!(write(&bad, &mut buf), Err(BlobError::BadParameter(ConfigError::PolicyStd)));
        let mut bad = c.clone();
        bad.dt = f32::NAN;
        assert_eq!(write(&bad, &mut buf), Err(BlobError::BadContract(ContractField::ControlPeriod)));
        // Zero-filled storage (what a `Zeroable` heap allocation gives) with only the checks
        // of `Controller::check` satisfied: its geometry and actuator range are refused.
        // SAFETY: Controller is Zeroable.
        let mut zeroed: Small = unsafe { core::mem::zeroed() };
        zeroed.policy.obs = ObservationKind::Reacher13;
        zeroed.policy_std = [1.0; 2];
        zeroed.dynamics.input = c.dynamics.input.clone();
        zeroed.dynamics.delta = c.dynamics.delta.clone();
        zeroed.policy.obs_norm = c.policy.obs_norm.clone();
        zeroed.dt = 0.02;
        assert_eq!(write(&zeroed, &mut buf), Err(BlobError::BadParameter(ConfigError::Geometry)));
        zeroed.geometry = ArmGeometry::REACHER;
        assert_eq!(write(&zeroed, &mut buf), Err(BlobError::BadParameter(ConfigError::ActionBounds)));
        assert_eq!(buf, [0u8; SMALL_LEN], "nothing written on refusal");
        zeroed.bounds = ActionBounds::UNIT;
        assert_eq!(write(&zeroed, &mut buf), Ok(SMALL_LEN));
    }

    #[test]
    fn errors_display_and_source() {
        use core::fmt::Write;
        let errors = [
            BlobError::Truncated,
            BlobError::BadMagic,
            BlobError::UnsupportedVersion(9),
            BlobError::UnsupportedFlags(2),
            BlobError::HeaderCrc,
            BlobError::PayloadCrc,
            BlobError::ShapeMismatch { network: Network::Policy, layer: 1, expected: [8, 4], found: [8, 8] },
            BlobError::BadContract(ContractField::ObservationSize),
            BlobError::BadActivation { network: Network::Dynamics, code: 3 },
            BlobError::NonFiniteWeight { offset: 200 },
            BlobError::BadParameter(ConfigError::Normalizer),
            BlobError::TrailingBytes,
        ];
        for e in errors {
            let mut s = heapless::String::<128>::new();
            write!(s, "{e}").unwrap();
            assert!(!s.is_empty());
        }
        let mut s = heapless::String::<128>::new();
        write!(s, "{}", errors[6]).unwrap();
        assert_eq!(s.as_str(), "policy layer 1 is 8x8 (in x out), expected 8x4");
        assert!(core::error::Error::source(&errors[10]).is_some());
        assert!(core::error::Error::source(&errors[0]).is_none());
    }

    #[test]
    fn a_blob_for_another_arm_is_refused_by_firmware_that_expects_reacher() {
        let mut c = Small::ZERO;
        random(7, &mut c);
        c.geometry = ArmGeometry::new(0.1, 0.12, 0.01).unwrap();
        let mut buf = [0u8; SMALL_LEN];
        write(&c, &mut buf).unwrap();
        let view = BlobView::new_checked(&buf).unwrap();
        let mut dst = Small::ZERO;
        let before = dst.clone();
        assert_eq!(
            view.load_into_for(&mut dst, &ArmGeometry::REACHER),
            Err(BlobError::BadParameter(ConfigError::GeometryMismatch))
        );
        assert_eq!(dst, before);
        assert!(view.load_into_for(&mut dst, &c.geometry).is_ok());
    }
}
