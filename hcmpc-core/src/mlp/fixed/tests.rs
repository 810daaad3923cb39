extern crate std;
use super::*;
use rand_core::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::vec::Vec;

fn uniform(rng: &mut Xoshiro256PlusPlus) -> f32 {
    (rng.next_u32() >> 8) as f32 / (1u32 << 24) as f32 * 2.0 - 1.0
}

fn fill(rng: &mut Xoshiro256PlusPlus, xs: &mut [f32], scale: f32) {
    xs.iter_mut().for_each(|x| *x = uniform(rng) * scale);
}

fn fill_i16(rng: &mut Xoshiro256PlusPlus, xs: &mut [i16], max: i32) {
    xs.iter_mut().for_each(|x| *x = ((rng.next_u32() % (2 * max as u32 + 1)) as i32 - max) as i16);
}

/// Weights of a realistic scale: uniform with the standard deviation `gain / sqrt(fan_in)`
/// (Kaiming for ReLU with gain √2, Xavier-like for tanh with gain 1).
fn random_mlp<const I: usize, const H1: usize, const H2: usize, const O: usize>(
    seed: u64,
    hidden: Activation,
    output: Activation,
) -> Mlp<I, H1, H2, O> {
    let gain = if hidden == Activation::Relu { 2f32.sqrt() } else { 1.0 };
    let u = |fan: usize| gain * (3.0 / fan as f32).sqrt();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut m = Mlp::<I, H1, H2, O>::ZERO;
    fill(&mut rng, m.l1.weight.as_flattened_mut(), u(I));
    fill(&mut rng, m.l2.weight.as_flattened_mut(), u(H1));
    fill(&mut rng, m.l3.weight.as_flattened_mut(), u(H2));
    fill(&mut rng, &mut m.l1.bias, 0.1);
    fill(&mut rng, &mut m.l2.bias, 0.1);
    fill(&mut rng, &mut m.l3.bias, 0.1);
    m.hidden = hidden;
    m.output = output;
    m
}

/// Normalized inputs: roughly N(0, 1) (a sum of three uniforms), so the tails go past ±2.
fn inputs<const I: usize>(seed: u64, n: usize) -> Vec<[f32; I]> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    (0..n)
        .map(|_| core::array::from_fn(|_| (uniform(&mut rng) + uniform(&mut rng) + uniform(&mut rng)) * 1.0))
        .collect()
}

/// The plain integer reference: exact sums in i64 (no wrapping), then the format's
/// requantization written out in i64. Returns `None` if a sum leaves the i32 range.
fn reference_layer(
    w: &[[i16; 256]],
    b: &[i32],
    x: &[i16],
    fr: (u8, u8, u8),
    act: Activation,
) -> Option<Vec<i16>> {
    let (fi, fw, fo) = (fr.0 as u32, fr.1 as u32, fr.2 as u32);
    let s = fi + fw - fo;
    let mut y = Vec::new();
    for (row, &b) in w.iter().zip(b) {
        let acc: i64 = b as i64 + row.iter().zip(x).map(|(&w, &x)| w as i64 * x as i64).sum::<i64>();
        let acc32 = i32::try_from(acc).ok()?;
        let q = if s == 0 { acc } else { (acc + (1i64 << (s - 1))) >> s };
        let q = q.clamp(-32768, 32767) as i16;
        y.push(match act {
            Activation::Identity => q,
            Activation::Relu => q.max(0),
            Activation::Tanh => tanh_q(acc32, fi + fw),
        });
    }
    Some(y)
}

fn pad<const I: usize, const O: usize>(d: &QDense<I, O>) -> Vec<[i16; 256]> {
    d.weight
        .iter()
        .map(|r| {
            let mut p = [0i16; 256];
            p[..I].copy_from_slice(r);
            p
        })
        .collect()
}

