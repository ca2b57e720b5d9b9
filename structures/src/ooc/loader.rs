//! [`Loader`]: Wald's MMU — a priority queue of page requests served by a loader thread; render
//! threads never block.

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use super::page_table::PageSet;
use super::pager::{lock, wait_for, Keep, Pager};
use super::sync::{Builder, Condvar, JoinHandle, Mutex, Ordering};
use super::{panic_message, CacheConfig, IoStats, IoTrace, LoadError, PageTable, PagedFile};
use crate::accel::StructureError;

/// Loads requested pages asynchronously on a background thread, within a memory budget.
///
/// Render threads call [`Loader::access`] (a bit test) before touching a page; when it is
/// absent they call [`Loader::request`] and carry on (the ray ends as
/// [`crate::Outcome::Missing`]). The loader thread serves requests smallest priority first
/// (equal priorities in request order), merges adjacent queued pages into one read, evicts the
/// least recently used pages when the budget would be exceeded, and marks pages present.
///
/// A page whose read failed stays absent and is not queued again; [`Loader::error`] reports
/// the first error. A panic on the loader thread (a bug) is caught: it is the error
/// ([`LoadError::Panicked`]), the thread ends, and [`Loader::wait_idle`] returns `false` at
/// once from then on. Dropping the loader stops and joins its thread (a read in progress is
/// finished first).
pub struct Loader {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

struct Shared {
    pager: Pager,
    /// Pages queued or being read (or whose read failed): requests for them are dropped.
    queued: PageSet,
    /// Pages whose read failed (they stay queued and are left out of batches).
    failed: PageSet,
    queue: Mutex<Queue>,
    /// Wakes the loader thread.
    wake: Condvar,
    /// Signalled when the loader becomes idle.
    idle: Condvar,
    max_batch: usize,
}

struct Queue {
    /// `(priority, sequence number, page)`, smallest first. Entries may be stale (the page was
    /// read in an earlier batch); the loader skips those.
    heap: BinaryHeap<Reverse<(u64, u64, usize)>>,
    seq: u64,
    in_flight: bool,
    paused: bool,
    shutdown: bool,
    /// The loader thread waits on `wake` (so a request needs to notify).
    sleeping: bool,
    /// The loader thread panicked and has ended: nothing will be served.
    dead: bool,
    /// The budget was full of pages used in this epoch: nothing more is served before the
    /// next one ([`Loader::advance_epoch`]).
    full: Option<u32>,
}

impl Queue {
    /// Nothing queued that can be served in this epoch, and nothing being read.
    fn idle(&self) -> bool {
        (self.heap.is_empty() || self.full.is_some()) && !self.in_flight
    }
}

impl Loader {
    /// Start a loader thread for `file` (paused if [`CacheConfig::start_paused`]). Fails when
    /// the budget is smaller than one page or the thread cannot be started.
    pub fn new(file: PagedFile, config: CacheConfig) -> Result<Loader, StructureError> {
        let path = file.path().to_path_buf();
        let pages = file.page_count();
        let shared = Arc::new(Shared {
            pager: Pager::new(file, &config, Keep::Epoch)?,
            queued: PageSet::new(pages),
            failed: PageSet::new(pages),
            queue: Mutex::new(Queue {
                heap: BinaryHeap::new(),
                seq: 0,
                in_flight: false,
                paused: config.start_paused,
                shutdown: false,
                sleeping: false,
                dead: false,
                full: None,
            }),
            wake: Condvar::new(),
            idle: Condvar::new(),
            max_batch: config.max_batch_pages.max(1),
        });
        let s = Arc::clone(&shared);
        let thread = Builder::new()
            .name("ooc-loader".into())
            .spawn(move || s.run())
            .map_err(|source| StructureError::Io { path, source })?;
        Ok(Loader {
            shared,
            thread: Some(thread),
        })
    }

    /// The file pages are loaded from; read present pages through [`PagedFile::bytes`].
    pub fn file(&self) -> &PagedFile {
        &self.shared.pager.file
    }

    /// The presence bits.
    pub fn pages(&self) -> &PageTable {
        &self.shared.pager.present
    }

