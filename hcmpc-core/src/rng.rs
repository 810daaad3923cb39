//! Random numbers for the planners: xoshiro256++ behind rand_core's `Rng` trait, uniform and
//! Gaussian samples in f32 without std. Box–Muller with libm's software `logf`/`sincosf`
//! consumes exactly two `u32` per pair and rounds the same on every target, so a seed fixes
//! every decision everywhere.

pub use rand_core::{Rng, SeedableRng};
pub use rand_xoshiro::Xoshiro256PlusPlus;

/// The generator the planners are tested with; any `Rng` works.
pub type ControlRng = Xoshiro256PlusPlus;

/// Uniform in [0, 1): the top 24 bits of one `u32`, exact in f32.
#[inline]
pub fn uniform01<R: Rng + ?Sized>(rng: &mut R) -> f32 {
    (rng.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// Uniform in [lo, hi).
#[inline]
pub fn uniform<R: Rng + ?Sized>(rng: &mut R, lo: f32, hi: f32) -> f32 {
    lo + (hi - lo) * uniform01(rng)
}

/// Two independent standard normal samples (Box–Muller).
#[inline]
pub fn normal_pair<R: Rng + ?Sized>(rng: &mut R) -> [f32; 2] {
    // u1 in (0, 1] so ln(u1) is finite; the largest |sample| is sqrt(-2 ln 2^-24) = 5.77.
    let u1 = 1.0 - uniform01(rng);
    let u2 = uniform01(rng);
    let r = crate::lanes::sqrtf(-2.0 * libm::logf(u1));
    let (s, c) = libm::sincosf(core::f32::consts::TAU * u2);
    [r * c, r * s]
}

/// [`normal_pair`] for each lane `l` with `draw[l]`, from that lane's generator (the lanes
/// without draw neither advance theirs nor get a value: `[0, 0]`). Bit for bit `normal_pair`
/// lane by lane: the same two `u32` per lane, and libm's `logf` / `sincosf` for the whole
/// block at once ([`crate::lanes`]).
#[inline]
pub fn normal_pairs<R: Rng, const N: usize>(rngs: &mut [R; N], draw: &[bool; N]) -> [[f32; 2]; N] {
    let (mut u1, mut u2) = ([1.0f32; N], [0.0f32; N]);
    for (((r, d), u1), u2) in rngs.iter_mut().zip(draw).zip(u1.iter_mut()).zip(u2.iter_mut()) {
        if *d {
            *u1 = 1.0 - uniform01(r);
            *u2 = core::f32::consts::TAU * uniform01(r);
        }
    }
    let mut ln = [0.0f32; N];
    crate::lanes::log_lanes(&u1, &mut ln);
    let (mut s, mut c) = ([0.0f32; N], [0.0f32; N]);
    crate::lanes::sincos_lanes(&u2, &mut s, &mut c);
    let mut out = [[0.0f32; 2]; N];
    for (((o, d), ln), (s, c)) in out.iter_mut().zip(draw).zip(&ln).zip(s.iter().zip(&c)) {
        if *d {
            let r = crate::lanes::sqrtf(-2.0 * ln);
            *o = [r * c, r * s];
        }
    }
    out
}

/// Bernoulli(p).
#[inline]
pub fn bernoulli<R: Rng + ?Sized>(rng: &mut R, p: f32) -> bool {
    uniform01(rng) < p
}

/// Uniform integer in [0, n) (n > 0) by Lemire's multiply-shift; n = 0 gives 0.
#[inline]
pub fn below<R: Rng + ?Sized>(rng: &mut R, n: u32) -> u32 {
    ((rng.next_u32() as u64 * n as u64) >> 32) as u32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_moments() {
        let mut rng = ControlRng::seed_from_u64(11);
        let n = 200_000;
        let (mut s1, mut s2, mut s4, mut cross) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for _ in 0..n / 2 {
            let [a, b] = normal_pair(&mut rng);
            for v in [a as f64, b as f64] {
                s1 += v;
                s2 += v * v;
                s4 += v * v * v * v;
            }
            cross += a as f64 * b as f64;
        }
        let nf = n as f64;
        assert!((s1 / nf).abs() < 0.01);
        assert!((s2 / nf - 1.0).abs() < 0.01);
        assert!((s4 / nf - 3.0).abs() < 0.06, "kurtosis {}", s4 / nf);
        assert!((cross / (nf / 2.0)).abs() < 0.01, "pair is uncorrelated");
    }

    #[test]
    fn normal_cdf_matches_at_quantiles() {
        // P(X < q) for q = -1.96, -1, 0, 1, 1.96.
        let mut rng = ControlRng::seed_from_u64(12);
        let qs = [(-1.96f32, 0.025f64), (-1.0, 0.158_655), (0.0, 0.5), (1.0, 0.841_345), (1.96, 0.975)];
        let mut counts = [0u32; 5];
        let n = 100_000;
        for _ in 0..n / 2 {
            for v in normal_pair(&mut rng) {
                for (c, (q, _)) in counts.iter_mut().zip(&qs) {
                    *c += (v < *q) as u32;
                }
            }
        }
        for (c, (_, p)) in counts.iter().zip(&qs) {
            let emp = *c as f64 / n as f64;
            let se = (p * (1.0 - p) / n as f64).sqrt();
            assert!((emp - p).abs() < 5.0 * se, "{emp} vs {p}");
        }
    }

    /// The block draw is the single one lane by lane, and advances exactly the lanes it
    /// draws for.
    #[test]
    fn normal_pairs_are_normal_pair_lane_by_lane() {
        for seed in 0..200u64 {
            let mut a: [ControlRng; 8] =
                core::array::from_fn(|l| ControlRng::seed_from_u64(seed * 8 + l as u64));
            let mut b = a.clone();
            let draw: [bool; 8] = core::array::from_fn(|l| (seed >> l) & 1 == 0 || l == 3);
            let got = normal_pairs(&mut a, &draw);
            for l in 0..8 {
                let want = if draw[l] { normal_pair(&mut b[l]) } else { [0.0; 2] };
                assert_eq!(got[l].map(f32::to_bits), want.map(f32::to_bits), "seed {seed} lane {l}");
                assert_eq!(a[l].next_u64(), b[l].next_u64(), "seed {seed} lane {l}");
            }
        }
    }

    #[test]
    fn same_seed_same_stream_and_ranges() {
        let mut a = ControlRng::seed_from_u64(5);
        let mut b = ControlRng::seed_from_u64(5);
        for _ in 0..1000 {
            let u = uniform(&mut a, -1.0, 1.0);
            assert_eq!(u.to_bits(), uniform(&mut b, -1.0, 1.0).to_bits());
            assert!((-1.0..1.0).contains(&u));
            assert!(below(&mut a, 7) < 7);
            below(&mut b, 7);
        }
        assert_eq!(below(&mut a, 0), 0);
    }
}
