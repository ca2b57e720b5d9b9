//! Traversal side by side: primary rays/s of every structure on the same views of the same
//! volumes, one thread (`wald` fully loaded for the view first; `treelet` with its own walk
//! and, as `treelet-generic-walk`, the same file with the generic kd-tree walk), plus build
//! times and the
//! per-query rebuild (`prepare`) of `bvh` on `rm` 256³ (and 512³ when `ISOACCEL_BENCH_SIZE` ≥
//! 512), and loading from a cold page cache: `treelet`'s whole working set for the iso-value
//! against `wald` completing one view. Nodes and cells per ray and structure bytes are printed
//! once per configuration (criterion measures time only).
//!
//! Volumes: `rm` and `attractor` at `ISOACCEL_BENCH_SIZE` samples per axis (default 128, so
//! that `cargo bench -- --quick` and CI stay short; use 512 for the figures in the notes).
//! Views: `overview` and `zoom` at 160×120 rays (the same camera as a 640×480 image, sampled
//! more sparsely).

mod common;

use std::hint::black_box;
use std::sync::Arc;
use structures::progress::Progress;
use structures::Tracing;

use criterion::{BenchmarkId, Criterion, Throughput};
use harness::render::{view_ray_blocks, view_rays, Camera};
use structures::accel::{Accelerator, NoStats, Outcome, Query, Totals};
use structures::kdtree::LANES;
use structures::{
    AnyVolume, BrickBvh, BvhBuilder, BvhParams, Grid, GridParams, KdParams, KdTree, Layout, Octree,
    Ray, Reference, Treelet, TreeletOptions, TreeletParams, Volume, Wald, WaldOptions, WaldParams,
};

fn size() -> usize {
    std::env::var("ISOACCEL_BENCH_SIZE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(128)
}

fn volume(name: &str, n: usize) -> Arc<Volume<u8>> {
    match harness::datasets::generate(name, [n; 3], 1, structures::VoxelType::U8).unwrap() {
        AnyVolume::U8(v) => Arc::new(v),
        _ => unreachable!("{name} is generated as u8"),
    }
}

/// Drop a file from the OS page cache (cold-cache runs).
fn drop_cache(path: &std::path::Path) {
    structures::ooc::PagedFile::open(path)
        .unwrap()
        .drop_from_page_cache()
        .unwrap();
}

/// `acc` prepared for `q`.
fn prepared<A: Accelerator>(mut acc: A, q: &Query) -> A {
    acc.prepare(q).unwrap();
    acc
}

fn trace_all<A: Accelerator>(acc: &A, rays: &[Ray]) -> u32 {
    let mut hits = 0;
    for ray in rays {
        hits += acc.intersect(black_box(ray), &mut NoStats).hit().is_some() as u32;
    }
    hits
}

/// `rays` (in pixel blocks, [`view_ray_blocks`]) traced as packets of [`LANES`].
fn trace_packets<A: Accelerator>(acc: &A, rays: &[Ray]) -> u32 {
    let mut out = [Outcome::Miss; LANES];
    let mut hits = 0;
    for packet in rays.chunks(LANES) {
        acc.intersect_packet(black_box(packet), &mut out, &mut NoStats);
        hits += out[..packet.len()]
            .iter()
            .filter(|o| o.hit().is_some())
            .count() as u32;
    }
    hits
}

fn report<A: Accelerator>(label: &str, acc: &A, rays: &[Ray]) {
    let mut t = Totals::default();
    for ray in rays {
        acc.intersect(ray, &mut t);
    }
    let m = acc.memory();
    eprintln!(
        "{label}: {:.1} nodes/ray, {:.2} cells/ray, {:.2} MMU requests/ray, {:.1} MB structure, {:.1} MB voxels in core",
        t.per_ray(t.nodes),
        t.per_ray(t.cells),
        t.per_ray(t.mmu_requests),
        m.structure_bytes as f64 / 1e6,
        m.voxel_bytes as f64 / 1e6
    );
}

/// Bench `name`: the structure file at `path`, opened by `open` from a cold page cache (the
/// file dropped from it before each run), prepared for `q` and loaded by `load`.
fn cold_load<A: Accelerator>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: String,
    path: &std::path::Path,
    q: &Query,
    open: impl Fn(&std::path::Path) -> A,
    load: impl Fn(&A),
) {
    g.bench_function(name, |b| {
        b.iter_batched(
            || {
                drop_cache(path);
                open(path)
            },
            |mut acc| {
                acc.prepare(q).unwrap();
                load(&acc);
                acc
            },
            criterion::BatchSize::PerIteration,
        )
    });
}

