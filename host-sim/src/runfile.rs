//! One finished run on disk: a compact binary file, written atomically.
//!
//! Layout (little-endian): magic `QSRUN\0\0\x07`; the [`ModelFingerprint`] (crate version as a
//! u32 length and UTF-8, the model source hash and the experiment hash as u64); the body's
//! length as u64; the body compressed with zstd; a CRC-32 (IEEE) of everything before it, as a
//! u64.
//! The body holds the scalar fields of [`RunResult`], then each array as a varint length and
//! its elements as LEB128 varints: the quorum counts as the run coded them
//! ([`crate::metrics::quorum_levels`]: second by second, the net changes of the robots'
//! quorum levels in each (config, G) cell, each as the rows skipped since the last and the
//! zigzag difference, one byte for both when they are small); `diversity_sum` as
//! zigzag differences; each episode bin as (cell difference, length or its difference within a
//! cell, closed, censored). A 900 s run of the paper's grid has 0.5-3.5 M level changes, so a
//! body is a few MB and reading it costs per change, not per second: the merge adds each run's
//! changes ([`decode_adding_changes`]) and turns their sums into the counts' sums once per
//! scenario ([`crate::metrics::quorum_levels::counts_of_level_changes`]). A file that is
//! truncated, corrupted or of another version reads as an error, and `--resume` simulates that
//! run again; one of another build or experiment reads back with its fingerprint, and is stale
//! ([`ModelFingerprint`]).
//!
//! Atomic write: the bytes go to `NAME.tmp`, are synced, and the file is renamed to `NAME`,
//! so a run file either is complete or does not exist.

use std::fs;
use std::io::Write;
use std::path::Path;
use std::sync::{Mutex, MutexGuard, PoisonError};

use crate::metrics::quorum_levels::{
    read_levels, AddingChanges, CodedBytes, LevelCoder, LevelVisitor, Recoder,
};
use crate::metrics::{EpisodeBin, LevelShape, QuorumLevels, RunResult, SumWord};
use crate::spare;
use crate::varint::{put_varint, read_varint, unzigzag, zigzag};
use zstd::zstd_safe::DCtx;

/// Version 7: the fingerprint, the body's quorum counts as level changes (see
/// [`crate::metrics::quorum_levels`]; version 6 coded each (config, G, tau) row's count
/// changes, short ones packed a byte each; version 5 two varints a change), zstd-compressed,
/// and a CRC-32 (version 4 had an FNV-1a-64 checksum).
const MAGIC: &[u8; 8] = b"QSRUN\0\0\x07";
/// zstd level: on the paper grid's bodies (two runs of each scenario) level 1 packed 2 % tighter
/// than level 3 and compressed 1.6 times as fast (decompressing 1.2 times slower).
const ZSTD_LEVEL: i32 = 1;
/// A body longer than this is refused before decompressing (the paper's grid needs a few MB).
const MAX_BODY: u64 = 1 << 31;
/// More quorum counts than this are refused before any is read (the paper's grid has 12.5 M).
const MAX_QUORUM_COUNTS: u64 = 1 << 28;
/// More (config, G, tau) rows than this are refused before any is read, whatever the seconds
/// (the paper's grid has 13,923; reading holds a level per row).
const MAX_QUORUM_ROWS: u64 = 1 << 24;

fn fnv(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    h
}

/// A run file's checksum of everything before it.
fn checksum(bytes: &[u8]) -> u64 {
    u64::from(crc32fast::hash(bytes))
}

/// What made a run file: a file whose fingerprint differs from the current one is stale, so
/// `--resume` simulates it again and the merge refuses it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ModelFingerprint {
    /// host-sim's crate version.
    pub crate_version: String,
    /// FNV-1a-64 of the sources that can change a result (see `build.rs`).
    pub source_hash: u64,
    /// FNV-1a-64 of the experiment, every default filled in (`experiment.toml`'s text).
    pub experiment_hash: u64,
}

impl ModelFingerprint {
    /// This build's fingerprint for the experiment whose `experiment.toml` text is `experiment`.
    pub fn current(experiment: &str) -> Self {
        ModelFingerprint {
            crate_version: env!("CARGO_PKG_VERSION").into(),
            source_hash: u64::from_str_radix(env!("QS_MODEL_SOURCE_HASH"), 16).unwrap_or(0),
            experiment_hash: fnv(experiment.as_bytes()),
        }
    }
}

impl core::fmt::Display for ModelFingerprint {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "host-sim {}, model {:016x}, experiment {:016x}",
            self.crate_version, self.source_hash, self.experiment_hash
        )
    }
}