    /// Whether `page` is present, without noting a use.
    #[inline(always)]
    pub fn is_present(&self, page: usize) -> bool {
        self.shared.pager.present.is_present(page)
    }

    /// The MMU check, for every node visit and voxel access: whether `page` is present (one
    /// bit test); if so, its last use is set to the current epoch (a store only when it
    /// changes). `false` for a page beyond the end.
    #[inline(always)]
    pub fn access(&self, page: usize) -> bool {
        self.shared.pager.access(page)
    }

    /// Ask for `page` to be loaded; smaller `priority` is served sooner (e.g. tree depth, or
    /// the request order for a breadth-first sweep). Never blocks on I/O: a page already
    /// present or queued costs two bit tests; otherwise the queue lock is taken briefly.
    /// Returns whether this call queued the page. A page beyond the end is rejected: `false`,
    /// and [`Loader::error`] reports it.
    pub fn request(&self, page: usize, priority: u64) -> bool {
        let s = &*self.shared;
        if page >= s.queued.len() {
            s.pager.record_error(&s.pager.out_of_range(page));
            return false;
        }
        if s.pager.present.is_present(page) || s.queued.contains(page) {
            return false;
        }
        // Marked queued and pushed under the queue's lock: `wait_idle` (which takes it) must
        // never see a page marked queued without its entry in the heap. It would report idle
        // while the page is still to be read, and another thread whose ray needs the page
        // (its request dropped as already queued) would stop waiting for it.
        let mut q = lock(&s.queue);
        if !s.queued.insert(page) {
            return false;
        }
        let seq = q.seq;
        q.seq += 1;
        q.heap.push(Reverse((priority, seq, page)));
        if q.sleeping {
            s.wake.notify_one();
        }
        drop(q);
        s.pager.misses.fetch_add(1, Ordering::Relaxed);
        true
    }

    /// Start a new epoch (call once per frame, between frames: no thread may hold bytes of a
    /// page it found present in the epoch that ends). Pages used from now on count as used
    /// later than pages used before; pages used only before become evictable, and a loader
    /// that found its budget full of pages used in the old epoch goes on. Returns the new
    /// epoch.
    pub fn advance_epoch(&self) -> u32 {
        let s = &*self.shared;
        let e = s.pager.advance_epoch();
        let mut q = lock(&s.queue);
        if q.full.take().is_some() && q.sleeping {
            s.wake.notify_one();
        }
        e
    }

    /// Stop serving requests after the read in progress (requests are still queued).
    pub fn pause(&self) {
        lock(&self.shared.queue).paused = true;
    }

    /// Serve requests again.
    pub fn resume(&self) {
        let mut q = lock(&self.shared.queue);
        q.paused = false;
        self.shared.wake.notify_one();
    }

    /// Drop every queued request (e.g. when the query changes); pages being read are still
    /// marked present. Dropped pages may be requested again.
    pub fn cancel_pending(&self) {
        let s = &*self.shared;
        let mut q = lock(&s.queue);
        for Reverse((_, _, page)) in q.heap.drain() {
            s.queued.remove(page);
        }
        if q.idle() {
            s.idle.notify_all();
        }
    }

    /// Whether nothing is queued and nothing is being read.
    pub fn is_idle(&self) -> bool {
        lock(&self.shared.queue).idle()
    }

    /// Wait until [`Loader::is_idle`] or `timeout` passes; returns whether idle. A paused
    /// loader with requests queued stays busy; one whose thread panicked returns `false` at
    /// once ([`Loader::error`] says why).
    pub fn wait_idle(&self, timeout: Duration) -> bool {
        let deadline = Instant::now() + timeout;
        wait_for(&self.shared.queue, &self.shared.idle, deadline, |q| {
            if q.dead {
                Some(false)
            } else {
                q.idle().then_some(true)
            }
        })
    }

    /// What was loaded, evicted and read so far.
    pub fn stats(&self) -> IoStats {
        self.shared.pager.stats()
    }

    /// Every read so far.
    pub fn trace(&self) -> &Arc<IoTrace> {
        &self.shared.pager.trace
    }

