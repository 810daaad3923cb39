//! The int16 fixed-point block kernel (`hcmpc_core::mlp::fixed`) beside the f32 one, same
//! run, same machine: one N x N ReLU layer over LANES candidates, and the two networks of the
//! embedded controller's shapes (8-64-64-4 ReLU, 13-32-32-2 tanh) with random weights of a
//! realistic scale, quantized from the f32 ones.
//!
//! `cargo run --release -p hcmpc-core --example i16_bench` (a plain build: both kernels are
//! chosen at run time)
//!
//! Prints one JSON line per case: the kernels, nanoseconds per block, multiply-accumulates
//! per second of each, and the int16 / f32 time ratio (best of 7 short runs each).

use std::hint::black_box;
use std::time::Instant;

use hcmpc_core::mlp::fixed::{self, QBlock, QDense, QMlp, quantize};
use hcmpc_core::mlp::{Activation, Block, Dense, LANES, Mlp, kernel};
use hcmpc_core::rng::{ControlRng, Rng, SeedableRng};
use hcmpc_core::zeroable::boxed;

/// Best seconds per call of `f` over 7 runs of `reps` calls.
fn best(reps: usize, mut f: impl FnMut()) -> f64 {
    (0..7)
        .map(|_| {
            let t0 = Instant::now();
            for _ in 0..reps {
                f();
            }
            t0.elapsed().as_secs_f64() / reps as f64
        })
        .fold(f64::INFINITY, f64::min)
}

fn uniform(rng: &mut ControlRng) -> f32 {
    (rng.next_u32() >> 8) as f32 / 16_777_216.0 * 2.0 - 1.0
}

fn print(case: &str, macs: usize, t32: f64, t16: f64) {
    println!(
        "{{\"case\":\"{case}\",\"lanes\":{LANES},\"f32_kernel\":\"{}\",\"i16_kernel\":\"{}\",\"f32_ns\":{:.0},\"i16_ns\":{:.0},\"f32_gmac_s\":{:.1},\"i16_gmac_s\":{:.1},\"i16_over_f32\":{:.3}}}",
        kernel(),
        fixed::kernel(),
        t32 * 1e9,
        t16 * 1e9,
        macs as f64 / t32 / 1e9,
        macs as f64 / t16 / 1e9,
        t16 / t32
    );
}

fn layer<const N: usize>() {
    let mut d = boxed::<Dense<N, N>>();
    let mut q = boxed::<QDense<N, N>>();
    for (k, (w, qw)) in d.weight.iter_mut().flatten().zip(q.weight.iter_mut().flatten()).enumerate() {
        *w = ((k * 7919) % 1000) as f32 * 1e-4 - 0.05;
        *qw = ((k * 7919) % 1000) as i16 - 500;
    }
    (q.in_frac, q.w_frac, q.out_frac) = (12, 12, 12);
    let x: Box<Block<N>> = Box::new([[0.5; LANES]; N]);
    let mut y: Box<Block<N>> = Box::new([[0.0; LANES]; N]);
    let qx: Box<QBlock<N>> = Box::new([[2048; LANES]; N]);
    let mut qy: Box<QBlock<N>> = Box::new([[0; LANES]; N]);
    let reps = (20_000_000 / (N * N * LANES)).max(3);
    let t32 = best(reps, || {
        d.forward_block(black_box(&x), &mut y, Activation::Relu);
        black_box(&mut y);
    });
    let t16 = best(reps, || {
        q.forward_block(black_box(&qx), &mut qy, Activation::Relu);
        black_box(&mut qy);
    });
    print(&format!("layer {N}x{N} relu"), N * N * LANES, t32, t16);
}

fn network<const I: usize, const H1: usize, const H2: usize, const O: usize>(
    hidden: Activation,
    output: Activation,
) {
    let mut rng = ControlRng::seed_from_u64(1);
    let mut m = boxed::<Mlp<I, H1, H2, O>>();
    let gain = if hidden == Activation::Relu { 2f32.sqrt() } else { 1.0 };
    for (ws, fan) in [
        (m.l1.weight.as_flattened_mut(), I),
        (m.l2.weight.as_flattened_mut(), H1),
        (m.l3.weight.as_flattened_mut(), H2),
    ] {
        let u = gain * (3.0 / fan as f32).sqrt();
        ws.iter_mut().for_each(|w| *w = uniform(&mut rng) * u);
    }
    (m.hidden, m.output) = (hidden, output);
    let calib: Vec<[f32; I]> = (0..1000)
        .map(|_| core::array::from_fn(|_| uniform(&mut rng) + uniform(&mut rng) + uniform(&mut rng)))
        .collect();
    let q: Box<QMlp<I, H1, H2, O>> = Box::new(quantize(&m, &calib).expect("quantizable"));
    let x: Box<Block<I>> = Box::new(core::array::from_fn(|i| core::array::from_fn(|l| calib[l][i])));
    let qx: Box<QBlock<I>> =
        Box::new(core::array::from_fn(|i| core::array::from_fn(|l| q.quantize_input(&calib[l]).unwrap()[i])));
    let mut y: Box<Block<O>> = Box::new([[0.0; LANES]; O]);
    let mut qy: Box<QBlock<O>> = Box::new([[0; LANES]; O]);
    let macs = Mlp::<I, H1, H2, O>::MACS * LANES;
    let reps = (20_000_000 / macs).max(3);
    let t32 = best(reps, || {
        m.forward_block(black_box(&x), &mut y);
        black_box(&mut y);
    });
    let t16 = best(reps, || {
        q.forward_block_q(black_box(&qx), &mut qy);
        black_box(&mut qy);
    });
    print(&format!("mlp {I}-{H1}-{H2}-{O} {hidden:?}/{output:?}"), macs, t32, t16);
}

fn main() {
    layer::<64>();
    layer::<256>();
    network::<8, 64, 64, 4>(Activation::Relu, Activation::Identity);
    network::<13, 32, 32, 2>(Activation::Tanh, Activation::Tanh);
}
