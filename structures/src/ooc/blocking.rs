//! [`BlockingCache`]: DeMarle's DataServer — a thread needing an absent page reads it and
//! waits; one read per page at a time.

use std::ops::Range;
use std::sync::Arc;

use super::sync::{Condvar, Mutex, Ordering};

use super::pager::{lock, Keep, Pager};
use super::{CacheConfig, IoStats, IoTrace, LoadError, PageTable, PagedFile};
use crate::accel::StructureError;

/// Number of lock/condition-variable pairs pages are spread over (page `p` uses `p % SHARDS`).
const SHARDS: usize = 64;

/// Loads pages on demand in the calling thread, within a memory budget.
///
/// [`BlockingCache::get_or_load`] returns at once when the page is present (a bit test).
/// Otherwise the first thread to ask claims the page (an atomic *loading* bit) and reads it;
/// threads asking for the same page meanwhile wait on the page's shard of condition variables
/// and wake when it is present; threads asking for other pages are not held up (except,
/// briefly, when the budget is full and every present page is still being read).
///
/// A read that fails is returned to the thread that did it (and recorded, first error kept);
/// threads that were waiting for that page then try the read themselves.
pub struct BlockingCache {
    pager: Pager,
    /// Pages being read: set by the one thread that reads the page.
    loading: PageTable,
    shards: Box<[Shard]>,
}

struct Shard {
    lock: Mutex<()>,
    done: Condvar,
}

impl BlockingCache {
    /// A cache over `file` ([`CacheConfig::max_batch_pages`] and `start_paused` are not used:
    /// a read covers what was asked for). Fails when the budget is smaller than one page.
    pub fn new(file: PagedFile, config: CacheConfig) -> Result<BlockingCache, StructureError> {
        let pages = file.page_count();
        Ok(BlockingCache {
            pager: Pager::new(
                file,
                &config,
                if config.keep_epoch {
                    Keep::Epoch
                } else {
                    Keep::Pins
                },
            )?,
            loading: PageTable::new(pages),
            shards: (0..SHARDS)
                .map(|_| Shard {
                    lock: Mutex::new(()),
                    done: Condvar::new(),
                })
                .collect(),
        })
    }

    /// The file pages are loaded from.
    pub fn file(&self) -> &PagedFile {
        &self.pager.file
    }

    /// The presence bits.
    pub fn pages(&self) -> &PageTable {
        &self.pager.present
    }

    /// Whether `page` is present, without noting a use.
    #[inline(always)]
    pub fn is_present(&self, page: usize) -> bool {
        self.pager.present.is_present(page)
    }

    /// Whether `page` is present (one bit test); if so, its last use is set to the current
    /// epoch. `false` for a page beyond the end.
    #[inline(always)]
    pub fn access(&self, page: usize) -> bool {
        self.pager.access(page)
    }

