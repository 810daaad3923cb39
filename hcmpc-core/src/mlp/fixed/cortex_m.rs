//! The Cortex-M7 (Armv7E-M, DSP extension) kernel: `smlad` does two int16
//! multiply-accumulates per instruction, `acc + lo(a)·lo(b) + hi(a)·hi(b)` modulo 2³² (it
//! sets the Q flag on overflow and keeps the low 32 bits: the format's wrapping add).
//! `core::arch::arm`'s `__smlad` is unstable, so it is one instruction in `asm!`.
//!
//! Two block kernels: [`layer`] for any [`QDense`] (row-major weights, one row at a time,
//! any activation), and the network kernel [`layer_tiled`] that `QMlp::forward_block_q`
//! runs for networks whose hidden and output sizes are even (any input count: an odd one's
//! last input is paired with 0): tiles of two rows by two lanes, the weights re-laid out once by the
//! checked constructor ([`Tiled`], a second copy of the weights in the network:
//! `2·(I·H1 + H1·H2 + H2·O)` bytes plus 8 per row), the activations handed packed from layer
//! to layer ([`Packed`]), the requantization of ReLU and identity in the same `asm!`; tanh
//! layers store their raw accumulators and [`tanh_asm`] (written out, 14.5 instructions per
//! value; [`tanh_asm4`] 13.75) takes them to i16, in both kernels.
//! 0.69 instructions per multiply-accumulate over 64x64 layers (`fw fixed` under QEMU), of
//! which 0.625 are the loop's `ldm`/`smlad`; 1.39 over the 13-32-32-2 tanh network (66 tanh
//! per input against 1 504 multiply-accumulates). Under QEMU an `ldm` of four words counts as one
//! instruction; a real M7 needs more than one cycle for it (it loads at most two words per
//! cycle), so on a board the cycle count is higher than this figure.

use super::{Activation, LANES, QBlock, QDense, Requant, TanhArg};
use core::arch::asm;
use core::mem::MaybeUninit;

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
    if rq.act == Activation::Tanh {
        // tanh reads the accumulators themselves: all of them, then the written-out tanh.
        let mut raw = [MaybeUninit::<[i32; LANES]>::uninit(); O];
        for ((row, &b), r) in d.weight.iter().zip(&d.bias).zip(raw.iter_mut()) {
            r.write(row4(row, b, xp));
        }
        // SAFETY: every entry of raw is written above (O rows, O entries); y is a QBlock<O>.
        unsafe { tanh_raw::<O>(raw.as_ptr().cast(), y, TanhArg::of(rq.acc_frac)) };
        return;
    }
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

/// One output row's share of a layer's [`Tiled`] stream: storage only, two of them hold a
/// row pair's stream of `4 + I` words. Halves, not words: for an odd `I` a word-aligned
/// slot would be padded in the middle of the stream, and the padding could not hold the
/// odd input's weight word.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(C)]
pub(super) struct Slot<const I: usize> {
    head: [i16; 4],
    body: [i16; I],
}

/// A layer's weights in the order of the network kernel ([`layer_tiled`]), built by the
/// checked constructor from the row-major [`QDense`]: per row pair (rows `2j`, `2j + 1`) the
/// four initial accumulators `b + 2^(s−1)` (the rounding term folded in, 0 for tanh, which
/// reads the accumulator without it; wrapping: the same
/// sum modulo 2³²; one per row and lane of a lane pair), then per step of two input pairs
/// `w[2j][2t]`, `w[2j][2t+1]`, `w[2j+1][2t]`, `w[2j+1][2t+1]` (pair words), then an odd last
/// pair of both rows, then for an odd `I` the last input's weights of both rows as one word
/// `(w[2j][I−1], w[2j+1][I−1])` (`smlad`/`smladx` against the input's word `(x, 0)`; the
/// one word that zero-padded pairs would make two, so that `4 + I` words still hold it).
/// One `ldm` fetches a step's four weight words; the row-major layout would need two loads
/// (the rows are `2I` bytes apart). Word-aligned for `ldm`.
#[derive(Clone, Debug, PartialEq, Eq)]
#[repr(C, align(4))]
pub(super) struct Tiled<const I: usize, const O: usize> {
    slots: [Slot<I>; O],
}

impl<const I: usize, const O: usize> Tiled<I, O> {
    pub(super) const ZERO: Self = Self { slots: [Slot { head: [0; 4], body: [0; I] }; O] };

