//! The out-of-core machinery: page table, paged file, trace, asynchronous loader and blocking
//! cache, on small files with known bytes.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Barrier};
use std::time::Duration;

#[path = "common/rng.rs"]
mod rng;
use rng::Rng;

use structures::ooc::{
    BlockingCache, CacheConfig, IoStats, IoTrace, LoadError, Loader, PageTable, PagedFile,
};

/// A cache after a stress run: the pages it loaded less those it evicted are those present,
/// and it met no error.
fn check_balanced(s: IoStats, pages: &PageTable, error: Option<LoadError>) {
    assert_eq!(
        s.pages_loaded - s.pages_evicted,
        pages.count_present() as u64
    );
    assert!(error.is_none(), "{error:?}");
}

const PS: usize = PagedFile::DEFAULT_PAGE_SIZE;
const WAIT: Duration = Duration::from_secs(30);

/// The byte at `offset` of every test file: differs between neighbouring pages.
fn expected(offset: usize) -> u8 {
    (offset as u32)
        .wrapping_mul(2_654_435_761)
        .wrapping_add((offset / PS) as u32 * 7)
        .rotate_right(13) as u8
}

fn make_file(dir: &Path, len: usize) -> PathBuf {
    let path = dir.join(format!("pages-{len}.bin"));
    std::fs::write(&path, (0..len).map(expected).collect::<Vec<u8>>()).unwrap();
    path
}

/// A new temporary folder holding a file of `len` bytes made by [`make_file`]; the folder goes
/// when the `TempDir` is dropped.
fn temp_file(len: usize) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = make_file(dir.path(), len);
    (dir, path)
}

/// Check the bytes of `page`, which the caller found present (and keeps so: a `Loader`'s page
/// seen by `access` in this epoch, or no loading going on).
fn check_page(file: &PagedFile, page: usize) {
    let r = file.byte_range(page..page + 1);
    // SAFETY: the page is present and kept while it is read (the callers' contract above).
    let got = unsafe { file.bytes(r.clone()) };
    assert!(
        got.iter().zip(r).all(|(&b, o)| b == expected(o)),
        "bytes of page {page}"
    );
}

fn paused(budget_pages: Option<usize>, max_batch: usize) -> CacheConfig {
    CacheConfig {
        budget_bytes: budget_pages.map(|n| (n * PS) as u64),
        max_batch_pages: max_batch,
        start_paused: true,
        ..CacheConfig::default()
    }
}

#[test]
fn types_are_send_and_sync() {
    fn check<T: Send + Sync>() {}
    check::<PageTable>();
    check::<PagedFile>();
    check::<IoTrace>();
    check::<Loader>();
    check::<BlockingCache>();
}

#[test]
fn page_table_set_clear_count() {
    let t = PageTable::new(1000);
    for p in (0..1000).step_by(3) {
        assert!(t.mark_present(p));
    }
    assert_eq!(t.count_present(), 334);
    for p in 0..1000 {
        assert_eq!(t.is_present(p), p % 3 == 0);
    }
    for p in (0..1000).step_by(6) {
        assert!(t.mark_absent(p));
    }
    assert_eq!(t.count_present(), 167);
    assert!(!t.is_present(1000));
}

