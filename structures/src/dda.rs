//! The one 3D-DDA: a walk through a regular grid of blocks of cells, in the order the ray
//! enters them, exact with respect to the contract in [`crate::accel`].
//!
//! `reference` walks the cell grid (blocks of one cell); `grid` walks each level of its
//! macrocell hierarchy (blocks of `r^k` cells, clipped to the parent macrocell). Exactness:
//!
//! * the block containing the ray at its entry is found by comparing plane crossings
//!   ([`Ray::plane_t`]), not by rounding a position, so it agrees with the solver's intervals;
//! * ties between axes step one axis at a time (x, then y, then z): the block touched in a
//!   single point is visited and yields nothing;
//! * a ray lying in an interior block face (a direction component of zero and the origin
//!   exactly on a block boundary) visits the blocks on both sides ([`Dda::dual_mask`]);
//! * the caller stops when [`Dda::next_t`] is *strictly* after its best crossing, so equal-t
//!   crossings in later blocks are still seen and the tie rule decides.

use crate::ray::Ray;

/// The walk's state along one axis.
#[derive(Clone, Copy, Debug)]
struct Axis {
    /// Current block index in `0..blocks`.
    block: i64,
    step: i64,
    next_t: f32,
}

/// A 3D-DDA over the blocks of a region of cells.
#[derive(Clone, Copy, Debug)]
pub struct Dda {
    axes: [Axis; 3],
    lo: [u64; 3],
    hi: [u64; 3],
    extent: [u64; 3],
    blocks: [i64; 3],
    dual: usize,
    t_enter: f32,
    t_exit: f32,
}

impl Dda {
    /// A walk over the region of cells `[lo, hi)` cut into blocks of `extent` cells per axis
    /// (the last block of an axis may be shorter), within the ray's t-range intersected with
    /// `[t_min, t_max]`. `None` when the ray does not pass through the region.
    #[inline(always)]
    pub fn new(
        ray: &Ray,
        lo: [u64; 3],
        hi: [u64; 3],
        extent: [u64; 3],
        t_min: f32,
        t_max: f32,
    ) -> Option<Dda> {
        let flo = lo.map(|v| v as f32);
        let fhi = hi.map(|v| v as f32);
        let (t0, t1) = ray
            .with_range(t_min.max(ray.t_min), t_max.min(ray.t_max))
            .clip_box(flo, fhi);
        if t0.partial_cmp(&t1) != Some(std::cmp::Ordering::Less) {
            return None;
        }
        let blocks: [i64; 3] = std::array::from_fn(|a| (hi[a] - lo[a]).div_ceil(extent[a]) as i64);
        let mut dda = Dda {
            axes: [Axis {
                block: 0,
                step: 0,
                next_t: f32::INFINITY,
            }; 3],
            lo,
            hi,
            extent,
            blocks,
            dual: 0,
            t_enter: t0,
            t_exit: t1,
        };
        // A first guess of the block (corrected below with the plane formula), in the
        // structure's frame.
        let p = ray.to_frame(ray.at(t0));
        for a in 0..3 {
            let d = ray.dir[a];
            // Truncation, not `floor`: the two differ only below 0, where the clamp gives 0
            // either way (and `floor` is a libm call on the x86-64 baseline).
            let guess = ((p[a] - flo[a]) / extent[a] as f32) as i64;
            let mut b = guess.clamp(0, blocks[a] - 1);
            if d == 0.0 {
                let from_lo = ray.origin_minus(a, flo[a]);
                b = ((from_lo / extent[a] as f32).floor() as i64).clamp(0, blocks[a] - 1);
                // Exactly on an interior block boundary: the block below is walked too.
                if from_lo > 0.0
                    && ray.origin_minus(a, fhi[a]) < 0.0
                    && ray.origin_minus(a, dda.plane(a, b)) == 0.0
                {
                    dda.dual |= 1 << a;
                }
            } else if d > 0.0 {
                while b < blocks[a] - 1 && ray.plane_t(a, dda.plane(a, b + 1)) <= t0 {
                    b += 1;
                }
                while b > 0 && ray.plane_t(a, dda.plane(a, b)) > t0 {
                    b -= 1;
                }
            } else {
                while b > 0 && ray.plane_t(a, dda.plane(a, b)) <= t0 {
                    b -= 1;
                }
                while b < blocks[a] - 1 && ray.plane_t(a, dda.plane(a, b + 1)) > t0 {
                    b += 1;
                }
            }
            dda.axes[a].block = b;
            if d != 0.0 {
                let plane = if d > 0.0 { b + 1 } else { b };
                let next_t = ray.plane_t(a, dda.plane(a, plane));
                let ax = &mut dda.axes[a];
                ax.step = if d > 0.0 { 1 } else { -1 };
                ax.next_t = next_t;
            }
        }
        Some(dda)
    }

