//! Data sets of the pipeline and their statistics: trajectories (D_RAND, D_RL), expert pairs
//! (D*), normalization (eq. 2.3) and the small checked binary codec every run file uses.
//!
//! States and actions are stored in f32, as the core sees them: the simulator's f64 state
//! rounded once. Model inputs are always the core's `dynamics::features`, observations the
//! core's `ObservationKind::observe`, so training and control read the same numbers.

use crate::shapes::OBS;
use hcmpc_core::arm::ArmState;
use hcmpc_core::dynamics::{self, FEATURES, STATE};
use hcmpc_core::norm::Normalizer;

/// One trajectory `s_0, a_0, …, a_{T−1}, s_T`.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Traj {
    /// T + 1 states `[q1, q2, qd1, qd2]`.
    pub states: Vec<[f32; 4]>,
    /// T actions.
    pub actions: Vec<[f32; 2]>,
    /// Held out for validation.
    pub val: bool,
}

impl Traj {
    /// Transitions (actions) in the trajectory.
    pub fn len(&self) -> usize {
        self.actions.len()
    }
    /// Whether it has no transition.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }
}

/// Observation-action pairs of D* (behaviour cloning, eq. 2.8).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Pairs {
    /// Observations (the core's Reacher13 layout, unnormalized).
    pub obs: Vec<[f32; OBS]>,
    /// The applied (expert) actions.
    pub actions: Vec<[f32; 2]>,
    /// Per pair: held out for validation.
    pub val: Vec<bool>,
}

impl Pairs {
    /// Pairs in the set.
    pub fn len(&self) -> usize {
        self.obs.len()
    }
    /// Whether the set has no pair.
    pub fn is_empty(&self) -> bool {
        self.obs.is_empty()
    }
    /// Appends `other`'s pairs (a DAgger round's labels).
    pub fn extend(&mut self, other: &Pairs) {
        self.obs.extend_from_slice(&other.obs);
        self.actions.extend_from_slice(&other.actions);
        self.val.extend_from_slice(&other.val);
    }
}

/// Mean and standard deviation per component (two-pass, f64), as a core [`Normalizer`].
/// A component whose spread is rounding noise (σ ≤ 1e-9·(1 + |μ|), e.g. the fixed scenario's
/// goal in the observation) gets σ = 0 exactly: eq. 2.3 then maps it to 0 through ε.
pub fn normalizer<const N: usize>(rows: &[[f32; N]], eps: f64) -> Result<Normalizer<N>, String> {
    if rows.is_empty() {
        return Err("no data to compute normalization statistics from".into());
    }
    let n = rows.len() as f64;
    let mut mean = [0.0f64; N];
    for r in rows {
        for (m, x) in mean.iter_mut().zip(r) {
            *m += *x as f64;
        }
    }
    mean.iter_mut().for_each(|m| *m /= n);
    let mut var = [0.0f64; N];
    for r in rows {
        for ((v, x), m) in var.iter_mut().zip(r).zip(&mean) {
            let d = *x as f64 - m;
            *v += d * d;
        }
    }
    let std: [f32; N] = core::array::from_fn(|i| {
        let s = (var[i] / n).sqrt();
        if s <= 1e-9 * (1.0 + mean[i].abs()) { 0.0 } else { s as f32 }
    });
    let mean: [f32; N] = core::array::from_fn(|i| mean[i] as f32);
    Normalizer::new(mean, std, eps as f32).map_err(|e| format!("normalization statistics refused: {e:?}"))
}

/// The core's raw features of transition `t` of a trajectory.
pub fn features_of(traj: &Traj, t: usize) -> [f32; FEATURES] {
    dynamics::features(&ArmState::from_array(traj.states[t]), &traj.actions[t])
}

/// Δ_t = s_{t+1} − s_t, in f32 (what the core adds to s_t).
pub fn delta_of(traj: &Traj, t: usize) -> [f32; STATE] {
    let (a, b) = (traj.states[t], traj.states[t + 1]);
    core::array::from_fn(|i| b[i] - a[i])
}