    /// Whether [`layer_tiled`] takes this shape: row pairs (even `O`), the immediate offset of
    /// its packed `strd` (`4O − 8 ≤ 1020`) and a bound on the unrolled code (`I/4` steps of
    /// 40 bytes, written out twice).
    pub(super) const FITS: bool = O % 2 == 0 && I >= 2 && O >= 2 && I <= 256 && O <= 255;

    /// The stream of `d` with rounding term `half`; all zero where `FITS` is false.
    pub(super) fn new(d: &QDense<I, O>, half: i32) -> Self {
        let mut t = Self::ZERO;
        if !Self::FITS {
            return t;
        }
        let rows = d.weight.as_chunks::<2>().0.iter().zip(d.bias.as_chunks::<2>().0);
        for (slots, (rows, b)) in t.slots.as_chunks_mut::<2>().0.iter_mut().zip(rows) {
            // The two slots' 8 + 2I halves are the row pair's 4 + I words, low half first.
            let dst = slots.iter_mut().flat_map(|Slot { head, body }| head.iter_mut().chain(body.iter_mut()));
            let halves = stream(rows, b, half).flat_map(|w| [w as u16 as i16, (w >> 16) as u16 as i16]);
            for (d, h) in dst.zip(halves) {
                *d = h;
            }
        }
        t
    }
}

/// A row pair's words in [`Tiled`] order.
fn stream<'a, const I: usize>(
    [r0, r1]: &'a [[i16; I]; 2],
    &[b0, b1]: &[i32; 2],
    half: i32,
) -> impl Iterator<Item = u32> + 'a {
    let (b0, b1) = (b0.wrapping_add(half) as u32, b1.wrapping_add(half) as u32);
    let (p0, p1) = (r0.as_chunks::<2>().0, r1.as_chunks::<2>().0);
    let ((q0, t0), (q1, t1)) = (p0.as_chunks::<2>(), p1.as_chunks::<2>());
    let steps = q0.iter().zip(q1).flat_map(|([a, b], [c, d])| [word(a), word(b), word(c), word(d)]);
    let tail = t0.iter().zip(t1).flat_map(|(a, c)| [word(a), word(c)]);
    let (o0, o1) = (r0.as_chunks::<2>().1, r1.as_chunks::<2>().1);
    let odd = o0.iter().zip(o1).map(|(&a, &c)| word(&[a, c]));
    [b0, b0, b1, b1].into_iter().chain(steps).chain(tail).chain(odd)
}

/// A block's activations as the network kernel reads and writes them: lane pair `m`'s
/// words of input pair `k` at `[m · P + k]` (`P = I.div_ceil(2)`), one word per lane
/// (`x[2k]` low, `x[2k+1]` high; an odd last input with 0), so that one `ldm` fetches two
/// input pairs of two lanes. `2P` entries: for an even `I` this type, for an odd one
/// (only the network's input) [`PackedIn`].
pub(super) type Packed<const I: usize> = [[u32; 2]; I];

/// The network's packed input: [`Packed`] and the one more entry per lane pair of an odd `I`
/// (contiguous: `repr(C)`, all words).
#[repr(C)]
struct PackedIn<const I: usize> {
    pairs: Packed<I>,
    odd: [[u32; 2]; 2],
}

/// `x` in [`Packed`] order, every one of its `2·I.div_ceil(2)` entries written.
///
/// # Safety
/// `xp` is valid for writes of `2·I.div_ceil(2)` entries (`Packed<I>` for an even `I`).
unsafe fn pack<const I: usize>(x: &QBlock<I>, xp: *mut [u32; 2]) {
    let p = I.div_ceil(2);
    // Low halves of two words, then high halves (`pkhbt`, `pkhtb`).
    let lo = |a: u32, b: u32| (a & 0xFFFF) | (b << 16);
    let hi = |a: u32, b: u32| (a >> 16) | (b & 0xFFFF_0000);
    let (pairs, last) = x.as_chunks::<2>();
    // An odd last input pairs with 0.
    let last = last.iter().map(|a| (a, &[0i16; LANES]));
    for (k, (a, b)) in pairs.iter().map(|[a, b]| (a, b)).chain(last).enumerate() {
        // SAFETY: a and b are [i16; 4], 8 bytes each, read as two words (`ldr`, which the
        // M7 allows at their 2-byte alignment); k < p, so entries k and p + k are within
        // the 2p entries of xp.
        unsafe {
            let [a01, a23] = core::ptr::read_unaligned(a.as_ptr().cast::<[u32; 2]>());
            let [b01, b23] = core::ptr::read_unaligned(b.as_ptr().cast::<[u32; 2]>());
            xp.add(k).write([lo(a01, b01), hi(a01, b01)]);
            xp.add(p + k).write([lo(a23, b23), hi(a23, b23)]);
        }
    }
}

