//! The `mesh` figures: extraction rate (best of 3), triangles, BVH build seconds and bytes for
//! each builder, on a volume file at an iso-value.
//!
//! `cargo run --release --example mesh_figures -- VOLUME ISO` (e.g. `/work/data/rm512.nrrd 16`);
//! threads: rayon's default (all cores), or `RAYON_NUM_THREADS`.

use std::sync::Arc;
use std::time::Instant;

use structures::accel::{Accelerator, Query};
use structures::mesh::{extract, MeshBuilder, MeshBvh, MeshParams};
use structures::{with_volume, Volume, Voxel};

fn go<T: Voxel>(v: Volume<T>, iso: f32) {
    let q = Query::single(iso);
    let cells: f64 = v.cell_dims().iter().map(|&c| c as f64).product();
    let mut best = f64::INFINITY;
    let mut n = 0;
    for _ in 0..3 {
        let t = Instant::now();
        let m = extract(&v, &q);
        best = best.min(t.elapsed().as_secs_f64());
        n = m.len();
    }
    println!(
        "extraction: {n} triangles, best of 3 {best:.3} s, {:.0} M cells/s ({} threads)",
        cells / best / 1e6,
        rayon::current_num_threads()
    );
    let v = Arc::new(v);
    for (builder, leaf) in [
        (MeshBuilder::Ploc, 1),
        (MeshBuilder::Ploc, 4),
        (MeshBuilder::Cwbvh, 1),
        (MeshBuilder::Cwbvh, 3),
    ] {
        let mut m = MeshBvh::new(v.clone(), MeshParams { builder, leaf }).unwrap();
        m.prepare(&q).unwrap();
        let r = m.report();
        println!(
            "{builder:?} leaf {leaf}: extraction {:.3} s, build {:.3} s, mesh {:.0} MB, BVH {:.0} MB",
            r.extraction_seconds,
            r.build_seconds,
            r.mesh_bytes as f64 / 1e6,
            r.bvh_bytes as f64 / 1e6
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (Some(path), Some(iso)) = (args.get(1), args.get(2).and_then(|s| s.parse().ok())) else {
        eprintln!("usage: mesh_figures VOLUME ISO");
        std::process::exit(2);
    };
    let v = structures::volume::open(std::path::Path::new(path)).unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(1)
    });
    with_volume!(v, v => go(v, iso));
}
