//! The out-of-core machinery shared by `wald`, `treelet` and `grid`: a paged file read into
//! memory of its own, a bit per page saying what is in memory, two ways of loading pages
//! under a memory budget, and a trace of every read.
//!
//! # Parts and the mechanisms they model
//!
//! * [`PageTable`]: one presence bit per page; the test is a single atomic load. It is the
//!   paper's **bit-table** ("for every memory-page this bit-table has an entry that is covered
//!   by the mmaped file", Friedrich et al. 2007, §4) and the presence check of **Wald's MMU**.
//! * [`PagedFile`]: a file cut into pages (4 KiB by default, the paper's page) and a private
//!   anonymous mapping of the file's length: byte `o` of the file is at byte `o` of the
//!   mapping once its page was read. [`PagedFile::fetch`] `pread`s pages into it,
//!   [`PagedFile::evict`] (`madvise(MADV_DONTNEED)`) frees them, and
//!   [`PagedFile::drop_from_page_cache`] (`posix_fadvise(POSIX_FADV_DONTNEED)`) makes the next
//!   reads cold; [`PagedFile::resident_bytes`] measures what is resident.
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
//! # The budget is resident memory
//!
//! `--memory B` bounds the bytes of pages present, and those are the bytes resident: pages
//! live in a private anonymous mapping (`MADV_NOHUGEPAGE`) into which the loader `pread`s the
//! pages it brings in, and eviction (`MADV_DONTNEED`) frees exactly those pages. So the
//! mapping's resident set is the pages present, to the operating-system page (4 KiB), plus
//! at most the pages being read. (Before, pages were brought into a shared file mapping with
//! `MADV_POPULATE_READ`: the kernel mapped whole large folios of the page cache around each
//! page and `MADV_DONTNEED` of one 4 KiB page freed little, so `wald --memory 8M` on `rm`
//! 256³ had 21 MB of the file's mapping resident, and `treelet --memory 40M` 73 MB with 34 MB
//! counted.) The addressing stays one base pointer plus the file offset, so the hot paths do
//! not change; what a read costs is one copy from the page cache (the kernel's readahead
//! still fills the page cache, which is not this process's memory). A file truncated or
//! rewritten underneath cannot raise `SIGBUS` any more: a short `pread` is an `UnexpectedEof`
//! error naming the file, a rewritten page fails its checksum. Pages smaller than the
//! operating system's (`grid`'s bricks of 64 bytes) are grouped: `grid` reads and evicts its
//! bricks in pages of 4 KiB, each brick still checked by its own CRC
//! ([`PageCrcs::per_unit`]).
//!
//! # A structure on top
//!
//! A structure lays its data out in pages of one file, opens it as a [`PagedFile`], and wraps
//! it in a [`Loader`] (non-blocking) or a [`BlockingCache`] (blocking). Each frame it calls
//! `advance_epoch` once, between frames; in traversal it asks `access(page)` before touching a
//! page and reads the bytes through `file().bytes(..)` (`unsafe`: the rules below).
//! `wald` requests a missing page with its tree depth as priority and returns `Missing`;
//! `treelet` sweeps its file breadth-first with [`BlockingCache::load_range`] in the step it
//! gives a [`Sweeper`], which tells render threads which levels are complete; `grid` calls
//! [`BlockingCache::get_or_load`], which pins the page while its [`PageRef`] lives. Counters:
//! every `access` is an `mmu_requests`, every `false` an `mmu_misses`
//! ([`crate::RayCounters`]).
//!
//! # Reading bytes: what keeps a page while it is read
//!
//! Loading writes a page (`pread` into the mapping) and evicting makes it zero, so a reader
//! must hold bytes only of pages that are present and stay so while it reads. Two rules keep
//! them, one per way of reading:
//!
//! * **Kept for the epoch** ([`Loader`], and a [`BlockingCache`] with
//!   [`CacheConfig::keep_epoch`], `treelet`'s): a page used in the current epoch is never
//!   evicted. `access` stores the epoch in the page's slot (`SeqCst`, only when it changes),
//!   then loads the presence bit (`SeqCst`); an eviction clears the bit (`SeqCst`), then loads
//!   the slot and the epoch (`SeqCst`) and, if the page was used in this epoch, sets the bit
//!   again without touching the bytes. In the single total order of `SeqCst` accesses either
//!   the reader sees the bit cleared (a miss) or the eviction sees the use. Epochs advance
//!   only between frames (the renderer's `frame_start`), when no reader holds bytes, so a
//!   reader may keep what it saw present until its frame ends. When every page within the
//!   budget was used in this epoch, nothing is evicted: the loader stops until the next
//!   epoch ([`LoadError::NoRoom`], not an error of the file), and rays that need more stay
//!   missing for a round. `treelet`'s epoch is its query: the sweep notes every page the
//!   current query needs, and pages of earlier iso-values are evicted least recently queried
//!   first.
//! * **Pinned** (a [`BlockingCache`], `grid`'s): [`BlockingCache::get_or_load`] increments
//!   the page's pin count (`SeqCst`) and then tests the bit (`SeqCst`); an eviction clears the
//!   bit, then loads the pin count, and gives the page back if it is pinned. A thread waiting
//!   for room while all pages are pinned is woken when a pin goes. A thread must not hold a
//!   pin while it waits for room (`grid` drops a brick's pin before it asks for the next).
//!
//! Loads take only absent pages, under the budget's lock, which an eviction holds while it
//! may give a page back: so no load writes a page a reader holds.
//!
//! # Memory ordering of loads
//!
//! A loading thread first reads the page into the mapping ([`PagedFile::fetch`]), and only
//! then sets the page's bit with a `Release` store. A render thread tests the bit with an
//! `Acquire` (or `SeqCst`) load, so once it sees the bit it also sees the bytes.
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
//!   counter, [`Loader::advance_epoch`]) in a per-page `AtomicU32`, written only when it
//!   differs. To evict, a CLOCK hand compares the next 32 evictable present pages and evicts
//!   the one whose last use is oldest (on a tie, the first after the hand). So ages are in
//!   frames, not accesses, and with more than 32 pages evictable the victim is the least
//!   recently used of a window, not of all pages.
//! * **Budget in pages.** A short last page counts as a whole page.
//! * **Batching.** The [`Loader`] merges queued adjacent pages into one read (up to
//!   [`CacheConfig::max_batch_pages`]), so a page may be read before higher-priority ones.
//!
//! # Loading is real I/O
//!
//! [`PagedFile::fetch`] reads with `pread` (the kernel reads what is not cached): a cold page
//! cache costs disk time, and the [`IoTrace`] times are those of real reads.
//! [`PagedFile::will_need`] lets a loader announce what it reads next (`treelet` does, a
//! window of runs ahead). For cold runs, call [`PagedFile::drop_from_page_cache`] before
//! loading starts.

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
pub use blocking::PageRef;
pub use loader::Loader;
pub use page_table::PageTable;
pub use paged_file::{PageView, PagedFile};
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
    /// [`BlockingCache`]: keep the pages used in the current epoch (readers test bits, as
    /// `treelet`'s do, and do not pin) instead of the pages pinned by
    /// [`BlockingCache::get_or_load`]. A [`Loader`] always keeps by epoch.
    pub keep_epoch: bool,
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
    /// Bytes covered by each checksum, a whole fraction of the page size (`None`: a page).
    /// E.g. `grid`'s checksums are per brick, several bricks to a page: `first` and the
    /// table then count units, not pages.
    pub unit: Option<usize>,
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
            unit: None,
        }
    }

    /// The same checksums, each covering `unit` bytes (`first` counts units).
    pub fn per_unit(self, unit: usize) -> PageCrcs {
        PageCrcs {
            unit: Some(unit.max(1)),
            ..self
        }
    }

    /// Whether `bytes`, the contents of `page` with pages of `page_size` bytes, match their
    /// checksums (one per page, or one per unit).
    pub fn matches_page(&self, page: usize, page_size: usize, bytes: &[u8]) -> bool {
        match self.unit {
            None => self.matches(page, bytes),
            Some(unit) => {
                let first = page * page_size / unit;
                bytes
                    .chunks(unit)
                    .enumerate()
                    .all(|(k, b)| self.matches(first + k, b))
            }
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
            keep_epoch: false,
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
    /// Every page within the budget is kept for the current epoch (used in this frame): the
    /// page can be loaded in a later one. Not an error of the file, and not recorded.
    #[error("{path}: no room: all {pages} pages of the budget are in use in this frame")]
    NoRoom { path: PathBuf, pages: usize },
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
            LoadError::OutOfRange { .. }
            | LoadError::Panicked { .. }
            | LoadError::NoRoom { .. } => StructureError::Invalid(e.to_string()),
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

/// The [`OutOfCore`](crate::accel::OutOfCore) methods of a structure that are its pages'
/// front end's, a [`Loader`] or a [`BlockingCache`] in the field `$pages`: a frame starts by
/// advancing its epoch, and its trace, the resident bytes of its mapping and its first error
/// are the structure's. Used inside the structure's `impl OutOfCore` (`wald`, `grid`).
macro_rules! front_end_methods {
    ($pages:ident) => {
        fn frame_start(&self) {
            self.$pages.advance_epoch();
        }

        fn io_trace(&self) -> &$crate::ooc::IoTrace {
            self.$pages.trace()
        }

        fn mapping_resident_bytes(&self) -> Option<u64> {
            self.$pages.file().resident_bytes()
        }

        fn load_error(&self) -> Option<String> {
            self.$pages.error().map(|e| e.to_string())
        }
    };
}
pub(crate) use front_end_methods;

/// `Debug` for a structure over a file of its own (`Name<T>` with fields `path` and
/// `header`): the path and the header, nothing of what is loaded.
macro_rules! debug_path_and_header {
    ($name:ident) => {
        impl<T: $crate::volume::Voxel> std::fmt::Debug for $name<T> {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.debug_struct(stringify!($name))
                    .field("path", &self.path)
                    .field("header", &self.header)
                    .finish()
            }
        }
    };
}
pub(crate) use debug_path_and_header;

/// `Debug` for a pages' front end (`Loader`, `BlockingCache`): its file, the pages present and
/// what it read so far.
macro_rules! debug_front_end {
    ($name:ident) => {
        impl std::fmt::Debug for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.debug_struct(stringify!($name))
                    .field("file", &self.file().path())
                    .field("present", &self.pages().count_present())
                    .field("stats", &self.stats())
                    .finish()
            }
        }
    };
}
pub(crate) use debug_front_end;
