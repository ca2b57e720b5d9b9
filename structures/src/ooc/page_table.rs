//! [`PageTable`]: one presence bit per page.

use super::sync::{AtomicU64, Ordering};

/// One bit per page of a file, set while the page is present in memory: the paper's
/// bit-table, and the presence test of Wald's MMU.
///
/// [`PageTable::is_present`] is one atomic load and a bit test: no lock, no hash map, so it can
/// be asked at every node visit and voxel access.
///
/// # Memory ordering
///
/// The thread that loads a page first makes its bytes available (reads the file and touches
/// the mapping, see [`super::PagedFile::fetch`]) and only then sets the bit with a `Release`
/// store ([`PageTable::mark_present`]). [`PageTable::is_present`] loads with `Acquire`: a
/// thread that sees the bit set also sees everything the loader did before setting it, the
/// page's bytes first.
///
/// Clearing a bit ([`PageTable::mark_absent`], `SeqCst`) alone does not protect a reader
/// that saw the bit a moment earlier: the pager's handshake with readers does (a use noted or
/// a pin taken before the bit is tested; see the module docs of `ooc`, "Reading bytes").
#[derive(Debug)]
pub struct PageTable {
    words: Vec<AtomicU64>,
    pages: usize,
}

impl PageTable {
    /// A table of `pages` pages, none present.
    pub fn new(pages: usize) -> PageTable {
        PageTable {
            words: (0..pages.div_ceil(64)).map(|_| AtomicU64::new(0)).collect(),
            pages,
        }
    }

    /// Number of pages.
    #[inline]
    pub fn len(&self) -> usize {
        self.pages
    }

    /// Whether the table has no pages.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.pages == 0
    }

    /// Whether `page` is present (`false` for a page beyond the end). The hot path: one
    /// `Acquire` load and a bit test.
    #[inline(always)]
    pub fn is_present(&self, page: usize) -> bool {
        match self.words.get(page >> 6) {
            Some(w) => w.load(Ordering::Acquire) & (1u64 << (page & 63)) != 0,
            None => false,
        }
    }

    /// [`PageTable::is_present`] with `SeqCst` ordering: the read side of the pager's
    /// handshake with eviction (a use noted, then the bit tested; see `Pager::access`).
    #[inline(always)]
    pub(crate) fn is_present_seq(&self, page: usize) -> bool {
        match self.words.get(page >> 6) {
            Some(w) => w.load(Ordering::SeqCst) & (1u64 << (page & 63)) != 0,
            None => false,
        }
    }

    /// Set the bit of `page` with `Release` ordering, after the page's bytes were made
    /// available. Returns whether it was absent before. Panics when `page >= len()`.
    #[inline]
    pub fn mark_present(&self, page: usize) -> bool {
        let bit = self.bit(page);
        self.words[page >> 6].fetch_or(bit, Ordering::AcqRel) & bit == 0
    }

    /// Clear the bit of `page` (`SeqCst`: the write side of the pager's handshake with
    /// readers, see `Pager::access`). Returns whether it was present before. Panics when
    /// `page >= len()`.
    #[inline]
    pub fn mark_absent(&self, page: usize) -> bool {
        let bit = self.bit(page);
        self.words[page >> 6].fetch_and(!bit, Ordering::SeqCst) & bit != 0
    }

    /// Number of pages present (a snapshot: other threads may change bits meanwhile).
    pub fn count_present(&self) -> usize {
        self.words
            .iter()
            .map(|w| w.load(Ordering::Relaxed).count_ones() as usize)
            .sum()
    }

    /// Bytes of the table itself.
    pub fn byte_size(&self) -> usize {
        self.words.len() * 8
    }

    /// The first present page in `from..limit`, skipping 64 absent pages per word loaded.
    pub(crate) fn next_present(&self, from: usize, limit: usize) -> Option<usize> {
        let limit = limit.min(self.pages);
        let mut p = from;
        while p < limit {
            let w = self.words[p >> 6].load(Ordering::Relaxed) & (!0u64 << (p & 63));
            if w != 0 {
                let q = (p & !63) + w.trailing_zeros() as usize;
                return (q < limit).then_some(q);
            }
            p = (p & !63) + 64;
        }
        None
    }

    #[inline]
    fn bit(&self, page: usize) -> u64 {
        assert!(
            page < self.pages,
            "page {page} beyond the table's {} pages",
            self.pages
        );
        1u64 << (page & 63)
    }
}

/// A set of pages that is not a presence table (the loader's "queued" and "failed" pages),
/// on the same lock-free bits.
pub(crate) struct PageSet(PageTable);

impl PageSet {
    /// An empty set over `pages` pages.
    pub fn new(pages: usize) -> PageSet {
        PageSet(PageTable::new(pages))
    }

    /// Pages the set ranges over.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Add `page`; returns whether it was not in the set before.
    #[inline]
    pub fn insert(&self, page: usize) -> bool {
        self.0.mark_present(page)
    }

    /// Take `page` out; returns whether it was in the set.
    #[inline]
    pub fn remove(&self, page: usize) -> bool {
        self.0.mark_absent(page)
    }

    /// Whether `page` is in the set.
    #[inline]
    pub fn contains(&self, page: usize) -> bool {
        self.0.is_present(page)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_clear_count() {
        let t = PageTable::new(130);
        assert_eq!(t.len(), 130);
        assert_eq!(t.count_present(), 0);
        assert!(t.mark_present(0));
        assert!(t.mark_present(64));
        assert!(t.mark_present(129));
        assert!(!t.mark_present(64), "already present");
        assert!(t.is_present(0) && t.is_present(64) && t.is_present(129));
        assert!(!t.is_present(1) && !t.is_present(63) && !t.is_present(128));
        assert!(
            !t.is_present(130) && !t.is_present(usize::MAX),
            "beyond the end"
        );
        assert_eq!(t.count_present(), 3);
        assert!(t.mark_absent(64));
        assert!(!t.mark_absent(64), "already absent");
        assert!(!t.is_present(64));
        assert_eq!(t.count_present(), 2);
        assert!(PageTable::new(0).is_empty());
    }

    #[test]
    fn next_present_skips_absent_words() {
        let t = PageTable::new(300);
        assert_eq!(t.next_present(0, 300), None);
        for p in [5, 70, 200, 299] {
            t.mark_present(p);
        }
        assert_eq!(t.next_present(0, 300), Some(5));
        assert_eq!(t.next_present(5, 300), Some(5));
        assert_eq!(t.next_present(6, 300), Some(70));
        assert_eq!(t.next_present(71, 200), None, "limit is exclusive");
        assert_eq!(t.next_present(71, 201), Some(200));
        assert_eq!(t.next_present(201, usize::MAX), Some(299));
        assert_eq!(t.next_present(300, 400), None);
    }

    #[test]
    #[should_panic(expected = "beyond")]
    fn mark_beyond_the_end_panics() {
        PageTable::new(10).mark_present(10);
    }
}
