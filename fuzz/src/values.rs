//! Decoding fuzzer bytes into bounded values, with non-finite values injected on demand.

use arbitrary::Arbitrary;

/// `lo + (hi − lo) · u / 65535`: a point of a sane range.
pub fn unit(u: u16, lo: f32, hi: f32) -> f32 {
    let t = f64::from(u) / 65535.0;
    (f64::from(lo) + (f64::from(hi) - f64::from(lo)) * t) as f32
}

/// Log-uniform in `[lo, hi]` (both > 0).
pub fn log_unit(u: u16, lo: f32, hi: f32) -> f32 {
    let t = f64::from(u) / 65535.0;
    (f64::from(lo).ln() + (f64::from(hi).ln() - f64::from(lo).ln()) * t).exp() as f32
}

/// A value that is not a finite number.
#[derive(Arbitrary, Clone, Copy, Debug)]
pub enum NonFinite {
    Nan,
    NegNan,
    PosInf,
    NegInf,
    /// Any NaN payload: `0x7f80_0001 | bits` with the sign bit from `bits`.
    Payload(u32),
}

impl NonFinite {
    pub fn value(self) -> f32 {
        match self {
            NonFinite::Nan => f32::NAN,
            NonFinite::NegNan => -f32::NAN,
            NonFinite::PosInf => f32::INFINITY,
            NonFinite::NegInf => f32::NEG_INFINITY,
            NonFinite::Payload(b) => f32::from_bits(0x7f80_0001 | (b & 0x807f_ffff)),
        }
    }
}

/// A parameter outside its sane range: raw bits (anything), a non-finite value, or an edge.
#[derive(Arbitrary, Clone, Copy, Debug)]
pub enum Wild {
    Bits(u32),
    NonFinite(NonFinite),
    Zero,
    NegZero,
    Max,
    Min,
    MinPositive,
    Denormal,
    /// A large but ordinary value: 10^(k mod 40) with a sign.
    Pow10(i8),
}

impl Wild {
    pub fn value(self) -> f32 {
        match self {
            Wild::Bits(b) => f32::from_bits(b),
            Wild::NonFinite(n) => n.value(),
            Wild::Zero => 0.0,
            Wild::NegZero => -0.0,
            Wild::Max => f32::MAX,
            Wild::Min => f32::MIN,
            Wild::MinPositive => f32::MIN_POSITIVE,
            Wild::Denormal => f32::from_bits(1),
            Wild::Pow10(k) => {
                let e = i32::from(k.unsigned_abs() % 40) - 1;
                let v = 10f32.powi(e);
                if k < 0 { -v } else { v }
            }
        }
    }
}
