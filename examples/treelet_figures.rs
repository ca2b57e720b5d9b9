//! The `treelet` traversal figures of issues 4 and 19 in one run: primary rays/s of `treelet`
//! (paper and compact layouts, height 9, fully loaded; its own walk and the generic kd-tree
//! walk on the same file) against `kdtree` and `wald` on the traversal bench's views (160×120
//! rays, one thread), interleaved passes, best of each. A pass is timed by the thread's CPU
//! time (`CLOCK_THREAD_CPUTIME_ID`), so that other programs on a busy machine, which take the
//! core away between passes and within them, do not count; they still share its caches.
//!
//! `cargo run --release --example treelet_figures -- [DATA] [SIZE] [ISO] [PASSES]` (default rm
//! 512 16 7; `attractor 512 25` for the other data set; more passes on a busy machine).

use std::sync::Arc;
use std::time::Duration;
use structures::Tracing;

use harness::render::{view_rays, Camera};
use structures::accel::{Accelerator, NoStats, Outcome, Query, Totals};
use structures::treelet::Walk;
use structures::{
    AnyVolume, KdParams, KdTree, Layout, Ray, Treelet, TreeletOptions, TreeletParams, Wald,
    WaldOptions, WaldParams,
};

/// Seconds of CPU time this thread has used.
fn thread_seconds() -> f64 {
    let t = rustix::time::clock_gettime(rustix::time::ClockId::ThreadCPUTime);
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

/// Rays/s of one pass over `rays`, one thread, in this thread's CPU time.
fn pass<A: Accelerator>(acc: &A, rays: &[Ray]) -> f64 {
    let t = thread_seconds();
    for r in rays {
        std::hint::black_box(acc.intersect(std::hint::black_box(r), &mut NoStats));
    }
    rays.len() as f64 / (thread_seconds() - t)
}

fn per_ray<A: Accelerator>(acc: &A, rays: &[Ray]) -> String {
    let mut t = Totals::default();
    for r in rays {
        acc.intersect(r, &mut t);
    }
    format!(
        "{:.1} nodes, {:.2} cells, {:.2} MMU requests per ray",
        t.per_ray(t.nodes),
        t.per_ray(t.cells),
        t.per_ray(t.mmu_requests)
    )
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let data = args.get(1).map_or("rm", |s| s.as_str()).to_string();
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(512);
    let iso: f32 = args
        .get(3)
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| harness::datasets::default_iso(&data, structures::VoxelType::U8));
    let v = match harness::datasets::generate(&data, [n; 3], 1, structures::VoxelType::U8).unwrap()
    {
        AnyVolume::U8(v) => Arc::new(v),
        _ => unreachable!("{data} is generated as u8"),
    };
    let passes: usize = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(7);
    let q = Query::single(iso);
    let dir = tempfile::tempdir().unwrap();
    let mut kd = KdTree::build(v.clone(), KdParams::default()).unwrap();
    kd.prepare(&q).unwrap();
    let mut wald = Wald::build_and_open(
        &v,
        WaldParams::default(),
        &dir.path().join("v.wald"),
        WaldOptions::default(),
    )
    .unwrap();
    wald.prepare(&q).unwrap();
    let open = |layout: Layout, name: &str| {
        let path = dir.path().join(name);
        let mut t = Treelet::build_and_open(
            &v,
            TreeletParams { height: 9, layout },
            &path,
            TreeletOptions::default(),
        )
        .unwrap();
        t.prepare(&q).unwrap();
        assert!(t.wait_complete(Duration::from_secs(600)));
        // The same file again, traced with the generic walk.
        let mut g = Treelet::<u8>::open(&path, TreeletOptions::default()).unwrap();
        g.set_walk(Walk::Generic);
        g.prepare(&q).unwrap();
        assert!(g.wait_complete(Duration::from_secs(600)));
        (t, g)
    };
    let (paper, paper_generic) = open(Layout::Paper, "p.treelet");
    let (compact, compact_generic) = open(Layout::Compact, "c.treelet");
    println!(
        "{data} {n}³ iso {iso}, one thread, 160×120 rays, best of {passes} interleaved passes \
         (thread CPU time)"
    );
    for view in ["overview", "zoom"] {
        let cam = Camera::named(view, [n; 3], v.spacing()).unwrap();
        let rays = view_rays(&cam, v.spacing(), 160, 120);
        for r in &rays {
            // Load what the view needs, so that `wald` is timed fully loaded.
            let mut o = wald.intersect(r, &mut NoStats);
            while o == Outcome::Missing {
                wald.wait_complete(Duration::from_secs(10));
                o = wald.intersect(r, &mut NoStats);
            }
        }
        for r in &rays {
            let o = paper.intersect(r, &mut NoStats);
            assert_eq!(o, paper_generic.intersect(r, &mut NoStats), "walks differ");
        }
        let mut best = [0f64; 6];
        for _ in 0..passes {
            best[0] = best[0].max(pass(&kd, &rays));
            best[1] = best[1].max(pass(&paper, &rays));
            best[2] = best[2].max(pass(&paper_generic, &rays));
            best[3] = best[3].max(pass(&compact, &rays));
            best[4] = best[4].max(pass(&compact_generic, &rays));
            best[5] = best[5].max(pass(&wald, &rays));
        }
        let k = |x: f64| x / 1e3;
        println!(
            "{view}: kdtree {:.0} k, wald {:.0} k rays/s; treelet {:.0} k ({:.2}× kdtree, \
             {:.2}× wald), generic walk {:.0} k ({:.2}× kdtree, {:.2}× wald); \
             treelet-compact {:.0} k ({:.2}× kdtree), generic walk {:.0} k ({:.2}× kdtree)",
            k(best[0]),
            k(best[5]),
            k(best[1]),
            best[1] / best[0],
            best[1] / best[5],
            k(best[2]),
            best[2] / best[0],
            best[2] / best[5],
            k(best[3]),
            best[3] / best[0],
            k(best[4]),
            best[4] / best[0],
        );
        println!("  kdtree: {}", per_ray(&kd, &rays));
        println!("  treelet: {}", per_ray(&paper, &rays));
        println!(
            "  treelet, generic walk: {}",
            per_ray(&paper_generic, &rays)
        );
        println!("  treelet-compact: {}", per_ray(&compact, &rays));
        println!("  wald: {}", per_ray(&wald, &rays));
    }
}