    /// The cell coordinate of block boundary `b` along axis `a`.
    #[inline(always)]
    fn plane(&self, a: usize, b: i64) -> f32 {
        (self.lo[a] + b as u64 * self.extent[a]).min(self.hi[a]) as f32
    }

    /// The current block, in block units of the region.
    #[inline(always)]
    pub fn block(&self) -> [i64; 3] {
        [self.axes[0].block, self.axes[1].block, self.axes[2].block]
    }

    /// Bit `a` is set when the ray lies in the face between the current block and the one
    /// below it along axis `a`: the caller visits `block - e_a` too (every combination of the
    /// set bits).
    #[inline(always)]
    pub fn dual_mask(&self) -> usize {
        self.dual
    }

    /// The cells `[lo, hi)` of a block.
    #[inline(always)]
    pub fn cells_of(&self, block: [i64; 3]) -> ([u64; 3], [u64; 3]) {
        let lo: [u64; 3] = std::array::from_fn(|a| self.lo[a] + block[a] as u64 * self.extent[a]);
        let hi: [u64; 3] = std::array::from_fn(|a| (lo[a] + self.extent[a]).min(self.hi[a]));
        (lo, hi)
    }

    /// The t at which the ray enters the region.
    #[inline(always)]
    pub fn t_enter(&self) -> f32 {
        self.t_enter
    }

    /// The t at which the ray enters the next block (`+inf` when it does not move).
    #[inline(always)]
    pub fn next_t(&self) -> f32 {
        self.axes[0]
            .next_t
            .min(self.axes[1].next_t)
            .min(self.axes[2].next_t)
    }

    /// Step into the next block; `false` when the ray leaves the region (or its t-range)
    /// instead, or when the next block starts after `stop` (the caller's best crossing).
    #[inline(always)]
    pub fn step(&mut self, ray: &Ray, stop: f32) -> bool {
        let mut a = 0;
        for b in 1..3 {
            if self.axes[b].next_t < self.axes[a].next_t {
                a = b;
            }
        }
        let tn = self.axes[a].next_t;
        if tn > self.t_exit || tn > stop || tn.is_infinite() {
            return false;
        }
        let ax = &mut self.axes[a];
        ax.block += ax.step;
        if ax.block < 0 || ax.block >= self.blocks[a] {
            return false;
        }
        let plane = if ax.step > 0 { ax.block + 1 } else { ax.block };
        let p = self.plane(a, plane);
        self.axes[a].next_t = ray.plane_t(a, p);
        true
    }
}

/// Every block the walk visits at its current position: the current one and, for a ray in a
/// face, its neighbours below (`mask` bits of [`Dda::dual_mask`]).
#[inline(always)]
pub fn with_duals(block: [i64; 3], dual: usize, mut f: impl FnMut([i64; 3])) {
    for mask in 0..8usize {
        if mask & !dual != 0 {
            continue;
        }
        f([
            block[0] - (mask & 1) as i64,
            block[1] - ((mask >> 1) & 1) as i64,
            block[2] - ((mask >> 2) & 1) as i64,
        ]);
    }
}
