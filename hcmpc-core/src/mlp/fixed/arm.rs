//! The Cortex-M7 (Armv7E-M, DSP extension) kernel: `smlad` does two int16
//! multiply-accumulates per instruction, `acc + lo(a)·lo(b) + hi(a)·hi(b)` modulo 2³² (it
//! sets the Q flag on overflow and keeps the low 32 bits: the format's wrapping add).
//! `core::arch::arm`'s `__smlad` is unstable, so it is one instruction in `asm!`.

use super::{LANES, QBlock, QDense, Requant};
use core::arch::asm;

/// `acc + lo(a)·lo(b) + hi(a)·hi(b)`, wrapping: one `smlad`.
#[inline(always)]
fn smlad(a: u32, b: u32, acc: i32) -> i32 {
    let d: i32;
    // SAFETY: one register-only instruction of the DSP extension, which this module's cfg
    // guarantees. It may set the sticky Q flag, which nothing here reads.
    unsafe {
        asm!("smlad {d}, {a}, {b}, {c}", d = lateout(reg) d, a = in(reg) a, b = in(reg) b, c = in(reg) acc,
             options(pure, nomem, nostack));
    }
    d
}

/// Two adjacent int16 as one word, the first in the low half (the little-endian word at
/// their address, so LLVM loads it with one `ldr`).
#[inline(always)]
fn word(&[lo, hi]: &[i16; 2]) -> u32 {
    lo as u16 as u32 | (hi as u16 as u32) << 16
}

/// One row's accumulator `b + Σ w·x`, two inputs per `smlad`; the format's bits.
#[inline(always)]
pub(super) fn dot(row: &[i16], x: &[i16], b: i32) -> i32 {
    let (rw, rr) = row.as_chunks::<2>();
    let (xw, xr) = x.as_chunks::<2>();
    let acc = rw.iter().zip(xw).fold(b, |acc, (w, x)| smlad(word(w), word(x), acc));
    rr.iter().zip(xr).fold(acc, |acc, (&w, &x)| acc.wrapping_add((w as i32).wrapping_mul(x as i32)))
}

const _: () = assert!(LANES == 4);

/// A block layer: the inputs packed into pairs once (`x[2k][l]` and `x[2k+1][l]` in one
/// word, an odd last input with 0), then row by row through [`row4`]. Packing costs
/// `I/2 · 4` words per layer, against `I/2 · O · 4` `smlad`. The packed inputs live on the
/// stack: `I x 16` bytes.
pub(super) fn layer<const I: usize, const O: usize>(
    d: &QDense<I, O>,
    x: &QBlock<I>,
    y: &mut QBlock<O>,
    rq: Requant,
) {
    let mut packed = [[0u32; LANES]; I];
    let (pairs, rest) = x.as_chunks::<2>();
    for (p, [a, b]) in packed.iter_mut().zip(pairs) {
        for (p, (&a, &b)) in p.iter_mut().zip(a.iter().zip(b)) {
            *p = word(&[a, b]);
        }
    }
    if let ([last], Some(p)) = (rest, packed.get_mut(pairs.len())) {
        for (p, &a) in p.iter_mut().zip(last) {
            *p = word(&[a, 0]);
        }
    }
    let xp = packed.get(..I.div_ceil(2)).unwrap_or(&[]);
    for ((row, &b), y) in d.weight.iter().zip(&d.bias).zip(y.iter_mut()) {
        let acc = row4(row, b, xp);
        for (y, a) in y.iter_mut().zip(acc) {
            *y = rq.apply(a);
        }
    }
}

/// One row for the four lanes: `b + Σ w·x` per lane. Two input pairs per pass of the
/// written-out loop: per pair one `ldm` of the four lanes' packed words, one `ldr` of the
/// weight pair (`ldr` allows the unaligned rows of an odd `I`; `ldm` would fault), four
/// `smlad`: 14 instructions per 16 multiply-accumulates with the loop's. LLVM keeps neither
/// the accumulators nor the packed words in registers on its own (measured 1.9 instructions
/// per multiply-accumulate). A last odd pair and an odd input in Rust.
#[inline(always)]
fn row4<const I: usize>(row: &[i16; I], b: i32, xp: &[[u32; LANES]]) -> [i32; LANES] {
    let (wpairs, wlast) = row.as_chunks::<2>();
    let twos = wpairs.len() / 2;
    let [mut a0, mut a1, mut a2, mut a3] = [b; LANES];
    if twos > 0 {
        let mut xptr = xp.as_ptr();
        let mut wptr = wpairs.as_ptr();
        let mut n = twos;
        // SAFETY: `twos` passes, each reading the next two `[u32; 4]` of `xp` (32 bytes,
        // word-aligned as `ldm` needs) and the next two weight pairs of the row (8 bytes
        // with `ldr`, which the M7 allows unaligned): `4 · twos <= I` weights and
        // `2 · twos <= xp.len()` (xp has I.div_ceil(2) entries) packed words, in bounds.
        // Writes only the declared registers and the flags (`subs`; `smlad` may set Q).
        unsafe {
            asm!(
                "2:",
                "ldm {xp}!, {{r0, r1, r2, r3}}",
                "ldr {w}, [{wp}], #4",
                "smlad r4, r0, {w}, r4",
                "smlad r5, r1, {w}, r5",
                "smlad r8, r2, {w}, r8",
                "smlad r10, r3, {w}, r10",
                "ldm {xp}!, {{r0, r1, r2, r3}}",
                "ldr {w}, [{wp}], #4",
                "smlad r4, r0, {w}, r4",
                "smlad r5, r1, {w}, r5",
                "smlad r8, r2, {w}, r8",
                "smlad r10, r3, {w}, r10",
                "subs {n}, {n}, #1",
                "bne 2b",
                xp = inout(reg) xptr,
                wp = inout(reg) wptr,
                n = inout(reg) n,
                w = out(reg) _,
                out("r0") _, out("r1") _, out("r2") _, out("r3") _,
                inout("r4") a0, inout("r5") a1, inout("r8") a2, inout("r10") a3,
                options(nostack, readonly),
            );
        }
        let _ = (xptr, wptr, n);
    }
    let mut acc = [a0, a1, a2, a3];
    // The pairs the loop left (at most one), then an odd last input (its packed word holds
    // the input and 0).
    let done = 2 * twos;
    let tail_w =
        wpairs.get(done..).unwrap_or(&[]).iter().map(word).chain(wlast.iter().map(|&w| word(&[w, 0])));
    for (w, xs) in tail_w.zip(xp.get(done..).unwrap_or(&[])) {
        for (a, &x) in acc.iter_mut().zip(xs) {
            *a = smlad(x, w, *a);
        }
    }
    acc
}
