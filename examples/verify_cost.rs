//! What checking page checksums on load costs: a `wald` file of a 256³ u8 volume loaded page
//! by page through the [`Loader`] (Wald's MMU) and the [`BlockingCache`] (the DataServer),
//! without and with its page CRCs, from a warm and from a cold page cache.
//!
//! `cargo run --release --example verify_cost [n]` (n: volume edge, default 256).

use std::time::{Duration, Instant};

use structures::ooc::{BlockingCache, CacheConfig, Loader, PageCrcs, PagedFile};
use structures::progress::Progress;
use structures::{wald, Volume};

/// The `wald` file at `path` as pages (dropped from the page cache first when `cold`), how
/// many pages it has, and the cache settings checking `crcs`.
fn open(
    path: &std::path::Path,
    crcs: Option<PageCrcs>,
    cold: bool,
) -> (PagedFile, usize, CacheConfig) {
    let pf = PagedFile::open_with_page_size(path, wald::file::PAGE).unwrap();
    if cold {
        pf.drop_from_page_cache().unwrap();
    }
    let pages = pf.page_count();
    let config = CacheConfig {
        crcs,
        ..CacheConfig::default()
    };
    (pf, pages, config)
}

fn load_all_loader(path: &std::path::Path, crcs: Option<PageCrcs>, cold: bool) -> Duration {
    let (pf, pages, config) = open(path, crcs, cold);
    let paused = CacheConfig {
        start_paused: true,
        ..config
    };
    let loader = Loader::new(pf, paused).unwrap();
    for p in 0..pages {
        loader.request(p, p as u64);
    }
    let start = Instant::now();
    loader.resume();
    assert!(loader.wait_idle(Duration::from_secs(120)));
    let t = start.elapsed();
    assert!(loader.error().is_none(), "{:?}", loader.error());
    t
}

fn load_all_blocking(path: &std::path::Path, crcs: Option<PageCrcs>, cold: bool) -> Duration {
    let (pf, pages, config) = open(path, crcs, cold);
    let cache = BlockingCache::new(pf, config).unwrap();
    let start = Instant::now();
    for p in 0..pages {
        cache.get_or_load(p).unwrap();
    }
    start.elapsed()
}

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(256);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("v.wald");
    let v = Volume::<u8>::from_fn([n, n, n], |i, j, k| ((i * 7 + j * 13 + k * 29) % 251) as u8)
        .unwrap();
    wald::build(&v, 2, &path, &Progress::none()).unwrap();
    let (_, _, crcs) = wald::file::read_meta(&path).unwrap();
    let mib = std::fs::metadata(&path).unwrap().len() as f64 / (1 << 20) as f64;
    println!(
        "wald file of {n}³ u8: {mib:.1} MiB, {} checked pages",
        crcs.crcs.len()
    );
    for cold in [false, true] {
        for (name, f) in [
            ("Loader", load_all_loader as fn(_, _, _) -> Duration),
            ("BlockingCache", load_all_blocking),
        ] {
            // Best of 5, alternating, so that both see the same cache state.
            let (mut without, mut with) = (Duration::MAX, Duration::MAX);
            for _ in 0..5 {
                without = without.min(f(&path, None, cold));
                with = with.min(f(&path, Some(crcs.clone()), cold));
            }
            let ms = |d: Duration| d.as_secs_f64() * 1e3;
            println!(
                "{} {name}: {:.1} ms without checksums, {:.1} ms with ({:+.0} %, {:.0} vs {:.0} MiB/s)",
                if cold { "cold" } else { "warm" },
                ms(without),
                ms(with),
                (ms(with) / ms(without) - 1.0) * 100.0,
                mib / without.as_secs_f64(),
                mib / with.as_secs_f64(),
            );
        }
    }
}
