//! The traversal: the DDA through each macrocell level, samples through the DataServer.
//!
//! A ray keeps the brick it read last (its page pinned) while it walks the cells of one
//! last-level macrocell: neighbouring cells share corners and nearly always their brick, so
//! a cell whose eight corners lie in that brick is read without asking the DataServer again.
//! A ray holds at most one pin, and gives it up before it asks for another page (under a
//! one-page budget this thread may have to evict it).

use super::*;

/// The brick a ray read last: its number, its page (pinned while this lives) and the brick's
/// first byte in the page.
pub(super) struct LastBrick<'a> {
    brick: usize,
    bytes: PageRef<'a>,
    start: usize,
}

impl<T: Voxel> Grid<T> {
    /// Sample `(i, j, k)` through the DataServer, with the brick it lies in cached in `last`.
    #[inline(always)]
    pub(super) fn sample<'a>(
        &'a self,
        i: usize,
        j: usize,
        k: usize,
        last: &mut Option<LastBrick<'a>>,
        c: &mut RayCounters,
    ) -> Option<f32> {
        self.read(self.tables.index(i, j, k) as usize, last, c)
    }

    /// The sample at bricked index `idx` (see [`Tables::index`]).
    #[inline(always)]
    fn read<'a>(
        &'a self,
        idx: usize,
        last: &mut Option<LastBrick<'a>>,
        c: &mut RayCounters,
    ) -> Option<f32> {
        let brick = idx >> self.tables.shift;
        let s = T::TYPE.size();
        let at = (idx & (self.tables.brick_samples() - 1)) * s;
        if let Some(l) = last {
            if l.brick == brick {
                return Some(
                    T::from_bytes(&l.bytes[l.start + at..l.start + at + s], true).to_f32(),
                );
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
        *last = Some(LastBrick {
            brick,
            bytes,
            start,
        });
        Some(v)
    }

    /// The corners of `cell`, in the order of [`CellCorners`]; read straight from `last`'s
    /// brick when all eight lie in it.
    #[inline(always)]
    fn corners<'a>(
        &'a self,
        cell: [u32; 3],
        last: &mut Option<LastBrick<'a>>,
        c: &mut RayCounters,
    ) -> Option<CellCorners> {
        let (i, j, k) = (cell[0] as usize, cell[1] as usize, cell[2] as usize);
        let t = &self.tables;
        let (x, y, z) = (
            [t.x[i], t.x[i + 1]],
            [t.y[j], t.y[j + 1]],
            [t.z[k], t.z[k + 1]],
        );
        let idx: [usize; 8] =
            std::array::from_fn(|n| (x[n & 1] + y[(n >> 1) & 1] + z[n >> 2]) as usize);
        let mut out = [0.0f32; 8];
        if let Some(l) = last {
            let shift = t.shift;
            if idx.iter().all(|&v| v >> shift == l.brick) {
                let s = T::TYPE.size();
                let brick = &l.bytes[l.start..l.start + (t.brick_samples() * s)];
                let mask = t.brick_samples() - 1;
                for (v, &n) in out.iter_mut().zip(&idx) {
                    let at = (n & mask) * s;
                    *v = T::from_bytes(&brick[at..at + s], true).to_f32();
                }
                return Some(out);
            }
        }
        for (v, &n) in out.iter_mut().zip(&idx) {
            *v = self.read(n, last, c)?;
        }
        Some(out)
    }

    /// Walk level `k` over the cells `[lo, hi)`. `stop` is set when the walk must end: data
    /// missing (`failed`) or, for `any_hit`, a crossing found.
    #[allow(clippy::too_many_arguments)]
    fn level(
        &self,
        k: usize,
        lo: [u64; 3],
        hi: [u64; 3],
        ray: &Ray,
        best: &mut BestHit,
        c: &mut RayCounters,
        w: &mut WalkEnd,
    ) {
        let e = self.shape.extent[k];
        let Some(mut dda) = Dda::new(ray, lo, hi, e, ray.t_min, ray.t_max) else {
            return;
        };
        let last_level = k + 1 == self.shape.depth as usize;
        let mut last = None;
        loop {
            with_duals(dda.block(), dda.dual_mask(), |b| {
                if w.stop() {
                    return;
                }
                c.nodes += 1;
                let (clo, chi) = dda.cells_of(b);
                if last_level {
                    c.leaves += 1;
                    let cell = clo.map(|v| v as u32);
                    let Some(corners) = self.corners(cell, &mut last, c) else {
                        w.failed = true;
                        return;
                    };
                    test_cell(ray, cell, &corners, &self.query, best, c);
                    w.found = w.any_hit && best.found();
                } else {
                    let g = self.shape.blocks[k];
                    let m: [u64; 3] = std::array::from_fn(|a| clo[a] / e[a]);
                    let [mn, mx] = self.levels[k][(m[0] + g[0] * (m[1] + g[1] * m[2])) as usize];
                    if self.query.any_in(mn.to_f32(), mx.to_f32()) {
                        self.level(k + 1, clo, chi, ray, best, c, w);
                    }
                }
            });
            if w.stop() || !dda.step(ray, best.t()) {
                break;
            }
        }
    }

    /// The hit of a finished walk: position, and the normal from samples gathered through the
    /// DataServer (missing when they cannot be read).
    pub(super) fn outcome(&self, ray: &Ray, best: &BestHit, c: &mut RayCounters) -> Outcome {
        best.outcome(ray, |cell, p| {
            let mut last = None;
            let block = NormalBlock::gather(cell, self.dims, |i, j, k| {
                self.sample(i, j, k, &mut last, c)
            })?;
            Some(block.normal(cell, p))
        })
    }

    /// The first crossing of `ray` (`any_hit`: any crossing), or `Err` when data was missing.
    pub(super) fn walk(
        &self,
        ray: &Ray,
        c: &mut RayCounters,
        any_hit: bool,
    ) -> Result<BestHit, ()> {
        let mut best = BestHit::new();
        let mut w = WalkEnd {
            any_hit,
            failed: false,
            found: false,
        };
        self.level(0, [0; 3], self.shape.cells, ray, &mut best, c, &mut w);
        if w.failed {
            Err(())
        } else {
            Ok(best)
        }
    }
}

/// Why a grid walk ends early.
struct WalkEnd {
    /// A shadow ray: any crossing will do.
    any_hit: bool,
    /// Data was missing.
    failed: bool,
    /// `any_hit` and a crossing was found.
    found: bool,
}

impl WalkEnd {
    #[inline(always)]
    fn stop(&self) -> bool {
        self.failed || self.found
    }
}