/// The benches of one view (`$tag`): each of `singles` reports its counters (all of them
/// first), then is timed on `$rays` one ray at a time; then each of `packets` is timed on
/// `$blocks` as packets (`LABEL/packet`).
macro_rules! view_benches {
    ($g:ident, $id:ident, $tag:expr, $rays:expr, $blocks:expr;
     singles: $($label:literal => $acc:ident),+;
     packets: $($plabel:literal => $pacc:ident),+) => {
        $(report(&format!("{} {}", $label, $tag), &$acc, $rays);)+
        $($g.bench_function($id($label), |b| b.iter(|| trace_all(&$acc, $rays)));)+
        $($g.bench_function($id(concat!($plabel, "/packet")), |b| {
            b.iter(|| trace_packets(&$pacc, $blocks))
        });)+
    };
}

fn bench(c: &mut Criterion) {
    let n = size();
    let mut g = c.benchmark_group("traversal");
    g.sample_size(10);
    for (data, iso) in [("rm", 16.0f32), ("attractor", 25.0)] {
        let v = volume(data, n);
        let spacing = v.spacing();
        let q = Query::single(iso);
        let reference = prepared(Reference::new(v.clone()), &q);
        let kd1 = prepared(
            KdTree::build(v.clone(), KdParams { leaf_cells: 1 }).unwrap(),
            &q,
        );
        let kd2 = prepared(
            KdTree::build(v.clone(), KdParams { leaf_cells: 2 }).unwrap(),
            &q,
        );
        let octree = prepared(Octree::build(v.clone()).unwrap(), &q);
        eprintln!("octree {data}{n}: {}", octree.report());
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("v.wald");
        let wald = Wald::build_and_open(&v, WaldParams::default(), &path, WaldOptions::default());
        let wald = prepared(wald.unwrap(), &q);
        let grid_path = dir.path().join("v.grid");
        let grid = Grid::build_and_open(&v, GridParams::default(), &grid_path, Default::default());
        let grid = prepared(grid.unwrap(), &q);
        let bvh = prepared(
            BrickBvh::build(v.clone(), BvhParams::default()).unwrap(),
            &q,
        );
        let cwbvh = BvhParams {
            builder: BvhBuilder::Cwbvh,
            ..BvhParams::default()
        };
        let cwbvh = prepared(BrickBvh::build(v.clone(), cwbvh).unwrap(), &q);
        let open_treelet = |layout: Layout, name: &str| {
            let params = TreeletParams { height: 9, layout };
            let path = dir.path().join(name);
            let mut t =
                Treelet::build_and_open(&v, params, &path, TreeletOptions::default()).unwrap();
            t.prepare(&q).unwrap();
            assert!(t.wait_complete(std::time::Duration::from_secs(600)));
            t
        };
        let treelet = open_treelet(Layout::Paper, "v.treelet");
        let treelet_compact = open_treelet(Layout::Compact, "c.treelet");
        // The same file with the generic kd-tree walk instead of the treelet walk.
        let mut treelet_generic =
            Treelet::<u8>::open(&dir.path().join("v.treelet"), TreeletOptions::default()).unwrap();
        treelet_generic.set_walk(structures::treelet::Walk::Generic);
        treelet_generic.prepare(&q).unwrap();
        assert!(treelet_generic.wait_complete(std::time::Duration::from_secs(600)));
        for view in ["overview", "zoom"] {
            let cam = Camera::named(view, [n; 3], spacing).unwrap();
            let rays = view_rays(&cam, spacing, 160, 120);
            let blocks = view_ray_blocks(&cam, spacing, 160, 120);
            // Load what the view needs, so that `wald` is timed fully loaded.
            for ray in &rays {
                harness::conformance::trace_complete(&wald, ray, harness::conformance::TRACE_TRIES);
            }
            g.throughput(Throughput::Elements(rays.len() as u64));
            let id = |s: &str| BenchmarkId::new(s, format!("{data}{n}/{view}"));
            let tag = format!("{data}{n}/{view}");
            view_benches!(g, id, tag, &rays, &blocks;
                singles: "reference" => reference, "kdtree-cell" => kd1, "kdtree-brick" => kd2,
                    "octree" => octree, "wald" => wald, "treelet" => treelet,
                    "treelet-generic-walk" => treelet_generic,
                    "treelet-compact" => treelet_compact, "grid" => grid, "bvh" => bvh,
                    "bvh-cwbvh" => cwbvh;
                // The same rays as packets of 4×4 pixels (structures without a packet walk
                // trace them one by one, so their figures show the cost of the default).
                packets: "kdtree-cell" => kd1, "wald" => wald, "treelet" => treelet,
                    "grid" => grid, "octree" => octree, "bvh" => bvh
            );
        }
    }
    g.finish();

    let mut g = c.benchmark_group("build");
    g.sample_size(10);
    let v = volume("rm", n);
    g.throughput(Throughput::Bytes(v.byte_len()));
    for leaf in [1u32, 2] {
        g.bench_function(format!("kdtree-leaf{leaf}/rm{n}"), |b| {
            b.iter(|| KdTree::build(v.clone(), KdParams { leaf_cells: leaf }).unwrap())
        });
    }
    g.bench_function(format!("octree/rm{n}"), |b| {
        b.iter(|| Octree::build(v.clone()).unwrap())
    });
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("b.wald");
    g.bench_function(format!("wald-file/rm{n}"), |b| {
        b.iter(|| {
            structures::wald::build(
                &*v,
                WaldParams::default().leaf_cells,
                &path,
                &Progress::none(),
            )
            .unwrap()
        })
    });
    let path = dir.path().join("b.grid");
    g.bench_function(format!("grid-file/rm{n}"), |b| {
        b.iter(|| {
            structures::grid::build(&*v, GridParams::default(), &path, &Progress::none()).unwrap()
        })
    });
    let path = dir.path().join("b.treelet");
    for height in [3, 6, 9, 12] {
        for layout in [Layout::Paper, Layout::Compact] {
            let params = TreeletParams { height, layout };
            let options = structures::treelet::BuildOptions::default();
            g.bench_function(format!("treelet-{layout}-h{height}/rm{n}"), |b| {
                b.iter(|| structures::treelet::build(&*v, params, &path, options.clone()).unwrap())
            });
        }
    }
    g.finish();

    // Loading from a cold page cache (the file dropped from the OS cache before each run):
    // `treelet` loads the working set of iso 16 level by level, `wald` loads what one view
    // needs, ray by ray, until no ray is missing.
    let mut g = c.benchmark_group("load-cold");
    g.sample_size(10);
    let q = Query::single(16.0);
    let treelet_path = dir.path().join("l.treelet");
    structures::treelet::build(
        &*v,
        TreeletParams::default(),
        &treelet_path,
        structures::treelet::BuildOptions::default(),
    )
    .unwrap();
    cold_load(
        &mut g,
        format!("treelet/rm{n}/iso16"),
        &treelet_path,
        &q,
        |p| Treelet::<u8>::open(p, TreeletOptions::default()).unwrap(),
        |t| assert!(t.wait_complete(std::time::Duration::from_secs(600))),
    );
    let wald_path = dir.path().join("l.wald");
    structures::wald::build(
        &*v,
        WaldParams::default().leaf_cells,
        &wald_path,
        &Progress::none(),
    )
    .unwrap();
    let cam = Camera::named("overview", [n; 3], v.spacing()).unwrap();
    let rays = view_rays(&cam, v.spacing(), 640, 480);
    cold_load(
        &mut g,
        format!("wald-overview/rm{n}/iso16"),
        &wald_path,
        &q,
        |p| Wald::<u8>::open(p, WaldOptions::default()).unwrap(),
        |w| {
            // Rounds as the renderer does them: trace the missing rays, let the loader work,
            // again until none is missing.
            let mut missing: Vec<&Ray> = rays.iter().collect();
            while !missing.is_empty() {
                missing.retain(|r| w.intersect(r, &mut NoStats) == Outcome::Missing);
                w.wait_complete(std::time::Duration::from_millis(20));
            }
        },
    );
    g.finish();

    // The per-query rebuild of `bvh`: active bricks and a new BVH for each iso-value.
    let mut g = c.benchmark_group("prepare");
    g.sample_size(10);
    let mut sizes = vec![256];
    if n >= 512 {
        sizes.push(512);
    }
    for m in sizes {
        let v = volume("rm", m);
        let q = Query::single(16.0);
        for (label, builder) in [("bvh", BvhBuilder::Ploc), ("bvh-cwbvh", BvhBuilder::Cwbvh)] {
            let params = BvhParams {
                builder,
                ..BvhParams::default()
            };
            let mut acc = BrickBvh::build(v.clone(), params).unwrap();
            let prep = acc.prepare(&q).unwrap();
            let r = acc.rebuild_report();
            eprintln!(
                "{label} rm{m} iso 16: {} of {} bricks active, BVH {} bytes, rebuild {:.1} ms",
                r.active_bricks,
                r.bricks,
                r.bvh_bytes,
                prep.seconds * 1e3
            );
            g.bench_function(format!("{label}/rm{m}/iso16"), |b| {
                b.iter(|| acc.prepare(black_box(&q)).unwrap())
            });
        }
    }
    g.finish();
}

common::bench_main!(bench);
