//! Tracing the brick BVH: obvhs's closest-hit traversal, a DDA through each brick it hands
//! back, and rays far beyond what obvhs's boxes cover.

use super::*;

impl<T: Voxel> BrickBvh<T> {
    /// The shared DDA ([`crate::dda`]) through the cells of `brick` the ray passes through,
    /// offering every crossing.
    #[inline]
    pub(super) fn brick_walk(
        &self,
        ray: &Ray,
        brick: &Brick,
        best: &mut BestHit,
        c: &mut RayCounters,
    ) {
        let lo = brick.lo.map(|v| v as u64);
        let hi = brick.hi.map(|v| v as u64);
        let Some(mut dda) = Dda::new(ray, lo, hi, [1; 3], ray.t_min, ray.t_max) else {
            return;
        };
        if dda.t_enter() > best.t() {
            return;
        }
        c.leaves += 1;
        let vol = &*self.volume;
        let query = &self.query;
        loop {
            c.nodes += 1;
            with_duals(dda.block(), dda.dual_mask(), |b| {
                let cell: [u32; 3] = std::array::from_fn(|a| (lo[a] as i64 + b[a]) as u32);
                let corners = vol.cell_corners(cell);
                test_cell(ray, cell, &corners, query, best, c);
            });
            if !dda.step(ray, best.t()) {
                break;
            }
        }
    }

    /// Whether `ray` (with `t_min ≥ 0`) passes through the volume's box at some `t > LARGE_T`
    /// (a direction of tiny components, or an origin very far away).
    #[inline(always)]
    pub(super) fn beyond_obvhs(&self, ray: &Ray) -> bool {
        let (lo, hi) = self.bounds();
        let (t0, t1) = ray.clip_box(lo, hi);
        t0 < t1 && t1 > LARGE_T
    }

    /// The best crossing along `ray`; with `any`, traversal stops at the first crossing found.
    pub(super) fn trace(&self, ray: &Ray, c: &mut RayCounters, any: bool) -> BestHit {
        let mut best = BestHit::new();
        if ray.t_min < 0.0 || ray.t_min.is_nan() || self.beyond_obvhs(ray) {
            // obvhs drops boxes behind the origin, and `BIG` stands for infinity only up to
            // `LARGE_T`: test every active brick.
            for brick in &self.active {
                self.brick_walk(ray, brick, &mut best, c);
                if any && best.found() {
                    break;
                }
            }
            return best;
        }
        match &self.tree {
            Tree::Empty => {}
            Tree::Bvh2(bvh) => {
                let mut oray = obvhs_ray(ray, 0.0, ray.t_min);
                oray.tmax = next_up(ray.t_max);
                let mut hit = RayHit::none();
                let mut leaf = |node: &Bvh2Node, r: &mut obvhs::ray::Ray, _: &mut RayHit| {
                    let first = node.first_index as usize;
                    for brick in &self.active[first..first + node.prim_count as usize] {
                        self.brick_walk(ray, brick, &mut best, c);
                    }
                    if any && best.found() {
                        return false;
                    }
                    r.tmax = next_up(best.t().min(ray.t_max));
                    true
                };
                obvhs::fast_stack!(u32, (96, 192), bvh.max_depth, stack, {
                    bvh.ray_traverse_dynamic(&mut stack, oray, &mut hit, &mut leaf)
                });
            }
            Tree::Cwbvh(bvh) => {
                // One unit of t earlier: obvhs clamps box entries to ≥ 1e-4.
                // Starting one unit of t earlier.
                let mut oray = obvhs_ray(ray, -1.0, ray.t_min + 1.0);
                let bound = |t: f32| {
                    let s = t + 1.0;
                    s + s.abs() * 1e-5 + 1e-5
                };
                oray.tmax = bound(ray.t_max);
                traverse_cwbvh(
                    bvh,
                    &mut oray,
                    || {},
                    |p, oray| {
                        self.brick_walk(ray, &self.active[p], &mut best, c);
                        if any && best.found() {
                            return true;
                        }
                        oray.tmax = bound(best.t().min(ray.t_max));
                        false
                    },
                );
            }
        }
        best
    }

    pub(super) fn hit(&self, ray: &Ray, best: &BestHit) -> Outcome {
        best.outcome(ray, |cell, p| Some(volume_normal_at(&self.volume, cell, p)))
    }
}
