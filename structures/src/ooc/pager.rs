//! The core shared by [`super::Loader`] and [`super::BlockingCache`]: a file, its presence
//! bits, the per-page last-use epochs, the memory budget with CLOCK eviction, the trace,
//! statistics and the first error. Not public: the two front ends decide who may load a page.

use std::ops::Range;
use std::sync::Arc;
use std::time::Instant;

#[allow(unused_imports)]
use super::sync::{fence, AtomicU32, AtomicU64, AtomicUsize, Condvar, Mutex, MutexGuard, Ordering};

use super::{CacheConfig, IoStats, IoTrace, LoadError, PageCrcs, PageTable, PagedFile};
use crate::accel::StructureError;

/// How many present pages past the CLOCK hand one eviction compares (see [`Pager::victim`]).
const CANDIDATES: usize = 32;

pub(crate) struct Pager {
    pub(crate) file: PagedFile,
    pub(crate) present: PageTable,
    /// Last epoch each page was used in (written by render threads).
    epochs: Vec<AtomicU32>,
    /// The current epoch (frame).
    epoch: AtomicU32,
    /// Most pages reserved at once (`usize::MAX`: no budget).
    budget_pages: usize,
    /// Pages used in the current epoch are never evicted ([`Pager::access`] notes the use
    /// before it tests the bit): readers may hold their bytes until the epoch ends.
    keep_epoch: bool,
    /// Readers holding each page ([`Pager::pin`]); empty when pages are kept by epoch.
    pins: Vec<AtomicU32>,
    /// Threads waiting on `freed` (read by [`Pager::unpin`], so only they pay for a wake-up).
    waiters: AtomicUsize,
    clock: Mutex<Clock>,
    /// Signalled when a reservation may succeed now (a load finished or failed, a pin was
    /// dropped).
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
    /// Pages being read.
    in_flight: usize,
}

/// How a [`Pager`] keeps pages that readers may be reading.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Keep {
    /// Pages used in the current epoch ([`Pager::access`]) are not evicted.
    Epoch,
    /// Pages pinned ([`Pager::pin`]) are not evicted.
    Pins,
}

/// Lock a mutex whose data stays consistent even if a holder panicked.
pub(crate) fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// Wait on `changed` (notified whenever what `answer` reads changes) until `answer` gives one,
/// or until `deadline`: then `false`.
pub(crate) fn wait_for<T>(
    m: &Mutex<T>,
    changed: &Condvar,
    deadline: Instant,
    mut answer: impl FnMut(&T) -> Option<bool>,
) -> bool {
    let mut g = lock(m);
    loop {
        if let Some(a) = answer(&g) {
            return a;
        }
        let now = Instant::now();
        if now >= deadline {
            return false;
        }
        g = changed
            .wait_timeout(g, deadline - now)
            .unwrap_or_else(|e| e.into_inner())
            .0;
    }
}

