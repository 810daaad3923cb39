//! The Cortex-M7 (Armv7E-M, DSP extension) kernel: `smlad` does two int16
//! multiply-accumulates per instruction, `acc + lo(a)·lo(b) + hi(a)·hi(b)` modulo 2³² (it
//! sets the Q flag on overflow and keeps the low 32 bits: the format's wrapping add).
//! `core::arch::arm`'s `__smlad` is unstable, so it is one instruction in `asm!`.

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