/// The tiled layers of a network (any activations; tanh through the raw epilogue).
#[derive(Clone, Debug, PartialEq, Eq)]
#[repr(C)]
pub(super) struct TiledMlp<const I: usize, const H1: usize, const H2: usize, const O: usize> {
    t1: Tiled<I, H1>,
    t2: Tiled<H1, H2>,
    t3: Tiled<H2, O>,
    /// Whether the network kernel runs this network (the shapes of layers 2 and 3).
    on: bool,
    /// Whether layer 1 runs it too; if not (`I` outside `2..=256`), the row kernel does,
    /// and `t1` is all zero.
    first: bool,
}

impl<const I: usize, const H1: usize, const H2: usize, const O: usize> TiledMlp<I, H1, H2, O> {
    pub(super) const ZERO: Self =
        Self { t1: Tiled::ZERO, t2: Tiled::ZERO, t3: Tiled::ZERO, on: false, first: false };

    /// The tiled copy of a checked network; off (and all zero, its bytes still part of the
    /// network) for a shape of layers 2 and 3 that [`Tiled::FITS`] refuses or an odd `H1`
    /// (the hidden activations are [`Packed`]: even sizes).
    pub(super) fn new(
        l1: &QDense<I, H1>,
        l2: &QDense<H1, H2>,
        l3: &QDense<H2, O>,
        hidden: Activation,
        output: Activation,
    ) -> Self {
        if !(H1 % 2 == 0 && Tiled::<H1, H2>::FITS && Tiled::<H2, O>::FITS) {
            return Self::ZERO;
        }
        // tanh reads the accumulator without the rounding term: none folded in.
        let half = |rq: Requant| if rq.act == Activation::Tanh { 0 } else { rq.half };
        Self {
            t1: Tiled::new(l1, half(Requant::of(l1, hidden))),
            t2: Tiled::new(l2, half(Requant::of(l2, hidden))),
            t3: Tiled::new(l3, half(Requant::of(l3, output))),
            on: true,
            first: Tiled::<I, H1>::FITS,
        }
    }

    /// The network for a block through [`layer_tiled`], if it runs this network; activations
    /// stay packed between the layers (`(I + 2 + H1 + H2) x 8` bytes of stack, and `24·N` for
    /// the raw accumulators and outputs of a tanh layer of `N`).
    pub(super) fn forward(
        &self,
        (l1, l2, l3): (&QDense<I, H1>, &QDense<H1, H2>, &QDense<H2, O>),
        (hidden, output): (Activation, Activation),
        x: &QBlock<I>,
        y: &mut QBlock<O>,
    ) -> bool {
        if !self.on {
            return false;
        }
        // Not zeroed first (that cost about 1 000 instructions per block, as much as the
        // packing and all the tiles' epilogues): `pack` and every layer write each word.
        let mut h1 = MaybeUninit::<Packed<H1>>::uninit();
        let mut h2 = MaybeUninit::<Packed<H2>>::uninit();
        let (rq1, rq2) = (Requant::of(l1, hidden), Requant::of(l2, hidden));
        // SAFETY: `pack` writes all 2·N.div_ceil(2) entries of its N-input buffer and
        // `layer_packed` all 2·O words of its output, so each buffer is initialised before it
        // is read; the pointers are the buffers' own (word-aligned; `PackedIn<I>` has
        // I + 2 ≥ 2·I.div_ceil(2) entries, `Packed<N>` N). H1 is even (checked by `new`) and
        // H2 too (`Tiled::FITS` of layer 2), as their `Packed` need.
        let h2 = unsafe {
            if self.first {
                let mut xp = MaybeUninit::<PackedIn<I>>::uninit();
                pack(x, xp.as_mut_ptr().cast());
                layer_packed(&self.t1, rq1, xp.as_ptr().cast(), h1.as_mut_ptr());
            } else {
                let mut q = [[0i16; LANES]; H1];
                layer(l1, x, &mut q, rq1);
                pack(&q, h1.as_mut_ptr().cast());
            }
            layer_packed(&self.t2, rq2, h1.as_ptr().cast(), h2.as_mut_ptr());
            h2.as_ptr().cast::<[u32; 2]>()
        };
        let rq3 = Requant::of(l3, output);
        // SAFETY: a QBlock<O> is 8·O bytes, as many as Packed<O>; the plain epilogue writes
        // it with `str` (the M7 allows the 2-byte alignment of an i16 array). The raw one
        // writes all 4·O words of `raw` (word-aligned, 16·O bytes).
        unsafe {
            match output {
                Activation::Relu => {
                    layer_tiled::<H2, O, false, true, false>(&self.t3, rq3.shift, h2, y.as_mut_ptr().cast())
                }
                Activation::Identity => {
                    layer_tiled::<H2, O, false, false, false>(&self.t3, rq3.shift, h2, y.as_mut_ptr().cast())
                }
                Activation::Tanh => {
                    let mut raw = MaybeUninit::<[[i32; LANES]; O]>::uninit();
                    layer_tiled::<H2, O, false, false, true>(&self.t3, 0, h2, raw.as_mut_ptr().cast());
                    tanh_raw(raw.as_ptr(), y, TanhArg::of(rq3.acc_frac));
                }
            }
        }
        true
    }
}

