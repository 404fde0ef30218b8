//! LEB128 varints and zigzag signs: the run files' integers, and the coded quorum changes a
//! run keeps them as.

/// Appends `v` as a LEB128 varint (7 bits a byte, low bits first).
pub(crate) fn put_varint(b: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        b.push((v as u8) | 0x80);
        v >>= 7;
    }
    b.push(v as u8);
}

/// Reads a LEB128 varint byte by byte from `byte`; `too_long` if it runs past 64 bits.
#[inline]
pub(crate) fn read_varint<E>(
    mut byte: impl FnMut() -> Result<u8, E>,
    too_long: E,
) -> Result<u64, E> {
    let mut v = 0u64;
    for shift in (0..64).step_by(7) {
        let b = byte()?;
        v |= u64::from(b & 0x7f) << shift;
        if b & 0x80 == 0 {
            return Ok(v);
        }
    }
    Err(too_long)
}

/// A signed difference as an unsigned varint value: 0, -1, 1, -2, ... as 0, 1, 2, 3, ...
pub(crate) fn zigzag(d: i64) -> u64 {
    ((d << 1) ^ (d >> 63)) as u64
}

/// The inverse of [`zigzag`].
pub(crate) fn unzigzag(z: u64) -> i64 {
    ((z >> 1) as i64) ^ -((z & 1) as i64)
}
