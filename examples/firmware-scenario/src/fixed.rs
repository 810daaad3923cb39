//! The int16 fixed-point path (`hcmpc_core::mlp::fixed`) on both targets: two networks of the
//! embedded controller's shapes with deterministic weights of a realistic scale, quantized
//! from f32 on the target itself, then evaluated one input at a time and in blocks. The
//! firmware (`examples/firmware`, bin `fixed`) and the host (`tests/tests/fixed_point.rs`)
//! must both reproduce [`EXPECTED`]: integer arithmetic gives the same bits everywhere, and
//! the quantizer's f32 forward follows the core's contract.

use hcmpc_core::mlp::fixed::{QBlock, QDense, QMlp, quantize};
use hcmpc_core::mlp::{Activation, LANES, Mlp};

/// Calibration (and test) inputs per network.
pub const INPUTS: usize = 64;

/// A 64-bit LCG (Knuth's MMIX constants): the same stream on every target.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        ((self.0 >> 40) as f32 / 16_777_216.0) * 2.0 - 1.0
    }
}

/// FNV-1a over i16s.
struct Fnv(u64);
impl Fnv {
    const NEW: Self = Self(0xcbf2_9ce4_8422_2325);
    fn i16(&mut self, v: i16) {
        for b in v.to_le_bytes() {
            self.0 = (self.0 ^ b as u64).wrapping_mul(0x100_0000_01b3);
        }
    }
}

/// What one network gives: hashes of the quantized weights, of the single-input outputs and
/// of the block outputs (the same values: one hash), and the time of each pass over the
/// inputs as the caller's clock counts it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Report {
    /// Hash of every quantized weight.
    pub weights: u64,
    /// Hash of the outputs of `forward_q`, input by input.
    pub single: u64,
    /// Hash of the outputs of `forward_block_q`, input by input.
    pub block: u64,
    /// Clock of the single-input passes.
    pub t_single: u32,
    /// Clock of the block passes.
    pub t_block: u32,
}

/// The figures both targets must give: (weights, single = block) of the ReLU network, of
/// the tanh one, then of the 64-64-64-64 ReLU network (three 64x64 layers: the block
/// kernel's figure for a 64x64 layer, as the f32 one).
pub const EXPECTED: [(u64, u64); 3] = [
    (0x4533_5705_54c3_c82f, 0xbfc9_37ed_2a0c_27be),
    (0xb723_49e5_bff4_74e5, 0xbfac_9dfc_0380_5938),
    (0x137b_932d_b470_a9d2, 0x6862_714e_4739_df45),
];

/// Weights uniform with the standard deviation `gain / sqrt(fan_in)` (`scale` per layer is
/// `gain · sqrt(3 / fan_in)`), biases ±0.1, inputs sums of three uniforms; quantized on
/// `inputs`, then evaluated on them.
#[allow(clippy::too_many_arguments)]
pub fn run<const I: usize, const H1: usize, const H2: usize, const O: usize>(
    m: &mut Mlp<I, H1, H2, O>,
    q: &mut QMlp<I, H1, H2, O>,
    inputs: &mut [[f32; I]; INPUTS],
    seed: u64,
    scale: [f32; 3],
    act: (Activation, Activation),
    mut clock: impl FnMut(&mut dyn FnMut()) -> u32,
) -> Report {
    let mut r = Lcg(seed);
    m.l1.weight.iter_mut().flatten().for_each(|w| *w = r.next() * scale[0]);
    m.l2.weight.iter_mut().flatten().for_each(|w| *w = r.next() * scale[1]);
    m.l3.weight.iter_mut().flatten().for_each(|w| *w = r.next() * scale[2]);
    m.l1.bias
        .iter_mut()
        .chain(m.l2.bias.iter_mut())
        .chain(m.l3.bias.iter_mut())
        .for_each(|b| *b = r.next() * 0.1);
    (m.hidden, m.output) = act;
    for x in inputs.iter_mut().flatten() {
        *x = r.next() + r.next() + r.next();
    }
    *q = quantize(m, inputs).unwrap_or(QMlp::ZERO);
    let mut hw = Fnv::NEW;
    let (l1, l2, l3) = (q.l1(), q.l2(), q.l3());
    l1.weight
        .iter()
        .flatten()
        .chain(l2.weight.iter().flatten())
        .chain(l3.weight.iter().flatten())
        .for_each(|&w| hw.i16(w));
    let (mut hs, mut t_single) = (Fnv::NEW, 0);
    for x in inputs.iter() {
        let xq = q.quantize_input(x).unwrap_or([0; I]);
        let mut y = [0i16; O];
        t_single += clock(&mut || y = q.forward_q(core::hint::black_box(&xq)));
        y.iter().for_each(|&v| hs.i16(v));
    }
    let (mut hb, mut t_block) = (Fnv::NEW, 0);
    for c in inputs.chunks_exact(LANES) {
        let mut xb: QBlock<I> = [[0; LANES]; I];
        for (l, x) in c.iter().enumerate() {
            let xq = q.quantize_input(x).unwrap_or([0; I]);
            for (row, v) in xb.iter_mut().zip(xq) {
                if let Some(slot) = row.get_mut(l) {
                    *slot = v;
                }
            }
        }
        let mut yb: QBlock<O> = [[0; LANES]; O];
        t_block += clock(&mut || q.forward_block_q(core::hint::black_box(&xb), &mut yb));
        for l in 0..LANES {
            yb.iter().for_each(|row| hb.i16(row.get(l).copied().unwrap_or(0)));
        }
    }
    Report { weights: hw.0, single: hs.0, block: hb.0, t_single, t_block }
}