#[test]
fn paged_file_pages_and_bytes() {
    let (dir, path) = temp_file(3 * PS + 100);
    let f = PagedFile::open(&path).unwrap();
    assert_eq!(f.path(), path);
    assert_eq!(f.len(), 3 * PS + 100);
    assert_eq!(f.page_size(), PS);
    assert_eq!(f.page_count(), 4);
    assert_eq!(f.byte_range(0..1).len(), PS);
    assert_eq!(f.byte_range(3..4).len(), 100, "the last page is short");
    assert_eq!(f.byte_range(2..4), 2 * PS..3 * PS + 100);
    assert_eq!(
        f.byte_range(3..9),
        3 * PS..3 * PS + 100,
        "clipped to the file"
    );
    assert_eq!(f.pages_of(PS - 1..PS + 1), 0..2);
    assert_eq!(f.pages_of(PS..2 * PS), 1..2);
    assert_eq!(f.pages_of(5..5), 0..0);
    assert_eq!(f.page_of(3 * PS + 99), 3);
    // SAFETY: no other thread touches `f`.
    let b = unsafe { f.bytes(PS - 10..PS + 10) };
    assert!(b.iter().all(|&v| v == 0), "pages not read are zero");
    // SAFETY: as above.
    assert_eq!(unsafe { f.fetch(0..4) }.unwrap(), f.len());
    for p in 0..4 {
        check_page(&f, p);
    }
    assert_eq!(
        f.read_at(PS - 10..PS + 10).unwrap(),
        (PS - 10..PS + 10).map(expected).collect::<Vec<u8>>()
    );
    assert!(f.read_at(3 * PS..4 * PS).is_err(), "beyond the end");

    let small = PagedFile::open_with_page_size(&path, 1000).unwrap();
    assert_eq!(small.page_count(), (3 * PS + 100).div_ceil(1000));
    assert!(PagedFile::open_with_page_size(&path, 0).is_err());
    assert!(PagedFile::open(&dir.path().join("missing")).is_err());

    let empty = dir.path().join("empty.bin");
    std::fs::write(&empty, b"").unwrap();
    let e = PagedFile::open(&empty).unwrap();
    assert!(e.is_empty());
    assert_eq!(e.page_count(), 0);
    e.drop_from_page_cache().unwrap();
}

#[test]
fn fetch_reads_and_evict_frees_exactly_the_pages() {
    let (_dir, path) = temp_file(64 * PS + 5);
    let file = std::fs::read(&path).unwrap();
    for page_size in [PS, 1000, 3 * PS] {
        let f = PagedFile::open_with_page_size(&path, page_size).unwrap();
        let n = f.page_count();
        let before = f.resident_bytes().expect("smaps");
        assert_eq!(before, 0, "nothing resident before a read");
        // SAFETY: no other thread touches `f` (here and below).
        assert_eq!(unsafe { f.fetch(0..n) }.unwrap(), f.len());
        assert_eq!(
            unsafe { f.bytes(0..f.len()) },
            &file[..],
            "the mapping holds the file after a fetch"
        );
        let all = f.resident_bytes().unwrap();
        assert_eq!(
            all,
            f.len().next_multiple_of(PS) as u64,
            "page size {page_size}"
        );
        assert_eq!(
            unsafe { f.fetch(n - 1..n) }.unwrap(),
            f.byte_range(n - 1..n).len()
        );
        for p in 0..n / 2 {
            unsafe { f.evict(p..p + 1) }.unwrap();
        }
        let r = f.byte_range(0..n / 2);
        // What is freed: the operating-system pages lying wholly inside one evicted page
        // (none for pages of 1000 bytes).
        let freed: Vec<usize> = (0..r.end / PS)
            .filter(|q| q * PS / page_size == ((q + 1) * PS - 1) / page_size)
            .collect();
        assert_eq!(
            f.resident_bytes().unwrap(),
            all - (freed.len() * PS) as u64,
            "page size {page_size}"
        );
        // They read as zero (after the measurement: reading maps the shared zero page, which
        // `mincore` counts as resident although it takes no memory).
        for q in freed {
            assert!(
                unsafe { f.bytes(q * PS..(q + 1) * PS) }
                    .iter()
                    .all(|&b| b == 0),
                "evicted pages are zero"
            );
        }
        for p in n / 2..n {
            check_page(&f, p);
        }
        f.drop_from_page_cache().unwrap();
        for p in n / 2..n {
            check_page(&f, p);
        }
        let e = unsafe { f.fetch(n..n + 1) }.unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::InvalidInput);
        assert!(unsafe { f.fetch(2..2) }.is_err(), "an empty range");
    }
}

