//! The hit of a finished walk: coarse cells at a level of detail, and the hit's position and
//! normal gathered out of the tree along the path to the hit.

use super::*;

impl<T: Voxel> Octree<T> {
    /// The coarse cell of node `(e, p)` at LOD `e` (module docs), offered to `best`.
    #[allow(clippy::too_many_arguments)]
    #[inline(never)]
    pub(super) fn lod_cell(
        &self,
        ray: &Ray,
        path: &WalkPath<T>,
        e: u32,
        p: [u64; 3],
        best: &mut BestHit,
        best_e: &mut u32,
        c: &mut RayCounters,
    ) {
        let g = self.grids[e as usize];
        if (0..3).any(|a| p[a] + 1 >= g[a]) {
            return;
        }
        let mut cache = None;
        let corners: CellCorners = std::array::from_fn(|n| {
            let q: [u64; 3] = std::array::from_fn(|a| p[a] + ((n >> a) & 1) as u64);
            self.rep_at(path, e, q, &mut cache).to_f32()
        });
        let s = (1u64 << e) as f32;
        let coarse = Ray::new(
            ray.to_frame(ray.origin) / s,
            ray.dir / s,
            ray.t_min,
            ray.t_max,
        );
        let before = best.get();
        test_cell(&coarse, p.map(|x| x as u32), &corners, &self.query, best, c);
        if best.get() != before {
            *best_e = e;
        }
    }

    /// The path of the node a crossing found at exponent `e` lies in, as the walk records it on
    /// its way there: entry `x` is that node's ancestor of exponent `x`, from the root down to
    /// the brick (`e = 0`, `cell` a cell of the volume) or to the LOD node (`e ≥ 1`, `cell` its
    /// coordinates at `e`); the entries below stay as a fresh walk leaves them.
    pub(super) fn hit_path(&self, cell: [u32; 3], e: u32) -> WalkPath<T> {
        let mut path = [(Ref::<T>::Empty, [0u32; 3], T::MIN); MAX_E + 1];
        let (mut r, mut rep, mut x) = (self.root.r, self.root.rep, self.layout.root_e);
        let last = e.max(1);
        loop {
            let p = cell.map(|v| v >> (x - e));
            path[x as usize] = (r, p, rep);
            if x <= last {
                return path;
            }
            let ci = (0..3).fold(0usize, |acc, a| {
                acc | ((((cell[a] >> (x - 1 - e)) & 1) as usize) << a)
            });
            let ch = self.child(r, x, p, ci);
            (r, rep, x) = (ch.r, ch.rep, x - 1);
        }
    }

    /// The hit of a finished walk (its best crossing found at exponent `e`): position and
    /// normal, the normal's samples gathered along the path to the hit ([`Octree::hit_path`]).
    pub(super) fn outcome(&self, ray: &Ray, best: &BestHit, e: u32) -> Outcome {
        let dims = self.layout.volume.dims;
        let Some((t, cell, iso_index)) = best.get() else {
            return Outcome::Miss;
        };
        let path = &self.hit_path(cell, e);
        if e == 0 {
            return best.outcome(ray, |cell, pos| {
                let lo: [u64; 3] = std::array::from_fn(|a| (cell[a] as u64).saturating_sub(1));
                let hi: [u64; 3] = std::array::from_fn(|a| (lo[a] + 4).min(dims[a]));
                let mut buf = [T::default(); 64];
                let c = cell.map(|x| x as u64);
                self.gather_voxels(path, 1, lo, hi, c, &mut buf, [4; 3]);
                let block = NormalBlock::gather(cell, dims.map(|x| x as usize), |i, j, k| {
                    let (x, y, z) = (i - lo[0] as usize, j - lo[1] as usize, k - lo[2] as usize);
                    Some(buf[x + 4 * (y + 4 * z)].to_f32())
                })
                .expect("every sample is present");
                Some(block.normal(cell, pos))
            });
        }
        let position = ray.at(t);
        let g = self.grids[e as usize];
        let local = ray.to_frame(position);
        let s = (1u64 << e) as f32;
        let gd = g.map(|x| x as usize);
        let mut cache = None;
        let block = NormalBlock::gather(cell, gd, |i, j, k| {
            let q = [i as u64, j as u64, k as u64];
            Some(self.rep_at(path, e, q, &mut cache).to_f32())
        })
        .expect("every sample is present");
        let normal = block.normal(cell, local / s);
        Outcome::Hit(Hit {
            t,
            cell,
            lod: e as u8,
            iso_index,
            position,
            normal,
        })
    }
}