    /// The first error met (a failed read, or a request beyond the end).
    pub fn error(&self) -> Option<LoadError> {
        self.shared.pager.error()
    }
}

impl Drop for Loader {
    fn drop(&mut self) {
        {
            let mut q = lock(&self.shared.queue);
            q.shutdown = true;
            self.shared.wake.notify_one();
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

super::debug_front_end!(Loader);

impl Shared {
    /// The loader thread.
    fn run(&self) {
        let mut q = lock(&self.queue);
        loop {
            if q.shutdown {
                return;
            }
            if q.full.is_some_and(|e| e != self.pager.epoch()) {
                q.full = None;
            }
            if q.paused || q.heap.is_empty() || q.full.is_some() {
                q.sleeping = true;
                q = self.wake.wait(q).unwrap_or_else(|e| e.into_inner());
                q.sleeping = false;
                continue;
            }
            let Some(Reverse((priority, seq, page))) = q.heap.pop() else {
                continue;
            };
            let pages = self.batch(page);
            if pages.is_empty() {
                // A stale entry: the page was read in an earlier batch (or its read failed,
                // and it stays queued).
                if self.pager.present.is_present(page) {
                    self.queued.remove(page);
                }
                if q.idle() {
                    self.idle.notify_all();
                }
                continue;
            }
            q.in_flight = true;
            let epoch = self.pager.epoch();
            drop(q);
            // A panic while loading (a bug) must not leave `wait_idle` waiting for a thread
            // that is gone: it becomes the loader's error, and the thread ends.
            let served =
                std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.serve(pages)));
            q = lock(&self.queue);
            q.in_flight = false;
            if let Err(payload) = served {
                self.pager.record_error(&LoadError::Panicked {
                    path: self.pager.file.path().to_path_buf(),
                    message: panic_message(&*payload),
                });
                q.dead = true;
                self.idle.notify_all();
                return;
            }
            if served.is_ok_and(|no_room| no_room) {
                // Served again in the next epoch (unless it was read meanwhile).
                if !self.pager.present.is_present(page) {
                    q.heap.push(Reverse((priority, seq, page)));
                }
                q.full = Some(epoch);
            }
            if q.idle() {
                self.idle.notify_all();
            }
        }
    }

    /// Read `pages` (queued, absent) and mark them present; pages that fail on their own are
    /// marked failed and stay queued. Returns whether the budget was full of pages used in
    /// this epoch (the pages not read stay queued).
    fn serve(&self, pages: std::ops::Range<usize>) -> bool {
        #[cfg(feature = "fault-injection")]
        crate::fault::point("wald-loader");
        let mut no_room = false;
        match self.pager.load(pages.clone()) {
            Ok(()) => {}
            Err(LoadError::NoRoom { .. }) => no_room = true,
            Err(_) => {
                // Find the pages that fail on their own; the others are read now.
                for p in pages.clone() {
                    if no_room || self.pager.present.is_present(p) {
                        continue;
                    }
                    let fails = pages.len() == 1
                        || match self.pager.load(p..p + 1) {
                            Ok(()) => false,
                            Err(LoadError::NoRoom { .. }) => {
                                no_room = true;
                                false
                            }
                            Err(_) => true,
                        };
                    if fails {
                        self.failed.insert(p);
                    }
                }
            }
        }
        // After the presence bits (set in `load`): see the module docs. A failed page stays
        // queued, so it is not requested again.
        for p in pages {
            if self.pager.present.is_present(p) {
                self.queued.remove(p);
            }
        }
        no_room
    }

    /// The pages to read for a request of `page`: it and the adjacent queued absent pages on
    /// either side, at most `max_batch`; empty when `page` is already present. Only the loader
    /// thread marks pages present, so all of them are still absent when read.
    fn batch(&self, page: usize) -> std::ops::Range<usize> {
        let present = &self.pager.present;
        if present.is_present(page) || self.failed.contains(page) {
            return page..page;
        }
        let wanted = |p: usize| {
            self.queued.contains(p) && !present.is_present(p) && !self.failed.contains(p)
        };
        let (mut lo, mut hi) = (page, page + 1);
        while hi - lo < self.max_batch && hi < present.len() && wanted(hi) {
            hi += 1;
        }
        while hi - lo < self.max_batch && lo > 0 && wanted(lo - 1) {
            lo -= 1;
        }
        lo..hi
    }
}