fn reference<const I: usize, const H1: usize, const H2: usize, const O: usize>(
    m: &QMlp<I, H1, H2, O>,
    x: &[i16; I],
) -> [i16; O] {
    fn fr<const I: usize, const O: usize>(d: &QDense<I, O>) -> (u8, u8, u8) {
        (d.in_frac, d.w_frac, d.out_frac)
    }
    let h1 = reference_layer(&pad(&m.l1), &m.l1.bias, x, fr(&m.l1), m.hidden).unwrap();
    let h2 = reference_layer(&pad(&m.l2), &m.l2.bias, &h1, fr(&m.l2), m.hidden).unwrap();
    let y = reference_layer(&pad(&m.l3), &m.l3.bias, &h2, fr(&m.l3), m.output).unwrap();
    core::array::from_fn(|o| y[o])
}

fn to_qblock<const N: usize>(xs: &[[i16; N]]) -> QBlock<N> {
    core::array::from_fn(|i| core::array::from_fn(|l| xs[l][i]))
}

/// Every block kernel this CPU has, one layer: the dispatcher's, the portable tile, and
/// (if present) VNNI directly.
fn all_block_kernels<const I: usize, const O: usize>(
    d: &QDense<I, O>,
    x: &QBlock<I>,
    act: Activation,
) -> Vec<QBlock<O>> {
    let mut out = Vec::new();
    let mut y = [[0i16; LANES]; O];
    d.forward_block(x, &mut y, act);
    out.push(y);
    d.layer_portable(x, &mut y, Requant::of(d, act));
    out.push(y);
    #[cfg(target_arch = "x86_64")]
    if x86::vnni() {
        // SAFETY: vnni() said the features are usable.
        unsafe { x86::layer_vnni(d, x, &mut y, Requant::of(d, act)) };
        out.push(y);
    }
    #[cfg(target_arch = "x86_64")]
    if avx2::available() {
        y = [[0i16; LANES]; O];
        // SAFETY: available() said AVX2 is usable.
        unsafe { avx2::layer_avx2(d, x, &mut y, Requant::of(d, act)) };
        out.push(y);
    }
    #[cfg(target_arch = "aarch64")]
    {
        y = [[0i16; LANES]; O];
        neon::layer(d, x, &mut y, Requant::of(d, act));
        out.push(y);
    }
    out
}

#[test]
fn tanh_table_matches_tanh() {
    for (k, &q) in TANH_TABLE.iter().enumerate() {
        let want = (libm::tanh(k as f64 / 64.0) * 32768.0).round().min(32767.0);
        assert_eq!(q as f64, want, "k = {k}");
    }
}

#[test]
fn tanh_q_error_bound() {
    // Every 7th Q20 argument over [-10, 10] (3e6 points; 7 is coprime to the table step).
    let f = 20;
    let mut worst = 0.0f64;
    let mut prev = i16::MIN;
    let mut acc = -10i32 << f;
    while acc <= 10 << f {
        let q = tanh_q(acc, f);
        let x = acc as f64 / (1u64 << f) as f64;
        worst = worst.max((q as f64 / 32768.0 - libm::tanh(x)).abs());
        assert_eq!(tanh_q(-acc, f), -q);
        assert!(q >= prev, "not monotone at {x}");
        prev = q;
        acc += 7;
    }
    std::println!("tanh_q worst |error| {worst:.3e}");
    assert!(worst <= TANH_Q_MAX_ABS_ERROR as f64, "worst {worst:e}");
    // Far arguments and every accumulator scale saturate or stay exact at zero.
    assert_eq!(tanh_q(i32::MAX, 0), 32767);
    assert_eq!(tanh_q(i32::MIN, 0), -32767);
    assert_eq!(tanh_q(0, 48), 0);
    assert_eq!(tanh_q(1 << 16, 16), TANH_TABLE[64]);
}

