//! The out-of-core protocols under loom's model checker: the real `PageTable`, `Loader` (with
//! its pager) and `BlockingCache`, built with loom's atomics, mutexes, condition variables and
//! threads (see `src/ooc/sync.rs`), run under every interleaving loom explores.
//!
//! ```sh
//! RUSTFLAGS="--cfg loom" cargo test -p structures --test loom --release
//! ```
//!
//! (`LOOM_MAX_PREEMPTIONS` bounds the preemptions per execution; the models set 3, which
//! covers every interleaving of these small models that loom reports as distinct within a
//! minute or two.) Without `--cfg loom` this file is empty.
//!
//! What is checked:
//! * a page's bytes written before its bit is set are seen by any thread that sees the bit
//!   (and a control model shows that loom does catch the race when the bit is published with
//!   `Relaxed`: the check can fail);
//! * the loader serves every request, racing requests for the same pages from two threads,
//!   with and without a budget that evicts, and with a query change (`cancel_pending`)
//!   racing the requests: it becomes idle (no lost wake-up: loom reports a deadlock
//!   otherwise), every page it reports present holds the file's bytes, a cancelled page can be
//!   asked for again, and dropping it joins its thread;
//! * two threads asking the blocking cache for the same page, or for different pages under a
//!   one-page budget, both get the file's bytes and never deadlock (a page is pinned while its
//!   `PageRef` lives: the other thread waits for the pin to go before it evicts the page);
//! * the eviction handshake of pages kept by epoch: a reader that finds a page present reads
//!   the file's bytes while the loader, short of room, tries to evict that page (it gives it
//!   back when it sees the reader's use), and the page is evicted in the next epoch;
//! * the sweeper's handshake: a second `prepare` while the first query's sweep runs never
//!   runs the top-level load during a step, never lets a step for the old query run after
//!   the new query's top level was loaded, never loses the new query (loom reports a
//!   deadlock if waiting for completion never returns), and waiting for completion returns
//!   once the last level is published, every level made for the new query;
//! * a query change during a sweep whose old query fails at its last level: what is
//!   published after the change (levels, and no error) is the new query's only; and after a
//!   `prepare` whose top-level load fails, no level is published.
#![cfg(loom)]

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use loom::cell::UnsafeCell;
use loom::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use loom::thread;
use structures::ooc::{
    BlockingCache, CacheConfig, Loader, PageTable, PagedFile, StepOutcome, Sweep, SweepStep,
    Sweeper,
};

const PS: usize = 4096;
const PAGES: usize = 4;

/// Run `f` under every interleaving loom explores; prints how many executions that was.
fn model(f: impl Fn() + Sync + Send + 'static) {
    use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};
    let mut b = loom::model::Builder::new();
    if b.preemption_bound.is_none() {
        b.preemption_bound = Some(3);
    }
    let runs = Arc::new(AtomicUsize::new(0));
    let counted = runs.clone();
    b.check(move || {
        counted.fetch_add(1, Relaxed);
        f()
    });
    eprintln!("{} executions explored", runs.load(Relaxed));
}

fn byte(offset: usize) -> u8 {
    (offset / PS * 31 + offset % 251) as u8
}

/// A file of `PAGES` known pages, one per test (`name`): tests run in parallel, and a file
/// rewritten under another model's open would make that model nondeterministic.
fn test_file(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("isoaccel-loom-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.bin"));
    std::fs::write(&path, (0..PAGES * PS).map(byte).collect::<Vec<u8>>()).unwrap();
    path
}

/// Whether `page` holds the file's bytes; the caller found it present and it is kept while
/// this reads it (seen by `access` in this epoch, or nothing loads any more).
fn page_ok(file: &PagedFile, page: usize) -> bool {
    let r = file.byte_range(page..page + 1);
    // SAFETY: the caller's contract above.
    unsafe { file.bytes(r.clone()) }
        .iter()
        .zip(r)
        .all(|(&b, o)| b == byte(o))
}

fn config(budget_pages: Option<usize>) -> CacheConfig {
    CacheConfig {
        budget_bytes: budget_pages.map(|n| (n * PS) as u64),
        max_batch_pages: 2,
        ..CacheConfig::default()
    }
}

