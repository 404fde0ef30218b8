//! Run-sized buffers kept between the runs of a process, so that each run (simulated, written
//! or merged) does not map and fault in megabytes of fresh zeroed pages (host-sim returns large
//! blocks to the system at once, see `main.rs`).

use std::sync::Mutex;

/// At most this many buffers of a kind are kept (two per worker of a 4-thread sweep).
const KEEP: usize = 8;

/// Values of one kind kept for later, at most [`KEEP`] of them.
pub(crate) struct Kept<T>(Mutex<Vec<T>>);

impl<T> Kept<T> {
    pub(crate) const fn new() -> Self {
        Kept(Mutex::new(Vec::new()))
    }

    /// A kept value, if any.
    pub(crate) fn pop(&self) -> Option<T> {
        self.0.lock().ok().and_then(|mut kept| kept.pop())
    }

    /// Keeps `v` (if fewer than `KEEP` are kept).
    pub(crate) fn keep(&self, v: T) {
        if let Ok(mut kept) = self.0.lock() {
            if kept.len() < KEEP {
                kept.push(v);
            }
        }
    }

    /// Frees every kept value.
    pub(crate) fn clear(&self) {
        if let Ok(mut kept) = self.0.lock() {
            kept.clear();
        }
    }
}

/// Spare buffers of one kind.
pub(crate) struct Spare<T>(Kept<Vec<T>>);

/// The accumulator's closed-episode histogram.
pub(crate) static EPISODE_HISTS: Spare<u32> = Spare(Kept::new());
/// A finished run's episode bins ([`crate::metrics::RunResult::episodes`]).
pub(crate) static EPISODE_LISTS: Spare<crate::metrics::EpisodeBin> = Spare(Kept::new());
/// A finished run's coded changes ([`crate::metrics::RunResult::quorum_levels`]).
pub(crate) static RUN_CHANGES: Spare<u8> = Spare(Kept::new());
/// A run file's uncompressed body, while it is written ([`crate::runfile`]).
pub(crate) static RUN_FILE_BODIES: Spare<u8> = Spare(Kept::new());
/// A run file's bytes, while it is written or read.
pub(crate) static RUN_FILES: Spare<u8> = Spare(Kept::new());

/// Run files' compression contexts ([`crate::runfile::encode_into`]): a fresh one maps and
/// zeroes its tables for every run.
pub(crate) static COMPRESSORS: Kept<zstd::bulk::Compressor<'static>> = Kept::new();

/// Run files' decompression contexts ([`crate::runfile`]'s readers), likewise.
pub(crate) static DECOMPRESSORS: Kept<zstd::zstd_safe::DCtx<'static>> = Kept::new();

/// Frees every kept buffer and context: the sweep calls it before the merge, and the merge
/// after each scenario's decoding, as what follows needs the memory.
pub(crate) fn release_all() {
    RUN_CHANGES.clear();
    EPISODE_LISTS.clear();
    EPISODE_HISTS.clear();
    RUN_FILE_BODIES.clear();
    RUN_FILES.clear();
    COMPRESSORS.clear();
    DECOMPRESSORS.clear();
}

impl<T: Copy + Default> Spare<T> {
    /// A buffer of `len` elements: all zero if `zeroed`, else of unspecified values.
    pub(crate) fn take(&self, len: usize, zeroed: bool) -> Vec<T> {
        let mut v = self.0.pop().unwrap_or_default();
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
        if v.capacity() > 0 {
            self.0.keep(v);
        }
    }

    /// Frees every kept buffer.
    pub(crate) fn clear(&self) {
        self.0.clear();
    }
}