/// `tanh_q` as it was written before its scaling was split out ([`TanhArg`]): the two
/// `get`s, `checked_shr`, the branch on the sign.
fn tanh_q_before(acc: i32, acc_frac: u32) -> i16 {
    let a = acc.unsigned_abs();
    let lim = (TANH_N as u32) << TANH_SHIFT;
    let t = if acc_frac >= TANH_ARG_FRAC {
        a.checked_shr(acc_frac - TANH_ARG_FRAC).unwrap_or(0).min(lim)
    } else {
        let k = TANH_ARG_FRAC - acc_frac;
        a.min(lim >> k) << k
    };
    let idx = (t >> TANH_SHIFT) as usize;
    let frac = (t & ((1 << TANH_SHIFT) - 1)) as i32;
    let y = match (TANH_TABLE.get(idx), TANH_TABLE.get(idx + 1)) {
        (Some(&y0), Some(&y1)) => {
            y0 as i32 + (((y1 as i32 - y0 as i32) * frac + (1 << (TANH_SHIFT - 1))) >> TANH_SHIFT)
        }
        _ => TANH_TABLE.last().map_or(0, |&y| y as i32),
    };
    (if acc < 0 { -y } else { y }) as i16
}

/// `tanh_q` (`TanhArg`: the scaling once, one read of the entry pair, the sign as a mask)
/// gives the former bits at every accumulator scale up to 64, at the ends of the i32 range
/// and over every magnitude.
#[test]
fn tanh_q_equals_its_former_code() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(12);
    let edges = [i32::MIN, i32::MIN + 1, -1, 0, 1, i32::MAX, 1 << 19, -(1 << 19), 65_535, -65_536];
    for acc_frac in 0..=64 {
        for &a in &edges {
            assert_eq!(tanh_q(a, acc_frac), tanh_q_before(a, acc_frac), "acc {a} frac {acc_frac}");
        }
        for _ in 0..20_000 {
            let a = (rng.next_u32() as i32) >> (rng.next_u32() % 32);
            assert_eq!(tanh_q(a, acc_frac), tanh_q_before(a, acc_frac), "acc {a} frac {acc_frac}");
        }
    }
    // Every table argument (at acc_frac 16 the accumulator is the argument), both signs.
    for a in 0..=(TANH_N as i32) << TANH_SHIFT {
        assert_eq!(tanh_q(a, 16), tanh_q_before(a, 16));
        assert_eq!(tanh_q(-a, 16), tanh_q_before(-a, 16));
    }
}

