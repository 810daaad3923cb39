//! The int16 variant of the weight blob: f_θ's network in fixed point
//! ([`crate::mlp::fixed`]), written beside the f32 blob of the same controller and loaded
//! against it (docs/blob-format.md, "The int16 dynamics blob").
//!
//! It holds the network only. The normalizers, the contract and the policy stay the f32
//! blob's, which this one names by its payload CRC: loaded against another controller it is
//! refused ([`BlobError::BaseMismatch`]). Loading runs the fixed-point loader's overflow proof
//! ([`QMlp::from_parts`]); a network that could overflow an accumulator is refused
//! ([`BlobError::Quantized`]), never run.

use super::{
    BlobError, CRC_LEN, Crc32, LayerShape, NET_DESC_LEN, Network, Writer, check_chain, check_target,
    decode_net, le_u16, le_u32, parse_net, size32,
};
use crate::blob::BlobView;
use crate::dynamics::{FEATURES, STATE};
use crate::mlp::Activation;
use crate::mlp::fixed::{QDense, QMlp};
use crate::norm::Normalizer;
use crate::qdynamics::QuantizedDynamics;

/// `HCMPCQ16`.
pub const MAGIC: [u8; 8] = *b"HCMPCQ16";
/// The format version this code writes and reads.
pub const VERSION: u16 = 1;
/// Header bytes, its CRC included.
pub const HEADER_LEN: usize = 60;

const OFF_FLAGS: usize = 10;
const OFF_BASE_CRC: usize = 12;
const OFF_NET: usize = 16;
const OFF_FRACS: usize = OFF_NET + NET_DESC_LEN;
const OFF_HEADER_CRC: usize = OFF_FRACS + 12;
const _: () = assert!(OFF_HEADER_CRC + CRC_LEN == HEADER_LEN);

/// Bytes of one layer's payload: `O × I` i16 weights, then `O` i32 biases.
const fn layer_len(inputs: usize, outputs: usize) -> usize {
    outputs.saturating_mul(inputs).saturating_mul(2).saturating_add(outputs.saturating_mul(4))
}

/// Bytes of the int16 blob of `QuantizedDynamics<H1, H2>`.
pub const fn encoded_len<const H1: usize, const H2: usize>() -> usize {
    HEADER_LEN
        .saturating_add(layer_len(FEATURES, H1))
        .saturating_add(layer_len(H1, H2))
        .saturating_add(layer_len(H2, STATE))
        .saturating_add(CRC_LEN)
}

/// A validated int16 dynamics blob borrowed from `bytes`.
#[derive(Clone, Copy, Debug)]
pub struct QuantizedView<'a> {
    payload: &'a [u8],
    base_crc: u32,
    layers: [LayerShape; 3],
    hidden: Activation,
    output: Activation,
    /// `[in_frac, w_frac, out_frac]` per layer.
    fracs: [[u8; 3]; 3],
}

impl<'a> QuantizedView<'a> {
    /// Validates `bytes` as a complete int16 dynamics blob: magic, version, header CRC,
    /// flags (none defined), shapes (`8 → H1 → H2 → 4`, chained), activation codes, the
    /// reserved fraction bytes, total length, payload CRC. The scales and the overflow proof
    /// are the loader's ([`load_into`](Self::load_into)): they need the const sizes.
    pub fn new_checked(bytes: &'a [u8]) -> Result<Self, BlobError> {
        let (header, rest) = super::checked_header(bytes, &MAGIC, VERSION, HEADER_LEN)?;
        let flags = le_u16(header, OFF_FLAGS).ok_or(BlobError::Truncated)?;
        if flags != 0 {
            return Err(BlobError::UnsupportedFlags(flags));
        }
        let base_crc = le_u32(header, OFF_BASE_CRC).ok_or(BlobError::Truncated)?;
        let raw = parse_net(header, OFF_NET)?;
        check_chain(&raw.layers, Network::Dynamics, size32(FEATURES), size32(STATE))?;
        let net = decode_net(&raw, Network::Dynamics)?;
        let f = header.get(OFF_FRACS..OFF_HEADER_CRC).ok_or(BlobError::Truncated)?;
        let mut fracs = [[0u8; 3]; 3];
        for (dst, src) in fracs.iter_mut().zip(f.as_chunks::<4>().0) {
            if src[3] != 0 {
                return Err(BlobError::UnsupportedFlags(u16::from(src[3])));
            }
            *dst = [src[0], src[1], src[2]];
        }
        let values = net
            .layers
            .iter()
            .try_fold(0u64, |acc, l| {
                let (i, o) = (u64::from(l.inputs), u64::from(l.outputs));
                acc.checked_add(o.checked_mul(i)?.checked_mul(2)?.checked_add(o.checked_mul(4)?)?)
            })
            .and_then(|v| usize::try_from(v).ok())
            .ok_or(BlobError::Truncated)?;
        let (payload, _) = super::checked_payload(rest, values)?;
        Ok(Self { payload, base_crc, layers: net.layers, hidden: net.hidden, output: net.output, fracs })
    }

    /// The payload CRC of the f32 blob this network quantizes.
    pub fn base_crc(&self) -> u32 {
        self.base_crc
    }