#[test]
fn a_file_truncated_after_open_is_a_short_read() {
    let (_dir, path) = temp_file(8 * PS);
    let f = PagedFile::open(&path).unwrap();
    std::fs::OpenOptions::new()
        .write(true)
        .open(&path)
        .unwrap()
        .set_len(3 * PS as u64)
        .unwrap();
    // SAFETY: no other thread touches `f`.
    assert_eq!(unsafe { f.fetch(0..3) }.unwrap(), 3 * PS);
    let e = unsafe { f.fetch(5..6) }.unwrap_err();
    assert_eq!(e.kind(), std::io::ErrorKind::UnexpectedEof);
    assert!(e.to_string().contains("truncated"), "{e}");
    let cache = BlockingCache::new(
        PagedFile::open_with_page_size(&path, PS).unwrap(),
        CacheConfig::default(),
    );
    // Opened after the truncation: 3 pages, the 4th is beyond the end.
    assert!(cache.unwrap().get_or_load(3).is_err());
    let cache = BlockingCache::new(f, CacheConfig::default()).unwrap();
    match cache.get_or_load(6) {
        Err(LoadError::Io { kind, .. }) => assert_eq!(kind, std::io::ErrorKind::UnexpectedEof),
        other => panic!("{other:?}"),
    }
    assert!(!cache.is_present(6));
    let one = cache.get_or_load(1).unwrap();
    assert!(
        one.iter().zip(PS..).all(|(&v, o)| v == expected(o)),
        "pages before the end still read"
    );
}

#[test]
fn trace_records_and_writes_csv() {
    let dir = tempfile::tempdir().unwrap();
    let t = IoTrace::new();
    t.record(0.5, 4096, 8192, 3);
    t.record(t.now(), 0, 10, 0);
    assert_eq!(t.reads(), 2);
    assert_eq!(t.bytes(), 8202);
    assert_eq!(t.events()[0].tag, 3);
    let path = dir.path().join("trace.csv");
    t.write_csv(&path).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let lines: Vec<_> = text.lines().collect();
    assert_eq!(lines[0], "t,offset,len,tag");
    assert_eq!(lines[1], "0.500000000,4096,8192,3");
    assert!(lines[2].ends_with(",0,10,0"));
    assert_eq!(lines.len(), 3);
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(names.len(), 1, "no temporary file left");
}

#[test]
fn loader_loads_requested_pages_with_their_bytes() {
    let (_dir, path) = temp_file(10 * PS + 7);
    let loader = Loader::new(PagedFile::open(&path).unwrap(), CacheConfig::default()).unwrap();
    assert!(loader.is_idle());
    assert!(!loader.access(2));
    for p in [2, 5, 10] {
        assert!(loader.request(p, 0));
    }
    assert!(loader.wait_idle(WAIT));
    for p in 0..11 {
        assert_eq!(loader.access(p), [2, 5, 10].contains(&p), "page {p}");
    }
    for p in [2, 5, 10] {
        check_page(loader.file(), p);
    }
    let mut events = loader.trace().events();
    events.sort_by_key(|e| e.offset);
    let got: Vec<_> = events.iter().map(|e| (e.offset, e.len)).collect();
    let want = vec![
        (2 * PS as u64, PS as u64),
        (5 * PS as u64, PS as u64),
        (10 * PS as u64, 7),
    ];
    assert_eq!(got, want);
    let s = loader.stats();
    assert_eq!(
        (
            s.pages_loaded,
            s.reads,
            s.bytes_read,
            s.misses,
            s.pages_evicted
        ),
        (3, 3, 2 * PS as u64 + 7, 3, 0)
    );
    assert!(!loader.request(5, 0), "present pages are not queued");
    assert!(loader.error().is_none());
}