/// The uncompressed body, into `b` (emptied first).
fn encode_body(r: &RunResult, b: &mut Vec<u8>) {
    // A run's levels are coded as the body keeps them; levels put together by hand in
    // another shape are coded again, or the file would not decode.
    let shape = LevelShape {
        rows: r.n_configs.wrapping_mul(r.n_g).wrapping_mul(r.n_tau),
        n_tau: r.n_tau,
        seconds: r.duration_s,
    };
    let recoded;
    let levels = if r.quorum_levels.shape() == shape {
        &r.quorum_levels
    } else {
        recoded = QuorumLevels::from_counts(&r.quorum_levels.counts(), shape);
        &recoded
    };
    let coded = levels.coded();
    b.clear();
    b.reserve(coded.len() + 4 * r.episodes.len() + 1024);
    let b = &mut *b;
    put_varint(b, r.scenario.len() as u64);
    b.extend_from_slice(r.scenario.as_bytes());
    for v in [
        r.run_index,
        r.n as u32,
        r.n_configs,
        r.n_g,
        r.n_tau,
        r.duration_s,
    ] {
        put_varint(b, u64::from(v));
    }
    put_varint(b, levels.len() as u64);
    b.extend_from_slice(coded);
    put_varint(b, r.latency_s.len() as u64);
    r.latency_s
        .iter()
        .for_each(|&x| put_varint(b, u64::from(x)));
    put_varint(b, r.diversity_sum.len() as u64);
    let mut prev = 0u64;
    for &x in &r.diversity_sum {
        put_varint(b, zigzag(x.wrapping_sub(prev) as i64));
        prev = x;
    }
    put_varint(b, r.episodes.len() as u64);
    let (mut cell, mut length) = (0u32, 0u32);
    for e in &r.episodes {
        let same_cell = e.cell == cell;
        put_varint(b, u64::from(e.cell.wrapping_sub(cell)));
        put_varint(
            b,
            u64::from(if same_cell {
                e.length_s.wrapping_sub(length)
            } else {
                e.length_s
            }),
        );
        put_varint(b, u64::from(e.closed));
        put_varint(b, u64::from(e.censored));
        (cell, length) = (e.cell, e.length_s);
    }
}

/// Encodes a run made by the build and experiment of `fingerprint`.
pub fn encode(r: &RunResult, fingerprint: &ModelFingerprint) -> Vec<u8> {
    let mut file = Vec::new();
    encode_into(r, fingerprint, &mut file);
    file
}

/// [`encode`] into `file` (emptied first), with a kept body buffer and compression context:
/// the sweep's path, which writes the same bytes without faulting in fresh pages every run.
pub fn encode_into(r: &RunResult, fingerprint: &ModelFingerprint, file: &mut Vec<u8>) {
    let mut body = spare::RUN_FILE_BODIES.take(0, true);
    encode_body(r, &mut body);
    file.clear();
    file.extend_from_slice(MAGIC);
    file.extend_from_slice(&(fingerprint.crate_version.len() as u32).to_le_bytes());
    file.extend_from_slice(fingerprint.crate_version.as_bytes());
    file.extend_from_slice(&fingerprint.source_hash.to_le_bytes());
    file.extend_from_slice(&fingerprint.experiment_hash.to_le_bytes());
    file.extend_from_slice(&(body.len() as u64).to_le_bytes());
    let at = file.len();
    // Room for the worst case, so that compressing into it fails only when zstd cannot
    // allocate; the bytes are those of `zstd::bulk::compress` at the same level.
    file.reserve(zstd::zstd_safe::compress_bound(body.len()) + 8);
    let mut compressor = spare::COMPRESSORS
        .pop()
        .or_else(|| zstd::bulk::Compressor::new(ZSTD_LEVEL).ok());
    let packed = compressor.as_mut().and_then(|c| {
        let mut tail = std::io::Cursor::new(&mut *file);
        tail.set_position(at as u64);
        c.compress_to_buffer(&body, &mut tail).ok()
    });
    if packed.is_none() {
        // As before the kept contexts: a fresh compression, or (failing that too) no body,
        // which the reader refuses.
        file.truncate(at);
        file.extend_from_slice(&zstd::bulk::compress(&body, ZSTD_LEVEL).unwrap_or_default());
    }
    if let Some(c) = compressor {
        spare::COMPRESSORS.keep(c);
    }
    spare::RUN_FILE_BODIES.give(body);
    let h = checksum(file);
    file.extend_from_slice(&h.to_le_bytes());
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
        Ok(u32::from_le_bytes(
            self.take(4)?.try_into().unwrap_or([0; 4]),
        ))
    }
    fn u64(&mut self) -> Result<u64, DecodeError> {
        Ok(u64::from_le_bytes(
            self.take(8)?.try_into().unwrap_or([0; 8]),
        ))
    }
}

/// The compressed body, read a byte at a time through a small buffer, so that a run's
/// ~14 MB of varints never sit in memory at once.
struct BodyReader<'a> {
    zstd: zstd::stream::read::Decoder<'a, &'a [u8]>,
    buf: Box<[u8]>,
    pos: usize,
    end: usize,
    /// Body bytes not yet read, by the header's length.
    remaining: u64,
}

impl<'a> BodyReader<'a> {
    /// Reads `packed` with `context` (any state: its session is reset).
    fn new(packed: &'a [u8], body_len: u64, context: &'a mut DCtx<'static>) -> Self {
        let zstd = zstd::stream::read::Decoder::with_context(packed, context);
        BodyReader {
            zstd,
            buf: vec![0; 1 << 16].into_boxed_slice(),
            pos: 0,
            end: 0,
            remaining: body_len,
        }
    }

