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

/// A signed difference as an unsigned varint value: 0, -1, 1, -2, ... as 0, 1, 2, 3, ...
pub(crate) fn zigzag(d: i64) -> u64 {
    ((d << 1) ^ (d >> 63)) as u64
}

/// The inverse of [`zigzag`].
pub(crate) fn unzigzag(z: u64) -> i64 {
    ((z >> 1) as i64) ^ -((z & 1) as i64)
}
