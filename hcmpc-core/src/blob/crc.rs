//! CRC-32 (IEEE 802.3): reflected, polynomial 0xEDB88320, init and xorout 0xFFFFFFFF.

const CRC_TABLE: [u32; 256] = crc_table();

// Evaluated at compile time only: an out-of-range index or an overflow would be a build
// error, not a run-time panic.
#[allow(clippy::indexing_slicing, clippy::arithmetic_side_effects)]
pub(super) const fn crc_table() -> [u32; 256] {
    let mut table = [0u32; 256];
    let mut n = 0;
    while n < 256 {
        let mut c = n as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
            k += 1;
        }
        table[n] = c;
        n += 1;
    }
    table
}

/// Running CRC-32 state.
#[derive(Clone, Copy)]
pub(super) struct Crc32(u32);

impl Crc32 {
    pub(super) const fn new() -> Self {
        Self(0xFFFF_FFFF)
    }
    pub(super) fn update(&mut self, bytes: &[u8]) {
        let mut c = self.0;
        for b in bytes {
            let i = usize::from((c as u8) ^ b);
            // i < 256: the lookup always hits.
            c = CRC_TABLE.get(i).copied().unwrap_or(0) ^ (c >> 8);
        }
        self.0 = c;
    }
    pub(super) const fn finish(self) -> u32 {
        self.0 ^ 0xFFFF_FFFF
    }
}

/// CRC-32 (IEEE 802.3, the zlib/PNG/Ethernet one) of `bytes`: `crc32(b"123456789") ==
/// 0xCBF43926`.
pub fn crc32(bytes: &[u8]) -> u32 {
    let mut c = Crc32::new();
    c.update(bytes);
    c.finish()
}