    fn byte(&mut self) -> Result<u8, DecodeError> {
        if self.pos == self.end {
            if self.remaining == 0 {
                return Err(DecodeError("truncated"));
            }
            let want = self
                .buf
                .len()
                .min(usize::try_from(self.remaining).unwrap_or(usize::MAX));
            let got = std::io::Read::read(&mut self.zstd, &mut self.buf[..want])
                .map_err(|_| DecodeError("body does not decompress"))?;
            if got == 0 {
                return Err(DecodeError("body length mismatch"));
            }
            (self.pos, self.end) = (0, got);
            self.remaining -= got as u64;
        }
        let b = self.buf[self.pos];
        self.pos += 1;
        Ok(b)
    }

    fn take(&mut self, n: usize) -> Result<Vec<u8>, DecodeError> {
        (0..n).map(|_| self.byte()).collect()
    }

    /// A varint: most of a run's are one byte (short repeats, small changes), read here inline;
    /// the rest in [`BodyReader::varint_long`].
    #[inline(always)]
    fn varint(&mut self) -> Result<u64, DecodeError> {
        if self.pos < self.end {
            if let Some(&byte) = self.buf.get(self.pos) {
                if byte & 0x80 == 0 {
                    self.pos += 1;
                    return Ok(u64::from(byte));
                }
            }
        }
        self.varint_long()
    }

    #[inline(never)]
    fn varint_long(&mut self) -> Result<u64, DecodeError> {
        // Fast path, the merge's hot loop: the longest varint (10 bytes) is in the buffer, so
        // no byte needs a refill check. Same value and error as the byte-wise path below.
        if let Some(b) = self.buf.get(self.pos..self.end).and_then(|b| b.get(..10)) {
            let mut v = 0u64;
            for (i, &byte) in b.iter().enumerate() {
                v |= u64::from(byte & 0x7f) << (7 * i);
                if byte & 0x80 == 0 {
                    self.pos += i + 1;
                    return Ok(v);
                }
            }
            return Err(DecodeError("varint longer than 64 bits"));
        }
        read_varint(|| self.byte(), DecodeError("varint longer than 64 bits"))
    }

    #[inline(always)]
    fn varint32(&mut self) -> Result<u32, DecodeError> {
        u32::try_from(self.varint()?).map_err(|_| DecodeError("value out of range"))
    }

    /// An array length: every element takes at least one byte.
    fn len(&mut self) -> Result<usize, DecodeError> {
        let n = self.varint()?;
        if n > self.remaining + (self.end - self.pos) as u64 {
            return Err(DecodeError("array longer than the file"));
        }
        usize::try_from(n).map_err(|_| DecodeError("array longer than the file"))
    }

    /// The body must end exactly here, and the compressed stream with it.
    fn finish(mut self) -> Result<(), DecodeError> {
        let mut one = [0u8; 1];
        let more = std::io::Read::read(&mut self.zstd, &mut one)
            .map_err(|_| DecodeError("body does not decompress"))?;
        if self.pos != self.end || self.remaining != 0 || more != 0 {
            return Err(DecodeError("trailing bytes"));
        }
        Ok(())
    }
}

impl CodedBytes for BodyReader<'_> {
    #[inline(always)]
    fn byte(&mut self) -> Result<u8, &'static str> {
        BodyReader::byte(self).map_err(|e| e.0)
    }

    #[inline(always)]
    fn varint(&mut self) -> Result<u64, &'static str> {
        BodyReader::varint(self).map_err(|e| e.0)
    }

    #[inline(always)]
    fn at_hand(&self) -> &[u8] {
        self.buf.get(self.pos..self.end).unwrap_or_default()
    }

    #[inline(always)]
    fn consume(&mut self, n: usize) {
        self.pos = self.pos.saturating_add(n).min(self.end);
    }
}

/// Where a run's quorum counts go as they are decoded.
enum QuorumSink<'s, 'c, W: SumWord> {
    /// Into the returned run.
    Keep,
    /// Each level change added (mod the width) into these sums at its second and row,
    /// second-major (`[second * rows + row]`, the merge's); the returned run's
    /// `quorum_levels` stay empty.
    AddChanges(&'s mut [W]),
    /// As `AddChanges`, into sums other threads add other runs into at the same time.
    AddShared(&'s SharedChanges<'c, W>),
}

/// Summed level changes ([`decode_adding_changes`], second-major) that several threads add
/// different runs into at once ([`decode_adding_changes_shared`]): split into bands of whole
/// seconds, each behind its own lock, which a decoding run takes one after another, so two
/// runs decode side by side a band apart. Additions mod 2^16 or 2^32 commute, so the sums are
/// the same bits in any order of the runs.
pub struct SharedChanges<'c, W: SumWord> {
    bands: Vec<Mutex<&'c mut [W]>>,
    /// Sums per band: a whole number of seconds.
    band_len: usize,
    /// Sums per second: the scenario's rows.
    rows: usize,
    len: usize,
}

impl<'c, W: SumWord> SharedChanges<'c, W> {
    /// `changes` (seconds of `rows` sums) split into about `bands` bands.
    pub fn new(changes: &'c mut [W], rows: usize, bands: usize) -> Self {
        let rows = rows.max(1);
        let len = changes.len();
        let band_len = len.div_ceil(rows).div_ceil(bands.max(1)).max(1) * rows;
        SharedChanges {
            bands: changes.chunks_mut(band_len).map(Mutex::new).collect(),
            band_len,
            rows,
            len,
        }
    }