#[test]
fn duplicate_requests_load_once() {
    let (_dir, path) = temp_file(8 * PS);
    let loader = Loader::new(PagedFile::open(&path).unwrap(), paused(None, 1)).unwrap();
    let queued: Vec<_> = (0..10).map(|i| loader.request(3, i)).collect();
    assert_eq!(queued.iter().filter(|&&q| q).count(), 1);
    assert!(!loader.is_idle());
    assert!(!loader.wait_idle(Duration::from_millis(20)), "paused");
    loader.resume();
    assert!(loader.wait_idle(WAIT));
    assert_eq!(loader.trace().reads(), 1);
    assert_eq!(loader.stats().misses, 1);
    assert!(loader.is_present(3));
}

#[test]
fn priorities_order_the_loads() {
    let (_dir, path) = temp_file(16 * PS);
    let loader = Loader::new(PagedFile::open(&path).unwrap(), paused(None, 1)).unwrap();
    // Smaller is sooner; equal priorities in request order.
    for (page, prio) in [(3, 10), (7, 2), (1, 5), (9, 2), (12, 0), (14, 99)] {
        assert!(loader.request(page, prio));
    }
    loader.resume();
    assert!(loader.wait_idle(WAIT));
    let order: Vec<_> = loader
        .trace()
        .events()
        .iter()
        .map(|e| e.offset as usize / PS)
        .collect();
    assert_eq!(order, vec![12, 7, 9, 1, 3, 14]);
    let t: Vec<_> = loader.trace().events().iter().map(|e| e.t).collect();
    assert!(t.windows(2).all(|w| w[0] <= w[1]));
}

#[test]
fn adjacent_pages_are_read_together() {
    let (_dir, path) = temp_file(16 * PS);
    for (batch, reads) in [(16, 1), (3, 2), (1, 5)] {
        let loader = Loader::new(PagedFile::open(&path).unwrap(), paused(None, batch)).unwrap();
        for p in [6, 4, 5, 8, 7] {
            loader.request(p, 0);
        }
        loader.resume();
        assert!(loader.wait_idle(WAIT));
        assert_eq!(loader.trace().reads(), reads, "batches of {batch}");
        assert_eq!(loader.stats().pages_loaded, 5);
        assert_eq!(loader.trace().bytes(), 5 * PS as u64);
        for p in 4..9 {
            check_page(loader.file(), p);
        }
        // The stale queue entries of pages read in a batch were dropped: everything may be
        // requested again after eviction and nothing is left queued.
        assert!(loader.is_idle());
    }
}

#[test]
fn budget_is_kept_and_least_recently_used_pages_go_first() {
    let (_dir, path) = temp_file(12 * PS);
    let config = CacheConfig {
        budget_bytes: Some(3 * PS as u64 + 100),
        max_batch_pages: 1,
        ..CacheConfig::default()
    };
    let loader = Loader::new(PagedFile::open(&path).unwrap(), config).unwrap();
    let load = |p| {
        assert!(loader.request(p, 0), "page {p} queued");
        assert!(loader.wait_idle(WAIT));
        assert!(loader.is_present(p));
        assert!(loader.pages().count_present() * PS <= 3 * PS + 100);
    };
    for p in [0, 1, 2] {
        load(p);
        loader.advance_epoch();
    }
    // Page 0 used last: 1 is the least recently used, then 2.
    assert!(loader.access(0));
    load(3);
    assert!(!loader.is_present(1) && loader.is_present(0) && loader.is_present(2));
    loader.advance_epoch();
    load(4);
    assert!(!loader.is_present(2), "2 was older than 0");
    assert_eq!(loader.stats().pages_evicted, 2);
    // Evicted pages can be requested again.
    load(1);
    check_page(loader.file(), 1);
    for p in 0..12 {
        if !loader.is_present(p) {
            loader.advance_epoch();
            load(p);
        }
    }
    let s = loader.stats();
    assert_eq!(s.pages_loaded - s.pages_evicted, 3);
    // Pages used in this epoch are kept: with the budget full of them the loader serves
    // nothing more (and is idle) until the next epoch, then evicts and serves the request.
    loader.advance_epoch();
    let present: Vec<usize> = (0..12).filter(|&p| loader.is_present(p)).collect();
    assert_eq!(present.len(), 3);
    for &p in &present {
        assert!(loader.access(p));
    }
    let absent = (0..12).find(|&p| !loader.is_present(p)).unwrap();
    assert!(loader.request(absent, 0));
    assert!(loader.wait_idle(WAIT));
    assert!(
        !loader.is_present(absent),
        "a page used in this epoch was evicted"
    );
    assert!(present.iter().all(|&p| loader.is_present(p)));
    loader.advance_epoch();
    assert!(loader.wait_idle(WAIT));
    assert!(loader.is_present(absent), "served in the next epoch");
    let tiny = CacheConfig {
        budget_bytes: Some(PS as u64 - 1),
        ..CacheConfig::default()
    };
    assert!(Loader::new(PagedFile::open(&path).unwrap(), tiny).is_err());
}

