//! The one cell solver: ns per cell test, for cells where the ray crosses the surface (hits)
//! and cells whose corner values span the iso-value but the ray does not cross it (misses).
//!
//! Two populations: `random` (independent u8 corner values: wiggly cells with extrema inside,
//! the worst case) and `rm` (cells of an `rm` 128³ volume spanning iso 16, hit by rays from the
//! overview camera: what a renderer really hands the solver).

mod common;

use std::hint::black_box;

use criterion::{Criterion, Throughput};
use glam::Vec3;
use harness::conformance::Rng;
use structures::cell::{intersect_cell, CellCorners};
use structures::Ray;

struct Case {
    ray: Ray,
    corners: CellCorners,
    iso: f32,
}

/// Cells of an `rm` 128³ volume whose corners span iso 16, with rays from the overview camera
/// through a random point of the cell, split by outcome.
fn rm_cases(n: usize) -> (Vec<Case>, Vec<Case>) {
    let structures::AnyVolume::U8(v) =
        harness::datasets::generate("rm", [128; 3], 1, structures::VoxelType::U8).unwrap()
    else {
        unreachable!("rm is u8")
    };
    let eye = harness::render::Camera::overview(v.dims(), v.spacing()).eye;
    let cd = v.cell_dims();
    let mut rng = Rng::new(7);
    let (mut hits, mut misses) = (Vec::new(), Vec::new());
    while hits.len() < n || misses.len() < n {
        let cell = [rng.below(cd[0]), rng.below(cd[1]), rng.below(cd[2])].map(|c| c as u32);
        let corners = v.cell_corners(cell);
        let iso = 16.0;
        let (lo, hi) = structures::cell::corner_range(&corners);
        if iso < lo || iso > hi {
            continue;
        }
        let p = Vec3::from(cell.map(|c| c as f32)) + Vec3::new(rng.unit(), rng.unit(), rng.unit());
        // The solver works in the cell's own coordinates: shift the ray so the cell is (0,0,0).
        let o = eye - Vec3::from(cell.map(|c| c as f32));
        let ray = Ray::infinite(o, p - eye);
        keep(Case { ray, corners, iso }, n, &mut hits, &mut misses);
    }
    (hits, misses)
}

/// Put `case` in `hits` or `misses` by its outcome, while that list holds fewer than `n`.
fn keep(case: Case, n: usize, hits: &mut Vec<Case>, misses: &mut Vec<Case>) {
    match intersect_cell(&case.ray, [0, 0, 0], &case.corners, case.iso) {
        Some(_) if hits.len() < n => hits.push(case),
        None if misses.len() < n => misses.push(case),
        _ => {}
    }
}

/// Random u8-valued cells with rays through them, split by outcome.
fn cases(n: usize) -> (Vec<Case>, Vec<Case>) {
    let mut rng = Rng::new(42);
    let (mut hits, mut misses) = (Vec::new(), Vec::new());
    while hits.len() < n || misses.len() < n {
        let corners: CellCorners = std::array::from_fn(|_| (rng.unit() * 255.0).round());
        let (lo, hi) = corners
            .iter()
            .fold((f32::MAX, f32::MIN), |(l, h), &v| (l.min(v), h.max(v)));
        if hi <= lo {
            continue;
        }
        let iso = rng.range(lo, hi);
        let p = Vec3::new(rng.unit(), rng.unit(), rng.unit());
        let d = rng.direction();
        let ray = Ray::infinite(p - d * 3.0, d);
        keep(Case { ray, corners, iso }, n, &mut hits, &mut misses);
    }
    (hits, misses)
}

fn bench(c: &mut Criterion) {
    let (hits, misses) = cases(1024);
    let (rm_hits, rm_misses) = rm_cases(1024);
    let mut g = c.benchmark_group("cell_solver");
    for (name, set) in [
        ("random/hit", &hits),
        ("random/miss", &misses),
        ("rm/hit", &rm_hits),
        ("rm/miss", &rm_misses),
    ] {
        g.throughput(Throughput::Elements(set.len() as u64));
        g.bench_function(name, |b| {
            b.iter(|| {
                let mut n = 0u32;
                for case in set.iter() {
                    n += black_box(intersect_cell(
                        black_box(&case.ray),
                        [0, 0, 0],
                        &case.corners,
                        case.iso,
                    ))
                    .is_some() as u32;
                }
                n
            })
        });
    }
    g.finish();
}

common::bench_main!(bench);
