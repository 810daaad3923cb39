//! Throughput of the dense block kernel alone (one N x N layer over LANES candidates) beside
//! this core's f32 FMA peak, measured in the same run.
//!
//! `cargo run --release -p hcmpc-core --example kernel_bench` (a plain build: the kernel and the
//! peak loop are both chosen at run time)
//!
//! Prints one JSON line per peak (24 independent vector FMA chains of the widest width the
//! CPU has, and the same with separate multiply and add) and one per layer, with the layer's
//! share of the FMA peak.

use std::hint::black_box;
use std::time::Instant;

use hcmpc_core::mlp::{Activation, Block, Dense, LANES, kernel};

use hcmpc_core::zeroable::boxed;

/// Seconds per call of `f` over `reps` calls.
fn time(reps: usize, mut f: impl FnMut()) -> f64 {
    let t0 = Instant::now();
    for _ in 0..reps {
        f();
    }
    t0.elapsed().as_secs_f64() / reps as f64
}

/// One N x N layer over a block, ReLU: GFLOP/s of one short run (about 20 ms).
fn layer<const N: usize>() -> impl FnMut() -> f64 {
    let mut d = boxed::<Dense<N, N>>();
    for (k, w) in d.weight.iter_mut().flatten().enumerate() {
        *w = ((k * 7919) % 1000) as f32 * 1e-4 - 0.05;
    }
    let x: Box<Block<N>> = Box::new([[0.5; LANES]; N]);
    let mut y: Box<Block<N>> = Box::new([[0.0; LANES]; N]);
    let reps = (150_000_000 / (N * N * LANES)).max(3);
    move || {
        let t = time(reps, || {
            d.forward_block(black_box(&x), &mut y, Activation::Relu);
            black_box(&mut y);
        });
        2.0 * (N * N * LANES) as f64 / t / 1e9
    }
}

