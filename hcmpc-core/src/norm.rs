//! Normalization of network inputs and outputs (eq. 2.3):
//! `x̃ = (x − μ) / (σ + ε)` on the way in, `Δ = μ_Δ + σ_Δ ⊙ y` on the way out.

use crate::error::ConfigError;
use crate::zeroable::Zeroable;

/// The thesis' ε: keeps a constant feature (σ = 0) from dividing by zero.
pub const EPSILON: f32 = 1e-8;

/// Per-component statistics of a data set, `N` components.
#[derive(Clone, Debug, PartialEq)]
#[repr(C)]
pub struct Normalizer<const N: usize> {
    mean: [f32; N],
    std: [f32; N],
    /// `1 / (σ + ε)`, computed once in f32 so every user multiplies by the same number.
    inv: [f32; N],
    eps: f32,
}

// SAFETY: only f32 arrays.
unsafe impl<const N: usize> Zeroable for Normalizer<N> {}

impl<const N: usize> Normalizer<N> {
    /// μ = 0, σ = 1, ε = [`EPSILON`]: passes values through (1/(1 + ε) rounds to 1 in f32).
    pub const IDENTITY: Self = Self { mean: [0.0; N], std: [1.0; N], inv: [1.0; N], eps: EPSILON };

    /// Checked statistics: finite μ, finite σ >= 0, finite ε > 0. A `const fn`, so a
    /// controller embedded as a `static` is built (and checked) at compile time; the same bits
    /// either way (`1/(σ + ε)` is one f32 add and one f32 divide, IEEE in both).
    ///
    /// In a `static`, statistics it refuses stop the build (the `panic!` runs in the compiler):
    /// ```
    /// use hcmpc_core::norm::{EPSILON, Normalizer};
    /// static N: Normalizer<1> = match Normalizer::new([0.5], [2.0], EPSILON) {
    ///     Ok(n) => n,
    ///     Err(_) => panic!("refused"),
    /// };
    /// assert_eq!(N.normalize(&[2.5]), [1.0]);
    /// ```
    /// ```compile_fail
    /// use hcmpc_core::norm::{EPSILON, Normalizer};
    /// static N: Normalizer<1> = match Normalizer::new([0.5], [-2.0], EPSILON) {
    ///     Ok(n) => n,
    ///     Err(_) => panic!("refused"),
    /// };
    /// ```
    pub const fn new(mean: [f32; N], std: [f32; N], eps: f32) -> Result<Self, ConfigError> {
        if !(eps.is_finite() && eps > 0.0) {
            return Err(ConfigError::Normalizer);
        }
        let mut inv = [0.0; N];
        let mut i = 0;
        while i < N {
            #[allow(clippy::indexing_slicing)] // i < N: the loop bound is the arrays' length.
            let (m, s) = (mean[i], std[i]);
            if !(m.is_finite() && s.is_finite() && s >= 0.0) {
                return Err(ConfigError::Normalizer);
            }
            let v = 1.0 / (s + eps);
            // A subnormal ε on σ = 0 overflows.
            if !v.is_finite() {
                return Err(ConfigError::Normalizer);
            }
            #[allow(clippy::indexing_slicing)] // i < N, as above.
            {
                inv[i] = v;
            }
            i += 1;
        }
        Ok(Self { mean, std, inv, eps })
    }

    /// μ.
    pub fn mean(&self) -> &[f32; N] {
        &self.mean
    }
    /// σ.
    pub fn std(&self) -> &[f32; N] {
        &self.std
    }
    /// ε.
    pub fn eps(&self) -> f32 {
        self.eps
    }

    /// `(x − μ) · 1/(σ + ε)` for component `i` (out of range: `x` unchanged).
    #[inline(always)]
    pub fn normalize_one(&self, i: usize, x: f32) -> f32 {
        match (self.mean.get(i), self.inv.get(i)) {
            (Some(m), Some(v)) => (x - m) * v,
            _ => x,
        }
    }

    /// `μ + σ · y` for component `i` (out of range: `y` unchanged).
    #[inline(always)]
    pub fn denormalize_one(&self, i: usize, y: f32) -> f32 {
        match (self.mean.get(i), self.std.get(i)) {
            (Some(m), Some(s)) => m + s * y,
            _ => y,
        }
    }

    /// Whole vector in.
    pub fn normalize(&self, x: &[f32; N]) -> [f32; N] {
        core::array::from_fn(|i| self.normalize_one(i, x.get(i).copied().unwrap_or(0.0)))
    }

