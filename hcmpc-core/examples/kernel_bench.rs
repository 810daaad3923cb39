//! Throughput of the dense block kernel alone (one N x N layer over LANES candidates).
//!
//! `RUSTFLAGS="-C target-cpu=native" cargo run --release -p hcmpc-core --example kernel_bench`

use std::hint::black_box;
use std::time::Instant;

use hcmpc_core::mlp::{Activation, Block, Dense, LANES};

use hcmpc_core::zeroable::boxed;

fn bench<const N: usize>() {
    let mut d = boxed::<Dense<N, N>>();
    for (k, w) in d.weight.iter_mut().flatten().enumerate() {
        *w = ((k * 7919) % 1000) as f32 * 1e-4 - 0.05;
    }
    let mut x: Box<Block<N>> = Box::new([[0.5; LANES]; N]);
    let mut y: Box<Block<N>> = Box::new([[0.0; LANES]; N]);
    let reps = (200_000_000 / (N * N * LANES)).max(3);
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let t0 = Instant::now();
        for _ in 0..reps {
            d.forward_block(black_box(&x), &mut y, Activation::Relu);
            black_box(&mut y);
        }
        best = best.min(t0.elapsed().as_secs_f64() / reps as f64);
        x[0][0] = y[0][0] * 1e-9;
    }
    let gflops = 2.0 * (N * N * LANES) as f64 / best / 1e9;
    println!(
        "{{\"layer\":\"{N}x{N}\",\"lanes\":{LANES},\"ns_per_block\":{:.0},\"gflops\":{gflops:.2}}}",
        best * 1e9
    );
}

/// The machine's f32 peak on one core: 12 independent vector chains, FMA and mul+add.
#[cfg(all(target_arch = "x86_64", target_feature = "avx512f"))]
#[target_feature(enable = "avx512f")]
fn peak() {
    use core::arch::x86_64::*;
    let n = 50_000_000u64;
    for fused in [true, false] {
        let t0 = Instant::now();
        let mut acc = [_mm512_set1_ps(0.0); 12];
        let (a, b) = (_mm512_set1_ps(black_box(0.999)), _mm512_set1_ps(black_box(1e-7)));
        for _ in 0..n {
            for x in acc.iter_mut() {
                *x = if fused { _mm512_fmadd_ps(a, *x, b) } else { _mm512_add_ps(_mm512_mul_ps(a, *x), b) };
            }
        }
        black_box(acc);
        let gflops = 2.0 * 16.0 * 12.0 * n as f64 / t0.elapsed().as_secs_f64() / 1e9;
        println!(
            "{{\"peak\":\"{}\",\"gflops\":{gflops:.1}}}",
            if fused { "avx512 fma" } else { "avx512 mul+add" }
        );
    }
}

fn main() {
    #[cfg(all(target_arch = "x86_64", target_feature = "avx512f"))]
    // SAFETY: avx512f is enabled for the whole build (cfg above).
    unsafe {
        peak()
    };
    bench::<64>();
    bench::<128>();
    bench::<500>();
}