/// A hidden layer, packed in and out; tanh through the raw accumulators.
///
/// # Safety
/// `x` is valid for reads of `2·I.div_ceil(2)` initialised entries ([`Packed`] order) and
/// `y` for writes of a `Packed<O>` (8·O bytes); both word-aligned.
#[inline(always)]
unsafe fn layer_packed<const I: usize, const O: usize>(
    t: &Tiled<I, O>,
    rq: Requant,
    x: *const [u32; 2],
    y: *mut Packed<O>,
) {
    // SAFETY: the caller's promises about x and y are the ones `layer_tiled` needs for PACKED;
    // `raw` is 16·O bytes, word-aligned, all written by the raw epilogue before `tanh_raw`
    // reads it, which writes 8·O bytes (a QBlock<O>) to y's 8·O.
    unsafe {
        match rq.act {
            Activation::Relu => layer_tiled::<I, O, true, true, false>(t, rq.shift, x, y.cast()),
            Activation::Identity => layer_tiled::<I, O, true, false, false>(t, rq.shift, x, y.cast()),
            Activation::Tanh => {
                // The raw accumulators in `Packed` order: tanh's pairs are y's words, no
                // `pack` (about 200 instructions for 32 outputs).
                let mut raw = MaybeUninit::<[[i32; LANES]; O]>::uninit();
                layer_tiled::<I, O, true, false, true>(t, 0, x, raw.as_mut_ptr().cast());
                tanh_raw(raw.as_ptr(), y.cast(), TanhArg::of(rq.acc_frac));
            }
        }
    }
}

/// [`TanhArg::apply`] of a layer's raw accumulators, written out: 14.5 instructions per value
/// (LLVM's code of the same took about 25 with its spills), two values per pass, both
/// stored by one `str`; 13.75 with four per pass ([`tanh_asm4`]: a right shift and a
/// word-aligned `y`, as the hidden layers' [`Packed`] words are). The shift is `k` (left,
/// after the clamp) or `s` (right, before it), the other 0 ([`TanhArg`]).
///
/// # Safety
/// `raw` is valid for reads of `[[i32; LANES]; N]` (word-aligned) and `y` for writes of a
/// `QBlock<N>`.
#[inline(always)]
unsafe fn tanh_raw<const N: usize>(raw: *const [[i32; LANES]; N], y: *mut QBlock<N>, ta: TanhArg) {
    if N == 0 {
        return;
    }
    let table = TANH_DIFF.as_ptr();
    // SAFETY: see the caller's promise; a TanhArg with s ≥ 1 has k = 0 and cap = lim, as
    // the right variant's `usat` assumes.
    unsafe {
        if ta.s >= 1 && (y as usize) % 4 == 0 {
            tanh_asm4(raw.cast(), y.cast(), N, ta.s, table);
        } else if ta.s >= 1 {
            tanh_asm::<false>(raw.cast(), y.cast(), 2 * N, ta.s, ta.cap, table);
        } else {
            tanh_asm::<true>(raw.cast(), y.cast(), 2 * N, ta.k, ta.cap, table);
        }
    }
}

/// [`super::TANH_TABLE`] as `(y0, y1 − y0)` words (entry k: `tanh[k]` low, `tanh[k + 1] −
/// tanh[k]` high; every difference in i16, the table rising), so that one `smlatb`
/// multiplies the difference by the fraction and adds the rounding term (`rsb` and `mla` on
/// the entry pair before). 2 KB of flash.
static TANH_DIFF: [u32; super::TANH_N + 1] = tanh_diff();

