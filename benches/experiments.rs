//! The issue-9 matrix: every structure × data set (`rm`, `attractor`, the `ch2better` MRI
//! volume, the analytic Marschner–Lobb signal) × view (overview, zoom): primary rays/s (LQ)
//! and rays/s of primary plus shadow rays (HQ), one thread, everything loaded; and the build of
//! every structure on every data set. The cell solver has its own bench (`cell_solver`).
//!
//! Sizes: generated data sets at `ISOACCEL_BENCH_SIZE` samples per axis (default 128); the MRI
//! volume at its own 301×370×316 (Debian's `mricron-data`; skipped with a message when
//! absent). Rays: 160×120 per view. Under `cargo test --benches` (criterion's test mode, no
//! `--bench` argument) everything is small — 32³, the MRI volume cut to its central 48³,
//! 40×30 rays — so CI runs every bench once in seconds.
//!
//! HQ: the shadow rays are those the renderer would trace: from each primary hit (found by
//! `reference`, offset along the normal) to the centre of the area light of the view; both
//! lists are traced by each structure, `intersect` for primary and `occluded` for shadow rays.

mod common;

use std::hint::black_box;
use std::sync::Arc;
use std::time::Duration;
use structures::Tracing;

use criterion::{BatchSize, BenchmarkId, Criterion, Throughput};
use glam::Vec3;
use harness::render::{view_rays, Camera};
use structures::accel::{Accelerator, NoStats, Query};
use structures::catalog;
use structures::{with_volume, AnyVolume, Ray, Reference, Visibility, Volume, Voxel};

/// Whether criterion runs as a bench (`cargo bench`) rather than once as a test.
fn bench_mode() -> bool {
    std::env::args().any(|a| a == "--bench")
}

fn size() -> usize {
    if !bench_mode() {
        return 32;
    }
    std::env::var("ISOACCEL_BENCH_SIZE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(128)
}

/// The data sets: (name, volume, iso-value).
fn datasets() -> Vec<(String, AnyVolume, f32)> {
    let n = size();
    // A tiny scene every structure of the catalog runs on, those meant for small volumes only
    // (a brute-force toy) too; the larger scenes leave those out.
    let info = harness::datasets::info("sphere").unwrap();
    let v = harness::datasets::generate("sphere", [16; 3], 1, info.default_type).unwrap();
    let mut out = vec![("sphere16".to_string(), v, info.default_iso)];
    for name in ["rm", "attractor", "marschner-lobb"] {
        let info = harness::datasets::info(name).unwrap();
        let v = harness::datasets::generate(name, [n; 3], 1, info.default_type).unwrap();
        out.push((format!("{name}{n}"), v, info.default_iso));
    }
    match harness::datasets::mri::path() {
        Some(p) => {
            let v = structures::volume::open(&p).unwrap();
            let v = if bench_mode() { v } else { centre_cut(&v, 48) };
            out.push(("mri".to_string(), v, harness::datasets::mri::ISO));
        }
        None => eprintln!("{}", harness::datasets::mri::missing_message()),
    }
    out
}

/// The central `n`³ block of a volume (test mode).
fn centre_cut(v: &AnyVolume, n: usize) -> AnyVolume {
    with_volume!(v, vol => {
        let d = vol.dims();
        let o: [usize; 3] = std::array::from_fn(|a| (d[a] - n.min(d[a])) / 2);
        let dims = d.map(|x| x.min(n));
        let mut cut = Volume::from_fn(dims, |i, j, k| vol.get(o[0] + i, o[1] + j, o[2] + k)).unwrap();
        cut.set_spacing(vol.spacing()).unwrap();
        cut.into()
    })
}

/// Shadow rays of a view: from `reference`'s hits towards the light.
fn shadow_rays<T: Voxel>(oracle: &Reference<T>, rays: &[Ray], light: Vec3) -> Vec<Ray> {
    rays.iter()
        .filter_map(|r| oracle.intersect(r, &mut NoStats).hit().copied())
        .map(|h| {
            let start = h.position + h.normal * 0.05;
            Ray::new(start, light - start, 1e-4, 1.0)
        })
        .collect()
}

fn trace_lq<A: Accelerator>(acc: &A, rays: &[Ray]) -> u32 {
    rays.iter()
        .map(|r| acc.intersect(black_box(r), &mut NoStats).hit().is_some() as u32)
        .sum()
}

fn trace_hq<A: Accelerator>(acc: &A, rays: &[Ray], shadows: &[Ray]) -> u32 {
    let lit = shadows
        .iter()
        .filter(|r| acc.occluded(black_box(r), &mut NoStats) == Visibility::Clear)
        .count() as u32;
    trace_lq(acc, rays) + lit
}

/// Make every pixel's data present (out-of-core structures) before timing.
fn load_all<A: Accelerator>(acc: &A, rays: &[Ray], shadows: &[Ray]) {
    use harness::conformance::{occluded_complete, trace_complete, TRACE_TRIES};
    acc.wait_complete(Duration::from_secs(600));
    for r in rays {
        trace_complete(acc, r, TRACE_TRIES);
    }
    for r in shadows {
        occluded_complete(acc, r, TRACE_TRIES);
    }
}

struct Views {
    label: String,
    lq: Vec<(String, Vec<Ray>, Vec<Ray>)>,
}

fn bench_one<A: Accelerator>(c: &mut Criterion, views: &Views, acc: A) {
    let name = acc.name();
    for (view, rays, shadows) in &views.lq {
        load_all(&acc, rays, shadows);
        let id = format!("{}/{view}", views.label);
        let mut g = c.benchmark_group("scenes-lq");
        g.sample_size(10);
        g.throughput(Throughput::Elements(rays.len() as u64));
        g.bench_function(BenchmarkId::new(name, &id), |b| {
            b.iter(|| trace_lq(&acc, rays))
        });
        g.finish();
        let mut g = c.benchmark_group("scenes-hq");
        g.sample_size(10);
        g.throughput(Throughput::Elements((rays.len() + shadows.len()) as u64));
        g.bench_function(BenchmarkId::new(name, &id), |b| {
            b.iter(|| trace_hq(&acc, rays, shadows))
        });
        g.finish();
    }
}

/// Prepares a structure for the scene's query and benches it.
struct Bench<'a> {
    c: &'a mut Criterion,
    views: &'a Views,
    query: &'a Query,
}

