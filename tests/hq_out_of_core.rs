//! HQ (soft shadows averaged over frames) of out-of-core structures from a freshly opened
//! file under a small budget: every frame is rendered until complete before it is averaged in,
//! so the image is `kdtree`'s HQ image bit for bit: `wald` (non-blocking, evicting), `grid`
//! (blocking) and `treelet` (levels of detail loading while frame 0 renders).

use std::time::Duration;

mod common;
use common::{open_grid_one_page, open_wald, settings, write_small_brick_grid, Scene};

use harness::render::{render_progressive, Completion, Frame, Quality, Settings};
use structures::accel::Accelerator;
use structures::progress::Progress;
use structures::{Layout, Treelet, TreeletOptions, TreeletParams};

const FRAMES: u32 = 4;
const UNTIL: Completion = Completion {
    max_rounds: 100_000,
    wait: Duration::from_millis(5),
};

/// The scene, the HQ zoom and `kdtree`'s HQ image of it.
fn hq_scene() -> (Scene, Settings, Frame) {
    let c = Scene::new();
    let s = settings(&c.v, Quality::Hq, true);
    let p = render_progressive(&c.kd, &s, FRAMES, UNTIL, |_, _| {});
    assert_eq!(p.rounds, [1; FRAMES as usize]);
    (c, s, p.frame)
}

/// HQ of `acc`, checked against `want`: every frame averaged in, none missing, same pixels.
fn check<A: Accelerator>(acc: &A, s: &Settings, want: &Frame, what: &str) -> Vec<u32> {
    let mut seen = 0;
    let p = render_progressive(acc, s, FRAMES, UNTIL, |_, f| {
        seen += 1;
        assert_eq!(
            f.missing, 0,
            "{what}: a frame with missing pixels was averaged in"
        );
    });
    assert!(p.complete(), "{what}: {} pixels missing", p.frame.missing);
    assert_eq!((seen, p.rounds.len()), (FRAMES, FRAMES as usize), "{what}");
    let differ = want
        .rgb
        .iter()
        .zip(&p.frame.rgb)
        .filter(|(a, b)| a != b)
        .count();
    assert_eq!(
        differ, 0,
        "{what}: {differ} pixels differ from kdtree's HQ image (rounds {:?})",
        p.rounds
    );
    assert_eq!((p.frame.hits, p.frame.missing), (want.hits, 0), "{what}");
    p.rounds
}

#[test]
fn wald_hq_under_a_small_budget_is_the_in_core_image() {
    let (c, s, want) = hq_scene();
    let (v, q, path) = (&c.v, &c.q, c.path("wald"));
    structures::wald::build(v, 2, &path, &Progress::none()).unwrap();
    for budget in [None, Some(48 * 4096)] {
        let w = open_wald(&path, budget, q);
        let rounds = check(&w, &s, &want, &format!("wald, budget {budget:?}"));
        assert!(
            rounds[0] > 1,
            "frame 0 of a fresh wald took one round: nothing loaded"
        );
    }
}

#[test]
fn grid_hq_under_a_small_budget_is_the_in_core_image() {
    let (c, s, want) = hq_scene();
    let (v, q, path) = (&c.v, &c.q, c.path("grid"));
    write_small_brick_grid(v, &path);
    let g = open_grid_one_page(&path, q);
    check(&g, &s, &want, "grid");
    assert!(g.io_stats().pages_evicted > 0, "the budget never evicted");
}

#[test]
fn treelet_hq_from_a_fresh_file_is_the_in_core_image() {
    let (c, s, want) = hq_scene();
    let (v, q, path) = (&c.v, &c.q, c.path("treelet"));
    let params = TreeletParams {
        height: 3,
        layout: Layout::Paper,
    };
    structures::treelet::build(v, params, &path, Default::default()).unwrap();
    let mut t = Treelet::<u8>::open(&path, TreeletOptions::default()).unwrap();
    t.prepare(q).unwrap();
    check(&t, &s, &want, "treelet");
}
