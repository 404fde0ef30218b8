//! Run-sized buffers kept between the runs of a process, so that each run (simulated, written
//! or merged) does not map and fault in megabytes of fresh zeroed pages (host-sim returns large
//! blocks to the system at once, see `main.rs`).

use std::sync::Mutex;

/// At most this many buffers of a kind are kept (two per worker of a 4-thread sweep).
pub(crate) const KEEP: usize = 8;

/// Spare buffers of one kind.
pub(crate) struct Spare<T>(Mutex<Vec<Vec<T>>>);

/// The accumulator's block of seconds.
pub(crate) static BLOCKS: Spare<u16> = Spare(Mutex::new(Vec::new()));
/// The accumulator's closed-episode histogram.
pub(crate) static EPISODE_HISTS: Spare<u32> = Spare(Mutex::new(Vec::new()));
/// A finished run's episode bins ([`crate::metrics::RunResult::episodes`]).
pub(crate) static EPISODE_LISTS: Spare<crate::metrics::EpisodeBin> = Spare(Mutex::new(Vec::new()));
/// The coded changes of each block of seconds, while a run goes.
pub(crate) static BLOCK_CHANGES: Spare<u8> = Spare(Mutex::new(Vec::new()));
/// Where each row's part of a block's coded changes ends, while a run goes.
pub(crate) static BLOCK_ENDS: Spare<usize> = Spare(Mutex::new(Vec::new()));
/// A finished run's coded changes ([`crate::metrics::RunResult::quorum_changes`]).
pub(crate) static RUN_CHANGES: Spare<u8> = Spare(Mutex::new(Vec::new()));
/// A run file's uncompressed body, while it is written ([`crate::runfile`]).
pub(crate) static RUN_FILE_BODIES: Spare<u8> = Spare(Mutex::new(Vec::new()));
/// A run file's bytes, while it is written or read.
pub(crate) static RUN_FILES: Spare<u8> = Spare(Mutex::new(Vec::new()));

/// Run files' compression contexts ([`crate::runfile::encode_into`]): a fresh one maps and
/// zeroes its tables for every run.
pub(crate) static COMPRESSORS: Mutex<Vec<zstd::bulk::Compressor<'static>>> = Mutex::new(Vec::new());

/// Run files' decompression contexts ([`crate::runfile`]'s readers), likewise.
pub(crate) static DECOMPRESSORS: Mutex<Vec<zstd::zstd_safe::DCtx<'static>>> =
    Mutex::new(Vec::new());

/// Frees every kept buffer and context; the sweep calls it before the merge, which needs the memory.
pub(crate) fn release_all() {
    RUN_CHANGES.clear();
    BLOCK_CHANGES.clear();
    BLOCK_ENDS.clear();
    EPISODE_LISTS.clear();
    BLOCKS.clear();
    EPISODE_HISTS.clear();
    RUN_FILE_BODIES.clear();
    RUN_FILES.clear();
    if let Ok(mut kept) = COMPRESSORS.lock() {
        kept.clear();
    }
    if let Ok(mut kept) = DECOMPRESSORS.lock() {
        kept.clear();
    }
}

impl<T: Copy + Default> Spare<T> {
    /// A buffer of `len` elements: all zero if `zeroed`, else of unspecified values.
    pub(crate) fn take(&self, len: usize, zeroed: bool) -> Vec<T> {
        let kept = self.0.lock().ok().and_then(|mut v| v.pop());
        let mut v = kept.unwrap_or_default();
        if zeroed {
            v.clear();
        } else {
            v.truncate(len);
        }
        v.resize(len, T::default());
        v
    }

    /// Keeps `v` for a later [`Spare::take`] (if fewer than `KEEP` are kept).
    pub(crate) fn give(&self, v: Vec<T>) {
        if v.capacity() == 0 {
            return;
        }
        if let Ok(mut kept) = self.0.lock() {
            if kept.len() < KEEP {
                kept.push(v);
            }
        }
    }

    /// Frees every kept buffer.
    pub(crate) fn clear(&self) {
        if let Ok(mut kept) = self.0.lock() {
            kept.clear();
        }
    }
}