    /// The band holding sum `at`, locked (a panic elsewhere leaves the sums unusable anyway:
    /// the merge that owns them unwinds).
    fn lock(&self, at: usize) -> Option<MutexGuard<'_, &'c mut [W]>> {
        let band = self.bands.get(at / self.band_len)?;
        Some(band.lock().unwrap_or_else(PoisonError::into_inner))
    }
}

/// Adds a run's level changes into sums shared with other threads
/// ([`QuorumSink::AddShared`]), holding one band's lock at a time.
struct AddingShared<'s, 'c, W: SumWord> {
    shared: &'s SharedChanges<'c, W>,
    band: Option<MutexGuard<'s, &'c mut [W]>>,
    /// The second's first sum within its band.
    from: usize,
}

impl<W: SumWord> LevelVisitor for AddingShared<'_, '_, W> {
    fn second(&mut self, second: usize) -> Result<(), &'static str> {
        let misfit = "quorum counts do not match the scenario";
        let start = second * self.shared.rows;
        if start.is_multiple_of(self.shared.band_len) {
            // The last band released before the next is waited for.
            drop(self.band.take());
            self.band = self.shared.lock(start);
        }
        self.from = start % self.shared.band_len;
        match self
            .band
            .as_deref()
            .and_then(|b| b.get(self.from..self.from + self.shared.rows))
        {
            Some(_) => Ok(()),
            None => Err(misfit),
        }
    }
    #[inline]
    fn change(&mut self, _second: usize, row: usize, change: i32) {
        // In range: `second` checked the second's sums are in the band.
        if let Some(s) = self
            .band
            .as_deref_mut()
            .and_then(|b| b.get_mut(self.from + row))
        {
            *s = s.add_change(i64::from(change));
        }
    }
}

fn decode_body<W: SumWord>(
    mut r: BodyReader<'_>,
    mut sink: QuorumSink<'_, '_, W>,
) -> Result<RunResult, DecodeError> {
    let name_len = r.len()?;
    let scenario = String::from_utf8(r.take(name_len)?)
        .map_err(|_| DecodeError("scenario name is not UTF-8"))?;
    let (run_index, n, n_configs, n_g, n_tau, duration_s) = (
        r.varint32()?,
        r.varint32()?,
        r.varint32()?,
        r.varint32()?,
        r.varint32()?,
        r.varint32()?,
    );
    if n > u32::from(u16::MAX) {
        return Err(DecodeError("robot count out of range"));
    }
    // A second without changes takes one byte whatever its rows, so the length is checked
    // against the shape instead of the bytes left.
    let len = r.varint()?;
    let rows = [n_g, n_tau]
        .iter()
        .try_fold(n_configs, |a, &b| a.checked_mul(b))
        .filter(|&rows| u64::from(rows) <= MAX_QUORUM_ROWS);
    let shape_len = rows.and_then(|rows| u64::from(rows).checked_mul(u64::from(duration_s)));
    let (Some(rows), true) = (rows, shape_len == Some(len) && len <= MAX_QUORUM_COUNTS) else {
        return Err(DecodeError("quorum counts do not match the run's shape"));
    };
    let shape = LevelShape {
        rows,
        n_tau,
        seconds: duration_s,
    };
    let misfit = DecodeError("quorum counts do not match the scenario");
    // What the returned run keeps: the levels as read, or none when they were added.
    let keeping = matches!(sink, QuorumSink::Keep);
    let mut keep = Recoder(LevelCoder::new(if keeping {
        spare::RUN_CHANGES.take(0, true)
    } else {
        Vec::new()
    }));
    let read = {
        let bytes = &mut r;
        match &mut sink {
            QuorumSink::Keep => read_levels(bytes, shape, n as u16, &mut keep),
            QuorumSink::AddChanges(sums) if sums.len() != shape.len() => return Err(misfit),
            QuorumSink::AddChanges(sums) => {
                let rows = shape.rows as usize;
                let mut adding = AddingChanges { sums, rows };
                read_levels(bytes, shape, n as u16, &mut adding)
            }
            QuorumSink::AddShared(shared)
                if shared.len != shape.len() || shared.rows != (shape.rows as usize).max(1) =>
            {
                return Err(misfit)
            }
            QuorumSink::AddShared(shared) => {
                let mut adding = AddingShared {
                    shared,
                    band: None,
                    from: 0,
                };
                read_levels(bytes, shape, n as u16, &mut adding)
            }
        }
    };
    read.map_err(DecodeError)?;
    let len = r.len()?;
    let latency_s = (0..len)
        .map(|_| r.varint32())
        .collect::<Result<Vec<_>, _>>()?;
    let len = r.len()?;
    let mut diversity_sum = Vec::with_capacity(len);
    let mut prev = 0u64;
    for _ in 0..len {
        prev = prev.wrapping_add(unzigzag(r.varint()?) as u64);
        diversity_sum.push(prev);
    }
    let len = r.len()?;
    let mut episodes = spare::EPISODE_LISTS.take(0, true);
    episodes.reserve(len);
    let (mut cell, mut length) = (0u32, 0u32);
    for _ in 0..len {
        let cell_step = r.varint32()?;
        let length_part = r.varint32()?;
        let next_cell = cell.wrapping_add(cell_step);
        let next_length = if cell_step == 0 {
            length.wrapping_add(length_part)
        } else {
            length_part
        };
        (cell, length) = (next_cell, next_length);
        episodes.push(EpisodeBin {
            cell,
            length_s: length,
            closed: r.varint32()?,
            censored: r.varint32()?,
        });
    }
    r.finish()?;
    Ok(RunResult {
        scenario,
        run_index,
        n: n as u16,
        n_configs,
        n_g,
        n_tau,
        duration_s,
        quorum_levels: keep.0.finish(if keeping {
            shape
        } else {
            LevelShape::default()
        }),
        latency_s,
        diversity_sum,
        episodes,
    })
}

