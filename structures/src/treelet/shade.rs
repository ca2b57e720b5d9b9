//! Normals at hits: central differences around a finest cell (from its treelet's block with
//! the outer layer), or on the LOD grid for a cell of a coarser level.

use glam::Vec3;

use super::Treelet;
use crate::cell::{interior_cell, interior_normal, NormalBlock};
use crate::volume::Voxel;

impl<T: Voxel> Treelet<T> {
    /// The base of the record of the treelet of level `t` holding part `p` (as in
    /// `View::block_first`).
    fn record_of_part(&self, t: usize, p: [u64; 3]) -> usize {
        let rt = &self.shared.rt[t];
        let s = self.schedule();
        let from = if rt.finest {
            s.depth().map(|d| d as u32)
        } else {
            rt.bottom_splits
        };
        let root_parts: [u64; 3] = std::array::from_fn(|a| p[a] >> (from[a] - rt.root_splits[a]));
        let id = s.index_of_parts(rt.root as usize, root_parts);
        rt.layout.record_offset(id) as usize
    }

    /// The normal at a hit in a finest cell.
    pub(super) fn finest_normal(&self, cell: [u32; 3], position: Vec3) -> Option<Vec3> {
        let t = self.shared.rt.len() - 1;
        let rt = &self.shared.rt[t];
        let s = self.schedule();
        let d = s.depth();
        let p: [u64; 3] = std::array::from_fn(|a| s.part_of_cell(a, cell[a] as u64, d[a] as u32));
        let base = self.record_of_part(t, p);
        let view = self.view();
        let first = view.block_first(rt, p);
        let dims = self.shared.header.geometry.dims.map(|d| d as usize);
        let samples = rt.layout.block;
        // The cell's 4×4×4 block, from sample `cell - 1` on (an interior cell has `cell ≥ 1`).
        let q0: [u64; 3] = std::array::from_fn(|a| (cell[a] as u64).saturating_sub(1));
        let inside =
            || (0..3).all(|a| q0[a] >= first[a] && q0[a] + 3 < first[a] + samples[a] as u64);
        if interior_cell(dims, cell) && inside() {
            // Read at fixed offsets from the record (the samples `view.sample` reads).
            let [sx, sy, sz] = rt.strides;
            let o = base
                + rt.voxels
                + (q0[0] - first[0]) as usize * sx
                + (q0[1] - first[1]) as usize * sy
                + (q0[2] - first[2]) as usize * sz;
            let bytes = view.bytes(o, 3 * (sx + sy + sz) + sx);
            let at = |x: usize, y: usize, z: usize| {
                let off = x * sx + y * sy + z * sz;
                T::from_bytes(&bytes[off..off + sx], true).to_f32()
            };
            return Some(interior_normal(at, cell, position));
        }
        let block = NormalBlock::gather(cell, dims, |i, j, k| {
            let q = [i as u64, j as u64, k as u64];
            if (0..3).any(|a| q[a] < first[a] || q[a] - first[a] >= samples[a] as u64) {
                return None;
            }
            Some(view.sample(
                base,
                rt,
                (q[0] - first[0]) as usize,
                (q[1] - first[1]) as usize,
                (q[2] - first[2]) as usize,
            ))
        })?;
        Some(block.normal(cell, position))
    }

    /// The normal at a hit in LOD cell `p` of level `t`: central differences on the LOD grid,
    /// divided by the sample distances, trilinearly interpolated.
    pub(super) fn lod_normal(&self, t: usize, p: [u32; 3], position: Vec3) -> Vec3 {
        let rt = &self.shared.rt[t];
        let s = self.schedule();
        let p = p.map(|x| x as u64);
        let base = self.record_of_part(t, p);
        let view = self.view();
        let first = view.block_first(rt, p);
        let last: [u64; 3] = std::array::from_fn(|a| 1u64 << rt.bottom_splits[a]);
        let pos = |a: usize, q: u64| s.boundary(a, q, rt.bottom_splits[a]) as f32;
        let value = |q: [u64; 3]| {
            view.sample(
                base,
                rt,
                (q[0] - first[0]) as usize,
                (q[1] - first[1]) as usize,
                (q[2] - first[2]) as usize,
            )
        };
        let gradient = |q: [u64; 3]| -> Vec3 {
            let mut g = [0f32; 3];
            for a in 0..3 {
                let lo = if q[a] > 0 { q[a] - 1 } else { q[a] };
                let hi = if q[a] < last[a] { q[a] + 1 } else { q[a] };
                let dist = pos(a, hi) - pos(a, lo);
                if dist > 0.0 {
                    let (mut ql, mut qh) = (q, q);
                    ql[a] = lo;
                    qh[a] = hi;
                    g[a] = (value(qh) - value(ql)) / dist;
                }
            }
            Vec3::from(g)
        };
        let lo: [f32; 3] = std::array::from_fn(|a| pos(a, p[a]));
        let hi: [f32; 3] = std::array::from_fn(|a| pos(a, p[a] + 1));
        let u: [f32; 3] = std::array::from_fn(|a| {
            let w = hi[a] - lo[a];
            if w > 0.0 {
                ((position[a] - lo[a]) / w).clamp(0.0, 1.0)
            } else {
                0.0
            }
        });
        let mut n = Vec3::ZERO;
        for corner in 0..8u64 {
            let b = [corner & 1, (corner >> 1) & 1, (corner >> 2) & 1];
            let w: f32 = (0..3)
                .map(|a| if b[a] == 1 { u[a] } else { 1.0 - u[a] })
                .product();
            n += w * gradient([p[0] + b[0], p[1] + b[1], p[2] + b[2]]);
        }
        n.normalize_or_zero()
    }
}