impl Pager {
    pub(crate) fn new(
        file: PagedFile,
        config: &CacheConfig,
        keep: Keep,
    ) -> Result<Pager, StructureError> {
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
            keep_epoch: keep == Keep::Epoch,
            pins: match keep {
                Keep::Epoch => Vec::new(),
                Keep::Pins => (0..pages).map(|_| AtomicU32::new(0)).collect(),
            },
            waiters: AtomicUsize::new(0),
            clock: Mutex::new(Clock {
                hand: 0,
                reserved: 0,
                in_flight: 0,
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

    /// Whether `page` is present; its use in the current epoch is noted first. `false` for a
    /// page beyond the end.
    ///
    /// With [`Keep::Epoch`] a page seen present here is not evicted before the epoch ends: the
    /// use is stored (`SeqCst`, only when it changes) before the bit is loaded (`SeqCst`), and
    /// an eviction clears the bit (`SeqCst`) before it loads the use again and gives the page
    /// back if it changed. In the single total order of these accesses, either this load sees
    /// the bit cleared, or the eviction sees the use (see the module docs).
    #[inline(always)]
    pub(crate) fn access(&self, page: usize) -> bool {
        let Some(slot) = self.epochs.get(page) else {
            return false;
        };
        let now = self.epoch.load(Ordering::Relaxed);
        // Only write when it changes, so pages used every frame are written once per frame
        // and the cache line stays shared between render threads.
        if slot.load(Ordering::Acquire) != now {
            slot.store(now, Ordering::SeqCst);
        }
        // loom models `SeqCst` accesses as acquire/release only; its `SeqCst` fence gives the
        // models the total order that `SeqCst` gives the real build.
        #[cfg(loom)]
        fence(Ordering::SeqCst);
        self.present.is_present_seq(page)
    }

    /// Whether there is a budget, so pages may be evicted.
    pub(crate) fn evicts(&self) -> bool {
        self.budget_pages != usize::MAX
    }

    /// Whether pages are kept by pins ([`Keep::Pins`]).
    pub(crate) fn pins_pages(&self) -> bool {
        !self.pins.is_empty() || !self.keep_epoch
    }

    /// Pin `page` if it is present ([`Keep::Pins`]): it is not evicted until [`Pager::unpin`].
    /// Returns whether it is present (and pinned); an absent page is left unpinned.
    pub(crate) fn pin(&self, page: usize) -> bool {
        let Some(pin) = self.pins.get(page) else {
            return false;
        };
        pin.fetch_add(1, Ordering::SeqCst);
        #[cfg(loom)]
        fence(Ordering::SeqCst);
        if self.present.is_present_seq(page) {
            let now = self.epoch.load(Ordering::Relaxed);
            let slot = &self.epochs[page];
            if slot.load(Ordering::Relaxed) != now {
                slot.store(now, Ordering::Relaxed);
            }
            return true;
        }
        self.unpin(page);
        false
    }

    /// Drop a pin taken by [`Pager::pin`]; wakes threads waiting for room.
    pub(crate) fn unpin(&self, page: usize) {
        self.pins[page].fetch_sub(1, Ordering::SeqCst);
        #[cfg(loom)]
        fence(Ordering::SeqCst);
        if self.waiters.load(Ordering::SeqCst) > 0 {
            let _clock = lock(&self.clock);
            self.freed.notify_all();
        }
    }

    /// The current epoch.
    pub(crate) fn epoch(&self) -> u32 {
        self.epoch.load(Ordering::SeqCst)
    }

    /// Start a new epoch. Call it between frames, with no reader holding bytes: pages used in
    /// the epoch that ends become evictable. (`SeqCst`: an eviction that sees a reader's use
    /// also sees the epoch it was made in.)
    pub(crate) fn advance_epoch(&self) -> u32 {
        self.epoch.fetch_add(1, Ordering::SeqCst).wrapping_add(1)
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
    /// pages are absent (pages found present are skipped) and that no other thread loads them
    /// meanwhile. On an I/O error the pages not yet read stay absent; the error is recorded
    /// and returned. [`LoadError::NoRoom`] (not recorded): every page within the budget is
    /// kept for the current epoch; the pages not yet read stay absent.
    pub(crate) fn load(&self, pages: Range<usize>) -> Result<(), LoadError> {
        if pages.end > self.file.page_count() {
            let e = self.out_of_range(pages.end - 1);
            self.record_error(&e);
            return Err(e);
        }
        let mut start = pages.start;
        while start < pages.end {
            let end = pages.end.min(start.saturating_add(self.budget_pages));
            let chunk = self.reserve(start..end)?;
            if chunk.is_empty() {
                start = end;
                continue;
            }
            let t = self.trace.now();
            // SAFETY: the pages of `chunk` are absent (checked under the clock lock by
            // `reserve`, which no eviction's give-back can interleave) and the caller
            // guarantees no other thread loads them: nobody reads or writes their bytes.
            #[allow(unsafe_code)]
            let fetched = unsafe { self.file.fetch(chunk.clone()) };
            #[cfg(feature = "fault-injection")]
            crate::fault::truncate_point("truncate-after-read", self.file.path(), 4096);
            match fetched {
                Ok(bytes) => {
                    // Pages are marked present only up to the first one failing its checksum.
                    let good = chunk
                        .clone()
                        .find(|&p| !self.verify(p))
                        .unwrap_or(chunk.end);
                    let now = self.epoch.load(Ordering::Relaxed);
                    for p in chunk.start..good {
                        self.epochs[p].store(now, Ordering::SeqCst);
                        self.present.mark_present(p);
                    }
                    let range = self.file.byte_range(chunk.clone());
                    self.trace
                        .record(t, range.start as u64, bytes as u64, self.tag);
                    self.pages_loaded
                        .fetch_add((good - chunk.start) as u64, Ordering::Relaxed);
                    self.bytes_read.fetch_add(bytes as u64, Ordering::Relaxed);
                    self.reads.fetch_add(1, Ordering::Relaxed);
                    self.release(chunk.len(), chunk.end - good);
                    if good < chunk.end {
                        // The pages after the bad one were written: make them zero again
                        // (they stay absent and take no memory).
                        self.discard(good..chunk.end);
                        let e = LoadError::Corrupt {
                            path: self.file.path().to_path_buf(),
                            page: good,
                        };
                        self.record_error(&e);
                        return Err(e);
                    }
                }
                Err(source) => {
                    self.discard(chunk.clone());
                    self.release(chunk.len(), chunk.len());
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
            start = chunk.end;
        }
        Ok(())
    }

    /// Whether page `p`, just read, matches its checksum(s).
    fn verify(&self, p: usize) -> bool {
        let Some(c) = &self.crcs else {
            return true;
        };
        // SAFETY: `p` was just read by this thread and is not present yet: nobody else reads
        // or writes it.
        #[allow(unsafe_code)]
        let bytes = unsafe { self.file.page(p) };
        c.matches_page(p, self.file.page_size(), bytes)
    }

    /// Free the memory of pages this thread read but did not mark present.
    fn discard(&self, pages: Range<usize>) {
        // SAFETY: the pages are absent and were being read by this thread only: nobody reads
        // them. Failing to free them only keeps memory a little longer.
        #[allow(unsafe_code)]
        let _ = unsafe { self.file.evict(pages) };
    }

    /// Reserve room for the absent pages at the start of `pages` (`len ≤ budget_pages`),
    /// evicting present pages as needed, and return them: leading present pages are skipped
    /// and the run ends at the next present one (the caller loads the rest next). Waits when
    /// every present page is pinned or kept and another thread's read is in flight or a pin
    /// is held (one of those ends soon); [`LoadError::NoRoom`] when only pages kept for the
    /// current epoch stand in the way.
    fn reserve(&self, pages: Range<usize>) -> Result<Range<usize>, LoadError> {
        debug_assert!(pages.len() <= self.budget_pages);
        let mut clock = lock(&self.clock);
        let s = pages
            .clone()
            .find(|&p| !self.present.is_present(p))
            .unwrap_or(pages.end);
        let e = (s..pages.end)
            .find(|&p| self.present.is_present(p))
            .unwrap_or(pages.end);
        let n = e - s;
        loop {
            if clock.reserved.saturating_add(n) <= self.budget_pages {
                clock.reserved += n;
                clock.in_flight += n;
                return Ok(s..e);
            }
            if let Some(v) = self.victim(&mut clock) {
                if self.evict(v) {
                    clock.reserved -= 1;
                    self.pages_evicted.fetch_add(1, Ordering::Relaxed);
                }
                continue;
            }
            // Nothing evictable. Register as a waiter before looking again, so that an
            // unpin after the second look sees the waiter and wakes it.
            self.waiters.fetch_add(1, Ordering::SeqCst);
            #[cfg(loom)]
            fence(Ordering::SeqCst);
            if let Some(v) = self.victim(&mut clock) {
                self.waiters.fetch_sub(1, Ordering::SeqCst);
                if self.evict(v) {
                    clock.reserved -= 1;
                    self.pages_evicted.fetch_add(1, Ordering::Relaxed);
                }
                continue;
            }
            if clock.in_flight == 0 && !self.any_pinned() {
                self.waiters.fetch_sub(1, Ordering::SeqCst);
                if self.pins.is_empty() {
                    return Err(LoadError::NoRoom {
                        path: self.file.path().to_path_buf(),
                        pages: self.budget_pages,
                    });
                }
                // A pin went after the look for a victim: one is evictable now.
                continue;
            }
            clock = self.freed.wait(clock).unwrap_or_else(|e| e.into_inner());
            self.waiters.fetch_sub(1, Ordering::SeqCst);
        }
    }

    /// Evict `v` (present, chosen by [`Pager::victim`] under the clock lock) unless a reader
    /// took it meanwhile: clear its bit, then look for a pin or a use in this epoch; if there
    /// is one, set the bit again (the bytes were not touched). Returns whether it was evicted.
    fn evict(&self, v: usize) -> bool {
        let was = self.present.mark_absent(v);
        debug_assert!(was, "victims are present");
        #[cfg(loom)]
        fence(Ordering::SeqCst);
        let taken = match self.pins.get(v) {
            Some(pin) => pin.load(Ordering::SeqCst) > 0,
            None => {
                self.keep_epoch
                    && self.epochs[v].load(Ordering::SeqCst) == self.epoch.load(Ordering::SeqCst)
            }
        };
        if taken {
            self.present.mark_present(v);
            return false;
        }
        // SAFETY: the page is absent, and no reader holds it: with pins, none was pinned when
        // the bit was cleared (a later pin sees the bit cleared and lets go); with epochs, it
        // was not used in this epoch when the bit was cleared (a later use sees the bit
        // cleared), and readers of earlier epochs are done (epochs advance between frames). Loads (which write pages) only take
        // absent pages under the clock lock, held here.
        #[allow(unsafe_code)]
        let _ = unsafe { self.file.evict(v..v + 1) };
        true
    }

    /// Whether any page is pinned.
    fn any_pinned(&self) -> bool {
        self.pins.iter().any(|p| p.load(Ordering::SeqCst) > 0)
    }

    /// After a read of `n` pages: give back `unused` of them (a failed read) and wake threads
    /// waiting for room (the pages just read are evictable now).
    fn release(&self, n: usize, unused: usize) {
        let mut clock = lock(&self.clock);
        clock.reserved -= unused;
        clock.in_flight -= n;
        if self.waiters.load(Ordering::SeqCst) > 0 {
            self.freed.notify_all();
        }
    }

    /// Whether page `q` may be evicted now: not pinned, and (kept by epoch) not used in the
    /// current epoch `now`.
    fn evictable(&self, q: usize, now: u32) -> bool {
        match self.pins.get(q) {
            Some(pin) => pin.load(Ordering::Relaxed) == 0,
            None => !self.keep_epoch || self.epochs[q].load(Ordering::Relaxed) != now,
        }
    }

    /// The page to evict: an approximate LRU by CLOCK. From the hand on, the next
    /// [`CANDIDATES`] evictable present pages are compared and the one whose last use is
    /// oldest (largest `now - epoch`, wrapping) is chosen (the first of those on a tie); the
    /// hand moves past the pages compared. Pages not evictable (pinned, or used in this epoch)
    /// are passed over, at most once around. With at most [`CANDIDATES`] evictable pages
    /// this is exact LRU at the granularity of epochs. `None` when no page is evictable.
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
                    if self.evictable(q, now) {
                        let age = now.wrapping_sub(self.epochs[q].load(Ordering::Relaxed));
                        if best.is_none_or(|(a, _)| age > a) {
                            best = Some((age, q));
                        }
                        seen += 1;
                    }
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