/// `n` iterations of 24 independent zmm chains (enough to cover 4 cycles of latency on 2
/// FMA ports with room), written in `asm!` so that nothing but the vector operations and one
/// loop branch runs: `fused` one `vfmadd` per step, else `vmulps` then `vaddps`. GFLOP/s.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn peak512(fused: bool, n: u64) -> f64 {
    use core::arch::x86_64::*;
    let (a, b) = (_mm512_set1_ps(black_box(0.999)), _mm512_set1_ps(black_box(1e-7)));
    let t0 = Instant::now();
    // SAFETY: register-only AVX-512F instructions (the caller checked the CPU has them) on
    // the declared registers; `n` >= 1.
    unsafe {
        if fused {
            core::arch::asm!(
                "2:",
                "vfmadd231ps zmm0, {a}, {b}",
                "vfmadd231ps zmm1, {a}, {b}",
                "vfmadd231ps zmm2, {a}, {b}",
                "vfmadd231ps zmm3, {a}, {b}",
                "vfmadd231ps zmm4, {a}, {b}",
                "vfmadd231ps zmm5, {a}, {b}",
                "vfmadd231ps zmm6, {a}, {b}",
                "vfmadd231ps zmm7, {a}, {b}",
                "vfmadd231ps zmm8, {a}, {b}",
                "vfmadd231ps zmm9, {a}, {b}",
                "vfmadd231ps zmm10, {a}, {b}",
                "vfmadd231ps zmm11, {a}, {b}",
                "vfmadd231ps zmm12, {a}, {b}",
                "vfmadd231ps zmm13, {a}, {b}",
                "vfmadd231ps zmm14, {a}, {b}",
                "vfmadd231ps zmm15, {a}, {b}",
                "vfmadd231ps zmm16, {a}, {b}",
                "vfmadd231ps zmm17, {a}, {b}",
                "vfmadd231ps zmm18, {a}, {b}",
                "vfmadd231ps zmm19, {a}, {b}",
                "vfmadd231ps zmm20, {a}, {b}",
                "vfmadd231ps zmm21, {a}, {b}",
                "vfmadd231ps zmm22, {a}, {b}",
                "vfmadd231ps zmm23, {a}, {b}",
                "dec {n}",
                "jnz 2b",
                n = inout(reg) n => _, a = in(zmm_reg) a, b = in(zmm_reg) b,
                out("zmm0") _, out("zmm1") _, out("zmm2") _, out("zmm3") _, out("zmm4") _, out("zmm5") _, out("zmm6") _, out("zmm7") _, out("zmm8") _, out("zmm9") _, out("zmm10") _, out("zmm11") _, out("zmm12") _, out("zmm13") _, out("zmm14") _, out("zmm15") _, out("zmm16") _, out("zmm17") _, out("zmm18") _, out("zmm19") _, out("zmm20") _, out("zmm21") _, out("zmm22") _, out("zmm23") _,
                options(nomem, nostack),
            );
        } else {
            core::arch::asm!(
                "2:",
                "vmulps zmm0, zmm0, {a}",
                "vaddps zmm0, zmm0, {b}",
                "vmulps zmm1, zmm1, {a}",
                "vaddps zmm1, zmm1, {b}",
                "vmulps zmm2, zmm2, {a}",
                "vaddps zmm2, zmm2, {b}",
                "vmulps zmm3, zmm3, {a}",
                "vaddps zmm3, zmm3, {b}",
                "vmulps zmm4, zmm4, {a}",
                "vaddps zmm4, zmm4, {b}",
                "vmulps zmm5, zmm5, {a}",
                "vaddps zmm5, zmm5, {b}",
                "vmulps zmm6, zmm6, {a}",
                "vaddps zmm6, zmm6, {b}",
                "vmulps zmm7, zmm7, {a}",
                "vaddps zmm7, zmm7, {b}",
                "vmulps zmm8, zmm8, {a}",
                "vaddps zmm8, zmm8, {b}",
                "vmulps zmm9, zmm9, {a}",
                "vaddps zmm9, zmm9, {b}",
                "vmulps zmm10, zmm10, {a}",
                "vaddps zmm10, zmm10, {b}",
                "vmulps zmm11, zmm11, {a}",
                "vaddps zmm11, zmm11, {b}",
                "vmulps zmm12, zmm12, {a}",
                "vaddps zmm12, zmm12, {b}",
                "vmulps zmm13, zmm13, {a}",
                "vaddps zmm13, zmm13, {b}",
                "vmulps zmm14, zmm14, {a}",
                "vaddps zmm14, zmm14, {b}",
                "vmulps zmm15, zmm15, {a}",
                "vaddps zmm15, zmm15, {b}",
                "vmulps zmm16, zmm16, {a}",
                "vaddps zmm16, zmm16, {b}",
                "vmulps zmm17, zmm17, {a}",
                "vaddps zmm17, zmm17, {b}",
                "vmulps zmm18, zmm18, {a}",
                "vaddps zmm18, zmm18, {b}",
                "vmulps zmm19, zmm19, {a}",
                "vaddps zmm19, zmm19, {b}",
                "vmulps zmm20, zmm20, {a}",
                "vaddps zmm20, zmm20, {b}",
                "vmulps zmm21, zmm21, {a}",
                "vaddps zmm21, zmm21, {b}",
                "vmulps zmm22, zmm22, {a}",
                "vaddps zmm22, zmm22, {b}",
                "vmulps zmm23, zmm23, {a}",
                "vaddps zmm23, zmm23, {b}",
                "dec {n}",
                "jnz 2b",
                n = inout(reg) n => _, a = in(zmm_reg) a, b = in(zmm_reg) b,
                out("zmm0") _, out("zmm1") _, out("zmm2") _, out("zmm3") _, out("zmm4") _, out("zmm5") _, out("zmm6") _, out("zmm7") _, out("zmm8") _, out("zmm9") _, out("zmm10") _, out("zmm11") _, out("zmm12") _, out("zmm13") _, out("zmm14") _, out("zmm15") _, out("zmm16") _, out("zmm17") _, out("zmm18") _, out("zmm19") _, out("zmm20") _, out("zmm21") _, out("zmm22") _, out("zmm23") _,
                options(nomem, nostack),
            );
        }
    }
    2.0 * 16.0 * 24.0 * n as f64 / t0.elapsed().as_secs_f64() / 1e9
}

