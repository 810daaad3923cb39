//! Little-endian field access that cannot panic: the reader and the writer.

use super::*;

pub(super) fn le_u16(b: &[u8], off: usize) -> Option<u16> {
    b.get(off..)?.first_chunk::<2>().map(|c| u16::from_le_bytes(*c))
}
pub(super) fn le_u32(b: &[u8], off: usize) -> Option<u32> {
    b.get(off..)?.first_chunk::<4>().map(|c| u32::from_le_bytes(*c))
}
pub(super) fn le_f32(b: &[u8], off: usize) -> Option<f32> {
    b.get(off..)?.first_chunk::<4>().map(|c| f32::from_le_bytes(*c))
}
pub(super) fn le_f32x2(b: &[u8], off: usize) -> Option<[f32; 2]> {
    Some([le_f32(b, off)?, le_f32(b, off.checked_add(4)?)?])
}

/// Sequential f32 reader over the payload.
pub(super) struct Reader<'a> {
    pub(super) rest: &'a [u8],
}

impl Reader<'_> {
    pub(super) fn fill(&mut self, out: &mut [f32]) -> Result<(), BlobError> {
        let n = out.len().checked_mul(4).ok_or(BlobError::Truncated)?;
        let (head, tail) = self.rest.split_at_checked(n).ok_or(BlobError::Truncated)?;
        let (words, _) = head.as_chunks::<4>();
        for (o, w) in out.iter_mut().zip(words) {
            *o = f32::from_le_bytes(*w);
        }
        self.rest = tail;
        Ok(())
    }
    pub(super) fn array<const N: usize>(&mut self) -> Result<[f32; N], BlobError> {
        let mut a = [0.0; N];
        self.fill(&mut a)?;
        Ok(a)
    }
    pub(super) fn dense<const I: usize, const O: usize>(
        &mut self,
        d: &mut Dense<I, O>,
    ) -> Result<(), BlobError> {
        self.fill(d.weight.as_flattened_mut())?;
        self.fill(&mut d.bias)
    }
    pub(super) fn mlp<const I: usize, const H1: usize, const H2: usize, const O: usize>(
        &mut self,
        m: &mut Mlp<I, H1, H2, O>,
    ) -> Result<(), BlobError> {
        self.dense(&mut m.l1)?;
        self.dense(&mut m.l2)?;
        self.dense(&mut m.l3)
    }
}

/// Sequential writer with a running CRC-32.
pub(super) struct Writer<'b> {
    pub(super) rest: &'b mut [u8],
    pub(super) crc: Crc32,
}

impl<'b> Writer<'b> {
    pub(super) fn new(out: &'b mut [u8]) -> Self {
        Self { rest: out, crc: Crc32::new() }
    }
    pub(super) fn put(&mut self, bytes: &[u8]) -> Result<(), BlobError> {
        let (head, tail) =
            core::mem::take(&mut self.rest).split_at_mut_checked(bytes.len()).ok_or(BlobError::Truncated)?;
        head.iter_mut().zip(bytes).for_each(|(d, s)| *d = *s);
        self.crc.update(bytes);
        self.rest = tail;
        Ok(())
    }
    pub(super) fn u16(&mut self, v: u16) -> Result<(), BlobError> {
        self.put(&v.to_le_bytes())
    }
    pub(super) fn u32(&mut self, v: u32) -> Result<(), BlobError> {
        self.put(&v.to_le_bytes())
    }
    pub(super) fn f32s(&mut self, xs: &[f32]) -> Result<(), BlobError> {
        xs.iter().try_for_each(|x| self.put(&x.to_le_bytes()))
    }
    pub(super) fn dense<const I: usize, const O: usize>(&mut self, d: &Dense<I, O>) -> Result<(), BlobError> {
        self.f32s(d.weight.as_flattened())?;
        self.f32s(&d.bias)
    }
    pub(super) fn mlp<const I: usize, const H1: usize, const H2: usize, const O: usize>(
        &mut self,
        m: &Mlp<I, H1, H2, O>,
    ) -> Result<(), BlobError> {
        self.dense(&m.l1)?;
        self.dense(&m.l2)?;
        self.dense(&m.l3)
    }
    pub(super) fn shape<const I: usize, const H1: usize, const H2: usize, const O: usize>(
        &mut self,
        m: &Mlp<I, H1, H2, O>,
    ) -> Result<(), BlobError> {
        for (i, o) in [(I, H1), (H1, H2), (H2, O)] {
            self.u32(size32(i))?;
            self.u32(size32(o))?;
        }
        self.u16(u16::from(m.hidden as u8))?;
        self.u16(u16::from(m.output as u8))
    }
}
