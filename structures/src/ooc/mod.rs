//! The out-of-core machinery shared by `wald`, `treelet` and `grid`: a paged, memory-mapped
//! file, a bit per page saying what is in memory, two ways of loading pages under a memory
//! budget, and a trace of every read.
//!
//! # Parts and the mechanisms they model
//!
//! * [`PageTable`]: one presence bit per page; the test is a single atomic load. It is the
//!   paper's **bit-table** ("for every memory-page this bit-table has an entry that is covered
//!   by the mmaped file", Friedrich et al. 2007, §4) and the presence check of **Wald's MMU**.
//! * [`PagedFile`]: a read-only `memmap2` mapping cut into pages (4 KiB by default, the
//!   paper's page), with [`PagedFile::fetch`] doing the real I/O, [`PagedFile::evict`]
//!   (`madvise(MADV_DONTNEED)`) and [`PagedFile::drop_from_page_cache`]
//!   (`posix_fadvise(POSIX_FADV_DONTNEED)`) for cold-cache runs.
//! * [`IoTrace`]: every read as `(t, offset, len, tag)`, for analysis and disk-model replay;
//!   [`IoTrace::write_csv`].
//! * [`Loader`]: the **MMU of Wald et al. 2005 / Dietrich et al.**: render threads ask
//!   [`Loader::access`] at every node visit and voxel access; on a miss they
//!   [`Loader::request`] the page into a priority queue and end the ray as
//!   [`crate::Outcome::Missing`], never blocking; a loader thread fetches pages
//!   asynchronously, smallest priority first, and marks them present.
//! * [`BlockingCache`]: **DeMarle et al.'s DataServer** (2003) for `grid`: a ray that touches a
//!   brick not present requests it and waits; exactly one thread reads a page while others
//!   asking for it wait, and threads asking for other pages go on. It also fits the paper's
//!   treelet loader: its sweep thread calls [`BlockingCache::load_range`] for each
//!   treelet in breadth-first file order (it needs a treelet's bytes to decide on its
//!   children), while render threads only test bits and never block.
//! * [`Sweeper`]: **the paper's loader thread** (Friedrich et al. 2007, §3.2.2), without
//!   what is the structure's: a thread that makes levels complete one after another for the
//!   current query, each by a [`SweepStep`] the structure plugs in, publishes the count of
//!   complete levels for the render threads, and starts over when the query changes
//!   ([`Sweeper::prepare`] stops the running sweep and waits for it, has the top level
//!   loaded, then hands over the new query).
//!
//! Both front ends keep the pages present within a memory budget ([`CacheConfig::budget_bytes`],
//! counted in whole pages) by evicting the least recently used page before a read would exceed
//! it, and count what they did ([`IoStats`]). I/O errors never panic: the first one is kept
//! ([`Loader::error`], [`BlockingCache::error`]) and the page stays absent. A panic on a
//! loading thread (a bug) is caught there and surfaces the same way, at once
//! ([`LoadError::Panicked`], [`Sweeper::panicked`]); the thread ends, and waiting for it
//! ([`Loader::wait_idle`], [`Sweeper::wait_complete`]) returns.
//!
//! # A structure on top
//!
//! A structure lays its data out in pages of one file, opens it as a [`PagedFile`], and wraps
//! it in a [`Loader`] (non-blocking) or a [`BlockingCache`] (blocking). Each frame it calls
//! `advance_epoch` once; in traversal it asks `access(page)` before touching a page and reads
//! the bytes through `file().bytes(..)`. `wald` requests a missing page with its tree depth as
//! priority and returns `Missing`; `treelet` sweeps its file breadth-first with
//! [`BlockingCache::load_range`] in the step it gives a [`Sweeper`], which tells render
//! threads which levels are complete; `grid` calls
//! [`BlockingCache::get_or_load`]. Counters: every `access` is an `mmu_requests`, every
//! `false` an `mmu_misses` ([`crate::RayCounters`]).
//!
//! # Memory ordering
//!
//! A loading thread first brings the page into the mapping ([`PagedFile::fetch`]), and only
//! then sets the page's bit with a `Release`
//! store. A render thread tests the bit with an `Acquire` load, so once it sees the bit it also
//! sees everything the loader did before. Clearing a bit guards nothing and needs no care: the
//! mapping is read-only, shared and stays mapped, so a page dropped while a thread reads it is
//! simply faulted in again from the file, with the same bytes. The presence bit says "reading
//! this costs no I/O", not "this memory is valid": every byte of the mapping is always valid.
//!
//! The [`Loader`]'s deduplication uses a second bit per page, *queued*: a request tests the
//! presence bit, then atomically sets the queued bit, and only the thread that set it takes the
//! queue lock. The loader clears the queued bit after setting the presence bit, so a request
//! racing with the load sees one of the two set, or queues a duplicate that the loader drops
//! when it finds the page present.
//!
//! # What is approximated
//!
//! * **LRU by CLOCK.** Render threads note a page's use as the current epoch (a frame
//!   counter, [`Loader::advance_epoch`]) in a per-page `AtomicU32`, written with `Relaxed` only
//!   when it differs. To evict, a CLOCK hand compares the next 32 present pages and evicts the
//!   one whose last use is oldest (on a tie, the first after the hand). So ages are in frames,
//!   not accesses, and with more than 32 pages present the victim is the least recently used
//!   of a window, not of all pages.
//! * **Budget in pages.** A short last page counts as a whole page.
//! * **Batching.** The [`Loader`] merges queued adjacent pages into one read (up to
//!   [`CacheConfig::max_batch_pages`]), so a page may be read before higher-priority ones.
//!
//! # Loading is real I/O
//!
//! [`PagedFile::fetch`] populates the mapping with `madvise(MADV_POPULATE_READ)` (the kernel
//! reads what is not cached and maps it, no copy), or, where that fails, reads with `pread`
//! and then touches the mapping: either way a cold page cache costs disk time, and the
//! [`IoTrace`] times are those of real reads. [`PagedFile::will_need`] lets a loader announce
//! what it reads next (`treelet` does, a window of runs ahead). For cold runs, call
//! [`PagedFile::drop_from_page_cache`] before loading starts. A page evicted but read anyway
//! (a thread still holding its bytes) is faulted in by the kernel without being traced.