/// [`decode_body`] of the compressed body `packed`, with a kept decompression context (a fresh
/// one maps and faults in its window for every file).
fn decode_packed<W: SumWord>(
    packed: &[u8],
    body_len: u64,
    sink: QuorumSink<'_, '_, W>,
) -> Result<RunResult, DecodeError> {
    let mut context = spare::DECOMPRESSORS.pop().unwrap_or_else(DCtx::create);
    let run = decode_body(BodyReader::new(packed, body_len, &mut context), sink);
    spare::DECOMPRESSORS.keep(context);
    run
}

/// Checks a file's version and checksum and reads its fingerprint; returns the compressed
/// body and its length too.
fn open(bytes: &[u8]) -> Result<(ModelFingerprint, &[u8], u64), DecodeError> {
    if bytes.len() < MAGIC.len() + 8 || &bytes[..8] != MAGIC {
        return Err(DecodeError("not a run file of this version"));
    }
    let (head, sum) = bytes.split_at(bytes.len() - 8);
    if checksum(head).to_le_bytes() != sum {
        return Err(DecodeError("checksum mismatch"));
    }
    let mut r = Reader { b: &head[8..] };
    let version_len = r.u32()? as usize;
    let crate_version = String::from_utf8(r.take(version_len)?.to_vec())
        .map_err(|_| DecodeError("crate version is not UTF-8"))?;
    let (source_hash, experiment_hash) = (r.u64()?, r.u64()?);
    let body_len = r.u64()?;
    if body_len > MAX_BODY {
        return Err(DecodeError("body too long"));
    }
    let fingerprint = ModelFingerprint {
        crate_version,
        source_hash,
        experiment_hash,
    };
    Ok((fingerprint, r.b, body_len))
}

/// The fingerprint of what made a run file, after checking its version and checksum.
pub fn fingerprint(bytes: &[u8]) -> Result<ModelFingerprint, DecodeError> {
    open(bytes).map(|(f, _, _)| f)
}

/// Decodes a run and the fingerprint of what made it; never panics on any bytes.
pub fn decode(bytes: &[u8]) -> Result<(ModelFingerprint, RunResult), DecodeError> {
    let (fingerprint, packed, body_len) = open(bytes)?;
    let run = decode_packed(packed, body_len, QuorumSink::<u32>::Keep)?;
    Ok((fingerprint, run))
}

/// Decodes a run, adding its quorum level changes into `changes` (second-major,
/// `[second * rows + row]`, as long as the counts, or an error) instead of keeping them, mod
/// the sums' width ([`SumWord`]). The returned run's `quorum_levels` are empty. Once every run
/// is added, [`crate::metrics::quorum_levels::counts_of_level_changes`] turns `changes` into the
/// sums of the runs' counts. The merge uses it so that no run's counts are ever held whole and
/// a run costs per change, not per second. An error after some changes were added (only a file
/// with a valid checksum but a bad body) leaves `changes` partly added: the merge then writes
/// nothing. Never panics on any bytes.
pub fn decode_adding_changes<W: SumWord>(
    bytes: &[u8],
    changes: &mut [W],
) -> Result<(ModelFingerprint, RunResult), DecodeError> {
    let (fingerprint, packed, body_len) = open(bytes)?;
    let run = decode_packed(packed, body_len, QuorumSink::AddChanges(changes))?;
    Ok((fingerprint, run))
}

/// [`decode_adding_changes`] into sums other threads add other runs into at the same time:
/// the same sums once every run is added, in whatever order. The sums must have this run's
/// rows and seconds, or it is an error.
pub fn decode_adding_changes_shared<W: SumWord>(
    bytes: &[u8],
    changes: &SharedChanges<'_, W>,
) -> Result<(ModelFingerprint, RunResult), DecodeError> {
    let (fingerprint, packed, body_len) = open(bytes)?;
    let run = decode_packed(packed, body_len, QuorumSink::AddShared(changes))?;
    Ok((fingerprint, run))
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

/// Creates `path` with `bytes` unless it exists, atomically and without replacing it: the
/// bytes go to a temporary file named after this process, which is then hard-linked to
/// `path`. Returns whether this call created it. Concurrent shards writing the same
/// experiment file this way never see a partial file and never overwrite one another.
pub fn write_once(path: &Path, bytes: &[u8]) -> std::io::Result<bool> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos())
        .unwrap_or(0);
    let tmp = path.with_file_name(format!(".{name}.{}.{nanos}.tmp", std::process::id()));
    {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    let linked = fs::hard_link(&tmp, path);
    // The link (if made) holds the bytes; the temporary name is never needed again.
    let _ = fs::remove_file(&tmp);
    match linked {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(false),
        Err(e) => Err(e),
    }
}

