//! `reference` rays/s: primary rays of an overview of an `rm` volume, one thread.

use std::hint::black_box;
use std::sync::Arc;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use harness::render::Camera;
use structures::accel::{Accelerator, NoStats, Query};
use structures::{AnyVolume, Ray, Reference};

/// Voxel-space primary rays of a `w × h` view.
fn view_rays(camera: &Camera, spacing: [f32; 3], w: usize, h: usize) -> Vec<Ray> {
    let inv = glam::Vec3::from(spacing).recip();
    (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| {
            let (o, d) = camera.primary(x, y, w, h);
            Ray::infinite(o * inv, d * inv)
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("reference");
    g.sample_size(10);
    for size in [64usize, 128] {
        let AnyVolume::U8(v) =
            harness::datasets::generate("rm", [size; 3], 1, structures::VoxelType::U8).unwrap()
        else {
            unreachable!("rm is u8")
        };
        let spacing = v.spacing();
        let mut r = Reference::new(Arc::new(v));
        r.prepare(&Query::single(16.0)).unwrap();
        for view in ["overview", "zoom"] {
            let cam = Camera::named(view, [size; 3], spacing).unwrap();
            let rays = view_rays(&cam, spacing, 80, 60);
            g.throughput(Throughput::Elements(rays.len() as u64));
            g.bench_function(format!("rm{size}/{view}"), |b| {
                b.iter(|| {
                    let mut hits = 0u32;
                    for ray in &rays {
                        hits += r.intersect(black_box(ray), &mut NoStats).hit().is_some() as u32;
                    }
                    hits
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