/// A value published with a flag: written before the flag is set, read after it is seen set.
/// Loom tracks the accesses to the cell and fails on a data race.
struct Published<F> {
    flag: F,
    data: UnsafeCell<u64>,
}
// SAFETY: `data` is written only by the publishing thread before it sets the flag, and read
// only by threads that saw the flag; that the flag orders these accesses is what the models
// check (loom's `UnsafeCell` reports any access that is not ordered). The control model's flag
// deliberately does not: loom catches the race and panics (its expected outcome).
unsafe impl<F: Sync> Sync for Published<F> {}

/// The publication protocol, in a model: a thread writes 42 to the data and then sets the flag
/// with `set`; this thread reads the data if `is_set` sees the flag, and wants 42. Returns what
/// was shared, after the writer joined.
fn publish<F: Send + Sync + 'static>(
    flag: F,
    set: fn(&F),
    is_set: fn(&F) -> bool,
) -> Arc<Published<F>> {
    let p = Arc::new(Published {
        flag,
        data: UnsafeCell::new(0),
    });
    let w = {
        let p = p.clone();
        thread::spawn(move || {
            p.data.with_mut(|d| unsafe { *d = 42 }); // SAFETY: see `Published`
            set(&p.flag);
        })
    };
    if is_set(&p.flag) {
        // SAFETY: see `Published`.
        assert_eq!(p.data.with(|d| unsafe { *d }), 42);
    }
    w.join().unwrap();
    p
}

#[test]
fn a_set_bit_publishes_what_was_written_before() {
    model(|| {
        let p = publish(
            PageTable::new(70),
            |t| {
                t.mark_present(65);
            },
            |t| t.is_present(65),
        );
        assert!(p.flag.is_present(65) && !p.flag.is_present(64));
    });
}

/// The control: the same protocol with the bit set by a `Relaxed` store is a data race, and
/// loom finds it. Shows that the model above can fail.
#[test]
#[should_panic(expected = "Causality violation")]
fn control_a_relaxed_bit_publishes_nothing() {
    model(|| {
        publish(
            AtomicU64::new(0),
            |bit| bit.store(1, Ordering::Relaxed),
            |bit| bit.load(Ordering::Relaxed) == 1,
        );
    });
}

fn loader_model(path: &Path, budget_pages: Option<usize>, cancel: bool) {
    let path = path.to_path_buf();
    model(move || {
        let loader =
            Arc::new(Loader::new(PagedFile::open(&path).unwrap(), config(budget_pages)).unwrap());
        let asker = {
            let l = loader.clone();
            thread::spawn(move || {
                l.request(0, 0);
                l.request(1, 1);
            })
        };
        // This thread races the other for page 1, then asks for page 2, or changes the query.
        loader.request(1, 0);
        if cancel {
            loader.cancel_pending();
        } else {
            loader.request(2, 2);
        }
        asker.join().unwrap();
        assert!(loader.wait_idle(Duration::from_secs(3600)), "never idle");
        assert!(loader.error().is_none(), "{:?}", loader.error());
        let file = loader.file();
        for p in 0..PAGES {
            if loader.is_present(p) {
                assert!(page_ok(file, p), "page {p} is present with the wrong bytes");
            }
        }
        if let Some(b) = budget_pages {
            assert!(loader.pages().count_present() <= b, "over the budget");
        }
        if cancel {
            // A page the query change dropped can be asked for again and is then served.
            for p in [0, 1] {
                if !loader.is_present(p) {
                    assert!(loader.request(p, 0), "page {p} cannot be requested again");
                }
            }
            assert!(loader.wait_idle(Duration::from_secs(3600)));
            assert!(budget_pages.is_some() || (loader.is_present(0) && loader.is_present(1)));
        } else if budget_pages.is_none() {
            for p in 0..3 {
                assert!(
                    loader.is_present(p),
                    "page {p} was asked for and never loaded"
                );
            }
        }
        // Dropping the last handle stops and joins the loader thread.
        drop(Arc::try_unwrap(loader).ok().expect("one handle left"));
    });
}

