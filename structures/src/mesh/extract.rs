//! Extraction: marching tetrahedra over the Kuhn decomposition of every cell, layers of cells
//! along z in parallel (see the module docs of [`super`] for the choice and its accuracy).

use glam::Vec3;
use rayon::prelude::*;

use crate::accel::Query;
use crate::volume::{Volume, Voxel};

/// A triangle soup: per triangle its three vertices (voxel space), the cell it came from and
/// the index of its iso-value in the query. Triangles face increasing values: the geometric
/// normal `(v1 - v0) × (v2 - v0)` points to where the field is above the iso-value.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    pub triangles: Vec<[Vec3; 3]>,
    pub cells: Vec<[u32; 3]>,
    pub isos: Vec<u8>,
}

impl Mesh {
    /// Triangles in the mesh.
    pub fn len(&self) -> usize {
        self.triangles.len()
    }

    /// Whether the mesh has no triangle.
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// Bytes of the mesh's arrays.
    pub fn bytes(&self) -> u64 {
        (std::mem::size_of_val(self.triangles.as_slice())
            + std::mem::size_of_val(self.cells.as_slice())
            + self.isos.len()) as u64
    }

    fn append(&mut self, mut other: Mesh) {
        self.triangles.append(&mut other.triangles);
        self.cells.append(&mut other.cells);
        self.isos.append(&mut other.isos);
    }
}

/// The six tetrahedra of a cell (Kuhn's decomposition): the monotone paths from corner 0 to
/// corner 7 along the axes in each of the six orders. Corner `c` is `(c & 1, c >> 1 & 1,
/// c >> 2 & 1)`, the order of [`Volume::cell_corners`]. The decomposition is the same in every
/// cell and induces the same diagonal on both sides of every face, so neighbouring cells share
/// the edges their triangles end on.
pub const TETRAHEDRA: [[usize; 4]; 6] = [
    [0, 1, 3, 7],
    [0, 1, 5, 7],
    [0, 2, 3, 7],
    [0, 2, 6, 7],
    [0, 4, 5, 7],
    [0, 4, 6, 7],
];

/// Offset of corner `c` within its cell.
#[inline(always)]
fn corner_offset(c: usize) -> Vec3 {
    Vec3::new((c & 1) as f32, ((c >> 1) & 1) as f32, ((c >> 2) & 1) as f32)
}

/// The crossing on the edge from `below` (value ≤ iso) to `above` (value > iso). Computed from
/// the two end points in this order whichever cell asks, so cells sharing an edge compute the
/// same bits.
#[inline(always)]
fn edge_point(pb: Vec3, fb: f32, pa: Vec3, fa: f32, iso: f32) -> Vec3 {
    let s = (iso - fb) / (fa - fb);
    pb + s * (pa - pb)
}

/// Cells of one layer `k` for iso-value `iso` (index `iso_index`).
fn layer<T: Voxel>(volume: &Volume<T>, k: usize, iso: f32, iso_index: u8, out: &mut Mesh) {
    let dims = volume.dims();
    let data = volume.data();
    let nx = dims[0];
    // Above-iso flags of the four sample rows a row of cells reads, reused as y advances.
    let flags = |y: usize, z: usize, buf: &mut Vec<u8>| {
        let start = volume.index(0, y, z);
        buf.clear();
        buf.extend(
            data[start..start + nx]
                .iter()
                .map(|v| (v.to_f32() > iso) as u8),
        );
    };
    let (mut b00, mut b10, mut b01, mut b11) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    // Per sample column of the four rows: any above, all above; per cell: active.
    let (mut any, mut all, mut active) = (vec![0u8; nx], vec![0u8; nx], vec![0u8; nx - 1]);
    flags(0, k, &mut b00);
    flags(0, k + 1, &mut b01);
    for y in 0..dims[1] - 1 {
        flags(y + 1, k, &mut b10);
        flags(y + 1, k + 1, &mut b11);
        for x in 0..nx {
            any[x] = b00[x] | b10[x] | b01[x] | b11[x];
            all[x] = b00[x] & b10[x] & b01[x] & b11[x];
        }
        // A cell is active when its eight flags differ: some above, not all.
        for (a, (o, n)) in active.iter_mut().zip(any.windows(2).zip(all.windows(2))) {
            *a = (o[0] | o[1]) & !(n[0] & n[1]) & 1;
        }
        for (c, chunk) in active.chunks(32).enumerate() {
            if chunk.iter().all(|&a| a == 0) {
                continue;
            }
            for (dx, &a) in chunk.iter().enumerate() {
                if a == 0 {
                    continue;
                }
                let x = 32 * c + dx;
                let code = b00[x]
                    | (b00[x + 1] << 1)
                    | (b10[x] << 2)
                    | (b10[x + 1] << 3)
                    | (b01[x] << 4)
                    | (b01[x + 1] << 5)
                    | (b11[x] << 6)
                    | (b11[x + 1] << 7);
                let cell = [x as u32, y as u32, k as u32];
                cell_triangles(volume, cell, code, iso, iso_index, out);
            }
        }
        std::mem::swap(&mut b00, &mut b10);
        std::mem::swap(&mut b01, &mut b11);
    }
}

