//! The checked view: validated once by `new_checked`, then no accessor fails.

use super::*;

/// A validated weight blob borrowed from `bytes` (flash, a `static`, a received buffer).
///
/// Every value an accessor returns was checked by [`new_checked`](Self::new_checked); none
/// of them can fail or panic.
#[derive(Clone, Copy)]
pub struct BlobView<'a> {
    pub(super) bytes: &'a [u8],
    pub(super) payload: &'a [u8],
    pub(super) observation: ObservationKind,
    pub(super) dt: f32,
    pub(super) geometry: ArmGeometry,
    pub(super) bounds: ActionBounds,
    pub(super) policy_std: PolicyStd,
    pub(super) eps: [f32; 3],
    pub(super) dynamics: NetShape,
    pub(super) policy: NetShape,
    pub(super) payload_crc: u32,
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
pub(super) fn checked_header<'a>(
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
pub(super) fn checked_payload(rest: &[u8], len: usize) -> Result<(&[u8], u32), BlobError> {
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
pub(super) struct RawNet {
    pub(super) layers: [LayerShape; 3],
    pub(super) codes: u32,
}

pub(super) fn parse_net(header: &[u8], off: usize) -> Result<RawNet, BlobError> {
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
pub(super) fn decode_net(raw: &RawNet, network: Network) -> Result<NetShape, BlobError> {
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
pub(super) fn check_chain(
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
pub(super) fn check_target(net: &NetShape, network: Network, sizes: [usize; 4]) -> Result<(), BlobError> {
    let [i, h1, h2, o] = sizes.map(size32);
    check_layers(&net.layers, network, [[i, h1], [h1, h2], [h2, o]])
}

/// Each layer's `[inputs, outputs]` against the expected ones; the first mismatch is named.
pub(super) fn check_layers(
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
pub(super) fn check_stats(r: &mut Reader<'_>, n: usize, eps: f32) -> Result<(), BlobError> {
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