    /// Whole vector out.
    pub fn denormalize(&self, y: &[f32; N]) -> [f32; N] {
        core::array::from_fn(|i| self.denormalize_one(i, y.get(i).copied().unwrap_or(0.0)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_eq_2_3() {
        let n = Normalizer::new([1.0, -2.0, 0.5], [2.0, 0.5, 0.0], EPSILON).unwrap();
        let x = [3.0, -1.0, 0.5];
        let z = n.normalize(&x);
        assert!((z[0] - 1.0).abs() < 1e-6);
        assert!((z[1] - 2.0).abs() < 1e-5);
        assert_eq!(z[2], 0.0, "a constant feature normalizes to 0, not NaN");
        let back = n.denormalize(&[1.0, 2.0, 7.0]);
        assert_eq!(back, [3.0, -1.0, 0.5]);
    }

    #[test]
    fn identity_is_what_new_builds() {
        let n = Normalizer::<3>::new([0.0; 3], [1.0; 3], EPSILON).unwrap();
        assert_eq!(n, Normalizer::<3>::IDENTITY);
    }

    #[test]
    fn refuses_bad_statistics() {
        assert_eq!(Normalizer::new([f32::NAN], [1.0], EPSILON), Err(ConfigError::Normalizer));
        assert_eq!(Normalizer::new([0.0], [-1.0], EPSILON), Err(ConfigError::Normalizer));
        assert_eq!(Normalizer::new([0.0], [f32::INFINITY], EPSILON), Err(ConfigError::Normalizer));
        assert_eq!(Normalizer::new([0.0], [1.0], 0.0), Err(ConfigError::Normalizer));
        assert_eq!(Normalizer::new([0.0], [0.0], 1e-45), Err(ConfigError::Normalizer));
    }

    /// The constructor as it was before it became a `const fn` (iterators, `from_fn`): the
    /// oracle the const version must match bit for bit.
    fn previous<const N: usize>(
        mean: [f32; N],
        std: [f32; N],
        eps: f32,
    ) -> Result<Normalizer<N>, ConfigError> {
        let ok = eps.is_finite()
            && eps > 0.0
            && mean.iter().all(|m| m.is_finite())
            && std.iter().all(|s| s.is_finite() && *s >= 0.0);
        if !ok {
            return Err(ConfigError::Normalizer);
        }
        let inv = core::array::from_fn(|i| 1.0 / (std[i] + eps));
        if inv.iter().any(|v: &f32| !v.is_finite()) {
            return Err(ConfigError::Normalizer);
        }
        Ok(Normalizer { mean, std, inv, eps })
    }

    fn bits<const N: usize>(r: &Result<Normalizer<N>, ConfigError>) -> Result<[[u32; N]; 3], ConfigError> {
        r.as_ref()
            .map(|n| [n.mean.map(f32::to_bits), n.std.map(f32::to_bits), n.inv.map(f32::to_bits)])
            .map_err(|e| *e)
    }

    #[test]
    fn const_new_equals_previous_bit_for_bit() {
        use crate::rng::{ControlRng, Rng, SeedableRng};
        let specials = [
            0.0f32,
            -0.0,
            1e-45,
            f32::MIN_POSITIVE,
            1e-8,
            0.02,
            0.7,
            1.0,
            3.0,
            1e30,
            f32::MAX,
            -1.0,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
        ];
        let mut rng = ControlRng::seed_from_u64(3);
        let randoms: [f32; 64] = core::array::from_fn(|_| f32::from_bits(rng.next_u32()));
        let values = || specials.iter().chain(&randoms).copied();
        for eps in values().chain([EPSILON]) {
            for s in values() {
                for m in [0.0, -2.5, f32::NAN, f32::INFINITY, 1e38] {
                    let (mean, std) = ([m, 0.5], [s, 0.25]);
                    let (now, before) = (Normalizer::new(mean, std, eps), previous(mean, std, eps));
                    assert_eq!(bits(&now), bits(&before), "μ {m:e} σ {s:e} ε {eps:e}");
                    assert_eq!(now.map(|n| n.eps.to_bits()), before.map(|n| n.eps.to_bits()));
                }
            }
        }
    }

    /// Evaluated by the compiler: what a controller embedded as a `static` gets.
    const AT_COMPILE_TIME: Result<Normalizer<3>, ConfigError> =
        Normalizer::new([1.0, -2.0, 0.5], [2.0, 0.7, 0.0], EPSILON);
    const _: () =
        assert!(matches!(Normalizer::<1>::new([f32::NAN], [1.0], EPSILON), Err(ConfigError::Normalizer)));
    const _: () =
        assert!(matches!(Normalizer::<1>::new([0.0], [-1.0], EPSILON), Err(ConfigError::Normalizer)));
    const _: () =
        assert!(matches!(Normalizer::<1>::new([0.0], [f32::NAN], EPSILON), Err(ConfigError::Normalizer)));
    const _: () = assert!(matches!(Normalizer::<1>::new([0.0], [0.0], 1e-45), Err(ConfigError::Normalizer)));

    #[test]
    fn compile_time_equals_run_time() {
        use core::hint::black_box;
        let run_time =
            Normalizer::new(black_box([1.0, -2.0, 0.5]), black_box([2.0, 0.7, 0.0]), black_box(EPSILON));
        assert!(run_time.is_ok());
        assert_eq!(bits(&AT_COMPILE_TIME), bits(&run_time));
        assert_eq!(bits(&AT_COMPILE_TIME), bits(&previous([1.0, -2.0, 0.5], [2.0, 0.7, 0.0], EPSILON)));
    }
}
