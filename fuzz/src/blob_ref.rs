//! An independent reading of `docs/blob-format.md` (version 1): a reference validator that
//! returns the error the document says `BlobView::new_checked` returns, and a reference
//! encoder that lays out any controller's fields byte by byte, unchecked. Its own bitwise
//! CRC-32. No code shared with `hcmpc_core::blob`.

use hcmpc_core::blob::{BlobError, ContractField, Network};
use hcmpc_core::controller::Controller;
use hcmpc_core::error::ConfigError;
use hcmpc_core::mlp::Mlp;

/// CRC-32/ISO-HDLC, bit by bit (no table).
pub fn crc32(bytes: &[u8]) -> u32 {
    let mut c = 0xFFFF_FFFFu32;
    for &b in bytes {
        c ^= u32::from(b);
        for _ in 0..8 {
            let mask = (c & 1).wrapping_neg();
            c = (c >> 1) ^ (0xEDB8_8320 & mask);
        }
    }
    !c
}

/// What the document says a valid blob contains.
#[derive(Clone, Debug, PartialEq)]
pub struct Parsed {
    pub observation_code: u16,
    pub obs_size: u16,
    pub dt: f32,
    pub geometry: [f32; 3],
    pub low: [f32; 2],
    pub high: [f32; 2],
    pub std: [f32; 2],
    pub eps: [f32; 3],
    /// `[inputs, outputs]` of the three layers.
    pub dynamics: [[u32; 2]; 3],
    pub policy: [[u32; 2]; 3],
    /// (hidden, output) activation codes.
    pub dynamics_acts: (u16, u16),
    pub policy_acts: (u16, u16),
    pub payload_crc: u32,
    pub len: usize,
}

fn u16_at(b: &[u8], o: usize) -> u16 {
    u16::from_le_bytes([b[o], b[o + 1]])
}
fn u32_at(b: &[u8], o: usize) -> u32 {
    u32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]])
}
fn f32_at(b: &[u8], o: usize) -> f32 {
    f32::from_bits(u32_at(b, o))
}

/// Which departures from the document's validation order to tolerate (fuzz/FINDINGS.md,
/// finding 1; fixed, the target now checks `Order::DOCUMENT`). `HCMPC_FUZZ_STRICT=1`
/// tolerates none.
#[derive(Clone, Copy, Debug)]
pub struct Order {
    /// The code reports an unknown activation code before a shape mismatch (the document
    /// lists shapes first).
    pub activation_before_shapes: bool,
}

impl Order {
    pub const DOCUMENT: Self = Self { activation_before_shapes: false };
}