/// The eviction handshake: a reader that finds page 0 present in the current epoch reads the
/// file's bytes although the loader, with room for one page, wants to evict it for page 1
/// meanwhile (page 0 was loaded in the epoch before, so it is a victim unless the reader's use
/// is seen). Either the reader sees page 0 absent, or the loader gives it back and waits for
/// the next epoch.
#[test]
fn a_page_seen_present_is_not_evicted_under_its_reader() {
    let path = test_file("evict-reader");
    model(move || {
        let loader =
            Arc::new(Loader::new(PagedFile::open(&path).unwrap(), config(Some(1))).unwrap());
        loader.request(0, 0);
        assert!(loader.wait_idle(Duration::from_secs(3600)));
        loader.advance_epoch();
        let reader = {
            let l = loader.clone();
            thread::spawn(move || {
                if l.access(0) {
                    assert!(page_ok(l.file(), 0), "page 0 changed under its reader");
                }
            })
        };
        loader.request(1, 0);
        reader.join().unwrap();
        assert!(loader.wait_idle(Duration::from_secs(3600)), "never idle");
        assert!(loader.pages().count_present() <= 1, "over the budget");
        // In the next epoch page 0 is evictable whatever the reader did: page 1 is served.
        loader.advance_epoch();
        assert!(loader.wait_idle(Duration::from_secs(3600)), "never idle");
        assert!(loader.is_present(1) && !loader.is_present(0));
        drop(Arc::try_unwrap(loader).ok().expect("one handle left"));
    });
}

#[test]
fn the_loader_serves_racing_requests() {
    loader_model(&test_file("loader"), None, false);
}

#[test]
fn the_loader_serves_racing_requests_under_a_one_page_budget() {
    loader_model(&test_file("loader-budget"), Some(1), false);
}

#[test]
fn a_query_change_races_the_requests() {
    loader_model(&test_file("cancel"), None, true);
}

fn blocking_model(path: &Path, budget_pages: Option<usize>, pages: [usize; 2]) {
    let path = path.to_path_buf();
    model(move || {
        let cache = Arc::new(
            BlockingCache::new(PagedFile::open(&path).unwrap(), config(budget_pages)).unwrap(),
        );
        let other = {
            let c = cache.clone();
            thread::spawn(move || {
                let b = c.get_or_load(pages[1]).unwrap();
                assert!(b
                    .iter()
                    .enumerate()
                    .all(|(i, &v)| v == byte(pages[1] * PS + i)));
            })
        };
        {
            // The page is pinned while `b` lives; the pin goes before the join (the other
            // thread may need this page's room under a one-page budget).
            let b = cache.get_or_load(pages[0]).unwrap();
            assert!(b
                .iter()
                .enumerate()
                .all(|(i, &v)| v == byte(pages[0] * PS + i)));
        }
        other.join().unwrap();
        if let Some(n) = budget_pages {
            assert!(cache.pages().count_present() <= n, "over the budget");
        }
    });
}

#[test]
fn two_readers_of_one_page() {
    blocking_model(&test_file("one-page"), None, [3, 3]);
}

#[test]
fn two_readers_of_two_pages_under_a_one_page_budget() {
    blocking_model(&test_file("two-pages"), Some(1), [0, 2]);
}

/// Levels of the sweeper models: the top one (loaded by `prepare`) and two swept.
const LEVELS: usize = 3;

/// What the sweeper models observe: whether a step is running, the query whose top level was
/// loaded last, and for each level the query that made it complete (written by the top-level
/// load or a step, read by the test thread once the level is published: loom reports a data
/// race if publication does not order the two).
struct Observed {
    busy: AtomicBool,
    current: AtomicU32,
    made: [UnsafeCell<u32>; LEVELS],
    /// A query whose sweep fails at the last level.
    failing: Option<u32>,
}
// SAFETY: `made[l]` is written by the top-level load (`l = 0`, in `prepare`) or by the step of
// level `l` (on the sweeper thread), and read only after level `l` was published; that this
// orders the accesses is what the models check.
unsafe impl Sync for Observed {}

