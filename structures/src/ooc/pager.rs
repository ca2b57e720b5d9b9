//! The core shared by [`super::Loader`] and [`super::BlockingCache`]: a file, its presence
//! bits, the per-page last-use epochs, the memory budget with CLOCK eviction, the trace,
//! statistics and the first error. Not public: the two front ends decide who may load a page.

use std::ops::Range;
use std::sync::Arc;

use super::sync::{AtomicU32, AtomicU64, Condvar, Mutex, MutexGuard, Ordering};

use super::{CacheConfig, IoStats, IoTrace, LoadError, PageCrcs, PageTable, PagedFile};
use crate::accel::StructureError;

/// How many present pages past the CLOCK hand one eviction compares (see [`Pager::victim`]).
const CANDIDATES: usize = 32;

pub(crate) struct Pager {
    pub(crate) file: PagedFile,
    pub(crate) present: PageTable,
    /// Last epoch each page was used in (written by render threads, Relaxed).
    epochs: Vec<AtomicU32>,
    /// The current epoch (frame).
    epoch: AtomicU32,
    /// Most pages reserved at once (`usize::MAX`: no budget).
    budget_pages: usize,
    clock: Mutex<Clock>,
    /// Signalled when a reservation may succeed now (a load finished or failed); only waited on
    /// when every reserved page is still being read.
    freed: Condvar,
    pub(crate) trace: Arc<IoTrace>,
    tag: u32,
    /// Checksums pages are verified against when read.
    crcs: Option<PageCrcs>,
    pages_loaded: AtomicU64,
    pages_evicted: AtomicU64,
    bytes_read: AtomicU64,
    reads: AtomicU64,
    pub(crate) misses: AtomicU64,
    error: Mutex<Option<LoadError>>,
}

struct Clock {
    hand: usize,
    /// Pages present or being read: never more than `budget_pages`.
    reserved: usize,
    /// Threads waiting on `freed`.
    waiting: usize,
}