#[allow(clippy::indexing_slicing)] // const evaluation: an out-of-range index fails the build.
const fn tanh_diff() -> [u32; super::TANH_N + 1] {
    let t = super::tanh_table();
    let mut d = [0u32; super::TANH_N + 1];
    let mut k = 0;
    while k <= super::TANH_N {
        d[k] = t[k] as u16 as u32 | ((t[k + 1] - t[k]) as u16 as u32) << 16;
        k += 1;
    }
    d
}

// `usat` clamps to 2^lim_bits − 1 = the table's end, 2¹⁹, minus one: the same
// interpolated value, as the last two entries are equal (tanh(8) and tanh(8 − 1/64) are
// both 32 767 in Q15).
const _: () = {
    assert!(super::TANH_N == 8 << super::TANH_STEP_BITS);
    let t = super::tanh_table();
    assert!(t[super::TANH_N - 1] == t[super::TANH_N]);
};

/// `pairs` pairs of accumulators from `src` through [`TanhArg::apply`] to `dst` (each pair a
/// word: the first value low): `t = min(|a|, cap) << sh` (`LEFT`, `sh` = k, s = 0) or
/// `min(|a| >> sh, 2¹⁹ − 1)` (`sh` = s ≥ 1, so the shifted |a| < 2³¹ is a non-negative i32
/// for `usat`; clamping to 2¹⁹ − 1 instead of the table's end, 2¹⁹, gives the same value,
/// the last two entries being equal, above), the entry `(y0, y1 − y0)` at `t >> 10` one
/// `ldr` ([`TANH_DIFF`]), `y0 + ((y1 − y0)·frac + 512) >> 10` one `smlatb` and one `add`, the
/// sign `(y ^ m) − m`: 12 instructions per value (14 with `LEFT`) and 5 per pair (`ldrd`,
/// `pkhbt`, `str`, the loop).
///
/// # Safety
/// `pairs ≥ 1`; `src` valid for reads of `2·pairs` words (word-aligned), `dst` for writes of
/// `pairs` words (2-aligned: the M7's `str` allows it); `sh ≤ 31`, and if `LEFT`, `cap << sh
/// ≤ TANH_N · 2^10`, else `sh ≥ 1` and `cap` = 2¹⁹ (a [`TanhArg`]'s), so every table read is
/// an entry of [`TANH_DIFF`] (`table`).
#[inline(always)]
unsafe fn tanh_asm<const LEFT: bool>(
    src: *const i32,
    dst: *mut u32,
    pairs: usize,
    sh: u32,
    cap: u32,
    table: *const u32,
) {
    // SAFETY: reads 2·pairs words of src and writes pairs words of dst (the caller's), and
    // table entries at t >> 10 ≤ TANH_N (the caller's bounds on sh and cap). Writes only
    // its declared registers and the flags (`cmp`, `subs`).
    unsafe {
        asm!(
            "2:",
            "ldrd {a0}, {a1}, [{src}], #8",
            ".irp a, {a0}, {a1}",
            // |a| = (a ^ m) − m, m = a >> 31
            "eor {t}, \\a, \\a, asr #31",
            "sub {t}, {t}, \\a, asr #31",
            ".if {left}",
            "cmp {t}, {cap}",
            "it hi",
            "movhi {t}, {cap}",
            "lsl {t}, {t}, {sh}",
            ".else",
            "lsr {t}, {t}, {sh}",
            "usat {t}, #{lim_bits}, {t}",
            ".endif",
            "lsr {i}, {t}, #10",
            "ldr {p}, [{table}, {i}, lsl #2]",
            "bfc {t}, #10, #22",
            "sxth {i}, {p}",
            // (y1 − y0)·frac + 512: the entry's high half by t's low (frac < 2¹⁰)
            "smlatb {t}, {p}, {t}, {half}",
            "add {t}, {i}, {t}, asr #10",
            "eor {t}, {t}, \\a, asr #31",
            "sub \\a, {t}, \\a, asr #31",
            ".endr",
            "pkhbt {a0}, {a0}, {a1}, lsl #16",
            "str {a0}, [{dst}], #4",
            "subs {n}, {n}, #1",
            "bne 2b",
            left = const LEFT as u32,
            lim_bits = const super::TANH_STEP_BITS + 3 + super::TANH_SHIFT,
            src = inout(reg) src => _,
            dst = inout(reg) dst => _,
            n = inout(reg) pairs => _,
            sh = in(reg) sh,
            cap = in(reg) cap,
            table = in(reg) table,
            half = in(reg) 1u32 << (super::TANH_SHIFT - 1),
            a0 = out(reg) _,
            a1 = out(reg) _,
            t = out(reg) _,
            i = out(reg) _,
            p = out(reg) _,
            options(nostack),
        );
    }
}