    /// The bytes of `page`, read first (by this thread, or by another one it waits for) if
    /// the page is absent, pinned: the page is not evicted while the [`PageRef`] lives. A page
    /// beyond the end, or a failed read by this thread, is an error. (Without a budget nothing
    /// is evicted, and nothing is pinned.) Drop a `PageRef` before
    /// asking for another page when the budget may be a single page (a thread waiting for
    /// room while it holds a pin may wait for itself). With [`CacheConfig::keep_epoch`]
    /// nothing is pinned: the page is kept for the current epoch.
    pub fn get_or_load(&self, page: usize) -> Result<PageRef<'_>, LoadError> {
        loop {
            // Without a budget nothing is ever evicted: no pin is needed.
            if self.pager.pins_pages() && self.pager.evicts() {
                if self.pager.pin(page) {
                    return Ok(self.page_ref(page, true));
                }
            } else if self.pager.access(page) {
                return Ok(self.page_ref(page, false));
            }
            self.load_range(page..page + 1)?;
        }
    }

    /// The [`PageRef`] of `page`, present and pinned (`pinned`) or kept otherwise.
    fn page_ref(&self, page: usize, pinned: bool) -> PageRef<'_> {
        // SAFETY: the page is present and kept while the `PageRef` lives: pinned (an eviction
        // that finds a pin gives the page back untouched), or without a budget (nothing is
        // ever evicted), or used in this epoch (kept until the epoch ends, which callers do
        // only between frames, when no `PageRef` is held). Loads only write absent pages.
        #[allow(unsafe_code)]
        let bytes = unsafe { self.pager.file.page(page) };
        PageRef {
            cache: self,
            page,
            pinned,
            bytes,
        }
    }

    /// Make `pages` present: this thread claims and reads the absent pages nobody else is
    /// reading (adjacent ones in one read), then waits for the others. With a budget smaller
    /// than the range, pages read first may be evicted again before this returns.
    pub fn load_range(&self, pages: Range<usize>) -> Result<(), LoadError> {
        if pages.end > self.pager.present.len() {
            let e = self.pager.out_of_range(pages.end.max(pages.start + 1) - 1);
            self.pager.record_error(&e);
            return Err(e);
        }
        if pages.clone().all(|p| self.pager.access(p)) {
            return Ok(());
        }
        self.pager.misses.fetch_add(1, Ordering::Relaxed);
        let mut others = Vec::new();
        let mut run: Option<Range<usize>> = None;
        let mut result = Ok(());
        for p in pages {
            match self.claim(p) {
                Claim::Present => {}
                Claim::Other => others.push(p),
                Claim::Mine => match &mut run {
                    Some(r) if r.end == p => r.end += 1,
                    _ => {
                        if let Some(r) = run.replace(p..p + 1) {
                            result = result.and(self.read_claimed(r));
                        }
                    }
                },
            }
        }
        if let Some(r) = run {
            result = result.and(self.read_claimed(r));
        }
        result?;
        for p in others {
            self.wait_or_load(p)?;
        }
        Ok(())
    }

    /// Start a new epoch (call once per frame). Returns the new epoch.
    pub fn advance_epoch(&self) -> u32 {
        self.pager.advance_epoch()
    }

    /// What was loaded, evicted and read so far.
    pub fn stats(&self) -> IoStats {
        self.pager.stats()
    }

    /// Every read so far.
    pub fn trace(&self) -> &Arc<IoTrace> {
        &self.pager.trace
    }

    /// The first error met.
    pub fn error(&self) -> Option<LoadError> {
        self.pager.error()
    }

    fn shard(&self, page: usize) -> &Shard {
        &self.shards[page % SHARDS]
    }

    /// Try to become the reader of `page`.
    fn claim(&self, page: usize) -> Claim {
        if self.pager.access(page) {
            return Claim::Present;
        }
        if !self.loading.mark_present(page) {
            return Claim::Other;
        }
        // The page may have been read (and its claim released) between the test above and
        // the claim: its reader sets the presence bit before it clears the loading bit.
        if self.pager.access(page) {
            self.release(page);
            return Claim::Present;
        }
        Claim::Mine
    }

    /// Read pages this thread claimed, then release the claims (waking waiters).
    fn read_claimed(&self, pages: Range<usize>) -> Result<(), LoadError> {
        let result = self.pager.load(pages.clone());
        for p in pages {
            self.release(p);
        }
        result
    }

    fn release(&self, page: usize) {
        let shard = self.shard(page);
        let guard = lock(&shard.lock);
        self.loading.mark_absent(page);
        drop(guard);
        shard.done.notify_all();
    }

    /// Wait for another thread's read of `page`; read it here if that one failed or the page
    /// was evicted again meanwhile.
    fn wait_or_load(&self, page: usize) -> Result<(), LoadError> {
        let shard = self.shard(page);
        loop {
            {
                // The reader clears the loading bit under this lock after setting the presence
                // bit, so checking both under the lock cannot miss its wake-up.
                let mut guard = lock(&shard.lock);
                while !self.pager.access(page) && self.loading.is_present(page) {
                    guard = shard.done.wait(guard).unwrap_or_else(|e| e.into_inner());
                }
            }
            match self.claim(page) {
                Claim::Present => return Ok(()),
                Claim::Mine => return self.read_claimed(page..page + 1),
                // Another thread claimed it in between: wait for that one.
                Claim::Other => {}
            }
        }
    }
}

/// The bytes of a page from [`BlockingCache::get_or_load`], kept in memory while this lives.
pub struct PageRef<'a> {
    cache: &'a BlockingCache,
    page: usize,
    pinned: bool,
    bytes: &'a [u8],
}

impl PageRef<'_> {
    /// The page.
    pub fn page(&self) -> usize {
        self.page
    }
}

impl std::ops::Deref for PageRef<'_> {
    type Target = [u8];

    #[inline(always)]
    fn deref(&self) -> &[u8] {
        self.bytes
    }
}

impl Drop for PageRef<'_> {
    fn drop(&mut self) {
        if self.pinned {
            self.cache.pager.unpin(self.page);
        }
    }
}

impl std::fmt::Debug for PageRef<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PageRef").field("page", &self.page).finish()
    }
}

enum Claim {
    Present,
    Mine,
    Other,
}

super::debug_front_end!(BlockingCache);