/// Lock a mutex whose data stays consistent even if a holder panicked.
pub(crate) fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Pager {
    pub(crate) fn new(file: PagedFile, config: &CacheConfig) -> Result<Pager, StructureError> {
        let pages = file.page_count();
        let budget_pages = match config.budget_bytes {
            None => usize::MAX,
            Some(b) => usize::try_from(b / file.page_size() as u64).unwrap_or(usize::MAX),
        };
        if budget_pages == 0 && pages > 0 {
            return Err(StructureError::Invalid(format!(
                "a memory budget of {} bytes is smaller than one page of {} bytes",
                config.budget_bytes.unwrap_or(0),
                file.page_size()
            )));
        }
        Ok(Pager {
            present: PageTable::new(pages),
            epochs: (0..pages).map(|_| AtomicU32::new(0)).collect(),
            epoch: AtomicU32::new(0),
            budget_pages,
            clock: Mutex::new(Clock {
                hand: 0,
                reserved: 0,
                waiting: 0,
            }),
            freed: Condvar::new(),
            trace: config.trace.clone().unwrap_or_default(),
            tag: config.tag,
            crcs: config.crcs.clone(),
            pages_loaded: AtomicU64::new(0),
            pages_evicted: AtomicU64::new(0),
            bytes_read: AtomicU64::new(0),
            reads: AtomicU64::new(0),
            misses: AtomicU64::new(0),
            error: Mutex::new(None),
            file,
        })
    }

    /// Whether `page` is present; if so, note its use in the current epoch.
    #[inline(always)]
    pub(crate) fn access(&self, page: usize) -> bool {
        if !self.present.is_present(page) {
            return false;
        }
        let now = self.epoch.load(Ordering::Relaxed);
        let slot = &self.epochs[page];
        // Only write when it changes, so pages used every frame are written once per frame
        // and the cache line stays shared between render threads.
        if slot.load(Ordering::Relaxed) != now {
            slot.store(now, Ordering::Relaxed);
        }
        true
    }

    pub(crate) fn advance_epoch(&self) -> u32 {
        self.epoch.fetch_add(1, Ordering::Relaxed).wrapping_add(1)
    }

    pub(crate) fn out_of_range(&self, page: usize) -> LoadError {
        LoadError::OutOfRange {
            path: self.file.path().to_path_buf(),
            page,
            pages: self.file.page_count(),
        }
    }

    /// Keep the first error.
    pub(crate) fn record_error(&self, e: &LoadError) {
        let mut slot = lock(&self.error);
        if slot.is_none() {
            *slot = Some(e.clone());
        }
    }

    pub(crate) fn error(&self) -> Option<LoadError> {
        lock(&self.error).clone()
    }

    pub(crate) fn stats(&self) -> IoStats {
        IoStats {
            pages_loaded: self.pages_loaded.load(Ordering::Relaxed),
            pages_evicted: self.pages_evicted.load(Ordering::Relaxed),
            bytes_read: self.bytes_read.load(Ordering::Relaxed),
            reads: self.reads.load(Ordering::Relaxed),
            misses: self.misses.load(Ordering::Relaxed),
        }
    }

    /// Read `pages` and mark them present, in reads of at most the budget, evicting the least
    /// recently used pages first so the budget is never exceeded. The caller guarantees the
    /// pages are absent and that no other thread loads them meanwhile. On an I/O error the
    /// pages not yet read stay absent; the error is recorded and returned.
    pub(crate) fn load(&self, pages: Range<usize>, scratch: &mut Vec<u8>) -> Result<(), LoadError> {
        if pages.end > self.file.page_count() {
            let e = self.out_of_range(pages.end - 1);
            self.record_error(&e);
            return Err(e);
        }
        let mut start = pages.start;
        while start < pages.end {
            let end = pages.end.min(start.saturating_add(self.budget_pages));
            let chunk = start..end;
            self.reserve(chunk.len());
            let t = self.trace.now();
            match self.file.fetch(chunk.clone(), scratch) {
                Ok(bytes) => {
                    // Pages are marked present only up to the first one failing its checksum.
                    let good = match &self.crcs {
                        None => chunk.end,
                        Some(c) => chunk
                            .clone()
                            .find(|&p| !c.matches(p, self.file.page(p)))
                            .unwrap_or(chunk.end),
                    };
                    let now = self.epoch.load(Ordering::Relaxed);
                    for p in chunk.start..good {
                        self.epochs[p].store(now, Ordering::Relaxed);
                        self.present.mark_present(p);
                    }
                    let range = self.file.byte_range(chunk.clone());
                    self.trace
                        .record(t, range.start as u64, bytes as u64, self.tag);
                    self.pages_loaded
                        .fetch_add((good - chunk.start) as u64, Ordering::Relaxed);
                    self.bytes_read.fetch_add(bytes as u64, Ordering::Relaxed);
                    self.reads.fetch_add(1, Ordering::Relaxed);
                    self.release(chunk.end - good);
                    if good < chunk.end {
                        let e = LoadError::Corrupt {
                            path: self.file.path().to_path_buf(),
                            page: good,
                        };
                        self.record_error(&e);
                        return Err(e);
                    }
                }
                Err(source) => {
                    self.release(chunk.len());
                    let e = LoadError::Io {
                        path: self.file.path().to_path_buf(),
                        first: chunk.start,
                        end: chunk.end,
                        kind: source.kind(),
                        message: source.to_string(),
                    };
                    self.record_error(&e);
                    return Err(e);
                }
            }
            start = end;
        }
        Ok(())
    }

    /// Reserve room for `n ≤ budget_pages` pages, evicting present pages as needed. Waits only
    /// when every reserved page is still being read by another thread (then one of those
    /// reads finishes soon and either makes pages evictable or gives its room back).
    fn reserve(&self, n: usize) {
        debug_assert!(n <= self.budget_pages);
        let mut clock = lock(&self.clock);
        loop {
            if clock.reserved.saturating_add(n) <= self.budget_pages {
                clock.reserved += n;
                return;
            }
            match self.victim(&mut clock) {
                Some(v) => {
                    let was = self.present.mark_absent(v);
                    debug_assert!(was, "victims are present");
                    // The pages stay readable whatever madvise does; failing to drop them
                    // only keeps memory mapped a little longer.
                    let _ = self.file.evict(v..v + 1);
                    clock.reserved -= 1;
                    self.pages_evicted.fetch_add(1, Ordering::Relaxed);
                }
                None => {
                    clock.waiting += 1;
                    clock = self.freed.wait(clock).unwrap_or_else(|e| e.into_inner());
                    clock.waiting -= 1;
                }
            }
        }
    }

    /// After a read: give back `unused` reserved pages (a failed read) and wake threads waiting
    /// for room (the pages just read are evictable now).
    fn release(&self, unused: usize) {
        let mut clock = lock(&self.clock);
        clock.reserved -= unused;
        if clock.waiting > 0 {
            self.freed.notify_all();
        }
    }

    /// The page to evict: an approximate LRU by CLOCK. From the hand on, the next
    /// [`CANDIDATES`] present pages are compared and the one whose last use is oldest (largest
    /// `now - epoch`, wrapping) is chosen (the first of those on a tie); the hand moves past
    /// the pages compared. With at most [`CANDIDATES`] pages present this is exact LRU at the
    /// granularity of epochs. `None` when no page is present.
    fn victim(&self, clock: &mut Clock) -> Option<usize> {
        let n = self.present.len();
        if n == 0 {
            return None;
        }
        let now = self.epoch.load(Ordering::Relaxed);
        let start = clock.hand.min(n - 1);
        let mut p = start;
        let mut wrapped = false;
        let mut seen = 0;
        let mut best: Option<(u32, usize)> = None;
        while seen < CANDIDATES {
            let limit = if wrapped { start } else { n };
            match self.present.next_present(p, limit) {
                Some(q) => {
                    let age = now.wrapping_sub(self.epochs[q].load(Ordering::Relaxed));
                    if best.is_none_or(|(a, _)| age > a) {
                        best = Some((age, q));
                    }
                    seen += 1;
                    p = q + 1;
                }
                None if wrapped => break,
                None => {
                    wrapped = true;
                    p = 0;
                }
            }
        }
        clock.hand = if p >= n { 0 } else { p };
        best.map(|(_, q)| q)
    }
}