#[test]
fn stress_four_threads_tiny_budget() {
    let pages = 64;
    let budget = 5;
    let (_dir, path) = temp_file(pages * PS - 123);
    let config = CacheConfig {
        budget_bytes: Some((budget * PS) as u64),
        max_batch_pages: 4,
        ..CacheConfig::default()
    };
    let loader = Loader::new(PagedFile::open(&path).unwrap(), config).unwrap();
    // Frames of 1000 accesses per thread; the epoch advances between frames, when no thread
    // reads (the contract of `advance_epoch`).
    for frame in 0..20u64 {
        std::thread::scope(|s| {
            for t in 0..4u64 {
                let loader = &loader;
                s.spawn(move || {
                    let mut rng = Rng(0x9E37_79B9_7F4A_7C15 ^ (t + 1) ^ (frame << 8));
                    for _ in 0..1000 {
                        let p = rng.below(pages);
                        if loader.access(p) {
                            // Read while the loader may be evicting other pages: a page seen
                            // present in this frame keeps the file's bytes.
                            check_page(loader.file(), p);
                        } else {
                            loader.request(p, rng.next() % 8);
                        }
                        assert!(loader.pages().count_present() <= budget);
                    }
                });
            }
        });
        loader.advance_epoch();
    }
    assert!(loader.wait_idle(WAIT), "the loader finishes");
    assert!(loader.pages().count_present() <= budget);
    for p in 0..pages {
        if loader.is_present(p) {
            check_page(loader.file(), p);
        }
    }
    let s = loader.stats();
    assert!(s.pages_loaded > 0 && s.pages_evicted > 0, "{s:?}");
    check_balanced(s, loader.pages(), loader.error());
}

#[test]
fn dropping_a_busy_loader_joins_its_thread() {
    let (_dir, path) = temp_file(256 * PS);
    let loader = Loader::new(
        PagedFile::open(&path).unwrap(),
        CacheConfig {
            max_batch_pages: 1,
            ..CacheConfig::default()
        },
    )
    .unwrap();
    for p in (0..256).rev() {
        loader.request(p, p as u64);
    }
    drop(loader);
    let paused_loader = Loader::new(PagedFile::open(&path).unwrap(), paused(None, 1)).unwrap();
    paused_loader.request(1, 0);
    drop(paused_loader);
}

#[test]
fn requests_beyond_the_end_are_rejected() {
    let (_dir, path) = temp_file(4 * PS);
    let loader = Loader::new(PagedFile::open(&path).unwrap(), CacheConfig::default()).unwrap();
    assert!(!loader.request(4, 0));
    assert!(!loader.request(usize::MAX, 0));
    assert!(!loader.access(4));
    assert!(matches!(
        loader.error(),
        Some(LoadError::OutOfRange {
            page: 4,
            pages: 4,
            ..
        })
    ));
    assert!(loader.request(0, 0));
    assert!(loader.wait_idle(WAIT));
    assert!(loader.is_present(0));

    let cache =
        BlockingCache::new(PagedFile::open(&path).unwrap(), CacheConfig::default()).unwrap();
    assert!(cache.get_or_load(4).is_err());
    assert!(cache.load_range(2..5).is_err());
    assert!(cache.error().is_some());
    let page = cache.get_or_load(3).unwrap();
    let r = cache.file().byte_range(3..4);
    assert!(page.iter().zip(r).all(|(&v, o)| v == expected(o)));
}

