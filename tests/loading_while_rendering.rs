//! Rendering while loading: the render threads (rayon's pool) trace frame after frame while the
//! loader thread of `wald` or `treelet` (or `grid`'s DataServer) fills memory, from a freshly
//! opened structure, again and again.
//!
//! What must hold on every run:
//! * `wald`: every pixel of every frame is either red (its data is not loaded yet) or exactly
//!   the in-core pixel (`kdtree`'s): missing data never makes a wrong pixel. Frames go on
//!   (each asks for what its red pixels missed) until one has no red pixel; with a budget of 48
//!   pages, evicting all the time, too.
//! * `treelet`: every frame is exactly the image of one level of detail (the fully loaded
//!   structure rendered with that many levels), never a mix of levels, and the levels never go
//!   back; the last frame is the finest level's, identical to the in-core frame.
//! * `grid` (blocking reads under a small budget): every frame is the in-core frame.
//!
//! Runs per structure: `LOADING_RUNS` (default 6).

use std::time::{Duration, Instant};
use structures::progress::Progress;
use structures::Tracing;

mod common;
use common::{open_grid_one_page, open_wald, settings, volume, write_small_brick_grid, Scene};

use harness::render::{render_frame, Frame, Quality, Settings, PIXEL_MISSING};
use structures::accel::{Accelerator, Query};
use structures::{
    Grid, GridOptions, GridParams, Layout, Treelet, TreeletOptions, TreeletParams, Wald,
    WaldOptions,
};