#![deny(unsafe_code)]

mod blocking;
mod loader;
mod page_table;
mod paged_file;
mod pager;
mod sweep;
mod sync;
mod trace;

use std::path::PathBuf;
use std::sync::Arc;

pub use blocking::BlockingCache;
pub use loader::Loader;
pub use page_table::PageTable;
pub use paged_file::PagedFile;
pub use sweep::{StepOutcome, Sweep, SweepStatus, SweepStep, Sweeper};
pub use trace::{IoEvent, IoTrace};

use crate::accel::StructureError;

/// How a [`Loader`] or [`BlockingCache`] loads.
#[derive(Clone, Debug)]
pub struct CacheConfig {
    /// Most bytes of pages present at once, counted in whole pages (at least one page);
    /// `None`: no limit.
    pub budget_bytes: Option<u64>,
    /// The [`Loader`] merges up to this many adjacent queued pages into one read (1: none).
    pub max_batch_pages: usize,
    /// Recorded with every read in the trace (e.g. which file of a structure).
    pub tag: u32,
    /// The trace to record into, e.g. one shared by a structure's files; a new one if `None`.
    pub trace: Option<Arc<IoTrace>>,
    /// Start a [`Loader`] paused: requests are queued but not served until
    /// [`Loader::resume`] (makes the order of loads deterministic in tests).
    pub start_paused: bool,
    /// Checksums to verify pages against as they are read (`None`: not verified). A page that
    /// fails stays absent and is a [`LoadError::Corrupt`].
    pub crcs: Option<PageCrcs>,
}