/// [`peak512`] on ymm: 12 chains (the 16 ymm registers less the operands).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn peak256(fused: bool, n: u64) -> f64 {
    use core::arch::x86_64::*;
    let (a, b) = (_mm256_set1_ps(black_box(0.999)), _mm256_set1_ps(black_box(1e-7)));
    let t0 = Instant::now();
    // SAFETY: register-only AVX2/FMA instructions (the caller checked the CPU has them) on
    // the declared registers; `n` >= 1.
    unsafe {
        if fused {
            core::arch::asm!(
                "2:",
                "vfmadd231ps ymm0, {a}, {b}",
                "vfmadd231ps ymm1, {a}, {b}",
                "vfmadd231ps ymm2, {a}, {b}",
                "vfmadd231ps ymm3, {a}, {b}",
                "vfmadd231ps ymm4, {a}, {b}",
                "vfmadd231ps ymm5, {a}, {b}",
                "vfmadd231ps ymm6, {a}, {b}",
                "vfmadd231ps ymm7, {a}, {b}",
                "vfmadd231ps ymm8, {a}, {b}",
                "vfmadd231ps ymm9, {a}, {b}",
                "vfmadd231ps ymm10, {a}, {b}",
                "vfmadd231ps ymm11, {a}, {b}",
                "dec {n}",
                "jnz 2b",
                n = inout(reg) n => _, a = in(ymm_reg) a, b = in(ymm_reg) b,
                out("ymm0") _, out("ymm1") _, out("ymm2") _, out("ymm3") _, out("ymm4") _, out("ymm5") _, out("ymm6") _, out("ymm7") _, out("ymm8") _, out("ymm9") _, out("ymm10") _, out("ymm11") _,
                options(nomem, nostack),
            );
        } else {
            core::arch::asm!(
                "2:",
                "vmulps ymm0, ymm0, {a}",
                "vaddps ymm0, ymm0, {b}",
                "vmulps ymm1, ymm1, {a}",
                "vaddps ymm1, ymm1, {b}",
                "vmulps ymm2, ymm2, {a}",
                "vaddps ymm2, ymm2, {b}",
                "vmulps ymm3, ymm3, {a}",
                "vaddps ymm3, ymm3, {b}",
                "vmulps ymm4, ymm4, {a}",
                "vaddps ymm4, ymm4, {b}",
                "vmulps ymm5, ymm5, {a}",
                "vaddps ymm5, ymm5, {b}",
                "vmulps ymm6, ymm6, {a}",
                "vaddps ymm6, ymm6, {b}",
                "vmulps ymm7, ymm7, {a}",
                "vaddps ymm7, ymm7, {b}",
                "vmulps ymm8, ymm8, {a}",
                "vaddps ymm8, ymm8, {b}",
                "vmulps ymm9, ymm9, {a}",
                "vaddps ymm9, ymm9, {b}",
                "vmulps ymm10, ymm10, {a}",
                "vaddps ymm10, ymm10, {b}",
                "vmulps ymm11, ymm11, {a}",
                "vaddps ymm11, ymm11, {b}",
                "dec {n}",
                "jnz 2b",
                n = inout(reg) n => _, a = in(ymm_reg) a, b = in(ymm_reg) b,
                out("ymm0") _, out("ymm1") _, out("ymm2") _, out("ymm3") _, out("ymm4") _, out("ymm5") _, out("ymm6") _, out("ymm7") _, out("ymm8") _, out("ymm9") _, out("ymm10") _, out("ymm11") _,
                options(nomem, nostack),
            );
        }
    }
    2.0 * 8.0 * 12.0 * n as f64 / t0.elapsed().as_secs_f64() / 1e9
}

/// A peak loop: `(fused, iterations)` to GFLOP/s.
type PeakLoop = fn(bool, u64) -> f64;
/// A layer's short run, GFLOP/s.
type LayerRun = Box<dyn FnMut() -> f64>;

/// The widest peak loop this CPU runs, by name.
fn peak_loop() -> Option<(&'static str, PeakLoop)> {
    #[cfg(target_arch = "x86_64")]
    {
        if is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F.
            return Some(("avx512", |f, n| unsafe { peak512(f, n) }));
        }
        if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
            // SAFETY: the CPU has AVX2 and FMA.
            return Some(("avx2", |f, n| unsafe { peak256(f, n) }));
        }
    }
    None
}

/// Rounds of short runs, the peak loops and the layers interleaved, best of each: the
/// machine is shared (other jobs take the cores and the clock moves), and the best
/// reading of each is the one least disturbed.
const ROUNDS: usize = 15;

fn main() {
    let peak = peak_loop();
    let mut layers: [(&str, LayerRun); 3] = [
        ("64x64", Box::new(layer::<64>())),
        ("128x128", Box::new(layer::<128>())),
        ("500x500", Box::new(layer::<500>())),
    ];
    let (mut fma, mut muladd, mut best) = (0.0f64, 0.0f64, [0.0f64; 3]);
    for _ in 0..ROUNDS {
        if let Some((_, run)) = peak {
            fma = fma.max(run(true, 2_000_000));
            muladd = muladd.max(run(false, 1_000_000));
        }
        for ((_, l), b) in layers.iter_mut().zip(&mut best) {
            *b = b.max(l());
        }
    }
    if let Some((name, _)) = peak {
        println!("{{\"peak\":\"{name} fma\",\"gflops\":{fma:.1}}}");
        println!("{{\"peak\":\"{name} mul+add\",\"gflops\":{muladd:.1}}}");
    }
    for ((name, _), g) in layers.iter().zip(best) {
        println!(
            "{{\"layer\":\"{name}\",\"lanes\":{LANES},\"kernel\":\"{}\",\"gflops\":{g:.1},\"of_fma_peak\":{:.3}}}",
            kernel(),
            if peak.is_some() { g / fma } else { f64::NAN }
        );
    }
}