#[test]
fn a_failed_read_is_an_error_and_the_page_stays_absent() {
    let (_dir, path) = temp_file(4 * PS);
    let loader = Loader::new(PagedFile::open(&path).unwrap(), paused(None, 4)).unwrap();
    let cache =
        BlockingCache::new(PagedFile::open(&path).unwrap(), CacheConfig::default()).unwrap();
    // Shrink the file under the mappings; nothing touches the mapped bytes past the new end,
    // because the loaders read with pread first.
    std::fs::OpenOptions::new()
        .write(true)
        .open(&path)
        .unwrap()
        .set_len(PS as u64)
        .unwrap();
    for p in [0, 2, 3] {
        loader.request(p, 0);
    }
    loader.resume();
    assert!(loader.wait_idle(WAIT));
    assert!(loader.is_present(0), "page 0 is still in the file");
    assert!(!loader.is_present(2) && !loader.is_present(3));
    match loader.error() {
        Some(LoadError::Io { kind, .. }) => assert_eq!(kind, std::io::ErrorKind::UnexpectedEof),
        other => panic!("expected an I/O error, got {other:?}"),
    }
    assert!(!loader.request(2, 0), "a failed page is not queued again");
    loader.request(1, 0);
    assert!(loader.wait_idle(WAIT));
    assert!(!loader.is_present(1) && loader.is_idle());

    assert!(matches!(cache.get_or_load(2), Err(LoadError::Io { .. })));
    assert!(!cache.is_present(2));
    assert!(cache.get_or_load(0).is_ok());
    let e: structures::StructureError = cache.error().unwrap().into();
    assert!(e.to_string().contains("pages 2..3"), "{e}");
}

#[test]
fn blocking_cache_reads_a_page_once_for_many_threads() {
    let (_dir, path) = temp_file(8 * PS);
    let cache =
        BlockingCache::new(PagedFile::open(&path).unwrap(), CacheConfig::default()).unwrap();
    let barrier = Barrier::new(4);
    std::thread::scope(|s| {
        for _ in 0..4 {
            s.spawn(|| {
                barrier.wait();
                let b = cache.get_or_load(5).unwrap();
                assert!(b.iter().zip(5 * PS..).all(|(&v, o)| v == expected(o)));
            });
        }
    });
    assert_eq!(cache.trace().reads(), 1);
    assert_eq!(cache.stats().pages_loaded, 1);
    assert!(cache.access(5));
}

#[test]
fn blocking_cache_loads_different_pages_in_parallel() {
    let pages = 40;
    let (_dir, path) = temp_file(pages * PS);
    let trace = Arc::new(IoTrace::new());
    let config = CacheConfig {
        tag: 7,
        trace: Some(Arc::clone(&trace)),
        ..CacheConfig::default()
    };
    let cache = BlockingCache::new(PagedFile::open(&path).unwrap(), config).unwrap();
    let barrier = Barrier::new(4);
    std::thread::scope(|s| {
        for t in 0..4 {
            let (cache, barrier) = (&cache, &barrier);
            s.spawn(move || {
                barrier.wait();
                for p in (t..pages).step_by(4) {
                    cache.get_or_load(p).unwrap();
                }
            });
        }
    });
    assert_eq!(cache.pages().count_present(), pages);
    assert_eq!(trace.reads(), pages, "every page read once");
    assert!(trace.events().iter().all(|e| e.tag == 7));
    // A range: the present pages are skipped, the absent ones read in one go.
    let cache =
        BlockingCache::new(PagedFile::open(&path).unwrap(), CacheConfig::default()).unwrap();
    cache.get_or_load(12).unwrap();
    cache.load_range(10..16).unwrap();
    let got: Vec<_> = cache
        .trace()
        .events()
        .iter()
        .map(|e| (e.offset as usize / PS, e.len as usize / PS))
        .collect();
    assert_eq!(got, vec![(12, 1), (10, 2), (13, 3)]);
}