/// Dynamics training arrays of the chosen trajectories: normalized features (`n x 8`,
/// sample-major) and normalized deltas (`n x 4`).
pub fn dynamics_arrays<'a>(
    trajs: impl Iterator<Item = &'a Traj>,
    input: &Normalizer<FEATURES>,
    delta: &Normalizer<STATE>,
) -> (Vec<f32>, Vec<f32>) {
    let (mut x, mut y) = (Vec::new(), Vec::new());
    for tr in trajs {
        for t in 0..tr.len() {
            x.extend_from_slice(&input.normalize(&features_of(tr, t)));
            y.extend_from_slice(&delta.normalize(&delta_of(tr, t)));
        }
    }
    (x, y)
}

// ---------------------------------------------------------------------------------------------
// Binary codec: little-endian values, a magic, and a CRC-32 (the blob's) over everything.

/// Appends values; [`Enc::finish`] adds the CRC.
#[derive(Default)]
pub struct Enc {
    /// The bytes so far (magic first).
    pub buf: Vec<u8>,
}

impl Enc {
    /// A file of the kind `magic` names.
    pub fn new(magic: &[u8; 8]) -> Self {
        Self { buf: magic.to_vec() }
    }
    /// A u64, little-endian.
    pub fn u64(&mut self, v: u64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// A usize, as a u64.
    pub fn usize(&mut self, v: usize) {
        self.u64(v as u64);
    }
    /// A flag byte, 0 or 1.
    pub fn bool(&mut self, v: bool) {
        self.buf.push(v as u8);
    }
    /// An f32, little-endian.
    pub fn f32(&mut self, v: f32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// An f64, little-endian.
    pub fn f64(&mut self, v: f64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// A length-prefixed f32 slice.
    pub fn f32s(&mut self, v: &[f32]) {
        self.usize(v.len());
        v.iter().for_each(|x| self.f32(*x));
    }
    /// A length-prefixed f64 slice.
    pub fn f64s(&mut self, v: &[f64]) {
        self.usize(v.len());
        v.iter().for_each(|x| self.f64(*x));
    }
    /// A normalizer's mean, std and ε.
    pub fn normalizer<const N: usize>(&mut self, n: &Normalizer<N>) {
        self.f32s(n.mean());
        self.f32s(n.std());
        self.f32(n.eps());
    }
    /// Trajectories with their validation flags.
    pub fn trajs(&mut self, t: &[Traj]) {
        self.usize(t.len());
        for tr in t {
            self.bool(tr.val);
            self.f32s(tr.states.as_flattened());
            self.f32s(tr.actions.as_flattened());
        }
    }
    /// Observation-action pairs with their validation flags.
    pub fn pairs(&mut self, p: &Pairs) {
        self.f32s(p.obs.as_flattened());
        self.f32s(p.actions.as_flattened());
        self.usize(p.val.len());
        p.val.iter().for_each(|v| self.bool(*v));
    }
    /// The file: the bytes and their CRC-32.
    pub fn finish(mut self) -> Vec<u8> {
        let crc = hcmpc_core::blob::crc32(&self.buf);
        self.buf.extend_from_slice(&crc.to_le_bytes());
        self.buf
    }
}

/// Why a run file (checkpoint or dataset) was refused: each variant names what is wrong.
#[derive(Clone, Debug, PartialEq)]
pub enum DecodeError {
    /// Shorter than a header.
    Header,
    /// The CRC does not match (truncated or damaged).
    Crc,
    /// Another kind of file (its magic).
    Magic(&'static [u8; 8]),
    /// A field runs past the end.
    Truncated,
    /// A length that does not fit this machine.
    Length,
    /// A flag byte other than 0 or 1.
    Flag(u8),
    /// `what` has `got` values, `want` expected.
    Count {
        /// The field.
        what: &'static str,
        /// Values found.
        got: usize,
        /// Values expected.
        want: usize,
    },
    /// `what` has `got` values, not a multiple of `of`.
    Chunks {
        /// The field.
        what: &'static str,
        /// Values found.
        got: usize,
        /// Width of one row.
        of: usize,
    },
    /// Normalizer statistics the core refuses.
    Normalizer,
    /// A trajectory whose states are not one more than its actions.
    Trajectory,
    /// Expert pairs whose columns differ in length.
    Pairs,
    /// Bytes after the last field.
    Trailing,
    /// `rows` metric rows for `iters` iterations.
    Rows {
        /// Rows found.
        rows: usize,
        /// Iterations the checkpoint says it holds.
        iters: usize,
    },
    /// `rows` metric rows for DAgger round `round`.
    RoundRows {
        /// Rows found.
        rows: usize,
        /// The DAgger round the checkpoint says it is at.
        round: usize,
    },
    /// A table of another width: which one.
    Width(&'static str),
    /// A network with this many layer sizes.
    NetDepth(usize),
    /// Network layer sizes out of range.
    NetSizes(Vec<usize>),
    /// An activation code the core does not know.
    Activation(usize),
    /// A model id out of range.
    ModelId,
}

impl std::fmt::Display for DecodeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Header => write!(f, "truncated (shorter than a header)"),
            Self::Crc => write!(f, "corrupt (CRC mismatch: truncated or damaged)"),
            Self::Magic(m) => write!(f, "not a {} file (wrong magic)", String::from_utf8_lossy(&m[..])),
            Self::Truncated => write!(f, "truncated"),
            Self::Length => write!(f, "length out of range"),
            Self::Flag(b) => write!(f, "bad flag byte {b}"),
            Self::Count { what, got, want } => write!(f, "{what}: {got} values, expected {want}"),
            Self::Chunks { what, got, of } => write!(f, "{what}: {got} values, not a multiple of {of}"),
            Self::Normalizer => write!(f, "invalid normalizer statistics"),
            Self::Trajectory => write!(f, "trajectory with mismatched states and actions"),
            Self::Pairs => write!(f, "pairs with mismatched lengths"),
            Self::Trailing => write!(f, "trailing bytes"),
            Self::Rows { rows, iters } => write!(f, "{rows} metric rows for {iters} iterations"),
            Self::RoundRows { rows, round } => write!(f, "{rows} metric rows for round {round}"),
            Self::Width(what) => write!(f, "{what} of the wrong width"),
            Self::NetDepth(n) => write!(f, "network with {n} sizes"),
            Self::NetSizes(s) => write!(f, "network sizes {s:?} out of range"),
            Self::Activation(c) => write!(f, "bad activation code {c}"),
            Self::ModelId => write!(f, "bad model id"),
        }
    }
}

impl std::error::Error for DecodeError {}

/// Reads what [`Enc`] wrote; every error says what is wrong.
pub struct Dec<'a> {
    rest: &'a [u8],
}

impl<'a> Dec<'a> {
    /// Checks length, CRC and magic.
    pub fn new(bytes: &'a [u8], magic: &'static [u8; 8]) -> Result<Self, DecodeError> {
        if bytes.len() < 12 {
            return Err(DecodeError::Header);
        }
        let (body, crc) = bytes.split_at(bytes.len() - 4);
        let want = u32::from_le_bytes(crc.try_into().expect("4 bytes"));
        if hcmpc_core::blob::crc32(body) != want {
            return Err(DecodeError::Crc);
        }
        if &body[..8] != magic {
            return Err(DecodeError::Magic(magic));
        }
        Ok(Self { rest: &body[8..] })
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        if self.rest.len() < n {
            return Err(DecodeError::Truncated);
        }
        let (a, b) = self.rest.split_at(n);
        self.rest = b;
        Ok(a)
    }
    /// A u64, little-endian.
    pub fn u64(&mut self) -> Result<u64, DecodeError> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().expect("8")))
    }
    /// A usize (a u64 that fits).
    pub fn usize(&mut self) -> Result<usize, DecodeError> {
        usize::try_from(self.u64()?).map_err(|_| DecodeError::Length)
    }
    /// A flag byte, 0 or 1.
    pub fn bool(&mut self) -> Result<bool, DecodeError> {
        match self.take(1)?[0] {
            0 => Ok(false),
            1 => Ok(true),
            b => Err(DecodeError::Flag(b)),
        }
    }
    /// An f32, little-endian.
    pub fn f32(&mut self) -> Result<f32, DecodeError> {
        Ok(f32::from_le_bytes(self.take(4)?.try_into().expect("4")))
    }
    /// An f64, little-endian.
    pub fn f64(&mut self) -> Result<f64, DecodeError> {
        Ok(f64::from_le_bytes(self.take(8)?.try_into().expect("8")))
    }
    fn len(&mut self, elem: usize) -> Result<usize, DecodeError> {
        let n = self.usize()?;
        if n.checked_mul(elem).is_none_or(|b| b > self.rest.len()) {
            return Err(DecodeError::Truncated);
        }
        Ok(n)
    }
    /// A length-prefixed f32 slice.
    pub fn f32s(&mut self) -> Result<Vec<f32>, DecodeError> {
        let n = self.len(4)?;
        (0..n).map(|_| self.f32()).collect()
    }
    /// A length-prefixed f64 slice.
    pub fn f64s(&mut self) -> Result<Vec<f64>, DecodeError> {
        let n = self.len(8)?;
        (0..n).map(|_| self.f64()).collect()
    }
    /// A length-prefixed f32 slice of exactly `n` values (`what` names it in the error).
    pub fn f32s_exact(&mut self, n: usize, what: &'static str) -> Result<Vec<f32>, DecodeError> {
        let v = self.f32s()?;
        if v.len() != n {
            return Err(DecodeError::Count { what, got: v.len(), want: n });
        }
        Ok(v)
    }
    fn chunks<const N: usize>(v: Vec<f32>, what: &'static str) -> Result<Vec<[f32; N]>, DecodeError> {
        if !v.len().is_multiple_of(N) {
            return Err(DecodeError::Chunks { what, got: v.len(), of: N });
        }
        Ok(v.as_chunks::<N>().0.to_vec())
    }
    /// A normalizer (mean, std, ε), checked by the core.
    pub fn normalizer<const N: usize>(&mut self) -> Result<Normalizer<N>, DecodeError> {
        let m = self.f32s_exact(N, "normalizer mean")?;
        let s = self.f32s_exact(N, "normalizer std")?;
        let e = self.f32()?;
        Normalizer::new(m.try_into().expect("N"), s.try_into().expect("N"), e)
            .map_err(|_| DecodeError::Normalizer)
    }
    /// Trajectories as [`Enc::trajs`] wrote them.
    pub fn trajs(&mut self) -> Result<Vec<Traj>, DecodeError> {
        let n = self.len(1)?;
        let mut out = Vec::with_capacity(n);
        for _ in 0..n {
            let val = self.bool()?;
            let states = Self::chunks::<4>(self.f32s()?, "states")?;
            let actions = Self::chunks::<2>(self.f32s()?, "actions")?;
            if states.len() != actions.len() + 1 {
                return Err(DecodeError::Trajectory);
            }
            out.push(Traj { states, actions, val });
        }
        Ok(out)
    }
    /// Observation-action pairs as [`Enc::pairs`] wrote them.
    pub fn pairs(&mut self) -> Result<Pairs, DecodeError> {
        let obs = Self::chunks::<OBS>(self.f32s()?, "observations")?;
        let actions = Self::chunks::<2>(self.f32s()?, "actions")?;
        let n = self.len(1)?;
        let val = (0..n).map(|_| self.bool()).collect::<Result<Vec<_>, _>>()?;
        if obs.len() != actions.len() || obs.len() != val.len() {
            return Err(DecodeError::Pairs);
        }
        Ok(Pairs { obs, actions, val })
    }
    /// Everything consumed.
    pub fn end(self) -> Result<(), DecodeError> {
        if self.rest.is_empty() { Ok(()) } else { Err(DecodeError::Trailing) }
    }
}

