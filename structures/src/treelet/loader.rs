//! The treelet part of the loader (paper §3.2.2). The sweep itself, its handshake with
//! `prepare` and the publication of complete levels are [`crate::ooc::Sweeper`]'s; here is the
//! step it runs for each level (which treelets the level needs, their pages, the budget,
//! loading them in file order), the top treelet `prepare` loads, and what loading reports.

use std::sync::atomic::Ordering;
use std::sync::Arc;

use super::layout::{PAGE, RECORD_HEAD};
use super::{lock, LoadReport, Shared, Treelet};
use crate::accel::{Query, StructureError};
use crate::kdtree::heap_index;
use crate::ooc::{LoadError, StepOutcome, Sweep, SweepStep};
use crate::volume::Voxel;

/// What the sweep found the current query needs so far (the rest of a [`LoadReport`] is the
/// sweeper's).
#[derive(Clone, Debug, Default)]
pub(super) struct Swept {
    pub(super) treelets: Vec<u64>,
    pub(super) pages: u64,
    pub(super) bytes: u64,
}

impl<T: Voxel> Treelet<T> {
    /// How loading for the current query went so far.
    pub fn load_report(&self) -> LoadReport {
        let status = self.loader.status();
        let swept = lock(&self.shared.report).clone();
        LoadReport {
            level_seconds: status.level_seconds,
            treelets: swept.treelets,
            pages: swept.pages,
            bytes: swept.bytes,
            finished: status.finished,
            error: status.error,
        }
    }

    /// The ids of the treelets the current query needs, per level, as far as the loader has
    /// swept (each level's are loaded once the level is complete).
    pub fn needed_treelets(&self) -> Vec<Vec<u64>> {
        lock(&self.shared.needed).clone()
    }

    /// Whether every page of treelet `id` of level `t` is present.
    pub fn is_loaded(&self, t: usize, id: u64) -> bool {
        let l = &self.shared.rt[t].layout;
        let o = l.record_offset(id) as usize;
        (o / PAGE..=(o + l.record as usize - 1) / PAGE).all(|p| self.shared.cache.is_present(p))
    }
}

impl Shared {
    /// What `prepare` does while the sweeper holds the loader stopped: reset what the sweep
    /// found, load the top treelet (before anything is traced), start frames at one level.
    pub(super) fn load_top(&self) -> Result<(), StructureError> {
        let top = self.runs(0, &[0]);
        let top_pages = top.iter().map(|r| r.len() as u64).sum::<u64>();
        *lock(&self.report) = Swept {
            treelets: vec![1],
            pages: top_pages,
            bytes: top_pages * PAGE as u64,
        };
        *lock(&self.needed) = vec![vec![0]];
        self.load(&top)?;
        self.frame_levels.store(1, Ordering::Release);
        Ok(())
    }

    /// Make the pages of `runs` present; the cache checks each page against its CRC as it
    /// reads it (a page failing is a [`crate::ooc::LoadError::Corrupt`] naming the file).
    pub(super) fn load(&self, runs: &[std::ops::Range<usize>]) -> Result<(), LoadError> {
        for r in runs {
            self.cache.load_range(r.clone())?;
        }
        Ok(())
    }

    /// The page runs covering the records of `ids` (sorted) at level `t`, adjacent pages merged.
    pub(super) fn runs(&self, t: usize, ids: &[u64]) -> Vec<std::ops::Range<usize>> {
        let l = &self.rt[t].layout;
        let mut runs: Vec<std::ops::Range<usize>> = Vec::new();
        for &id in ids {
            let o = l.record_offset(id) as usize;
            let r = o / PAGE..(o + l.record as usize - 1) / PAGE + 1;
            match runs.last_mut() {
                Some(last) if r.start <= last.end => last.end = last.end.max(r.end),
                _ => runs.push(r),
            }
        }
        runs
    }