    /// Loads the network into `out`, with the normalizers of `base` (the f32 blob it was
    /// quantized from). Refused, `out` unchanged: another base ([`BlobError::BaseMismatch`]),
    /// shapes other than `8 → H1 → H2 → 4` or than the base's dynamics, activations other
    /// than the base's, and a network the fixed-point loader refuses (inconsistent scales, a
    /// possible accumulator overflow: [`BlobError::Quantized`]).
    pub fn load_into<const H1: usize, const H2: usize>(
        &self,
        base: &BlobView<'_>,
        out: &mut QuantizedDynamics<H1, H2>,
    ) -> Result<(), BlobError> {
        if base.payload_crc() != self.base_crc {
            return Err(BlobError::BaseMismatch);
        }
        let base_net = base.dynamics_shape();
        let shape = super::NetShape { layers: self.layers, hidden: self.hidden, output: self.output };
        check_target(&shape, Network::Dynamics, [FEATURES, H1, H2, STATE])?;
        check_target(&base_net, Network::Dynamics, [FEATURES, H1, H2, STATE])?;
        // The base's activations: the int16 network must compute the same function.
        for (base_act, own) in [(base_net.hidden, self.hidden), (base_net.output, self.output)] {
            if base_act != own {
                return Err(BlobError::BadActivation { network: Network::Dynamics, code: own as u16 });
            }
        }
        // The base's payload starts with the dynamics' input and delta statistics.
        let mut r = super::Reader { rest: base.payload };
        let [e_in, e_delta, _] = base.eps();
        let input = Normalizer::<FEATURES>::new(r.array()?, r.array()?, e_in)?;
        let delta = Normalizer::<STATE>::new(r.array()?, r.array()?, e_delta)?;
        let mut q = QReader { rest: self.payload };
        let [f1, f2, f3] = self.fracs;
        let l1: QDense<FEATURES, H1> = q.dense(f1)?;
        let l2: QDense<H1, H2> = q.dense(f2)?;
        let l3: QDense<H2, STATE> = q.dense(f3)?;
        let net = QMlp::from_parts(l1, l2, l3, self.hidden, self.output).map_err(BlobError::Quantized)?;
        *out = QuantizedDynamics { net, input, delta };
        Ok(())
    }
}

/// Sequential reader of int16 weights and int32 biases.
struct QReader<'a> {
    rest: &'a [u8],
}

impl QReader<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8], BlobError> {
        let (head, tail) = self.rest.split_at_checked(n).ok_or(BlobError::Truncated)?;
        self.rest = tail;
        Ok(head)
    }
    fn dense<const I: usize, const O: usize>(&mut self, fracs: [u8; 3]) -> Result<QDense<I, O>, BlobError> {
        let mut d = QDense::<I, O>::ZERO;
        let w = self.take(I.checked_mul(O).and_then(|n| n.checked_mul(2)).ok_or(BlobError::Truncated)?)?;
        for (x, b) in d.weight.as_flattened_mut().iter_mut().zip(w.as_chunks::<2>().0) {
            *x = i16::from_le_bytes(*b);
        }
        let b = self.take(O.checked_mul(4).ok_or(BlobError::Truncated)?)?;
        for (x, b) in d.bias.iter_mut().zip(b.as_chunks::<4>().0) {
            *x = i32::from_le_bytes(*b);
        }
        [d.in_frac, d.w_frac, d.out_frac] = fracs;
        Ok(d)
    }
}

/// Writes `q`, the int16 network quantized from the f32 blob whose payload CRC is
/// `base_crc` ([`BlobView::payload_crc`]), into the front of `out`; returns its length
/// ([`encoded_len`]`::<H1, H2>()`). [`BlobError::Truncated`] if `out` is too short.
pub fn write<const H1: usize, const H2: usize>(
    q: &QuantizedDynamics<H1, H2>,
    base_crc: u32,
    out: &mut [u8],
) -> Result<usize, BlobError> {
    let total = encoded_len::<H1, H2>();
    let out = out.get_mut(..total).ok_or(BlobError::Truncated)?;
    let n = &q.net;
    let mut header = [0u8; HEADER_LEN];
    let mut w = Writer::new(&mut header);
    w.put(&MAGIC)?;
    w.u16(VERSION)?;
    w.u16(0)?; // flags
    w.u32(base_crc)?;
    for (i, o) in [(FEATURES, H1), (H1, H2), (H2, STATE)] {
        w.u32(size32(i))?;
        w.u32(size32(o))?;
    }
    w.u16(u16::from(n.hidden() as u8))?;
    w.u16(u16::from(n.output() as u8))?;
    for f in [fracs(n.l1()), fracs(n.l2()), fracs(n.l3())] {
        w.put(&[f[0], f[1], f[2], 0])?;
    }
    let crc = w.crc.finish();
    w.u32(crc)?;

    let mut w = Writer::new(out);
    w.put(&header)?;
    w.crc = Crc32::new();
    dense(&mut w, n.l1())?;
    dense(&mut w, n.l2())?;
    dense(&mut w, n.l3())?;
    let crc = w.crc.finish();
    w.u32(crc)?;
    Ok(total)
}

fn fracs<const I: usize, const O: usize>(d: &QDense<I, O>) -> [u8; 3] {
    [d.in_frac, d.w_frac, d.out_frac]
}

fn dense<const I: usize, const O: usize>(w: &mut Writer<'_>, d: &QDense<I, O>) -> Result<(), BlobError> {
    d.weight.as_flattened().iter().try_for_each(|x| w.put(&x.to_le_bytes()))?;
    d.bias.iter().try_for_each(|x| w.put(&x.to_le_bytes()))
}

#[cfg(test)]
mod tests;