/// The document's validation, in its order (section "Validation order").
pub fn validate(b: &[u8], order: Order) -> Result<Parsed, BlobError> {
    // 1.
    if b.len() < 8 {
        return Err(BlobError::Truncated);
    }
    if b[..8] != *b"HCMPCBLB" {
        return Err(BlobError::BadMagic);
    }
    // 2.
    if b.len() < 10 {
        return Err(BlobError::Truncated);
    }
    let version = u16_at(b, 8);
    if version != 1 {
        return Err(BlobError::UnsupportedVersion(version));
    }
    // 3.
    if b.len() < 132 {
        return Err(BlobError::Truncated);
    }
    if u32_at(b, 128) != crc32(&b[..128]) {
        return Err(BlobError::HeaderCrc);
    }
    // 4. flags, contract, shapes, activations, parameters.
    let flags = u16_at(b, 10);
    if flags != 0 {
        return Err(BlobError::UnsupportedFlags(flags));
    }
    if u16_at(b, 12) != 4 {
        return Err(BlobError::BadContract(ContractField::StateDim));
    }
    if u16_at(b, 14) != 2 {
        return Err(BlobError::BadContract(ContractField::ActionDim));
    }
    let kind = u16_at(b, 16);
    let dim = match kind {
        0 => 10u16,
        1 => 13,
        _ => return Err(BlobError::BadContract(ContractField::ObservationKind)),
    };
    let obs_size = u16_at(b, 18);
    if obs_size != dim {
        return Err(BlobError::BadContract(ContractField::ObservationSize));
    }
    let dt = f32_at(b, 20);
    if !(dt.is_finite() && dt > 0.0) {
        return Err(BlobError::BadContract(ContractField::ControlPeriod));
    }
    let net = |off: usize| -> ([[u32; 2]; 3], (u16, u16)) {
        let l = |k: usize| [u32_at(b, off + 8 * k), u32_at(b, off + 8 * k + 4)];
        ([l(0), l(1), l(2)], (u16_at(b, off + 24), u16_at(b, off + 26)))
    };
    let (dynamics, dynamics_acts) = net(72);
    let (policy, policy_acts) = net(100);
    let chain =
        |layers: &[[u32; 2]; 3], network: Network, inputs: u32, outputs: u32| -> Result<(), BlobError> {
            let expected = [[inputs, layers[0][1]], [layers[0][1], layers[1][1]], [layers[1][1], outputs]];
            for k in 0..3 {
                if layers[k] != expected[k] {
                    return Err(BlobError::ShapeMismatch {
                        network,
                        layer: k as u8,
                        expected: expected[k],
                        found: layers[k],
                    });
                }
            }
            Ok(())
        };
    let acts = |codes: (u16, u16), network: Network| -> Result<(), BlobError> {
        for code in [codes.0, codes.1] {
            if code > 2 {
                return Err(BlobError::BadActivation { network, code });
            }
        }
        Ok(())
    };
    if order.activation_before_shapes {
        acts(dynamics_acts, Network::Dynamics)?;
        acts(policy_acts, Network::Policy)?;
    }
    chain(&dynamics, Network::Dynamics, 8, 4)?;
    chain(&policy, Network::Policy, u32::from(obs_size), 2)?;
    acts(dynamics_acts, Network::Dynamics)?;
    acts(policy_acts, Network::Policy)?;
    let geometry = [f32_at(b, 24), f32_at(b, 28), f32_at(b, 32)];
    let sane = |v: f32| v.is_finite() && (0.0..100.0).contains(&v);
    if !(geometry.iter().all(|v| sane(*v)) && geometry[0] > 0.0 && geometry[1] > 0.0) {
        return Err(BlobError::BadParameter(ConfigError::Geometry));
    }
    let low = [f32_at(b, 36), f32_at(b, 40)];
    let high = [f32_at(b, 44), f32_at(b, 48)];
    if !(0..2).all(|i| low[i].is_finite() && high[i].is_finite() && low[i] < high[i]) {
        return Err(BlobError::BadParameter(ConfigError::ActionBounds));
    }
    let std = [f32_at(b, 52), f32_at(b, 56)];
    if !std.iter().all(|s| s.is_finite() && *s > 0.0) {
        return Err(BlobError::BadParameter(ConfigError::PolicyStd));
    }
    let eps = [f32_at(b, 60), f32_at(b, 64), f32_at(b, 68)];
    for e in eps {
        if !(e.is_finite() && e > 0.0 && (1.0 / e).is_finite()) {
            return Err(BlobError::BadParameter(ConfigError::Normalizer));
        }
    }
    // 5. Total length: V values from the shapes, in 64-bit arithmetic.
    let o = u64::from(obs_size);
    let layer = |l: [u32; 2]| u64::from(l[1]) * u64::from(l[0]) + u64::from(l[1]);
    let v: u64 = 24 + 2 * o + dynamics.iter().chain(&policy).map(|l| layer(*l)).sum::<u64>();
    let total = 136u128 + 4 * u128::from(v);
    if (b.len() as u128) < total {
        return Err(BlobError::Truncated);
    }
    if (b.len() as u128) > total {
        return Err(BlobError::TrailingBytes);
    }
    // 6.
    let payload = &b[132..b.len() - 4];
    let payload_crc = crc32(payload);
    if u32_at(b, b.len() - 4) != payload_crc {
        return Err(BlobError::PayloadCrc);
    }
    // 7. Finite payload, then the statistics (input, delta, observation normalizers).
    for k in 0..payload.len() / 4 {
        if !f32_at(payload, 4 * k).is_finite() {
            return Err(BlobError::NonFiniteWeight { offset: (132 + 4 * k) as u32 });
        }
    }
    let mut off = 0usize;
    for (n, e) in [(8usize, eps[0]), (4, eps[1]), (usize::from(obs_size), eps[2])] {
        for i in 0..n {
            let s = f32_at(payload, off + 4 * (n + i));
            if !(s >= 0.0 && (1.0 / (s + e)).is_finite()) {
                return Err(BlobError::BadParameter(ConfigError::Normalizer));
            }
        }
        off += 8 * n;
    }
    Ok(Parsed {
        observation_code: kind,
        obs_size,
        dt,
        geometry,
        low,
        high,
        std,
        eps,
        dynamics,
        policy,
        dynamics_acts,
        policy_acts,
        payload_crc,
        len: b.len(),
    })
}

