//! `isoaccel extract`: the iso-surface mesh of a volume (what the `mesh` structure traces) as a
//! binary little-endian PLY file with per-vertex normals, written to a temporary name and
//! renamed.

use std::sync::Arc;

use anyhow::Result;
use structures::accel::Accelerator;
use structures::mesh::ply::{write_ply, PlyInfo};
use structures::mesh::{vertex_normals, MeshBvh, MeshParams};
use structures::{with_volume, Volume, Voxel};

use super::shared::{open_volume, query_of, warn_volume_iso_range, Stamp};
use crate::ExtractArgs;

fn go<T: Voxel>(v: Volume<T>, a: &ExtractArgs) -> Result<()> {
    let isos: Vec<f32> = a.isos.iso.iter().map(|&i| v.meta().stored_iso(i)).collect();
    let query = query_of(&isos)?;
    let dims = v.dims();
    let spacing = v.spacing();
    let start = std::time::Instant::now();
    let mesh = structures::mesh::extract(&v, &query);
    let extraction = start.elapsed().as_secs_f64();
    let normals = vertex_normals(&v, &mesh);
    let info = PlyInfo {
        query,
        dims,
        spacing,
    };
    write_ply(&a.out, &mesh, &normals, &info)?;
    let cells: u64 = v.cell_dims().iter().map(|&c| c as u64).product();
    println!(
        "{}: {} triangles from {} cells in {:.3} s ({:.0} M cells/s), {} vertices; {:.3} s in all",
        a.out.display(),
        mesh.len(),
        cells,
        extraction,
        cells as f64 / extraction.max(1e-9) / 1e6,
        3 * mesh.len(),
        start.elapsed().as_secs_f64()
    );
    if a.bvh {
        // The rest of the mesh structure's price: its BVH over these triangles.
        let mut m = MeshBvh::new(Arc::new(v), MeshParams::default())?;
        m.prepare(&query)?;
        let r = m.report();
        println!(
            "mesh structure: {} triangles, extraction {:.3} s, BVH build {:.3} s, {:.1} MB in core (mesh {:.1} + BVH {:.1})",
            r.triangles,
            r.extraction_seconds,
            r.build_seconds,
            (r.mesh_bytes + r.bvh_bytes) as f64 / 1e6,
            r.mesh_bytes as f64 / 1e6,
            r.bvh_bytes as f64 / 1e6
        );
    }
    Ok(())
}

pub fn extract(a: ExtractArgs) -> Result<()> {
    let stamp = Stamp::take(&a.volume.volume)?;
    let v = open_volume(&a.volume.volume, &a.volume.raw)?;
    warn_volume_iso_range(&v, &a.volume.volume, &a.isos.iso);
    with_volume!(v, v => go(v, &a))?;
    stamp.check()
}