    /// The children to load below the treelets `ids` of level `t`: both children of every
    /// bottom node whose range holds an iso-value.
    pub(super) fn children(&self, t: usize, ids: &[u64], query: &Query) -> Vec<u64> {
        let rt = &self.rt[t];
        let vs = self.header.geometry.voxel.size();
        let h = rt.layout.height;
        // SAFETY: only the records of `ids` are read: treelets of level `t` this thread loaded
        // (or found present) for the current query, so their pages are present and kept for
        // the query's epoch; loads write only absent pages.
        #[allow(unsafe_code)]
        let bytes = unsafe { self.cache.file().view() };
        let mut out = Vec::new();
        for &id in ids {
            let base = rt.layout.record_offset(id) as usize;
            for j in 0..(1u64 << (h - 1)) {
                let o = base + RECORD_HEAD + heap_index(h - 1, j) * vs;
                let [mn, mx] = self.header.quant.read(&bytes[o..o + vs], vs);
                if query.any_in(mn, mx) {
                    let b = (id << (h - 1)) + j;
                    out.push(2 * b);
                    out.push(2 * b + 1);
                }
            }
        }
        out
    }
}

/// The treelet part of the loader's sweep ([`crate::ooc::Sweeper`] runs it): the treelets each
/// level needs (both children of every bottom node whose range holds an iso-value), their
/// pages, the budget, and loading them in file order.
pub(super) struct TreeletSweep {
    pub(super) shared: Arc<Shared>,
    /// The treelets of the level complete last.
    pub(super) current: Vec<u64>,
    /// Pages of the treelets of the levels so far.
    pub(super) pages: u64,
}

impl SweepStep<Query> for TreeletSweep {
    fn begin(&mut self, _query: &Query) {
        self.current = vec![0];
        self.pages = self
            .shared
            .runs(0, &self.current)
            .iter()
            .map(|r| r.len() as u64)
            .sum::<u64>();
    }

    fn level(&mut self, level: u32, query: &Query, sweep: &Sweep<'_>) -> StepOutcome {
        #[cfg(feature = "fault-injection")]
        crate::fault::point("treelet-loader");
        let sh = &*self.shared;
        #[cfg(feature = "fault-injection")]
        while sh.hold.load(std::sync::atomic::Ordering::SeqCst) {
            if sweep.is_stale() {
                return StepOutcome::Abandoned;
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        let t = level as usize - 1;
        let pages = self.pages;
        let next = sh.children(t, &self.current, query);
        let runs = sh.runs(t + 1, &next);
        let new_pages: u64 = runs.iter().map(|r| r.len() as u64).sum();
        {
            let mut r = lock(&sh.report);
            r.treelets.push(next.len() as u64);
            r.pages = pages + new_pages;
            r.bytes = (pages + new_pages) * PAGE as u64;
        }
        if let Some(b) = sh.budget {
            if (pages + new_pages) * PAGE as u64 > b {
                return StepOutcome::Failed(format!(
                    "the working set needs {} MiB up to level {}, more than the {} MiB \
                     budget: rendering stays at {} levels of detail",
                    ((pages + new_pages) * PAGE as u64) >> 20,
                    t + 1,
                    b >> 20,
                    t + 1
                ));
            }
        }
        self.pages += new_pages;
        lock(&sh.needed).push(next.clone());
        // Load in file order, in runs, checking between runs for a new query. The runs of
        // the next window are announced to the operating system first, so that it has
        // several reads in flight while this thread copies the current ones.
        let file = sh.cache.file();
        let chunks: Vec<&[std::ops::Range<usize>]> = runs.chunks(64).collect();
        let announce = |c: &[std::ops::Range<usize>]| {
            for r in c {
                let _ = file.will_need(r.clone());
            }
        };
        if let Some(c) = chunks.first() {
            announce(c);
        }
        for (k, chunk) in chunks.iter().enumerate() {
            if sweep.is_stale() {
                return StepOutcome::Abandoned;
            }
            if let Some(c) = chunks.get(k + 1) {
                announce(c);
            }
            if let Err(e) = sh.load(chunk) {
                return StepOutcome::Failed(e.to_string());
            }
        }
        self.current = next;
        StepOutcome::Complete
    }
}