/// Reads the file at `path` into `bytes` (emptied first), in the allocation it has.
pub fn read_into(path: &Path, bytes: &mut Vec<u8>) -> std::io::Result<()> {
    bytes.clear();
    std::io::Read::read_to_end(&mut fs::File::open(path)?, bytes).map(|_| ())
}

/// Reads a run file and the fingerprint of what made it.
pub fn read(path: &Path) -> anyhow::Result<(ModelFingerprint, RunResult)> {
    let bytes = fs::read(path)?;
    decode(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::metrics::quorum_levels::counts_of_level_changes;

    /// `counts` in rows of `duration_s` seconds, cells of `n_tau` rows.
    fn coded(counts: &[u16], n_tau: u32, duration_s: u32) -> QuorumLevels {
        let rows = (counts.len() / duration_s.max(1) as usize) as u32;
        QuorumLevels::from_counts(
            counts,
            LevelShape {
                rows,
                n_tau,
                seconds: duration_s,
            },
        )
    }

    /// Counts a run could have ([row * duration + second]): in each cell and second at most
    /// `n`, falling with tau.
    fn draw_counts(
        next: &mut impl FnMut() -> u64,
        cells: usize,
        n_tau: usize,
        duration: usize,
        n: u16,
    ) -> Vec<u16> {
        let mut counts = vec![0u16; cells * n_tau * duration];
        for cell in 0..cells {
            for s in 0..duration {
                let mut c = (next() % (u64::from(n) + 1)) as u16;
                for j in 0..n_tau {
                    counts[(cell * n_tau + j) * duration + s] = c;
                    c -= (next() % (u64::from(c) + 1)) as u16;
                }
            }
        }
        counts
    }

    fn sample(n: u16) -> RunResult {
        RunResult {
            scenario: "hd25".into(),
            run_index: 7,
            n,
            n_configs: 2,
            n_g: 1,
            n_tau: 2,
            duration_s: 3,
            // Cells (config 0, config 1) of taus (0, 1), three seconds each.
            quorum_levels: coded(
                &[
                    n / 4,
                    n / 2,
                    n,
                    0,
                    n / 3,
                    n / 2, // config 0
                    n,
                    n,
                    n / 5,
                    n / 2,
                    0,
                    n / 5, // config 1
                ],
                2,
                3,
            ),
            latency_s: vec![3, 1, 2, 3],
            diversity_sum: vec![1, 2, 3, 4, 5, 6],
            episodes: vec![
                EpisodeBin {
                    cell: 0,
                    length_s: 1,
                    closed: 4,
                    censored: 0,
                },
                EpisodeBin {
                    cell: 3,
                    length_s: 2,
                    closed: 0,
                    censored: 1,
                },
            ],
        }
    }

    fn fp() -> ModelFingerprint {
        ModelFingerprint::current("seed = 1\n")
    }

    #[test]
    fn round_trip_narrow_and_wide() {
        for n in [25, 300, u16::MAX] {
            let r = sample(n);
            let (f, back) = decode(&encode(&r, &fp())).unwrap();
            assert_eq!((f, back), (fp(), r));
        }
    }

    #[test]
    fn round_trip_extremes() {
        let mut r = sample(u16::MAX);
        r.quorum_levels = coded(
            &[u16::MAX, 0, u16::MAX, 7, 0, 0, 1, u16::MAX, 2, 0, 0, 0],
            2,
            3,
        );
        r.diversity_sum = vec![u64::MAX, 0, 1, u64::MAX - 1, 5, 5];
        r.latency_s = vec![u32::MAX, 0, 3, 3];
        r.episodes = vec![
            EpisodeBin {
                cell: 0,
                length_s: 3,
                closed: u32::MAX,
                censored: 0,
            },
            EpisodeBin {
                cell: 0,
                length_s: 9,
                closed: 1,
                censored: 2,
            },
            EpisodeBin {
                cell: 5,
                length_s: 1,
                closed: 0,
                censored: 1,
            },
            EpisodeBin {
                cell: u32::MAX,
                length_s: u32::MAX,
                closed: 1,
                censored: 1,
            },
        ];
        assert_eq!(decode(&encode(&r, &fp())).unwrap().1, r);
    }

    /// The sample's shape: 4 rows (2 cells of 2 taus), 3 seconds.
    const SAMPLE: LevelShape = LevelShape {
        rows: 4,
        n_tau: 2,
        seconds: 3,
    };

    #[test]
    fn added_changes_turn_into_the_sums_of_the_counts() {
        let mut runs = vec![sample(25), sample(u16::MAX)];
        runs[1].quorum_levels = coded(
            &[u16::MAX, 0, u16::MAX, 7, 0, 0, 1, u16::MAX, 2, 0, 0, 0],
            2,
            3,
        );
        let mut changes = vec![0u32; 12];
        for r in &runs {
            let (_, back) = decode_adding_changes(&encode(r, &fp()), &mut changes).unwrap();
            assert!(back.quorum_levels.is_empty());
            assert_eq!(
                RunResult {
                    quorum_levels: r.quorum_levels.clone(),
                    ..back
                },
                *r
            );
        }
        let want: Vec<u32> = (0..12)
            .map(|i| {
                runs.iter()
                    .map(|r| u32::from(r.quorum_levels.counts()[i]))
                    .sum()
            })
            .collect();
        assert_eq!(counts_of_level_changes(&changes, SAMPLE), want);
        let mut short = vec![0u32; 11];
        assert!(decode_adding_changes(&encode(&runs[0], &fp()), &mut short).is_err());
    }

    /// A cell with more robots than the run has is a damaged file's (sums sized for runs x N
    /// rely on it): refused by every reading, kept or added.
    #[test]
    fn counts_above_the_robots_are_refused() {
        let mut r = sample(5);
        r.quorum_levels = coded(&[1, 5, 5, 1, 2, 3, 0, 4, 5, 0, 4, 5], 2, 3);
        assert!(decode(&encode(&r, &fp())).is_ok());
        r.quorum_levels = coded(&[1, 6, 5, 1, 2, 3, 0, 4, 5, 0, 4, 5], 2, 3);
        let file = encode(&r, &fp());
        assert!(decode(&file).is_err());
        assert!(decode_adding_changes(&file, &mut [0u16; 12]).is_err());
        let mut sums = vec![0u32; 12];
        let shared = SharedChanges::new(&mut sums, 4, 2);
        assert!(decode_adding_changes_shared(&file, &shared).is_err());
    }

    /// Changes added mod 2^16 turn into the exact sums whenever they are below 2^16, though
    /// the summed changes wrap on the way (every fall is a change below 0); one run more, whose
    /// sums pass 2^16, and the narrow sums are the wide ones mod 2^16 (why the merge sizes
    /// them for its runs).
    #[test]
    fn narrow_sums_are_exact_below_their_width() {
        let high = u16::MAX / 3;
        let rows = [[high, high, 1], [0, high, 0], [high, 0, high], [1, 0, high]];
        let counts: Vec<u16> = rows.concat();
        let files: Vec<Vec<u8>> = (0..4)
            .map(|k| {
                let mut r = sample(u16::MAX);
                r.run_index = k;
                r.quorum_levels = coded(&counts, 2, 3);
                encode(&r, &fp())
            })
            .collect();
        let (mut narrow, mut wide) = (vec![0u16; 12], vec![0u32; 12]);
        for (k, f) in files.iter().enumerate() {
            decode_adding_changes(f, &mut narrow).unwrap();
            decode_adding_changes(f, &mut wide).unwrap();
            let n = counts_of_level_changes(&narrow, SAMPLE);
            let w = counts_of_level_changes(&wide, SAMPLE);
            let runs = k as u32 + 1;
            assert_eq!(
                w,
                counts
                    .iter()
                    .map(|&c| runs * u32::from(c))
                    .collect::<Vec<_>>()
            );
            let fits = runs * u32::from(high) <= u32::from(u16::MAX);
            assert_eq!(fits, k < 3);
            let n: Vec<u32> = n.into_iter().map(u32::from).collect();
            if fits {
                assert_eq!(n, w, "{runs} runs");
            } else {
                assert_ne!(n, w);
                assert_eq!(n, w.iter().map(|&x| x % 65536).collect::<Vec<_>>());
            }
        }
    }

    /// Runs added into shared sums by two threads at once, in bands of one second, give the
    /// sums a one-thread merge gives; sums of another row count are refused.
    #[test]
    fn shared_changes_add_like_one_thread() {
        let mut next = crate::test_draws::xorshift64(0x5ba7ed);
        let runs: Vec<RunResult> = (0..6u16)
            .map(|k| {
                let mut r = sample(31 + k);
                r.quorum_levels = coded(&draw_counts(&mut next, 2, 2, 3, 31 + k), 2, 3);
                r
            })
            .collect();
        let files: Vec<Vec<u8>> = runs.iter().map(|r| encode(r, &fp())).collect();
        let mut alone = vec![0u32; 12];
        for f in &files {
            decode_adding_changes(f, &mut alone).unwrap();
        }
        let mut together = vec![0u32; 12];
        let shared = SharedChanges::new(&mut together, 4, 4);
        std::thread::scope(|s| {
            for half in files.chunks(3) {
                let shared = &shared;
                s.spawn(move || {
                    for f in half {
                        let (_, back) = decode_adding_changes_shared(f, shared).unwrap();
                        assert!(back.quorum_levels.is_empty());
                    }
                });
            }
        });
        let mut other_rows = vec![0u32; 12];
        let misfit = SharedChanges::new(&mut other_rows, 3, 3);
        assert!(decode_adding_changes_shared(&files[0], &misfit).is_err());
        drop((shared, misfit));
        assert_eq!(together, alone);
        let want: Vec<u32> = (0..12)
            .map(|i| {
                runs.iter()
                    .map(|r| u32::from(r.quorum_levels.counts()[i]))
                    .sum()
            })
            .collect();
        assert_eq!(counts_of_level_changes(&together, SAMPLE), want);
    }

    /// Rows of repeats, of changes every second, and of both, each with a count returning to a
    /// previous one, read back; so do runs of one second.
    #[test]
    fn level_coding_round_trips_every_row_shape() {
        let mut r = sample(25);
        r.duration_s = 5;
        let counts = [
            3, 3, 3, 3, 3, // one change, then repeats to the end
            0, 0, 0, 0, 0, // all repeats of the start
            9, 9, 0, 0, 9, // back to 0 and up again
            1, 2, 0, 0, 5, // a change every second but two
        ];
        r.quorum_levels = coded(&counts, 2, 5);
        r.latency_s = vec![5; 4];
        r.diversity_sum = vec![0; 10];
        assert_eq!(decode(&encode(&r, &fp())).unwrap().1, r);
        r.duration_s = 1;
        r.quorum_levels = coded(&[5, 0, 7, 7], 2, 1);
        r.diversity_sum = vec![0; 2];
        assert_eq!(decode(&encode(&r, &fp())).unwrap().1, r);
    }

    /// The kept body buffer and compression context write the bytes that a fresh body and
    /// `zstd::bulk::compress` did before them, run after run: large, small, large again, one
    /// context and buffer passed from run to run and each file in a used buffer.
    #[test]
    fn kept_contexts_write_the_bytes_of_fresh_ones() {
        let fresh = |r: &RunResult| -> Vec<u8> {
            let body = encode_body_of(r);
            let packed = zstd::bulk::compress(&body, ZSTD_LEVEL).unwrap();
            let mut b = MAGIC.to_vec();
            let f = fp();
            b.extend_from_slice(&(f.crate_version.len() as u32).to_le_bytes());
            b.extend_from_slice(f.crate_version.as_bytes());
            b.extend_from_slice(&f.source_hash.to_le_bytes());
            b.extend_from_slice(&f.experiment_hash.to_le_bytes());
            b.extend_from_slice(&(body.len() as u64).to_le_bytes());
            b.extend_from_slice(&packed);
            let h = checksum(&b);
            b.extend_from_slice(&h.to_le_bytes());
            b
        };
        let mut next = crate::test_draws::xorshift64(0xc0ffee);
        let mut large = sample(100);
        (large.n_configs, large.n_g, large.n_tau, large.duration_s) = (3, 5, 7, 900);
        let counts = draw_counts(&mut next, 3 * 5, 7, 900, 100);
        large.quorum_levels = coded(&counts, 7, 900);
        large.latency_s = vec![900; 3 * 5 * 7];
        large.diversity_sum = (0..3 * 900).map(|_| next() % 5000).collect();
        let mut file = vec![0xaa; 100];
        for r in [&large, &sample(25), &large, &sample(7)] {
            encode_into(r, &fp(), &mut file);
            assert_eq!(file, fresh(r));
            assert_eq!(decode(&file).unwrap().1, *r);
        }
        // A context left mid-frame by a body that ends early (a header claiming one byte more,
        // checksummed) reads the next file as a fresh one would.
        encode_into(&large, &fp(), &mut file);
        let mut short = file[..file.len() - 8].to_vec();
        let at = short.len()
            - zstd::bulk::compress(&encode_body_of(&large), ZSTD_LEVEL)
                .unwrap()
                .len()
            - 8;
        let claimed = u64::from_le_bytes(short[at..at + 8].try_into().unwrap()) + 1;
        short[at..at + 8].copy_from_slice(&claimed.to_le_bytes());
        let h = checksum(&short);
        short.extend_from_slice(&h.to_le_bytes());
        for _ in 0..3 {
            assert!(decode(&short).is_err());
            assert_eq!(decode(&file).unwrap().1, large);
        }
    }

    fn encode_body_of(r: &RunResult) -> Vec<u8> {
        let mut body = Vec::new();
        encode_body(r, &mut body);
        body
    }

    /// Levels coded in a shape other than the run's (a run put together by hand) are coded
    /// again in the run's, and read back as the same counts.
    #[test]
    fn levels_of_another_shape_are_coded_again() {
        let mut r = sample(25);
        let counts = r.quorum_levels.counts();
        for (n_tau, seconds) in [(1, 12), (1, 3)] {
            r.quorum_levels = coded(&counts, n_tau, seconds);
            assert_eq!(r.quorum_levels.counts(), counts);
            let back = decode(&encode(&r, &fp())).unwrap().1;
            assert_eq!(
                back.quorum_levels,
                coded(&counts, 2, 3),
                "{n_tau} {seconds}"
            );
        }
    }

    #[test]
    fn the_fingerprint_names_the_build_and_the_experiment() {
        let a = ModelFingerprint::current("seed = 1\n");
        assert_eq!(a.crate_version, env!("CARGO_PKG_VERSION"));
        assert_ne!(a.source_hash, 0);
        assert_ne!(a, ModelFingerprint::current("seed = 2\n"));
        let other_build = ModelFingerprint {
            source_hash: a.source_hash ^ 1,
            ..a.clone()
        };
        assert_eq!(
            decode(&encode(&sample(25), &other_build)).unwrap().0,
            other_build
        );
    }

    #[test]
    fn the_old_format_is_refused() {
        for old in [2, 6] {
            let mut b = encode(&sample(25), &fp());
            b[7] = old;
            assert_eq!(
                decode(&b).unwrap_err(),
                DecodeError("not a run file of this version")
            );
        }
    }

    #[test]
    fn write_once_never_replaces() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("experiment.toml");
        assert!(write_once(&p, b"first").unwrap());
        assert!(!write_once(&p, b"second").unwrap());
        assert_eq!(fs::read(&p).unwrap(), b"first");
        // No temporary file is left behind.
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn damage_is_detected() {
        let b = encode(&sample(25), &fp());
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