fn runs() -> usize {
    std::env::var("LOADING_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(6)
}

/// Render frames of `acc` back to back, each going to `check`, until `last(frame, loading was
/// over before it began)` says the frame was the last. Gives up (panics) after a minute.
fn render_while_loading<A: Accelerator>(
    acc: &A,
    s: &Settings,
    mut check: impl FnMut(usize, &Frame),
    last: impl Fn(&Frame, bool) -> bool,
) -> usize {
    let start = Instant::now();
    let mut n = 0;
    loop {
        let loaded = acc.wait_complete(Duration::ZERO);
        let f = render_frame(acc, s, 0);
        check(n, &f);
        n += 1;
        if last(&f, loaded) {
            return n;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "{}: loading did not finish within a minute ({n} frames)",
            acc.name()
        );
    }
}

#[test]
fn wald_frames_are_red_or_exact_until_complete() {
    let c = Scene::new();
    let (v, q, kd, path) = (&c.v, &c.q, &c.kd, c.path("wald"));
    structures::wald::build(v, 2, &path, &Progress::none()).unwrap();
    let mut frames_with_red = 0;
    for run in 0..runs() {
        // A budget on every other run: pages are evicted while frames are rendered.
        let budget = (run % 2 == 1).then_some(48 * 4096);
        for (quality, zoom) in [(Quality::Lq, false), (Quality::Hq, true)] {
            let s = settings(v, quality, zoom);
            let want = render_frame(kd, &s, 0);
            let w = open_wald(&path, budget, q);
            let mut last = None;
            let check = |n: usize, f: &Frame| {
                for (p, (&state, rgb)) in f.state.iter().zip(&f.rgb).enumerate() {
                    if state != PIXEL_MISSING {
                        assert_eq!(
                            (state, *rgb),
                            (want.state[p], want.rgb[p]),
                            "run {run}, budget {budget:?}, {quality:?}: frame {n}, pixel {p} \
                             is neither red nor the in-core pixel"
                        );
                    }
                }
                if f.missing > 0 {
                    frames_with_red += 1;
                }
                last = Some(f.rgb.clone());
            };
            render_while_loading(&w, &s, check, |f, _| f.missing == 0);
            // Every non-red pixel was checked above; the last frame has none.
            assert!(
                last.unwrap() == want.rgb,
                "run {run}: final frame differs from kdtree's"
            );
        }
    }
    assert!(
        frames_with_red > 0,
        "no frame was rendered before its data was loaded: the test did not test loading"
    );
}

#[test]
fn treelet_frames_are_whole_levels_of_detail_until_the_finest() {
    let c = Scene::new();
    let (v, q, kd, dir) = (&c.v, &c.q, &c.kd, &c.dir);
    for (height, layout) in [(3, Layout::Paper), (4, Layout::Compact)] {
        let path = dir.path().join(format!("v{height}.treelet"));
        structures::treelet::build(
            v,
            TreeletParams { height, layout },
            &path,
            structures::treelet::BuildOptions::default(),
        )
        .unwrap();
        let s = settings(v, Quality::Lq, false);
        // The image of every level of detail, from a fully loaded structure.
        let mut full = Treelet::<u8>::open(&path, TreeletOptions::default()).unwrap();
        full.prepare(q).unwrap();
        assert!(full.wait_complete(Duration::from_secs(30)));
        let levels = full.residency().lod_levels as u32;
        assert!(levels >= 3, "{levels} levels: too few to see refinement");
        let per_level: Vec<Vec<[f32; 3]>> = (1..=levels)
            .map(|k| {
                full.set_level_cap(Some(k));
                render_frame(&full, &s, 0).rgb
            })
            .collect();
        let want = render_frame(kd, &s, 0);
        assert!(
            per_level[levels as usize - 1] == want.rgb,
            "the finest level is not the in-core image"
        );
        let mut coarse_frames = 0;
        for run in 0..runs() {
            let mut t = Treelet::<u8>::open(&path, TreeletOptions::default()).unwrap();
            // A paused loader (the `fault-injection` hook): the first frame must be rendered
            // with the top level only, so every run has a coarse frame to check.
            t.hold_loading(true);
            t.prepare(q).unwrap();
            let first = render_frame(&t, &s, 0);
            assert_eq!(first.missing, 0, "treelet frames never have red pixels");
            assert_eq!(
                first.lod_loaded, 1,
                "height {height}, run {run}: the loader was held"
            );
            assert!(
                per_level[0] == first.rgb,
                "height {height}, run {run}: the frame with the top level loaded is not that \
                 level's image"
            );
            coarse_frames += 1;
            t.hold_loading(false);
            let mut level_seen = 1usize;
            let mut last = None;
            render_while_loading(
                &t,
                &s,
                |n, f| {
                    assert_eq!(f.missing, 0, "treelet frames never have red pixels");
                    // The frame is one level's image, at least the level loaded when it began.
                    let from = (f.lod_loaded.max(1) as usize).max(level_seen.max(1));
                    let k = (from..=levels as usize)
                        .find(|&k| per_level[k - 1] == f.rgb)
                        .unwrap_or_else(|| {
                            panic!(
                                "height {height}, run {run}: frame {n} (≥ {from} of {levels} \
                             levels) is not the image of one level of detail"
                            )
                        });
                    level_seen = k;
                    if k < levels as usize {
                        coarse_frames += 1;
                    }
                    last = Some(f.rgb.clone());
                },
                |_, loaded| loaded,
            );
            assert!(
                last.unwrap() == want.rgb,
                "height {height}, run {run}: the final frame is not the in-core image"
            );
        }
        // Every run had at least its held frame at the coarsest level, checked as a whole
        // level's image; frames while loading resumed are checked the same way.
        assert!(
            coarse_frames >= runs(),
            "height {height}: {coarse_frames} coarse frames in {} runs",
            runs()
        );
    }
}

#[test]
fn grid_frames_under_a_small_budget_are_the_in_core_frame() {
    let c = Scene::new();
    let (v, q, kd, path) = (&c.v, &c.q, &c.kd, c.path("grid"));
    write_small_brick_grid(v, &path);
    let s = settings(v, Quality::Hq, true);
    let want = render_frame(kd, &s, 0);
    for run in 0..runs() {
        let g = open_grid_one_page(&path, q);
        let f = render_frame(&g, &s, 0);
        assert_eq!(f.missing, 0);
        assert!(f.rgb == want.rgb, "run {run}: grid frame differs");
        assert!(g.io_stats().pages_evicted > 0, "the budget never evicted");
    }
}

/// Budgets smaller than anything useful: below one page (`wald`, `grid`) opening fails with a
/// message naming the budget; `treelet` loads its top level whatever the budget (rays need
/// it) and stops before the next with an error naming the budget, and frames render at that
/// one level rather than hanging; a build budget below what the pre-process holds refuses to
/// start and leaves no file.
#[test]
fn budgets_below_one_page_or_level() {
    let v = volume();
    let q = Query::single(16.0);
    let dir = tempfile::tempdir().unwrap();
    let wald = dir.path().join("v.wald");
    structures::wald::build(&v, 2, &wald, &Progress::none()).unwrap();
    let tiny = Some(100);
    let e = Wald::<u8>::open(
        &wald,
        WaldOptions {
            budget_bytes: tiny,
            ..WaldOptions::default()
        },
    )
    .expect_err("wald opens with a 100-byte budget")
    .to_string();
    assert!(e.contains("budget") && e.contains("100"), "{e}");
    let grid = dir.path().join("v.grid");
    structures::grid::build(&v, GridParams::default(), &grid, &Progress::none()).unwrap();
    let e = Grid::<u8>::open(&grid, GridOptions { budget_bytes: tiny })
        .expect_err("grid opens with a 100-byte budget")
        .to_string();
    assert!(e.contains("budget") && e.contains("100"), "{e}");

    let treelet = dir.path().join("v.treelet");
    let params = TreeletParams {
        height: 3,
        layout: Layout::Paper,
    };
    let small = structures::treelet::BuildOptions {
        budget_bytes: 1000,
        progress: Default::default(),
    };
    let e = structures::treelet::build(&v, params, &treelet, small)
        .expect_err("a treelet build within 1000 bytes")
        .to_string();
    assert!(e.contains("memory") || e.contains("budget"), "{e}");
    assert!(!treelet.exists());
    structures::treelet::build(&v, params, &treelet, Default::default()).unwrap();
    let mut t = Treelet::<u8>::open(&treelet, TreeletOptions { budget_bytes: tiny }).unwrap();
    t.prepare(&q).unwrap();
    assert!(!t.wait_complete(Duration::from_secs(30)));
    let e = t
        .load_report()
        .error
        .expect("an error for a 100-byte budget");
    assert!(e.contains("budget"), "{e}");
    let f = render_frame(&t, &settings(&v, Quality::Lq, false), 0);
    assert_eq!((f.missing, f.lod_loaded), (0, 1));
}