/// [`tanh_asm`]'s right variant four values per pass: per pair one `ldrd` and one `pkhbt`,
/// then one `strd` of both words and the loop: 7 instructions per four values against 10
/// (the left variant's `cap` would need a thirteenth register). Fixed registers, all of
/// LLVM's twelve.
///
/// # Safety
/// `quads ≥ 1`; `src` valid for reads of `4·quads` words and `dst` for writes of `2·quads`
/// words, both word-aligned (`ldrd`, `strd`); `1 ≤ sh ≤ 31`, so that every table read is an
/// entry of [`TANH_DIFF`] (`table`), as in [`tanh_asm`].
#[inline(always)]
unsafe fn tanh_asm4(src: *const i32, dst: *mut u32, quads: usize, sh: u32, table: *const u32) {
    // SAFETY: reads 4·quads words of src and writes 2·quads words of dst (the caller's), and
    // table entries at t >> 10 ≤ 511 (usat). Writes only its declared registers and the
    // flags (`subs`).
    unsafe {
        asm!(
            "2:",
            // two pairs: the first packed into r8, the second into r9
            ".irp w, r8, r9",
            "ldrd r9, r10, [r0], #8",
            ".irp a, r9, r10",
            "eor r11, \\a, \\a, asr #31",
            "sub r11, r11, \\a, asr #31",
            "lsr r11, r11, r3",
            "usat r11, #{lim_bits}, r11",
            "lsr r12, r11, #10",
            "ldr lr, [r4, r12, lsl #2]",
            "bfc r11, #10, #22",
            "sxth r12, lr",
            "smlatb r11, lr, r11, r5",
            "add r11, r12, r11, asr #10",
            "eor r11, r11, \\a, asr #31",
            "sub \\a, r11, \\a, asr #31",
            ".endr",
            "pkhbt \\w, r9, r10, lsl #16",
            ".endr",
            "strd r8, r9, [r1], #8",
            "subs r2, r2, #1",
            "bne 2b",
            lim_bits = const super::TANH_STEP_BITS + 3 + super::TANH_SHIFT,
            inout("r0") src => _,
            inout("r1") dst => _,
            inout("r2") quads => _,
            in("r3") sh,
            in("r4") table,
            in("r5") 1u32 << (super::TANH_SHIFT - 1),
            out("r8") _, out("r9") _, out("r10") _, out("r11") _, out("r12") _, out("lr") _,
            options(nostack),
        );
    }
}

/// The network kernel: one layer for the four lanes, tiles of two rows by two lanes, all of
/// it in one `asm!` (its 14 registers leave LLVM none to spill around a per-tile block).
/// Per step of two input pairs: one `ldm` of the lane pair's four packed words, one `ldm` of
/// the row pair's four weight words, eight `smlad` (10 instructions per 16
/// multiply-accumulates; the steps written out by `.rept`, no loop counter). Per tile the
/// initial accumulators are one `ldm` from the stream; the epilogue (one `ldm` of the loop
/// state, kept in five stack words) jumps by `tbh` to the variant for the layer's shift,
/// `usat #15, asr #s` (ReLU: `max(sat16(v), 0)`) or `ssat #16, asr #s` (the rounding term
/// is in the accumulator), then `pkhbt` to the next layer's [`Packed`] words (`PACKED`) or
/// the [`QBlock`] rows; or (`RAW`, for tanh, which reads the accumulator itself) two `strd`
/// of the accumulators to `[[i32; LANES]; O]` (with `PACKED`, in [`Packed`] order: each
/// lane's rows 2j, 2j + 1 adjacent, so that [`tanh_raw`] writes [`Packed`] words). Per row pair of a 64x64 layer 2 x 16 x 10 + 27 instructions (0.678
/// per multiply-accumulate, counted from the code). An odd `I`'s last input: one `ldm` of
/// its two words `(x, 0)`, one `ldr` of the row pair's weight word, `smlad` (row 2j) and
/// `smladx` (row 2j + 1): 6 instructions per tile.
///
/// # Safety
/// `FITS` holds for `I`, `O` (checked here), `x` is valid for reads of `2·I.div_ceil(2)`
/// initialised entries ([`Packed`] order), word-aligned, and `y` for writes of `8·O` bytes,
/// word-aligned if `PACKED`; if `RAW`, of `16·O` bytes, word-aligned.
// Not inlined: LLVM sizes an `asm!` by its lines, not by what `.rept` and `.irp` expand to
// (about 3 KB here), so a branch of the caller's around it could be emitted out of range.
#[inline(never)]
unsafe fn layer_tiled<
    const I: usize,
    const O: usize,
    const PACKED: bool,
    const RELU: bool,
    const RAW: bool,