/// Drops what it is handed (the build benches time the build alone).
struct Built;

impl catalog::Visit for Built {
    type Out = ();
    fn visit<A: Accelerator, T: Voxel>(self, acc: A, _: f64) {
        black_box(&acc);
    }
}

impl catalog::Visit for Bench<'_> {
    type Out = ();
    fn visit<A: Accelerator, T: Voxel>(self, mut acc: A, _: f64) {
        acc.prepare(self.query).unwrap();
        bench_one(self.c, self.views, acc);
    }
}

fn scene<T: Voxel>(c: &mut Criterion, label: &str, v: Arc<Volume<T>>, iso: f32) {
    let q = Query::single(iso);
    let (w, h) = if bench_mode() { (160, 120) } else { (40, 30) };
    let spacing = v.spacing();
    let mut oracle = Reference::new(v.clone());
    oracle.prepare(&q).unwrap();
    let lq = ["overview", "zoom"]
        .iter()
        .map(|view| {
            let cam = Camera::named(view, v.dims(), spacing).unwrap();
            let rays = view_rays(&cam, spacing, w, h);
            // The area light's centre, in voxel space: above and to the side of the camera.
            let f = (cam.target - cam.eye).normalize();
            let r = f.cross(cam.up).normalize();
            let u = r.cross(f);
            let dist = (cam.target - cam.eye).length();
            let light =
                (cam.eye + u * dist * 0.8 - r * dist * 0.5 + f * dist * 0.2) / Vec3::from(spacing);
            let shadows = shadow_rays(&oracle, &rays, light);
            (view.to_string(), rays, shadows)
        })
        .collect();
    let views = Views {
        label: label.to_string(),
        lq,
    };
    // Every structure of the catalog, built as the command line builds it.
    let any = AnyVolume::from((*v).clone());
    for d in catalog::DESCRIPTORS {
        if !d.suits(v.dims()) {
            eprintln!("{label}: {} left out (meant for smaller volumes)", d.name);
            continue;
        }
        catalog::build(
            d.name,
            any.clone(),
            &catalog::Settings::default(),
            Bench {
                c: &mut *c,
                views: &views,
                query: &q,
            },
        )
        .unwrap();
    }
    let dir = tempfile::tempdir().unwrap();

    // Builds of every structure of the catalog as the command line builds it: the file written
    // for those with a file, in core for the others (the volume's copy is not timed).
    let mut g = c.benchmark_group("scenes-build");
    g.sample_size(10);
    g.throughput(Throughput::Bytes(v.byte_len()));
    let settings = catalog::Settings::default();
    for d in catalog::DESCRIPTORS.iter().filter(|d| d.suits(v.dims())) {
        g.bench_function(BenchmarkId::new(d.name, label), |b| match d.file {
            Some(kind) => {
                let path = dir.path().join(format!("b.{}", kind.extension));
                b.iter(|| catalog::write_file(d.name, &any, &path, &settings).unwrap())
            }
            None => b.iter_batched(
                || any.clone(),
                |vol| catalog::build(d.name, vol, &settings, Built).unwrap(),
                BatchSize::LargeInput,
            ),
        });
    }
    g.finish();
}

fn bench(c: &mut Criterion) {
    for (label, v, iso) in datasets() {
        with_volume!(v, vol => scene(c, &label, Arc::new(vol), iso));
    }
}

common::bench_main!(bench);
