//! The traversals with `unsafe` in their hot loop (the uninitialised `Stack` of every walk:
//! single-ray `kdtree::walk` and packet `kdtree::packet`, shared by `kdtree`, `wald` and
//! `treelet`; `octree`'s child array and stack, single-ray and packet), on volumes small
//! enough for Miri to check every access:
//!
//! ```sh
//! MIRIFLAGS="-Zmiri-tree-borrows -Zmiri-permissive-provenance -Zmiri-ignore-leaks" \
//!   cargo +nightly miri test -p structures --test unsafe_walks
//! ```
//!
//! (`rayon`'s thread pool, which builds the trees, needs those flags: its `crossbeam-epoch`
//! breaks the experimental Stacked Borrows rules, casts integers to pointers, and its threads
//! outlive the test.) CI runs this (`.ci/run`).
//!
//! (In-core structures only: Miri cannot memory-map files.) Under plain `cargo test` the same
//! checks run as ordinary tests: both structures return `reference`'s outcome for every ray.

use std::sync::Arc;

use glam::Vec3;
use structures::accel::{Accelerator, NoStats, Query};
use structures::kdtree::LANES;
use structures::{KdParams, KdTree, Octree, Ray, Reference, Volume};

fn volume(dims: [usize; 3]) -> Arc<Volume<u8>> {
    Arc::new(
        Volume::from_fn(dims, |i, j, k| {
            let c = Vec3::new(i as f32, j as f32, k as f32) - Vec3::splat(2.5);
            (c.length() * 40.0).min(255.0) as u8
        })
        .unwrap(),
    )
}

fn rays(dims: [usize; 3]) -> Vec<Ray> {
    let hi = Vec3::new(dims[0] as f32, dims[1] as f32, dims[2] as f32) - 1.0;
    let mut out = Vec::new();
    // First a coherent packet: one eye, a grid of targets four wide, one per lane (the packet
    // walk proper).
    let eye = Vec3::new(-2.0, -1.5, -3.0);
    for n in 0..LANES {
        let target = hi * 0.5 + Vec3::new((n % 4) as f32 * 0.4 - 0.6, (n / 4) as f32 * 0.3, 0.1);
        out.push(Ray::infinite(eye, target - eye));
    }
    for n in 0..12 {
        let a = n as f32 * 0.7;
        let o = hi * 0.5 + Vec3::new(a.cos(), a.sin(), (a * 1.3).sin()) * hi.length();
        let target = hi * (0.2 + 0.05 * n as f32);
        out.push(Ray::infinite(o, target - o));
    }
    // Along a face and an edge, and through lattice points.
    out.push(Ray::infinite(Vec3::new(-1.0, 2.0, 0.0), Vec3::X));
    out.push(Ray::infinite(Vec3::new(1.0, -1.0, 3.0), Vec3::Y));
    out.push(Ray::infinite(Vec3::splat(-1.0), Vec3::ONE));
    out
}

/// The oracle's outcome of every ray, as `check` compares them (`Debug`: bit for bit).
fn oracle_outcomes(oracle: &Reference<u8>, rays: &[Ray]) -> Vec<String> {
    rays.iter()
        .map(|r| format!("{:?}", oracle.intersect(r, &mut NoStats)))
        .collect()
}

/// Compare every ray with the oracle's outcome `want` (of [`oracle_outcomes`]), and the packet
/// paths too; returns how many hit.
fn check(acc: &impl Accelerator, want: &[String], rays: &[Ray]) -> usize {
    let mut hits = 0;
    let mut single = Vec::with_capacity(rays.len());
    for (n, r) in rays.iter().enumerate() {
        let got = acc.intersect(r, &mut NoStats);
        assert_eq!(format!("{got:?}"), want[n], "{}: ray {n}", acc.name());
        hits += matches!(got, structures::accel::Outcome::Hit(_)) as usize;
        single.push(got);
    }
    // The packet paths, in packets of `LANES` in order: the outcomes of the single-ray path
    // (each ray traced once above, the outcomes kept: Miri's time goes on the traces).
    let mut packet = vec![structures::accel::Outcome::Miss; rays.len()];
    acc.intersect_packet(rays, &mut packet, &mut NoStats);
    let mut shadow = vec![structures::accel::Visibility::Clear; rays.len()];
    acc.occluded_packet(rays, &mut shadow, &mut NoStats);
    for (n, r) in rays.iter().enumerate() {
        assert_eq!(
            format!("{:?}", packet[n]),
            format!("{:?}", single[n]),
            "{} packet: ray {n}",
            acc.name()
        );
        assert_eq!(
            shadow[n],
            acc.occluded(r, &mut NoStats),
            "{} shadow packet: ray {n}",
            acc.name()
        );
    }
    hits
}

#[test]
fn kdtree_and_octree_walks_on_small_volumes() {
    let mut hits = 0;
    for dims in [[6usize, 5, 7], [2, 2, 2], [9, 3, 4]] {
        let v = volume(dims);
        let rays = rays(dims);
        for iso in [60.0, 100.0] {
            let q = Query::single(iso);
            let mut oracle = Reference::new(v.clone());
            oracle.prepare(&q).unwrap();
            let want = oracle_outcomes(&oracle, &rays);
            for leaf_cells in [1, 2] {
                let mut kd = KdTree::build(v.clone(), KdParams { leaf_cells }).unwrap();
                kd.prepare(&q).unwrap();
                hits += check(&kd, &want, &rays);
            }
            let mut o = Octree::build(v.clone()).unwrap();
            o.prepare(&q).unwrap();
            hits += check(&o, &want, &rays);
        }
    }
    assert!(
        hits > 20,
        "only {hits} hits: the walks were hardly exercised"
    );
}
