//! The `octree` figures of issue 6 in one run: for `rm`, `attractor`, `gyroid` (smooth, no
//! uniform regions) and white noise at SIZE³ (u8): build time, nodes, bytes per node and per
//! voxel, compressed/raw ratio, a lossless check, and primary rays/s of `octree` against
//! `kdtree` on the traversal bench's views (160×120 rays, one thread, best of seven passes
//! interleaved with kdtree's; LOD rates best of five, against that kdtree figure),
//! nodes and cells per ray, and rays/s at LOD 1–3 and with a one-pixel footprint.
//!
//! `cargo run --release --example octree_figures -- [SIZE] [DATASETS]` (default 512,
//! `rm,attractor,gyroid,noise`).

use std::sync::Arc;
use std::time::Instant;
use structures::LevelsOfDetail;

use harness::render::{view_rays, Camera};
use structures::accel::{Accelerator, NoStats, Query, Totals};
use structures::{AnyVolume, KdParams, KdTree, Lod, Octree, Ray, Volume};

/// One pass over `rays`: (rays/s, hits).
fn pass<A: Accelerator>(acc: &A, rays: &[Ray]) -> (f64, u32) {
    let t = Instant::now();
    let mut hits = 0;
    for r in rays {
        hits += acc
            .intersect(std::hint::black_box(r), &mut NoStats)
            .hit()
            .is_some() as u32;
    }
    (rays.len() as f64 / t.elapsed().as_secs_f64(), hits)
}

/// Best rays/s of five passes over `rays`, one thread.
fn rays_per_second<A: Accelerator>(acc: &A, rays: &[Ray]) -> (f64, u32) {
    let mut best = (0.0f64, 0);
    for _ in 0..5 {
        let p = pass(acc, rays);
        best = (best.0.max(p.0), p.1);
    }
    best
}

/// Best rays/s of `a` and of `b` over seven rounds of one pass each, interleaved, so that a
/// change of load on a shared machine hits both alike.
fn interleaved<A: Accelerator, B: Accelerator>(a: &A, b: &B, rays: &[Ray]) -> [(f64, u32); 2] {
    let mut best = [(0.0f64, 0u32); 2];
    for _ in 0..7 {
        let pa = pass(a, rays);
        let pb = pass(b, rays);
        best[0] = (best[0].0.max(pa.0), pa.1);
        best[1] = (best[1].0.max(pb.0), pb.1);
    }
    best
}

fn per_ray<A: Accelerator>(acc: &A, rays: &[Ray]) -> Totals {
    let mut t = Totals::default();
    for r in rays {
        acc.intersect(r, &mut t);
    }
    t
}

fn volume(name: &str, n: usize) -> (Arc<Volume<u8>>, f32) {
    if name == "noise" {
        let mut s = 0x9E37_79B9_7F4A_7C15u64;
        let v = Volume::<u8>::from_fn([n; 3], |_, _, _| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 56) as u8
        })
        .unwrap();
        return (Arc::new(v), 128.0);
    }
    let iso = harness::datasets::default_iso(name, structures::VoxelType::U8);
    match harness::datasets::generate(name, [n; 3], 1, structures::VoxelType::U8).unwrap() {
        AnyVolume::U8(v) => (Arc::new(v), iso),
        _ => unreachable!(),
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(512);
    let sets = args
        .get(2)
        .cloned()
        .unwrap_or_else(|| "rm,attractor,gyroid,noise".into());
    for name in sets.split(',') {
        let t = Instant::now();
        let (v, iso) = volume(name, n);
        eprintln!(
            "{name} {n}³ generated in {:.1} s",
            t.elapsed().as_secs_f64()
        );
        let t = Instant::now();
        let mut oct = Octree::build(v.clone()).unwrap();
        let build = t.elapsed().as_secs_f64();
        let r = oct.report();
        println!("octree {name}{n}: built in {build:.2} s; {r}");
        let t = Instant::now();
        let back = oct.decompress();
        println!(
            "  lossless: {} (decompressed in {:.2} s)",
            back.data() == v.data(),
            t.elapsed().as_secs_f64()
        );
        drop(back);
        if name == "noise" {
            continue;
        }
        let q = Query::single(iso);
        oct.prepare(&q).unwrap();
        let t = Instant::now();
        let mut kd = KdTree::build(v.clone(), KdParams::default()).unwrap();
        println!(
            "  kdtree built in {:.2} s, {:.1} MB ranges + {:.1} MB voxels",
            t.elapsed().as_secs_f64(),
            kd.memory().structure_bytes as f64 / 1e6,
            kd.memory().voxel_bytes as f64 / 1e6
        );
        kd.prepare(&q).unwrap();
        let spacing = v.spacing();
        for view in ["overview", "zoom"] {
            let cam = Camera::named(view, [n; 3], spacing).unwrap();
            let rays = view_rays(&cam, spacing, 160, 120);
            let [(kr, kh), (or, oh)] = interleaved(&kd, &oct, &rays);
            let kt = per_ray(&kd, &rays);
            let ot = per_ray(&oct, &rays);
            println!(
                "  {name}{n}/{view} iso {iso}: kdtree {:.3} Mrays/s ({kh} hits, {:.1} nodes/ray, {:.2} cells/ray); \
                 octree {:.3} Mrays/s ({oh} hits, {:.1} nodes/ray, {:.1} leaves/ray, {:.2} cells/ray): {:.2}x kdtree",
                kr / 1e6,
                kt.per_ray(kt.nodes),
                kt.per_ray(kt.cells),
                or / 1e6,
                ot.per_ray(ot.nodes),
                ot.per_ray(ot.leaves),
                ot.per_ray(ot.cells),
                or / kr
            );
            let pixel = cam.fov_y.to_radians() / 480.0; // the 640×480 image these rays sample
            let lods = if std::env::var_os("OCTREE_FULL_ONLY").is_some() {
                vec![] // for profiling the full-resolution walk
            } else {
                vec![
                    Lod::Level(1),
                    Lod::Level(2),
                    Lod::Level(3),
                    Lod::Footprint { angle: pixel },
                ]
            };
            for lod in lods {
                oct.set_lod(lod).expect("a valid level of detail");
                let (lr, lh) = rays_per_second(&oct, &rays);
                let lt = per_ray(&oct, &rays);
                println!(
                    "    {lod:?}: {:.3} Mrays/s ({lh} hits, {:.1} nodes/ray, {:.2} cells/ray): {:.2}x kdtree",
                    lr / 1e6,
                    lt.per_ray(lt.nodes),
                    lt.per_ray(lt.cells),
                    lr / kr
                );
            }
            oct.set_lod(Lod::Full).expect("full resolution");
        }
    }
}
