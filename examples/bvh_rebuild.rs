//! The `bvh` figures of issue 7 in one run: rebuild time per iso-value (PLOC and CWBVH, a few
//! obvhs presets), active bricks, BVH bytes, and primary rays/s of `bvh` against `kdtree` on the
//! traversal bench's views (160×120 rays, one thread).
//!
//! `cargo run --release --example bvh_rebuild -- [SIZE] [ISO]` (default 512, 16).

use std::sync::Arc;
use std::time::Instant;

use harness::render::{view_rays, Camera};
use structures::accel::{Accelerator, NoStats, Query, Totals};
use structures::bvh::BvhBuildParams;
use structures::{AnyVolume, BrickBvh, BvhBuilder, BvhParams, KdParams, KdTree, Ray};

/// Best rays/s of five passes over `rays`, one thread.
fn rays_per_second<A: Accelerator>(acc: &A, rays: &[Ray]) -> (f64, u32) {
    let mut best = 0.0f64;
    let mut hits = 0;
    for _ in 0..5 {
        let t = Instant::now();
        hits = 0;
        for r in rays {
            hits += acc
                .intersect(std::hint::black_box(r), &mut NoStats)
                .hit()
                .is_some() as u32;
        }
        best = best.max(rays.len() as f64 / t.elapsed().as_secs_f64());
    }
    (best, hits)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(512);
    let iso: f32 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(16.0);
    let t = Instant::now();
    let v = match harness::datasets::generate("rm", [n; 3], 1, structures::VoxelType::U8).unwrap() {
        AnyVolume::U8(v) => Arc::new(v),
        _ => unreachable!(),
    };
    eprintln!("rm {n}³ generated in {:.1} s", t.elapsed().as_secs_f64());
    let q = Query::single(iso);
    let spacing = v.spacing();
    let views: Vec<(&str, Vec<Ray>)> = ["overview", "zoom"]
        .iter()
        .map(|&name| {
            let cam = Camera::named(name, [n; 3], spacing).unwrap();
            (name, view_rays(&cam, spacing, 160, 120))
        })
        .collect();

    let mut kd = KdTree::build(v.clone(), KdParams::default()).unwrap();
    kd.prepare(&q).unwrap();
    let kd_rates: Vec<f64> = views
        .iter()
        .map(|(name, rays)| {
            let (r, hits) = rays_per_second(&kd, rays);
            println!("kdtree rm{n}/{name}: {:.3} Mrays/s ({hits} hits)", r / 1e6);
            r
        })
        .collect();

    let presets = [
        ("fastest_build", BvhBuildParams::fastest_build()),
        ("very_fast_build", BvhBuildParams::very_fast_build()),
        ("fast_build", BvhBuildParams::fast_build()),
    ];
    for builder in [BvhBuilder::Ploc, BvhBuilder::Cwbvh] {
        for (preset, build) in presets {
            let t = Instant::now();
            let mut bvh = BrickBvh::build(
                v.clone(),
                BvhParams {
                    builder,
                    build,
                    ..BvhParams::default()
                },
            )
            .unwrap();
            let ranges = t.elapsed().as_secs_f64();
            // Rebuild several times (the first warms allocations); report min and median.
            let mut times: Vec<f64> = (0..7).map(|_| bvh.prepare(&q).unwrap().seconds).collect();
            times.sort_by(f64::total_cmp);
            let r = bvh.rebuild_report().clone();
            println!(
                "bvh {builder:?}/{preset} rm{n} iso {iso}: brick ranges {:.0} ms; rebuild min {:.1} ms, \
                 median {:.1} ms (collect {:.1} ms, obvhs {:.1} ms); {} of {} bricks active; \
                 BVH {:.2} MB; structure {:.2} MB",
                ranges * 1e3,
                times[0] * 1e3,
                times[3] * 1e3,
                r.collect_seconds * 1e3,
                r.build_seconds * 1e3,
                r.active_bricks,
                r.bricks,
                r.bvh_bytes as f64 / 1e6,
                bvh.memory().structure_bytes as f64 / 1e6,
            );
            for ((name, rays), kd_rate) in views.iter().zip(&kd_rates) {
                let (rate, hits) = rays_per_second(&bvh, rays);
                let mut tot = Totals::default();
                for r in rays {
                    bvh.intersect(r, &mut tot);
                }
                println!(
                    "  rm{n}/{name}: {:.3} Mrays/s ({hits} hits), {:.2}x kdtree; {:.1} bricks/ray, \
                     {:.1} nodes/ray, {:.2} cells/ray",
                    rate / 1e6,
                    rate / kd_rate,
                    tot.per_ray(tot.leaves),
                    tot.per_ray(tot.nodes),
                    tot.per_ray(tot.cells)
                );
            }
        }
    }
}