/// The triangles of one cell whose corners are not all on one side (`code`: bit `c` set when
/// corner `c` is above the iso-value).
fn cell_triangles<T: Voxel>(
    volume: &Volume<T>,
    cell: [u32; 3],
    code: u8,
    iso: f32,
    iso_index: u8,
    out: &mut Mesh,
) {
    let f = volume.cell_corners(cell);
    let base = Vec3::new(cell[0] as f32, cell[1] as f32, cell[2] as f32);
    let p: [Vec3; 8] = std::array::from_fn(|c| base + corner_offset(c));
    let above = |c: usize| (code >> c) & 1 == 1;
    let mut emit = |tri: [Vec3; 3], below: usize, up: usize| {
        // Face increasing values: the normal along an edge from below to above.
        let n = (tri[1] - tri[0]).cross(tri[2] - tri[0]);
        let tri = if n.dot(p[up] - p[below]) < 0.0 {
            [tri[0], tri[2], tri[1]]
        } else {
            tri
        };
        out.triangles.push(tri);
        out.cells.push(cell);
        out.isos.push(iso_index);
    };
    for tet in TETRAHEDRA {
        let (mut up, mut down) = ([0usize; 4], [0usize; 4]);
        let (mut nu, mut nd) = (0, 0);
        for &c in &tet {
            if above(c) {
                up[nu] = c;
                nu += 1;
            } else {
                down[nd] = c;
                nd += 1;
            }
        }
        let e = |b: usize, a: usize| edge_point(p[b], f[b], p[a], f[a], iso);
        match nu {
            1 => {
                let a = up[0];
                let (b0, b1, b2) = (down[0], down[1], down[2]);
                emit([e(b0, a), e(b1, a), e(b2, a)], b0, a);
            }
            3 => {
                let b = down[0];
                let (a0, a1, a2) = (up[0], up[1], up[2]);
                emit([e(b, a0), e(b, a1), e(b, a2)], b, a0);
            }
            2 => {
                // The quad a0-b0, a0-b1, a1-b1, a1-b0 (cyclic), as two triangles.
                let (a0, a1, b0, b1) = (up[0], up[1], down[0], down[1]);
                let q = [e(b0, a0), e(b1, a0), e(b1, a1), e(b0, a1)];
                emit([q[0], q[1], q[2]], b0, a0);
                emit([q[0], q[2], q[3]], b0, a0);
            }
            _ => {}
        }
    }
}

/// The parts one after another, copied in parallel.
fn concat(parts: Vec<Mesh>) -> Mesh {
    let total: usize = parts.iter().map(Mesh::len).sum();
    let mut out = Mesh {
        triangles: vec![[Vec3::ZERO; 3]; total],
        cells: vec![[0; 3]; total],
        isos: vec![0; total],
    };
    let (mut t, mut c, mut i) = (
        out.triangles.as_mut_slice(),
        out.cells.as_mut_slice(),
        out.isos.as_mut_slice(),
    );
    let mut slots = Vec::with_capacity(parts.len());
    for p in &parts {
        let n = p.len();
        let (t0, t1) = std::mem::take(&mut t).split_at_mut(n);
        let (c0, c1) = std::mem::take(&mut c).split_at_mut(n);
        let (i0, i1) = std::mem::take(&mut i).split_at_mut(n);
        slots.push((t0, c0, i0));
        (t, c, i) = (t1, c1, i1);
    }
    slots
        .into_par_iter()
        .zip(parts.par_iter())
        .for_each(|((t, c, i), p)| {
            t.copy_from_slice(&p.triangles);
            c.copy_from_slice(&p.cells);
            i.copy_from_slice(&p.isos);
        });
    out
}

/// The surface of `query`'s iso-values in `volume`, one iso-value after another, the cell layers
/// along z in parallel (rayon); triangles in the order of (iso index, k, j, i).
pub fn extract<T: Voxel>(volume: &Volume<T>, query: &Query) -> Mesh {
    let layers = volume.cell_dims()[2];
    let mut mesh = Mesh::default();
    for (n, &iso) in query.isos().iter().enumerate() {
        let parts: Vec<Mesh> = (0..layers)
            .into_par_iter()
            .map(|k| {
                let mut m = Mesh::default();
                layer(volume, k, iso, n as u8, &mut m);
                m
            })
            .collect();
        let part = concat(parts);
        if mesh.is_empty() {
            mesh = part;
        } else {
            mesh.append(part);
        }
    }
    mesh
}