/// The AVX2 tanh gives the scalar one's bits at every accumulator scale the format allows
/// (both shift directions), at the ends of the i32 range and in between.
#[cfg(target_arch = "x86_64")]
#[test]
fn avx2_tanh_equals_scalar_tanh() {
    if !avx2::available() {
        return;
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(12);
    let edges = [i32::MIN, i32::MIN + 1, -1, 0, 1, i32::MAX, 1 << 19, -(1 << 19), 65_535, -65_536];
    for acc_frac in 0..=2 * MAX_FRAC as u32 {
        for round in 0..400 {
            let acc: [i32; 8] = core::array::from_fn(|l| match (round, l) {
                (0, l) => edges[l],
                (1, l) => edges[l + 2],
                // Values spread over every magnitude.
                _ => (rng.next_u32() as i32) >> (rng.next_u32() % 32),
            });
            // SAFETY: available() said AVX2 is usable.
            let got = unsafe { avx2::tanh_lanes(&acc, acc_frac) };
            for (a, g) in acc.iter().zip(got) {
                assert_eq!(g, tanh_q(*a, acc_frac) as i32, "acc {a} frac {acc_frac}");
            }
        }
    }
}

/// The vectorised tanh gives the scalar one's bits at every accumulator scale the format
/// allows (both shift directions), at the ends of the i32 range and in between.
#[cfg(target_arch = "x86_64")]
#[test]
fn vector_tanh_equals_scalar_tanh() {
    if !x86::vnni() {
        return;
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
    let edges = [i32::MIN, i32::MIN + 1, -1, 0, 1, i32::MAX, 1 << 19, -(1 << 19), 65_535, -65_536];
    for acc_frac in 0..=2 * MAX_FRAC as u32 {
        for round in 0..200 {
            let acc: [i32; 16] = core::array::from_fn(|l| match (round, l) {
                (0, l) if l < edges.len() => edges[l],
                // Values spread over every magnitude.
                _ => (rng.next_u32() as i32) >> (rng.next_u32() % 32),
            });
            // SAFETY: vnni() said AVX-512F is usable.
            let got = unsafe { x86::tanh_lanes(&acc, acc_frac) };
            for (a, g) in acc.iter().zip(got) {
                assert_eq!(g, tanh_q(*a, acc_frac) as i32, "acc {a} frac {acc_frac}");
            }
        }
    }
}

/// The NEON tanh (aarch64) gives the scalar one's bits at every accumulator scale the format
/// allows (both shift directions, and beyond: a shift of 32 or more), at the ends of the i32
/// range and in between.
#[cfg(target_arch = "aarch64")]
#[test]
fn neon_tanh_equals_scalar_tanh() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(13);
    let edges = [i32::MIN, i32::MIN + 1, -1, 0, 1, i32::MAX, 1 << 19, -(1 << 19), 65_535, -65_536];
    for acc_frac in 0..=64 {
        for round in 0..400usize {
            let acc: [i32; 4] = core::array::from_fn(|l| match (round, l) {
                (0..3, l) => edges[(4 * round + l) % edges.len()],
                // Values spread over every magnitude.
                _ => (rng.next_u32() as i32) >> (rng.next_u32() % 32),
            });
            let got = neon::tanh_lanes(&acc, acc_frac);
            for (a, g) in acc.iter().zip(got) {
                assert_eq!(g, tanh_q(*a, acc_frac) as i32, "acc {a} frac {acc_frac}");
            }
        }
    }
}

/// The NEON kernel at every input tail (I mod 8 = 0..7) and row tail (4, 2, 1), every
/// activation and scale direction, with full-range weights, inputs and biases whose sums
/// wrap: the portable tile's bits (addition modulo 2³² in any order).
#[cfg(target_arch = "aarch64")]
#[test]
fn neon_kernel_equals_the_portable_tile_at_every_tail() {
    fn check<const I: usize, const O: usize>(seed: u64) {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        for (in_frac, w_frac, out_frac) in
            [(10u8, 12u8, 9u8), (4, 6, 0), (12, 12, 20), (0, 0, 0), (24, 24, 18)]
        {
            let mut d = QDense::<I, O> { in_frac, w_frac, out_frac, ..QDense::ZERO };
            fill_i16(&mut rng, d.weight.as_flattened_mut(), 32767);
            d.bias.iter_mut().for_each(|b| *b = rng.next_u32() as i32);
            let mut x = [[0i16; LANES]; I];
            fill_i16(&mut rng, x.as_flattened_mut(), 32767);
            x[0][0] = i16::MIN;
            for act in [Activation::Identity, Activation::Relu, Activation::Tanh] {
                let rq = Requant::of(&d, act);
                let mut want = [[0i16; LANES]; O];
                d.layer_portable(&x, &mut want, rq);
                let mut got = [[i16::MIN; LANES]; O];
                neon::layer(&d, &x, &mut got, rq);
                assert_eq!(got, want, "{I}x{O} {act:?} fracs {in_frac} {w_frac} {out_frac}");
                let mut got = [[i16::MIN; LANES]; O];
                d.forward_block(&x, &mut got, act);
                assert_eq!(got, want, "{I}x{O} {act:?} fracs {in_frac} {w_frac} {out_frac}");
            }
        }
    }
    check::<1, 1>(1);
    check::<2, 2>(2);
    check::<3, 3>(3);
    check::<4, 4>(4);
    check::<5, 5>(5);
    check::<6, 6>(6);
    check::<7, 7>(7);
    check::<8, 8>(8);
    check::<9, 9>(9);
    check::<13, 32>(10);
    check::<15, 2>(11);
    check::<64, 64>(12);
    check::<32, 37>(13);
    assert_eq!(kernel(), "neon");
}

/// Equal to the integer reference bit for bit: quantized random networks of the trained
/// sizes and of sizes that exercise every tile tail and odd input counts, every kernel,
/// single and block.
#[test]
fn every_kernel_equals_the_integer_reference() {
    fn check<const I: usize, const H1: usize, const H2: usize, const O: usize>(
        seed: u64,
        hidden: Activation,
        output: Activation,
    ) {
        let m = random_mlp::<I, H1, H2, O>(seed, hidden, output);
        let xs = inputs::<I>(seed + 100, 4 * LANES);
        let q = quantize(&m, &xs).unwrap();
        let qx: Vec<[i16; I]> = xs.iter().map(|x| q.quantize_input(x).unwrap()).collect();
        for chunk in qx.chunks(LANES) {
            let xb = to_qblock(chunk);
            let mut yb = [[0i16; LANES]; O];
            q.forward_block_q(&xb, &mut yb);
            let mut h1 = [[0i16; LANES]; H1];
            q.l1.layer_portable(&xb, &mut h1, Requant::of(&q.l1, hidden));
            for (l, x) in chunk.iter().enumerate() {
                let want = reference(&q, x);
                assert_eq!(q.forward_q(x), want);
                assert!((0..O).all(|o| yb[o][l] == want[o]));
            }
            // Each layer through every kernel (a layer's input: the reference's h1).
            for k in all_block_kernels(&q.l2, &h1, hidden) {
                let mut want = [[0i16; LANES]; H2];
                q.l2.layer_portable(&h1, &mut want, Requant::of(&q.l2, hidden));
                assert_eq!(k, want);
            }
        }
    }
    use Activation::{Identity, Relu, Tanh};
    check::<8, 64, 64, 4>(1, Relu, Identity);
    check::<13, 32, 32, 2>(2, Tanh, Tanh);
    check::<7, 13, 9, 3>(3, Relu, Relu);
    check::<5, 27, 15, 1>(4, Tanh, Identity);
    check::<10, 37, 33, 4>(5, Identity, Tanh);
    // Wider than the AVX2 kernel's narrow bound (its 6-row tiles and their tails).
    check::<9, 150, 131, 4>(6, Relu, Identity);
}

/// Full-range weights and inputs (the proof refuses such rows): the kernels
/// still agree with each other bit for bit, because int32 addition wraps the same way in
/// any order; where no sum leaves the i32 range they also equal the reference.
#[test]
fn kernels_agree_even_where_sums_wrap() {
    fn check<const I: usize, const O: usize>(seed: u64) {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let mut d = QDense::<I, O> { in_frac: 10, w_frac: 12, out_frac: 9, ..QDense::ZERO };
        fill_i16(&mut rng, d.weight.as_flattened_mut(), 32767);
        d.bias.iter_mut().for_each(|b| *b = rng.next_u32() as i32);
        let mut x = [[0i16; LANES]; I];
        fill_i16(&mut rng, x.as_flattened_mut(), 32767);
        for act in [Activation::Identity, Activation::Relu, Activation::Tanh] {
            let d = QDense { out_frac: if act == Activation::Tanh { 15 } else { 9 }, ..d.clone() };
            let ks = all_block_kernels(&d, &x, act);
            assert!(ks.iter().all(|k| *k == ks[0]));
            for l in 0..LANES {
                let xl: [i16; I] = core::array::from_fn(|i| x[i][l]);
                let mut y = [0i16; O];
                d.forward(&xl, &mut y, act);
                assert!((0..O).all(|o| y[o] == ks[0][o][l]));
            }
        }
    }
    check::<64, 64>(1);
    check::<13, 5>(2);
    check::<3, 17>(3);
    check::<131, 23>(4);
}

/// The loader's proof: an accumulator that can exceed 2³¹ − 1 is refused, one that reaches
/// it exactly is accepted, and the refused network really does overflow.
#[test]
fn the_loader_refuses_a_network_that_can_overflow() {
    // Layer 0 reads any i16 (32 768 at most): two weights of 32 767 and the largest bias the
    // bound allows.
    let edge = i32::MAX - 2 * 32767 * 32768;
    let l1 =
        |b: i32| QDense::<2, 1> { weight: [[32767, 32767]], bias: [b], in_frac: 8, w_frac: 8, out_frac: 16 };
    let l2 = QDense::<1, 1> { in_frac: 16, w_frac: 0, out_frac: 16, ..QDense::ZERO };
    let l3 = QDense::<1, 1> { in_frac: 16, w_frac: 0, out_frac: 16, ..QDense::ZERO };
    let ok = QMlp::from_parts(l1(edge), l2.clone(), l3.clone(), Activation::Identity, Activation::Identity);
    assert!(ok.is_ok());
    let bad =
        QMlp::from_parts(l1(edge + 1), l2.clone(), l3.clone(), Activation::Identity, Activation::Identity);
    assert_eq!(bad, Err(QuantError::Overflow { layer: 0, output: 0, bound: 1 << 31 }));
    // The rounding term counts: a shift of 1 adds 1 to the bound.
    let shifted = QDense { out_frac: 15, ..l1(edge) };
    let l2s = QDense { in_frac: 15, ..l2.clone() };
    assert!(matches!(
        QMlp::from_parts(shifted, l2s, l3.clone(), Activation::Identity, Activation::Identity),
        Err(QuantError::Overflow { layer: 0, .. })
    ));

    // A crafted hidden layer: 64 inputs of ReLU outputs up to 32 767, weights of 2 000.
    let mut big = QDense::<64, 4> { in_frac: 12, w_frac: 12, out_frac: 12, ..QDense::ZERO };
    big.weight[2] = [2000; 64];
    let first = QDense::<8, 64> { in_frac: 12, w_frac: 12, out_frac: 12, ..QDense::ZERO };
    let mid = QDense::<64, 64> { in_frac: 12, w_frac: 12, out_frac: 12, ..QDense::ZERO };
    let r = QMlp::from_parts(first.clone(), mid.clone(), big.clone(), Activation::Relu, Activation::Identity);
    assert_eq!(r, Err(QuantError::Overflow { layer: 2, output: 2, bound: 64 * 2000 * 32767 + (1 << 11) }));
    // ... and its sum does wrap: all inputs at the ReLU maximum.
    let x = [[32767i16; LANES]; 64];
    let mut y = [[0i16; LANES]; 4];
    big.forward_block(&x, &mut y, Activation::Identity);
    let exact = reference_layer(&pad(&big), &big.bias, &[32767; 64], (12, 12, 12), Activation::Identity);
    assert_eq!(exact, None, "the exact sum leaves the i32 range");
    let wrapped = (64i64 * 2000 * 32767) as i32; // what the kernels computed
    assert!(wrapped < 0, "a positive sum wrapped to a negative one");
    assert_eq!(y[2][0], sat16(wrapped.wrapping_add(1 << 11) >> 12));
    // The same weights at 1/4 the size pass.
    big.weight[2] = [500; 64];
    assert!(QMlp::from_parts(first, mid, big, Activation::Relu, Activation::Identity).is_ok());
}

/// The ReLU bound is the sign-split one, and it is sharp: a row of mixed signs that the
/// |w| bound would refuse is accepted, and the inputs that reach each end of its range (ReLU
/// outputs at 0 or at 32 767 by the weight's sign) give the exact sum on every kernel.
#[test]
fn the_relu_bound_is_sharp_and_sound() {
    // 32 weights of +1 000 and 32 of -1 000: Σ|w|·32 767 = 2.1e9 > 2³¹ − 1, but each side
    // alone is 1.05e9.
    let mut l3 = QDense::<64, 4> { in_frac: 12, w_frac: 12, out_frac: 12, ..QDense::ZERO };
    for (i, w) in l3.weight[1].iter_mut().enumerate() {
        *w = if i % 2 == 0 { 1000 } else { -1000 };
    }
    l3.bias[1] = -1_000_000_000;
    let first = QDense::<8, 64> { in_frac: 12, w_frac: 12, out_frac: 12, ..QDense::ZERO };
    let mid = QDense::<64, 64> { in_frac: 12, w_frac: 12, out_frac: 12, ..QDense::ZERO };
    let relu = Activation::Relu;
    assert!(QMlp::from_parts(first.clone(), mid.clone(), l3.clone(), relu, Activation::Identity).is_ok());
    // The same row after a tanh (signed inputs) is refused.
    let midt = QDense { in_frac: 15, out_frac: 15, ..mid.clone() };
    let l3t = QDense { in_frac: 15, w_frac: 9, ..l3.clone() };
    assert!(matches!(
        QMlp::from_parts(QDense { out_frac: 15, ..first }, midt, l3t, Activation::Tanh, Activation::Identity),
        Err(QuantError::Overflow { layer: 2, output: 1, .. })
    ));
    // Both ends: inputs at 32 767 where the weight is positive (or negative), 0 elsewhere.
    for sign in [1i16, -1] {
        let xr: [i16; 64] = core::array::from_fn(|i| if l3.weight[1][i] * sign > 0 { 32767 } else { 0 });
        let want = reference_layer(&pad(&l3), &l3.bias, &xr, (12, 12, 12), Activation::Identity)
            .expect("the exact sum stays in the i32 range");
        let xb: QBlock<64> = core::array::from_fn(|i| [xr[i]; LANES]);
        for k in all_block_kernels(&l3, &xb, Activation::Identity) {
            assert!(k[1].iter().all(|&v| v == want[1]));
        }
    }
}

#[test]
fn the_loader_refuses_inconsistent_scales() {
    let a = QDense::<2, 2> { in_frac: 8, w_frac: 8, out_frac: 10, ..QDense::ZERO };
    let b = QDense::<2, 2> { in_frac: 10, w_frac: 8, out_frac: 10, ..QDense::ZERO };
    let id = Activation::Identity;
    assert!(QMlp::from_parts(a.clone(), b.clone(), b.clone(), id, id).is_ok());
    // The chain: layer 1 must read layer 0's scale.
    let b9 = QDense { in_frac: 9, ..b.clone() };
    assert_eq!(QMlp::from_parts(a.clone(), b9, b.clone(), id, id), Err(QuantError::Scale { layer: 1 }));
    // An output finer than the accumulator (a left shift).
    let fine = QDense { out_frac: 20, ..b.clone() };
    assert_eq!(QMlp::from_parts(a.clone(), b.clone(), fine, id, id), Err(QuantError::Scale { layer: 2 }));
    // A shift above 30 and a fraction count above MAX_FRAC.
    let coarse = QDense::<2, 2> { in_frac: 24, w_frac: 24, out_frac: 10, ..QDense::ZERO };
    let next = QDense { in_frac: 10, ..b.clone() };
    assert_eq!(
        QMlp::from_parts(coarse, next.clone(), b.clone(), id, id),
        Err(QuantError::Scale { layer: 0 })
    );
    let wide = QDense::<2, 2> { in_frac: 25, w_frac: 0, out_frac: 10, ..QDense::ZERO };
    assert_eq!(QMlp::from_parts(wide, next, b.clone(), id, id), Err(QuantError::Scale { layer: 0 }));
    // tanh must give Q15.
    let t = Activation::Tanh;
    assert_eq!(QMlp::from_parts(a.clone(), b.clone(), b.clone(), id, t), Err(QuantError::Scale { layer: 2 }));
    let q15 = QDense { out_frac: 15, ..b };
    assert!(QMlp::from_parts(a, QDense { in_frac: 10, ..QDense::ZERO }, q15, id, t).is_err());
}

#[test]
fn quantize_refuses_what_it_cannot_represent() {
    let m = random_mlp::<8, 16, 16, 4>(7, Activation::Relu, Activation::Identity);
    let xs = inputs::<8>(8, 64);
    assert!(quantize(&m, &xs).is_ok());
    let mut nan = m.clone();
    nan.l2.weight[3][4] = f32::NAN;
    assert_eq!(quantize(&nan, &xs), Err(QuantError::NonFinite));
    let mut xs_inf = xs.clone();
    xs_inf[5][2] = f32::INFINITY;
    assert_eq!(quantize(&m, &xs_inf), Err(QuantError::NonFinite));
    let mut huge = m.clone();
    huge.l1.weight[0][0] = 1.0e6;
    assert_eq!(quantize(&huge, &xs), Err(QuantError::Range { layer: 0 }));
    let q = quantize(&m, &xs).unwrap();
    assert_eq!(q.forward(&[0.0, 0.0, f32::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]), Err(QuantError::NonFinite));
}

/// The quantization error of trained-size networks with realistic weights, on held-out
/// inputs: max and RMS |int16 − f32| against the f32 outputs' RMS.
fn error<const I: usize, const H1: usize, const H2: usize, const O: usize>(
    m: &Mlp<I, H1, H2, O>,
    q: &QMlp<I, H1, H2, O>,
    xs: &[[f32; I]],
) -> (f32, f32, f32) {
    let (mut max, mut se, mut ss) = (0.0f32, 0.0f64, 0.0f64);
    for x in xs {
        let (f, i) = (m.forward(x), q.forward(x).unwrap());
        for (f, i) in f.iter().zip(&i) {
            max = max.max((f - i).abs());
            se += ((f - i) as f64).powi(2);
            ss += (*f as f64).powi(2);
        }
    }
    let n = (xs.len() * O) as f64;
    (max, (se / n).sqrt() as f32, (ss / n).sqrt() as f32)
}

#[test]
fn quantization_error_is_bounded() {
    use Activation::{Identity, Relu, Tanh};
    let calib = inputs::<8>(20, 1000);
    let held_out = inputs::<8>(21, 2000);
    for seed in 0..4 {
        let m = random_mlp::<8, 64, 64, 4>(seed, Relu, Identity);
        let q = quantize(&m, &calib).unwrap();
        let (max, rms, scale) = error(&m, &q, &held_out);
        std::println!("8-64-64-4 relu seed {seed}: max {max:.2e} rms {rms:.2e} (output rms {scale:.3})");
        // Measured: rms 2.5e-4 to 5.2e-4 of the output rms, max 2.1e-3 of it (seed 1).
        assert!(rms <= 8e-4 * scale && max <= 4e-3 * scale, "{max} {rms} {scale}");
    }
    let calib = inputs::<13>(22, 1000);
    let held_out = inputs::<13>(23, 2000);
    for seed in 0..4 {
        let m = random_mlp::<13, 32, 32, 2>(seed, Tanh, Tanh);
        let q = quantize(&m, &calib).unwrap();
        let (max, rms, scale) = error(&m, &q, &held_out);
        std::println!("13-32-32-2 tanh seed {seed}: max {max:.2e} rms {rms:.2e} (output rms {scale:.3})");
        // Measured: rms 1.3e-4 to 1.5e-4, max 6.1e-4 (outputs in (-1, 1)).
        assert!(rms <= 2.5e-4 && max <= 1e-3, "{max} {rms} {scale}");
    }
}

#[test]
fn round_sat16_is_roundf() {
    let reference = |v: f32| libm::roundf(v).clamp(-32768.0, 32767.0) as i16;
    let check = |v: f32| {
        if !v.is_nan() {
            assert_eq!(round_sat16(v), reference(v), "v = {v:e} ({:#010x})", v.to_bits());
        }
    };
    // Every half-integer and integer of the range and beyond, and their neighbours.
    for k in -33_000i32..=33_000 {
        for v in [k as f32, k as f32 + 0.5] {
            check(v);
            check(f32::from_bits(v.to_bits().wrapping_add(1)));
            check(f32::from_bits(v.to_bits().wrapping_sub(1)));
        }
    }
    // A stride through all bit patterns (both signs, every exponent), and the specials.
    for bits in (0..=u32::MAX).step_by(977) {
        check(f32::from_bits(bits));
    }
    for v in [0.0, -0.0, f32::MIN_POSITIVE, -f32::MIN_POSITIVE, 1e-45, f32::MAX, f32::MIN] {
        check(v);
    }
    check(f32::INFINITY);
    check(f32::NEG_INFINITY);
    // NaN has a defined result, 0 on every target (its lane is refused by the callers): no
    // unchecked cast of it.
    assert_eq!(round_sat16(f32::NAN), 0);
    assert_eq!(round_sat16(-f32::NAN), 0);
}