/// File of trajectories (`datasets/d_rand.bin`, `d_rl.bin`).
pub const TRAJ_MAGIC: &[u8; 8] = b"HCMPCTRJ";
/// File of expert pairs (`datasets/d_star.bin`).
pub const PAIRS_MAGIC: &[u8; 8] = b"HCMPCPRS";

/// A trajectory file (`datasets/d_rand.bin`, `d_rl.bin`).
pub fn encode_trajs(t: &[Traj]) -> Vec<u8> {
    let mut e = Enc::new(TRAJ_MAGIC);
    e.trajs(t);
    e.finish()
}

/// Reads a trajectory file, checking magic, CRC and every length.
pub fn decode_trajs(bytes: &[u8]) -> Result<Vec<Traj>, DecodeError> {
    let mut d = Dec::new(bytes, TRAJ_MAGIC)?;
    let t = d.trajs()?;
    d.end()?;
    Ok(t)
}

/// An expert-pair file (`datasets/d_star.bin`).
pub fn encode_pairs(p: &Pairs) -> Vec<u8> {
    let mut e = Enc::new(PAIRS_MAGIC);
    e.pairs(p);
    e.finish()
}

/// Reads an expert-pair file, checking magic, CRC and every length.
pub fn decode_pairs(bytes: &[u8]) -> Result<Pairs, DecodeError> {
    let mut d = Dec::new(bytes, PAIRS_MAGIC)?;
    let p = d.pairs()?;
    d.end()?;
    Ok(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalizer_is_eq_2_3() {
        let rows = [[1.0f32, 5.0, 2.0], [3.0, 5.0, 4.0], [5.0, 5.0, 6.0]];
        let n = normalizer(&rows, 1e-8).unwrap();
        assert_eq!(n.mean(), &[3.0, 5.0, 4.0]);
        let s = (8.0f64 / 3.0).sqrt() as f32;
        assert_eq!(n.std(), &[s, 0.0, s]);
        let z = n.normalize(&[5.0, 5.0, 2.0]);
        assert!((z[0] - 2.0 / s).abs() < 1e-6 && z[1] == 0.0 && (z[2] + 2.0 / s).abs() < 1e-6, "{z:?}");
        // Normalized data have mean 0 and std 1.
        let zs: Vec<[f32; 3]> = rows.iter().map(|r| n.normalize(r)).collect();
        let m = normalizer(&zs, 1e-8).unwrap();
        assert!(m.mean().iter().all(|v| v.abs() < 1e-6), "{:?}", m.mean());
        assert!((m.std()[0] - 1.0).abs() < 1e-6 && m.std()[1] == 0.0);
        assert!(normalizer::<3>(&[], 1e-8).is_err());
    }

    #[test]
    fn codec_round_trips_and_refuses_damage() {
        let t = vec![
            Traj { states: vec![[1.0, -0.0, 2.5, 3.0], [0.1; 4]], actions: vec![[0.5, -1.0]], val: true },
            Traj { states: vec![[f32::MIN_POSITIVE; 4]], actions: vec![], val: false },
        ];
        let bytes = encode_trajs(&t);
        let back = decode_trajs(&bytes).unwrap();
        assert_eq!(back, t);
        assert_eq!(back[0].states[0][1].to_bits(), (-0.0f32).to_bits());
        for cut in [0, 5, bytes.len() - 1] {
            assert!(decode_trajs(&bytes[..cut]).is_err());
        }
        let mut bad = bytes.clone();
        bad[20] ^= 1;
        assert_eq!(decode_trajs(&bad).unwrap_err(), DecodeError::Crc);
        assert_eq!(decode_pairs(&bytes).unwrap_err(), DecodeError::Magic(PAIRS_MAGIC));
        let p =
            Pairs { obs: vec![[0.25; OBS]; 3], actions: vec![[1.0, 0.0]; 3], val: vec![true, false, false] };
        assert_eq!(decode_pairs(&encode_pairs(&p)).unwrap(), p);
    }
}
