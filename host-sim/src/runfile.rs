//! One finished run on disk: a compact binary file, written atomically.
//!
//! Layout (little-endian): magic `QSRUN\0\0\x01`, then the scalar fields of
//! [`RunResult`], then each array as a u64 length and its elements (`quorum_counts` as one
//! byte per value when N <= 255), then an FNV-1a-64 checksum of everything before it. A file
//! that is truncated, corrupted or of another version reads as an error, and `--resume`
//! simulates that run again.
//!
//! Atomic write: the bytes go to `NAME.tmp`, are synced, and the file is renamed to `NAME`,
//! so a run file either is complete or does not exist.

use std::fs;
use std::io::Write;
use std::path::Path;

use crate::metrics::RunResult;

const MAGIC: &[u8; 8] = b"QSRUN\0\0\x01";

fn fnv(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    h
}

/// Encodes a run.
pub fn encode(r: &RunResult) -> Vec<u8> {
    let narrow = r.n <= 255 && r.quorum_counts.iter().all(|&c| c <= 255);
    let mut b = Vec::with_capacity(64 + r.quorum_counts.len() * if narrow { 1 } else { 2 });
    b.extend_from_slice(MAGIC);
    b.extend_from_slice(&(r.scenario.len() as u32).to_le_bytes());
    b.extend_from_slice(r.scenario.as_bytes());
    for v in [r.run_index, r.n as u32, r.n_configs, r.n_g, r.n_tau, r.duration_s, narrow as u32] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    b.extend_from_slice(&(r.quorum_counts.len() as u64).to_le_bytes());
    if narrow {
        b.extend(r.quorum_counts.iter().map(|&c| c as u8));
    } else {
        r.quorum_counts.iter().for_each(|c| b.extend_from_slice(&c.to_le_bytes()));
    }
    let put32 = |b: &mut Vec<u8>, v: &[u32]| {
        b.extend_from_slice(&(v.len() as u64).to_le_bytes());
        v.iter().for_each(|x| b.extend_from_slice(&x.to_le_bytes()));
    };
    put32(&mut b, &r.latency_s);
    b.extend_from_slice(&(r.diversity_sum.len() as u64).to_le_bytes());
    r.diversity_sum.iter().for_each(|x| b.extend_from_slice(&x.to_le_bytes()));
    put32(&mut b, &r.episodes_closed);
    put32(&mut b, &r.episodes_censored);
    let h = fnv(&b);
    b.extend_from_slice(&h.to_le_bytes());
    b
}

/// A run file that cannot be read back.
#[derive(Debug, PartialEq, Eq)]
pub struct DecodeError(pub &'static str);

impl core::fmt::Display for DecodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "run file: {}", self.0)
    }
}

impl std::error::Error for DecodeError {}

struct Reader<'a> {
    b: &'a [u8],
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        if self.b.len() < n {
            return Err(DecodeError("truncated"));
        }
        let (a, rest) = self.b.split_at(n);
        self.b = rest;
        Ok(a)
    }
    fn u32(&mut self) -> Result<u32, DecodeError> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap_or([0; 4])))
    }
    fn u64(&mut self) -> Result<u64, DecodeError> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().unwrap_or([0; 8])))
    }
    fn len(&mut self, width: usize) -> Result<usize, DecodeError> {
        let n = self.u64()?;
        if n > (self.b.len() / width) as u64 {
            return Err(DecodeError("array longer than the file"));
        }
        Ok(n as usize)
    }
    fn vec32(&mut self) -> Result<Vec<u32>, DecodeError> {
        let n = self.len(4)?;
        Ok(self.take(n * 4)?.chunks_exact(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
    }
}

/// Decodes a run; never panics on any bytes.
pub fn decode(bytes: &[u8]) -> Result<RunResult, DecodeError> {
    if bytes.len() < MAGIC.len() + 8 || &bytes[..8] != MAGIC {
        return Err(DecodeError("not a run file of this version"));
    }
    let (body, sum) = bytes.split_at(bytes.len() - 8);
    if fnv(body).to_le_bytes() != sum {
        return Err(DecodeError("checksum mismatch"));
    }
    let mut r = Reader { b: &body[8..] };
    let name_len = r.u32()? as usize;
    let scenario = String::from_utf8(r.take(name_len)?.to_vec()).map_err(|_| DecodeError("scenario name is not UTF-8"))?;
    let (run_index, n, n_configs, n_g, n_tau, duration_s, narrow) = (r.u32()?, r.u32()?, r.u32()?, r.u32()?, r.u32()?, r.u32()?, r.u32()?);
    let q = if narrow == 1 {
        let len = r.len(1)?;
        r.take(len)?.iter().map(|&c| c as u16).collect()
    } else {
        let len = r.len(2)?;
        r.take(len * 2)?.chunks_exact(2).map(|c| u16::from_le_bytes([c[0], c[1]])).collect()
    };
    let latency_s = r.vec32()?;
    let dn = r.len(8)?;
    let diversity_sum = r
        .take(dn * 8)?
        .chunks_exact(8)
        .map(|c| u64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
        .collect();
    let episodes_closed = r.vec32()?;
    let episodes_censored = r.vec32()?;
    if !r.b.is_empty() {
        return Err(DecodeError("trailing bytes"));
    }
    if n > u16::MAX as u32 {
        return Err(DecodeError("robot count out of range"));
    }
    Ok(RunResult {
        scenario,
        run_index,
        n: n as u16,
        n_configs,
        n_g,
        n_tau,
        duration_s,
        quorum_counts: q,
        latency_s,
        diversity_sum,
        episodes_closed,
        episodes_censored,
    })
}

/// Writes `bytes` to `path` atomically (temporary file, sync, rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_extension("tmp");
    {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    fs::rename(&tmp, path)
}

/// Reads a run file.
pub fn read(path: &Path) -> anyhow::Result<RunResult> {
    let bytes = fs::read(path)?;
    decode(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(n: u16) -> RunResult {
        RunResult {
            scenario: "hd25".into(),
            run_index: 7,
            n,
            n_configs: 2,
            n_g: 1,
            n_tau: 2,
            duration_s: 3,
            quorum_counts: (0..12).map(|i| i * n / 12).collect(),
            latency_s: vec![3, 1, 2, 3],
            diversity_sum: vec![1, 2, 3, 4, 5, 6],
            episodes_closed: vec![0; 8],
            episodes_censored: vec![1; 8],
        }
    }

    #[test]
    fn round_trip_narrow_and_wide() {
        for n in [25, 300] {
            let r = sample(n);
            assert_eq!(decode(&encode(&r)).unwrap(), r);
        }
    }

    #[test]
    fn damage_is_detected() {
        let b = encode(&sample(25));
        for cut in [0, 5, 20, b.len() - 1] {
            assert!(decode(&b[..cut]).is_err());
        }
        for i in 0..b.len() {
            let mut c = b.clone();
            c[i] ^= 0x10;
            assert!(decode(&c).is_err(), "flip at {i}");
        }
    }
}