/// The CRC-32 of every page of a run of pages, checked when a page is loaded: a structure
/// stores them in a table covered by its header's checksum and hands them to its
/// [`Loader`] or [`BlockingCache`], so no corrupted page is ever marked present.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PageCrcs {
    /// The first page covered; pages before it (and after the table's end) are not checked.
    pub first: usize,
    /// CRC-32 of pages `first..first + crcs.len()`.
    pub crcs: Arc<[u32]>,
}

impl PageCrcs {
    /// Whether `bytes`, the contents of `page`, match its checksum (pages not covered do).
    #[inline]
    pub fn matches(&self, page: usize, bytes: &[u8]) -> bool {
        match page.checked_sub(self.first).and_then(|i| self.crcs.get(i)) {
            Some(&crc) => crc32fast::hash(bytes) == crc,
            None => true,
        }
    }

    /// Read a table of little-endian u32 checksums (`bytes`, a multiple of 4) for pages from
    /// `first` on.
    pub fn from_le_bytes(first: usize, bytes: &[u8]) -> PageCrcs {
        PageCrcs {
            first,
            crcs: bytes
                .chunks_exact(4)
                .map(|c| u32::from_le_bytes(c.try_into().expect("4 bytes")))
                .collect(),
        }
    }
}

impl Default for CacheConfig {
    fn default() -> Self {
        CacheConfig {
            budget_bytes: None,
            max_batch_pages: 16,
            tag: 0,
            trace: None,
            start_paused: false,
            crcs: None,
        }
    }
}

/// What a [`Loader`] or [`BlockingCache`] did so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct IoStats {
    /// Pages read and marked present.
    pub pages_loaded: u64,
    /// Pages evicted to stay within the budget.
    pub pages_evicted: u64,
    /// Bytes read from the file.
    pub bytes_read: u64,
    /// Reads (one per batch of adjacent pages).
    pub reads: u64,
    /// [`Loader`]: requests that queued a page (duplicates not counted). [`BlockingCache`]:
    /// calls that found a page absent and loaded or waited for it.
    pub misses: u64,
}

/// Why a page could not be loaded.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum LoadError {
    #[error("{path}: page {page} is beyond the end ({pages} pages)")]
    OutOfRange {
        path: PathBuf,
        page: usize,
        pages: usize,
    },
    #[error("{path}: reading pages {first}..{end}: {message}")]
    Io {
        path: PathBuf,
        first: usize,
        end: usize,
        kind: std::io::ErrorKind,
        message: String,
    },
    #[error("{path}: page {page} fails its checksum: the file is corrupted")]
    Corrupt { path: PathBuf, page: usize },
    /// The loading thread panicked (a bug); it has ended and loads nothing more.
    #[error("{path}: the loader thread panicked: {message}")]
    Panicked { path: PathBuf, message: String },
}

/// The message of a panic's payload (`panic!` with a literal or with a format string).
pub(crate) fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    match (
        payload.downcast_ref::<&str>(),
        payload.downcast_ref::<String>(),
    ) {
        (Some(s), _) => (*s).to_string(),
        (_, Some(s)) => s.clone(),
        _ => "(no message)".to_string(),
    }
}

impl From<LoadError> for StructureError {
    fn from(e: LoadError) -> StructureError {
        match e {
            LoadError::OutOfRange { .. } | LoadError::Panicked { .. } => {
                StructureError::Invalid(e.to_string())
            }
            LoadError::Corrupt { path, page } => StructureError::Format {
                path,
                why: format!("page {page} fails its checksum: the file is corrupted"),
            },
            LoadError::Io {
                path,
                first,
                end,
                kind,
                message,
            } => StructureError::Io {
                path,
                source: std::io::Error::new(kind, format!("pages {first}..{end}: {message}")),
            },
        }
    }
}