/// `gain · sqrt(3 / fan_in)` for 8-64-64-4 ReLU (gain √2) and 13-32-32-2 tanh (gain 1).
pub const RELU_SCALE: [f32; 3] = [0.866_025_4, 0.306_186_2, 0.306_186_2];
/// `gain · sqrt(3 / fan_in)` for 64-64-64-64 ReLU (gain √2).
pub const WIDE_SCALE: [f32; 3] = [0.306_186_2; 3];
/// See [`RELU_SCALE`].
pub const TANH_SCALE: [f32; 3] = [0.480_384_5, 0.306_186_2, 0.306_186_2];

/// Fraction bits `(in, w, out)` of each layer of the edge-case networks: requantization
/// shifts 12, 0, 30 and 16, 1, 7 (the extremes of `0..=MAX_SHIFT` and both sides of 16).
const EDGE_FRACS: [[(u8, u8, u8); 3]; 2] =
    [[(12, 12, 12), (12, 6, 18), (18, 12, 0)], [(10, 10, 4), (4, 20, 23), (23, 0, 16)]];

/// A layer of random weights as large as the overflow proof admits for full-range inputs
/// (`I · |w| · 2¹⁵ ≤ 2³⁰`), biases up to ±2²⁰: most outputs saturate one way or the other.
fn edge_layer<const I: usize, const O: usize>(
    r: &mut Lcg,
    (in_frac, w_frac, out_frac): (u8, u8, u8),
) -> QDense<I, O> {
    let w = (32_767 / I) as f32;
    let mut d = QDense::<I, O> { in_frac, w_frac, out_frac, ..QDense::ZERO };
    d.weight.iter_mut().flatten().for_each(|x| *x = (r.next() * w) as i16);
    d.bias.iter_mut().for_each(|b| *b = (r.next() * 1_048_576.0) as i32);
    d
}

/// One edge-case network: the block kernel against the single-input one on full-range
/// random inputs, for both scale sets; the number of outputs compared, `None` on a mismatch
/// or a network the loader refused.
fn edge<const I: usize, const H1: usize, const H2: usize, const O: usize>(
    seed: u64,
    (hidden, output): (Activation, Activation),
) -> Option<usize> {
    let mut r = Lcg(seed);
    let mut n = 0;
    for fr in EDGE_FRACS {
        let (fr, fo) = (fr, if output == Activation::Tanh { 15 } else { fr[2].2 });
        let fh = |f: (u8, u8, u8)| if hidden == Activation::Tanh { (f.0, f.1, 15) } else { f };
        let (f1, f2) = (fh(fr[0]), fh(fr[1]));
        let f2 = (f1.2, f2.1, f2.2);
        // (tanh hidden: Q15 in, so at least 15 fraction bits for the accumulator's 16 out)
        let f3 = (f2.2, fr[2].1.max(fo.saturating_sub(f2.2)), fo);
        let l1 = edge_layer::<I, H1>(&mut r, f1);
        let l2 = edge_layer::<H1, H2>(&mut r, f2);
        let l3 = edge_layer::<H2, O>(&mut r, f3);
        let q = QMlp::from_parts(l1, l2, l3, hidden, output).ok()?;
        for _ in 0..4 {
            let mut xb: QBlock<I> = [[0; LANES]; I];
            xb.iter_mut().flatten().for_each(|x| *x = (r.next() * 32_768.0) as i16);
            let mut yb: QBlock<O> = [[0; LANES]; O];
            q.forward_block_q(&xb, &mut yb);
            for l in 0..LANES {
                let x: [i16; I] =
                    core::array::from_fn(|i| xb.get(i).and_then(|r| r.get(l)).copied().unwrap_or(0));
                let y = q.forward_q(&x);
                for (o, y) in y.iter().enumerate() {
                    if yb.get(o).and_then(|r| r.get(l)) != Some(y) {
                        return None;
                    }
                    n += 1;
                }
            }
        }
    }
    Some(n)
}

/// Block kernel = single-input kernel where the block kernels have their edges: odd pair
/// counts (a tail step), the smallest shapes, an odd input count and tanh (the generic
/// kernel), identity and ReLU hidden layers, shifts 0 to 30 with saturation both ways. The
/// number of outputs compared, or `None` on the first mismatch.
pub fn edge_cases() -> Option<usize> {
    use Activation::{Identity, Relu, Tanh};
    let n = [
        edge::<6, 10, 6, 2>(11, (Relu, Identity))?,
        edge::<8, 16, 12, 4>(12, (Identity, Relu))?,
        edge::<2, 2, 2, 2>(13, (Relu, Relu))?,
        edge::<4, 6, 8, 6>(14, (Identity, Identity))?,
        edge::<5, 8, 4, 2>(15, (Relu, Identity))?,
        edge::<8, 16, 12, 4>(16, (Tanh, Identity))?,
    ];
    Some(n.iter().sum())
}
