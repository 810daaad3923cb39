//! Writing a controller into a blob, allocation-free.

use super::*;

pub(super) fn check_normalizer<const N: usize>(n: &Normalizer<N>) -> Result<(), BlobError> {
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