>(
    t: &Tiled<I, O>,
    shift: u32,
    x: *const [u32; 2],
    y: *mut u32,
) {
    if !Tiled::<I, O>::FITS {
        return;
    }
    let w = t.slots.as_ptr().cast::<u32>();
    // One past the stream: O/2 row pairs of 4 + I words, the size of `slots`.
    let wend = w.wrapping_add(O / 2 * (4 + I));
    // The shift indexes the epilogue's jump table: at most MAX_SHIFT (`Requant::of` clamps).
    let shift = shift.min(super::MAX_SHIFT as u32);
    let state: [u32; 5] = [y as u32, shift, wend as u32, x as u32, w as u32];
    // SAFETY: each tile reads one row pair's 4 + I stream words (the O/2 row pairs are
    // `slots`, word-aligned by `Tiled`'s `align(4)`) and the 2·I.div_ceil(2) packed words of
    // one lane pair (`x` has twice that, word-aligned; lane pair 0's tile leaves r8 at lane
    // pair 1's, the epilogue of lane pair 1 reloads lane pair 0's); the loop ends when the weight pointer reaches `wend`
    // (O ≥ 2, so at least one pass). `tbh` indexes its 31 entries by the shift, ≤ 30 (above);
    // the assembler checks the table's and the variants' sizes its offsets assume. The stores of row pair j are words 2j, 2j + 1 and O + 2j, O + 2j + 1
    // (packed) or bytes 16j..16j + 16 (plain) of y's 8·O bytes, or bytes 32j..32j + 32 (raw)
    // or 16j..16j + 16 and 8·O + 16j..8·O + 16j + 16 (raw, packed) of its 16·O. r6 and r7 (LLVM's base and
    // frame pointers) are saved and restored on the stack, with the five state words; every
    // other register it writes is declared.
    unsafe {
        asm!(
            "push {{r6, r7}}",
            "ldm r0, {{r1, r2, r3, r4, r5}}",
            "push {{r1, r2, r3, r4, r5}}",
            // [sp]: y, shift, end of the stream, x of lane pair 0, the row pair's stream
            "mov r8, r4",
            "mov r9, r5",
            "3:",
            ".irp m, 0, 1",
            // r8 is lane pair m's x: lane pair 0's stream ends where lane pair 1's begins,
            // and the last epilogue reloads lane pair 0's
            ".if \\m",
            "ldr r9, [sp, #16]",
            ".else",
            "str r9, [sp, #16]",
            ".endif",
            "ldm r9!, {{r10, r11, r12, lr}}",
            ".rept {steps}",
            "ldm r8!, {{r0, r1, r2, r3}}",
            "ldm r9!, {{r4, r5, r6, r7}}",
            "smlad r10, r4, r0, r10",
            "smlad r11, r4, r1, r11",
            "smlad r12, r6, r0, r12",
            "smlad lr, r6, r1, lr",
            "smlad r10, r5, r2, r10",
            "smlad r11, r5, r3, r11",
            "smlad r12, r7, r2, r12",
            "smlad lr, r7, r3, lr",
            ".endr",
            ".if {tail}",
            "ldm r8!, {{r0, r1}}",
            "ldm r9!, {{r4, r6}}",
            "smlad r10, r4, r0, r10",
            "smlad r11, r4, r1, r11",
            "smlad r12, r6, r0, r12",
            "smlad lr, r6, r1, lr",
            ".endif",
            ".if {odd}",
            // the last input: words (x, 0) of both lanes, the weights (w[2j], w[2j + 1]);
            // smladx crosses the halves, w[2j + 1]·x
            "ldm r8!, {{r0, r1}}",
            "ldr r4, [r9], #4",
            "smlad r10, r4, r0, r10",
            "smlad r11, r4, r1, r11",
            "smladx r12, r4, r0, r12",
            "smladx lr, r4, r1, lr",
            ".endif",
            ".if \\m",
            "ldm sp, {{r0, r1, r2, r8}}",
            ".else",
            "ldm sp, {{r0, r1}}",
            ".endif",
            ".if {raw}",
            ".if {packed}",
            // [`Packed`] order, each lane's rows 2j and 2j + 1 adjacent (lane 2m at words
            // 4(m·O/2 + j), + 1, lane 2m + 1 at + 2, + 3): the tanh after pairs them into
            // the next layer's words; lane pair 1 through r1 (the offset exceeds `strd`'s)
            ".if \\m",
            "addw r1, r0, #(2 * {yoff})",
            "strd r10, r12, [r1]",
            "strd r11, lr, [r1, #8]",
            "add r0, r0, #16",
            "str r0, [sp]",
            ".else",
            "strd r10, r12, [r0]",
            "strd r11, lr, [r0, #8]",
            ".endif",
            ".else",
            // rows 2j (words 8j + 2m, + 1) and 2j + 1 (8j + 4 + 2m, + 1), lanes 2m, 2m + 1
            "strd r10, r11, [r0, #(8 * \\m)]",
            "strd r12, lr, [r0, #(16 + 8 * \\m)]",
            ".if \\m",
            "add r0, r0, #32",
            "str r0, [sp]",
            ".endif",
            ".endif",
            ".else",
            // sat(acc >> s): `tbh` into the variant of this shift (s ≤ 30, the variants
            // 20 bytes each), whose `usat`/`ssat` shift by an immediate: 6 instructions
            // per tile against 8 for `asr` by register and the saturations
            "tbh [pc, r1, lsl #1]",
            "0:",
            ".irp s, 0,1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,16,17,18,19,20,21,22,23,24,25,26,27,28,29,30",
            ".hword 31 + 10 * \\s",
            ".endr",
            "1:",
            ".irp s, 0,1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,16,17,18,19,20,21,22,23,24,25,26,27,28,29,30",
            ".irp r, r10, r11, r12, lr",
            ".if {relu}",
            ".if \\s",
            "usat \\r, #15, \\r, asr #\\s",
            ".else",
            "usat \\r, #15, \\r",
            ".endif",
            ".else",
            ".if \\s",
            "ssat \\r, #16, \\r, asr #\\s",
            ".else",
            "ssat \\r, #16, \\r",
            ".endif",
            ".endif",
            ".endr",
            "b.w 2f",
            ".endr",
            "2:",
            // the offsets of the table above assume these sizes
            ".if (1b - 0b) - 62",
            ".error \"epilogue table: 31 half-words\"",
            ".endif",
            ".if (2b - 1b) - 620",
            ".error \"epilogue variants: 20 bytes each\"",
            ".endif",
            ".if {packed}",
            // lanes 2m and 2m + 1, rows 2j (low) and 2j + 1 (high); y advances after
            // lane pair 0's store
            "pkhbt r4, r10, r12, lsl #16",
            "pkhbt r5, r11, lr, lsl #16",
            ".if \\m",
            "strd r4, r5, [r0, #({yoff} - 8)]",
            ".else",
            "strd r4, r5, [r0], #8",
            "str r0, [sp]",
            ".endif",
            ".else",
            // rows 2j and 2j + 1, lanes 2m (low) and 2m + 1 (high)
            "pkhbt r4, r10, r11, lsl #16",
            "pkhbt r5, r12, lr, lsl #16",
            "str r4, [r0, #(4 * \\m)]",
            "str r5, [r0, #(8 + 4 * \\m)]",
            ".if \\m",
            "add r0, r0, #16",
            "str r0, [sp]",
            ".endif",
            ".endif",
            ".endif",
            ".endr",
            "cmp r9, r2",
            "bne.w 3b",
            "add sp, sp, #20",
            "pop {{r6, r7}}",
            yoff = const 4 * O,
            steps = const I / 4,
            tail = const (I / 2) % 2,
            odd = const I % 2,
            relu = const RELU as u32,
            packed = const PACKED as u32,
            raw = const RAW as u32,
            inout("r0") state.as_ptr() => _,
            out("r1") _, out("r2") _, out("r3") _, out("r4") _, out("r5") _,
            out("r8") _, out("r9") _, out("r10") _, out("r11") _, out("r12") _, out("lr") _,
        );
    }
}
