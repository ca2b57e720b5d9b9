//! The mesh as a binary little-endian PLY file: three vertices per triangle (the soup as
//! extracted) with per-vertex normals, and one face per triangle; written to a temporary name
//! and renamed ([`crate::format::write_atomically`]).
//!
//! Positions are in voxel space (sample `(i, j, k)` at `(i, j, k)`); the header's comments name
//! the iso-values, the dims and the spacing (world space is voxel space × spacing). Normals
//! are the field's ([`super::vertex_normals`]), towards increasing values; triangles face the
//! same way.

use std::io::Write;
use std::path::Path;

use glam::Vec3;

use super::Mesh;
use crate::accel::{Query, StructureError};

/// What a PLY file holds besides its triangles: comments for the header.
pub struct PlyInfo {
    pub query: Query,
    pub dims: [usize; 3],
    pub spacing: [f32; 3],
}

/// The PLY header for `faces` triangles.
pub fn header(info: &PlyInfo, faces: usize) -> String {
    let isos: Vec<String> = info.query.isos().iter().map(|v| v.to_string()).collect();
    format!(
        "ply\nformat binary_little_endian 1.0\n\
         comment isoaccel mesh: marching tetrahedra, iso {}\n\
         comment dims {} {} {}, spacing {} {} {}, positions in voxel space\n\
         element vertex {}\n\
         property float x\nproperty float y\nproperty float z\n\
         property float nx\nproperty float ny\nproperty float nz\n\
         element face {}\n\
         property list uchar uint vertex_indices\n\
         end_header\n",
        isos.join(" "),
        info.dims[0],
        info.dims[1],
        info.dims[2],
        info.spacing[0],
        info.spacing[1],
        info.spacing[2],
        faces * 3,
        faces
    )
}

/// Write `mesh` with its per-vertex `normals` to `path` (atomically).
pub fn write_ply(
    path: &Path,
    mesh: &Mesh,
    normals: &[[Vec3; 3]],
    info: &PlyInfo,
) -> Result<(), StructureError> {
    let faces = mesh.len();
    if normals.len() != faces {
        return Err(StructureError::Invalid(format!(
            "{} normals for {faces} triangles",
            normals.len()
        )));
    }
    if faces as u64 * 3 > u32::MAX as u64 {
        return Err(StructureError::Invalid(format!(
            "{faces} triangles: more vertices than a PLY face's 32-bit indices reach"
        )));
    }
    crate::format::write_atomically(path, |w| {
        w.write_all(header(info, faces).as_bytes())?;
        let mut buf = Vec::with_capacity(1 << 16);
        for (tri, n) in mesh.triangles.iter().zip(normals) {
            for v in 0..3 {
                for x in tri[v].to_array().into_iter().chain(n[v].to_array()) {
                    buf.extend_from_slice(&x.to_le_bytes());
                }
            }
            if buf.len() >= 1 << 16 {
                w.write_all(&buf)?;
                buf.clear();
            }
        }
        w.write_all(&buf)?;
        buf.clear();
        for f in 0..faces as u32 {
            buf.push(3u8);
            for v in 0..3 {
                buf.extend_from_slice(&(3 * f + v).to_le_bytes());
            }
            if buf.len() >= 1 << 16 {
                w.write_all(&buf)?;
                buf.clear();
            }
        }
        w.write_all(&buf)
    })?;
    Ok(())
}