#[test]
fn blocking_cache_stress_tiny_budget() {
    let pages = 32;
    let budget = 2;
    let (_dir, path) = temp_file(pages * PS);
    let config = CacheConfig {
        budget_bytes: Some((budget * PS) as u64),
        ..CacheConfig::default()
    };
    let cache = BlockingCache::new(PagedFile::open(&path).unwrap(), config).unwrap();
    std::thread::scope(|s| {
        for t in 0..4u64 {
            let cache = &cache;
            s.spawn(move || {
                let mut rng = Rng(0x2545_F491_4F6C_DD1D ^ (t + 1));
                for _ in 0..3000 {
                    let p = rng.below(pages);
                    if rng.below(8) == 0 {
                        let end = (p + 1 + rng.below(4)).min(pages);
                        cache.load_range(p..end).unwrap();
                    } else {
                        let b = cache.get_or_load(p).unwrap();
                        assert!(b.iter().zip(p * PS..).all(|(&v, o)| v == expected(o)));
                    }
                    assert!(cache.pages().count_present() <= budget);
                }
            });
        }
    });
    check_balanced(cache.stats(), cache.pages(), cache.error());
}

#[test]
fn fetch_reads_large_ranges_in_pieces() {
    let len = (1 << 20) * 2 + 3 * PS + 17;
    let (_dir, path) = temp_file(len);
    let f = PagedFile::open(&path).unwrap();
    // SAFETY: no other thread touches `f`.
    assert_eq!(unsafe { f.fetch(0..f.page_count()) }.unwrap(), len);
    let cache =
        BlockingCache::new(PagedFile::open(&path).unwrap(), CacheConfig::default()).unwrap();
    cache.load_range(0..f.page_count()).unwrap();
    assert_eq!(cache.trace().reads(), 1, "one traced read");
    assert_eq!(cache.trace().bytes(), len as u64);
    for p in 0..f.page_count() {
        check_page(cache.file(), p);
    }
}

/// A sweep step that panics at level 2 (as a bug in a structure's step would).
struct PanicsAtLevelTwo;

impl structures::ooc::SweepStep<u32> for PanicsAtLevelTwo {
    fn begin(&mut self, _: &u32) {}
    fn level(
        &mut self,
        level: u32,
        _: &u32,
        _: &structures::ooc::Sweep<'_>,
    ) -> structures::ooc::StepOutcome {
        assert!(level != 2, "a bug in the step at level {level}");
        structures::ooc::StepOutcome::Complete
    }
}

/// A step that panics is the sweep's error at once: `wait_complete` returns instead of waiting
/// for a thread that is gone, and the failure stays for later queries.
#[test]
fn a_panicking_sweep_step_is_an_error_not_a_wait() {
    let sweeper = structures::ooc::Sweeper::new(4, "panicking-sweep", PanicsAtLevelTwo).unwrap();
    sweeper.prepare(1, || Ok::<(), ()>(())).unwrap();
    assert!(!sweeper.wait_complete(WAIT));
    let why = sweeper.error().expect("the panic is the sweep's error");
    assert!(
        why.contains("panicked") && why.contains("a bug in the step at level 2"),
        "{why}"
    );
    assert_eq!(sweeper.levels_done(), 2, "levels 0 and 1 were complete");
    assert_eq!(sweeper.panicked().as_deref(), Some(why.as_str()));
    // The thread has ended: a new query gets the same error, and nothing is swept.
    sweeper.prepare(2, || Ok::<(), ()>(())).unwrap();
    assert!(!sweeper.wait_complete(WAIT));
    assert_eq!(sweeper.error().as_deref(), Some(why.as_str()));
    assert_eq!(sweeper.levels_done(), 1);
}