fn put_mlp<const I: usize, const A: usize, const B: usize, const O: usize>(
    out: &mut Vec<u8>,
    m: &Mlp<I, A, B, O>,
) {
    let f = |out: &mut Vec<u8>, xs: &[f32]| xs.iter().for_each(|x| out.extend_from_slice(&x.to_le_bytes()));
    f(out, m.l1.weight.as_flattened());
    f(out, &m.l1.bias);
    f(out, m.l2.weight.as_flattened());
    f(out, &m.l2.bias);
    f(out, m.l3.weight.as_flattened());
    f(out, &m.l3.bias);
}

fn put_desc<const I: usize, const A: usize, const B: usize, const O: usize>(
    out: &mut Vec<u8>,
    m: &Mlp<I, A, B, O>,
) {
    for (i, o) in [(I, A), (A, B), (B, O)] {
        out.extend_from_slice(&(i as u32).to_le_bytes());
        out.extend_from_slice(&(o as u32).to_le_bytes());
    }
    out.extend_from_slice(&u16::from(m.hidden as u8).to_le_bytes());
    out.extend_from_slice(&u16::from(m.output as u8).to_le_bytes());
}

/// The document's layout of `c`, whatever its values (no checks).
pub fn encode<const O: usize, const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    c: &Controller<O, H1, H2, P1, P2>,
) -> Vec<u8> {
    let mut h = Vec::with_capacity(132);
    h.extend_from_slice(b"HCMPCBLB");
    for v in [1u16, 0, 4, 2, u16::from(c.policy.obs as u8), O as u16] {
        h.extend_from_slice(&v.to_le_bytes());
    }
    let g = c.geometry;
    let (dn, dd, on) = (&c.dynamics.input, &c.dynamics.delta, &c.policy.obs_norm);
    let header_f32 = [
        c.dt,
        g.l1(),
        g.l2(),
        g.radius(),
        c.bounds.low()[0],
        c.bounds.low()[1],
        c.bounds.high()[0],
        c.bounds.high()[1],
        c.policy_std[0],
        c.policy_std[1],
        dn.eps(),
        dd.eps(),
        on.eps(),
    ];
    header_f32.iter().for_each(|x| h.extend_from_slice(&x.to_le_bytes()));
    put_desc(&mut h, &c.dynamics.net);
    put_desc(&mut h, &c.policy.mean);
    assert_eq!(h.len(), 128);
    let crc = crc32(&h);
    h.extend_from_slice(&crc.to_le_bytes());
    let mut p = Vec::new();
    let f = |out: &mut Vec<u8>, xs: &[f32]| xs.iter().for_each(|x| out.extend_from_slice(&x.to_le_bytes()));
    f(&mut p, dn.mean());
    f(&mut p, dn.std());
    f(&mut p, dd.mean());
    f(&mut p, dd.std());
    f(&mut p, on.mean());
    f(&mut p, on.std());
    put_mlp(&mut p, &c.dynamics.net);
    put_mlp(&mut p, &c.policy.mean);
    let crc = crc32(&p);
    h.extend_from_slice(&p);
    h.extend_from_slice(&crc.to_le_bytes());
    h
}

#[cfg(test)]
mod tests {
    #[test]
    fn crc_check_value() {
        assert_eq!(super::crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(super::crc32(b""), 0);
    }
}