impl Observed {
    fn new(failing: Option<u32>) -> Arc<Observed> {
        Arc::new(Observed {
            busy: AtomicBool::new(false),
            current: AtomicU32::new(0),
            made: std::array::from_fn(|_| UnsafeCell::new(0)),
            failing,
        })
    }

    /// The top-level load of `prepare` for query `q`.
    fn top(&self, q: u32) -> Result<(), ()> {
        assert!(
            !self.busy.load(Ordering::SeqCst),
            "the top level is loaded while a step runs"
        );
        self.current.store(q, Ordering::SeqCst);
        self.made[0].with_mut(|m| unsafe { *m = q }); // SAFETY: see `Observed`
        Ok(())
    }

    /// The levels published for the current query were all made for `q`.
    fn check_published(&self, sweeper: &Sweeper<u32>, q: u32) {
        let n = sweeper.levels_done() as usize;
        for (l, made) in self.made.iter().enumerate().take(n) {
            // SAFETY: see `Observed` (level `l` is published).
            let by = made.with(|m| unsafe { *m });
            assert_eq!(
                by, q,
                "level {l} is published for query {q} but was made for {by}"
            );
        }
    }
}

struct ModelStep(Arc<Observed>);

impl SweepStep<u32> for ModelStep {
    fn begin(&mut self, _: &u32) {}

    fn level(&mut self, level: u32, q: &u32, sweep: &Sweep<'_>) -> StepOutcome {
        let o = &*self.0;
        assert!(!o.busy.swap(true, Ordering::SeqCst), "two steps at once");
        assert_eq!(
            o.current.load(Ordering::SeqCst),
            *q,
            "a step for an old query after the new one's top level was loaded"
        );
        let out = if sweep.is_stale() {
            StepOutcome::Abandoned
        } else if o.failing == Some(*q) && level as usize == LEVELS - 1 {
            StepOutcome::Failed(format!("query {q} fails"))
        } else {
            o.made[level as usize].with_mut(|m| unsafe { *m = *q }); // SAFETY: see `Observed`
            StepOutcome::Complete
        };
        o.busy.store(false, Ordering::SeqCst);
        out
    }
}

/// Query 1, then query 2 while 1's sweep may be running; then wait for completion.
fn sweeper_model(failing: Option<u32>) {
    model(move || {
        let o = Observed::new(failing);
        let sweeper = Sweeper::new(LEVELS as u32, "sweep", ModelStep(o.clone())).unwrap();
        sweeper.prepare(1, || o.top(1)).unwrap();
        o.check_published(&sweeper, 1);
        sweeper.prepare(2, || o.top(2)).unwrap();
        // Whatever the old sweep was doing, nothing of it shows for query 2.
        o.check_published(&sweeper, 2);
        assert_eq!(
            sweeper.error(),
            None,
            "query 1's failure reported for query 2"
        );
        assert!(
            sweeper.wait_complete(Duration::from_secs(3600)),
            "{:?}",
            sweeper.error()
        );
        assert_eq!(sweeper.levels_done() as usize, LEVELS);
        assert!(sweeper.status().finished);
        o.check_published(&sweeper, 2);
        // Dropping it stops and joins the sweeper thread.
        drop(sweeper);
    });
}

#[test]
fn prepare_during_a_sweep_hands_over_the_new_query() {
    sweeper_model(None);
}

#[test]
fn the_old_sweep_is_not_reported_for_the_new_query() {
    sweeper_model(Some(1));
}

/// Query 1, then query 2 whose top-level load fails: nothing of query 1 stays published, and
/// nothing is swept for either.
#[test]
fn a_failed_top_level_load_publishes_nothing() {
    model(|| {
        let o = Observed::new(None);
        let sweeper = Sweeper::new(LEVELS as u32, "sweep", ModelStep(o.clone())).unwrap();
        sweeper.prepare(1, || o.top(1)).unwrap();
        assert_eq!(sweeper.prepare(2, || Err(())), Err(()));
        assert_eq!(
            sweeper.levels_done(),
            0,
            "query 1's levels published after a failed prepare"
        );
        assert!(!sweeper.status().finished);
        drop(sweeper);
    });
}
