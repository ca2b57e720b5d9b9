//! The one cell solver: ns per cell test, for cells where the ray crosses the surface (hits)
//! and cells whose corner values span the iso-value but the ray does not cross it (misses).

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use glam::Vec3;
use harness::conformance::Rng;
use structures::cell::{intersect_cell, CellCorners};
use structures::Ray;

struct Case {
    ray: Ray,
    corners: CellCorners,
    iso: f32,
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
        let case = Case { ray, corners, iso };
        match intersect_cell(&ray, [0, 0, 0], &corners, iso) {
            Some(_) if hits.len() < n => hits.push(case),
            None if misses.len() < n => misses.push(case),
            _ => {}
        }
    }
    (hits, misses)
}

fn bench(c: &mut Criterion) {
    let (hits, misses) = cases(1024);
    let mut g = c.benchmark_group("cell_solver");
    for (name, set) in [("hit", &hits), ("miss", &misses)] {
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

criterion_group!(benches, bench);
criterion_main!(benches);
