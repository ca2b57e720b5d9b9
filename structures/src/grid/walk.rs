//! The traversal: the DDA through each macrocell level, samples through the DataServer.

use super::*;

impl<T: Voxel> Grid<T> {
    /// Sample `(i, j, k)` through the DataServer, with the brick it lies in cached in `last`
    /// (the brick, its page pinned, and the brick's first byte in the page).
    #[inline(always)]
    pub(super) fn sample<'a>(
        &'a self,
        i: usize,
        j: usize,
        k: usize,
        last: &mut Option<(usize, PageRef<'a>, usize)>,
        c: &mut RayCounters,
    ) -> Option<f32> {
        let idx = self.tables.index(i, j, k) as usize;
        let brick = idx >> self.tables.shift;
        let s = T::TYPE.size();
        let at = (idx & (self.tables.brick_samples() - 1)) * s;
        if let Some((b, bytes, start)) = last {
            if *b == brick {
                return Some(T::from_bytes(&bytes[*start + at..*start + at + s], true).to_f32());
            }
        }
        c.mmu_requests += 1;
        let b = self.first_brick + brick;
        let page = b >> self.bricks_per_page_shift;
        if !self.cache.is_present(page) {
            c.mmu_misses += 1;
        }
        // The old brick's pin goes first: under a one-page budget this thread may have to
        // evict it.
        *last = None;
        let bytes = self.cache.get_or_load(page).ok()?;
        let start = (b & ((1 << self.bricks_per_page_shift) - 1)) * self.brick_bytes;
        let v = T::from_bytes(&bytes[start + at..start + at + s], true).to_f32();
        *last = Some((brick, bytes, start));
        Some(v)
    }

    fn corners(&self, cell: [u32; 3], c: &mut RayCounters) -> Option<CellCorners> {
        let (i, j, k) = (cell[0] as usize, cell[1] as usize, cell[2] as usize);
        let mut last = None;
        let mut out = [0.0f32; 8];
        for (n, v) in out.iter_mut().enumerate() {
            *v = self.sample(
                i + (n & 1),
                j + ((n >> 1) & 1),
                k + ((n >> 2) & 1),
                &mut last,
                c,
            )?;
        }
        Some(out)
    }

    /// Walk level `k` over the cells `[lo, hi)`.
    #[allow(clippy::too_many_arguments)]
    fn level(
        &self,
        k: usize,
        lo: [u64; 3],
        hi: [u64; 3],
        ray: &Ray,
        best: &mut BestHit,
        c: &mut RayCounters,
        failed: &mut bool,
    ) {
        let e = self.shape.extent[k];
        let Some(mut dda) = Dda::new(ray, lo, hi, e, ray.t_min, ray.t_max) else {
            return;
        };
        let last_level = k + 1 == self.shape.depth as usize;
        loop {
            with_duals(dda.block(), dda.dual_mask(), |b| {
                if *failed {
                    return;
                }
                c.nodes += 1;
                let (clo, chi) = dda.cells_of(b);
                if last_level {
                    c.leaves += 1;
                    let cell = clo.map(|v| v as u32);
                    let Some(corners) = self.corners(cell, c) else {
                        *failed = true;
                        return;
                    };
                    test_cell(ray, cell, &corners, &self.query, best, c);
                } else {
                    let g = self.shape.blocks[k];
                    let m: [u64; 3] = std::array::from_fn(|a| clo[a] / e[a]);
                    let [mn, mx] = self.levels[k][(m[0] + g[0] * (m[1] + g[1] * m[2])) as usize];
                    if self.query.any_in(mn.to_f32(), mx.to_f32()) {
                        self.level(k + 1, clo, chi, ray, best, c, failed);
                    }
                }
            });
            if *failed || !dda.step(ray, best.t()) {
                break;
            }
        }
    }

    pub(super) fn walk(&self, ray: &Ray, c: &mut RayCounters) -> Result<BestHit, ()> {
        let mut best = BestHit::new();
        let mut failed = false;
        self.level(0, [0; 3], self.shape.cells, ray, &mut best, c, &mut failed);
        if failed {
            Err(())
        } else {
            Ok(best)
        }
    }
}
