//! Packet traversal of the brick BVH: up to [`LANES`] rays walk obvhs's binary BVH together,
//! each node's two child boxes read once and tested for all of them.
//!
//! # What the papers say
//!
//! Wald, Boulos and Shirley ("Ray tracing deformable scenes using dynamic bounding volume
//! hierarchies", TOG 2007) trace BVHs with packets of coherent rays: the packet descends into
//! a node if any of its active rays hits the node's box, each ray keeping its own `tmax`, and
//! the children are visited in an order chosen for the packet (they use the sign of the first
//! ray's direction along the node's split axis). obvhs traces one ray at a time
//! ([`obvhs::bvh2::Bvh2::ray_traverse_dynamic`]), so this walk is ours; it reads obvhs's nodes
//! (`aabb`, `first_index`, `prim_count`; the children of an inner node at `first_index` and
//! `first_index + 1`).
//!
//! # What we chose where they are silent
//!
//! * **The same hits as the single-ray walk, in any order.** A lane's walk may meet bricks in
//!   another order than alone (the packet's order, not the lane's), and its `tmax` shrinks at
//!   other times; that does not change its result. The box test below is obvhs's formula
//!   (`(min − origin) · inv`, the slab `min`/`max`, entry below `tmax`, exit not below entry
//!   nor below 0) with the same `1/dir` ([`obvhs_ray`]'s), on the same boxes, so a box holding a
//!   cell the ray passes through from some `t0` on has its entry at most `t0` (the argument of
//!   the module docs of `bvh`), and is never culled while the lane's best crossing is at or
//!   after `t0`: every brick that can hold the lane's first crossing is walked, by the same
//!   [`BrickBvh::brick_walk`], and [`BestHit::offer`]'s tie rule is a total order, so the best
//!   of the crossings offered is the same crossing. Shadow rays stop at their first crossing,
//!   as alone (only whether there is one is returned).
//! * **Which rays form a packet.** Any rays: a BVH needs no common direction signs. Rays the
//!   single walk does not give to obvhs (a range starting below 0, passing the volume at
//!   `|t| > LARGE_T`), rays with a non-finite origin or direction, and the CWBVH
//!   ([`super::BvhBuilder::Cwbvh`], whose 8-wide nodes obvhs traverses) are traced one by one.
//! * **Order.** The child whose earliest entry over the packet's lanes is smaller first; the
//!   other is pushed with its lanes and their entries, and tested again against the lanes'
//!   `tmax` when popped.
//! * **Lanes in plain arrays** (`[f32; LANES]` per axis), the box test of all lanes written so
//!   the compiler vectorises it; masks from [`lanes_where`]. No counters, as in every packet
//!   walk: structures trace single rays when their [`Stats`](crate::accel::Stats) are on.
//!
//! # Measured (rm 512³, iso 16, 640×480 LQ, `render --repeat 3 --threads 1`, two rounds)
//!
//! 1.03× the single-ray rays/s on the overview (1.74 M against 1.69 M), 1.05× on the zoom
//! (425 k against 402 k), images identical. The walk shares what a BVH can share: a
//! software-clock profile of the overview in packets puts 19 % of the time in this walk and
//! about 65 % in each lane's own brick DDA, corner reads and cell solver (`brick_walk`,
//! `Volume::cell_corners`, `Dda::new`, `intersect_cell_query`), which a packet of rays whose
//! cells differ cannot share. The 2× aimed at would need bricks walked for the packet, as the
//! grid's packet walk tried (and lost: "Single rays, also in packets" in the grid's docs).
//!
//! That profile showed `Dda::new` (10 %) and `Volume::cell_corners` (16 %) as calls from
//! `brick_walk`; both are now always inlined, and the DDA's first guess truncates instead of
//! calling libm's `floorf`. Against the commit before (`render --repeat 5 --threads 1`, best
//! of 6 interleaved runs on the overview, of 3 on the zoom): packets 1.40 M → 1.61 M rays/s
//! (1.16×) and 350 k → 449 k (1.28×), single rays 1.32 M → 1.55 M (1.17×) and 346 k → 414 k
//! (1.20×); the grid, which takes the same DDA, 1.05–1.08×; images identical.

use super::*;
use obvhs::faststack::FastStack;

use crate::kdtree::packet::{lanes, lanes_where, Lanes, LANES};

/// A node waiting on the packet's stack: its index, the lanes that hit its box and each one's
/// entry t.
#[derive(Clone, Copy, Default)]
struct Pending {
    node: u32,
    mask: Lanes,
    entry: [f32; LANES],
}

/// The packet's rays by axis, as obvhs's box test reads them.
struct Lanes3 {
    o: [[f32; LANES]; 3],
    inv: [[f32; LANES]; 3],
}

impl Lanes3 {
    /// The lanes of `mask` whose ray hits `node`'s box with an entry below its `tmax`, and each
    /// lane's entry (obvhs's `Aabb::intersect_ray`, lane by lane).
    #[inline(always)]
    fn hit(&self, node: &Bvh2Node, mask: Lanes, tmax: &[f32; LANES]) -> (Lanes, [f32; LANES]) {
        let (lo, hi) = (node.aabb.min, node.aabb.max);
        let mut near = [f32::NEG_INFINITY; LANES];
        let mut far = [f32::INFINITY; LANES];
        for a in 0..3 {
            let (o, inv) = (&self.o[a], &self.inv[a]);
            for l in 0..LANES {
                let t1 = (lo[a] - o[l]) * inv[l];
                let t2 = (hi[a] - o[l]) * inv[l];
                near[l] = near[l].max(t1.min(t2));
                far[l] = far[l].min(t1.max(t2));
            }
        }
        let zero = [0.0f32; LANES];
        let m = lanes_where!(near <= far) & lanes_where!(zero <= far) & lanes_where!(near < tmax);
        (m & mask, near)
    }
}

/// The earliest entry of the lanes `m` (`+inf` for none).
#[inline(always)]
fn earliest(entry: &[f32; LANES], m: Lanes) -> f32 {
    lanes(m).fold(f32::INFINITY, |e, l| e.min(entry[l]))
}

impl<T: Voxel> BrickBvh<T> {
    /// Whether the packet walk takes `ray` (module docs): what the single walk gives obvhs,
    /// with a finite origin and direction.
    #[inline(always)]
    fn packet_takes(&self, ray: &Ray) -> bool {
        ray.t_min >= 0.0 && ray.origin.is_finite() && ray.dir.is_finite() && !self.beyond_obvhs(ray)
    }

    /// The best crossings of up to [`LANES`] rays (`any`: stop at a lane's first), each what
    /// [`BrickBvh::trace`] finds for it.
    pub(super) fn trace_packet(&self, rays: &[Ray], any: bool) -> [BestHit; LANES] {
        assert!(rays.len() <= LANES, "at most LANES rays per packet");
        let mut best = [BestHit::new(); LANES];
        let mut c = RayCounters::default();
        let Tree::Bvh2(bvh) = &self.tree else {
            for (b, ray) in best.iter_mut().zip(rays) {
                *b = self.trace(ray, &mut c, any);
            }
            return best;
        };
        let mut take: Lanes = 0;
        for (l, ray) in rays.iter().enumerate() {
            if self.packet_takes(ray) {
                take |= 1 << l;
            } else {
                best[l] = self.trace(ray, &mut c, any);
            }
        }
        if take != 0 {
            self.walk_bvh2(bvh, rays, take, any, &mut best, &mut c);
        }
        best
    }

    /// The packet walk proper over the lanes `take` of `rays`, into `best`.
    fn walk_bvh2(
        &self,
        bvh: &Bvh2,
        rays: &[Ray],
        take: Lanes,
        any: bool,
        best: &mut [BestHit; LANES],
        c: &mut RayCounters,
    ) {
        let Some(root) = bvh.nodes.first() else {
            return;
        };
        // Unused lanes get a finite stand-in (their results are never read).
        let lane = |l: usize| -> obvhs::ray::Ray {
            let r = if take & (1 << l) != 0 {
                &rays[l]
            } else {
                &rays[take.trailing_zeros() as usize]
            };
            obvhs_ray(r, 0.0, r.t_min)
        };
        let or: [obvhs::ray::Ray; LANES] = std::array::from_fn(lane);
        let p = Lanes3 {
            o: std::array::from_fn(|a| std::array::from_fn(|l| or[l].origin[a])),
            inv: std::array::from_fn(|a| std::array::from_fn(|l| or[l].inv_direction[a])),
        };
        let mut tmax: [f32; LANES] = std::array::from_fn(|l| {
            if take & (1 << l) != 0 {
                next_up(rays[l].t_max)
            } else {
                f32::NEG_INFINITY
            }
        });
        // Shadow lanes that found a crossing.
        let mut done: Lanes = 0;
        let mut leaf = |node: &Bvh2Node, m: Lanes, tmax: &mut [f32; LANES], done: &mut Lanes| {
            let first = node.first_index as usize;
            let bricks = &self.active[first..first + node.prim_count as usize];
            for l in lanes(m) {
                for brick in bricks {
                    self.brick_walk(&rays[l], brick, &mut best[l], c);
                }
                if any && best[l].found() {
                    *done |= 1 << l;
                    tmax[l] = f32::NEG_INFINITY;
                } else {
                    tmax[l] = next_up(best[l].t().min(rays[l].t_max));
                }
            }
        };
        let (m, _) = p.hit(root, take, &tmax);
        if m == 0 {
            return;
        }
        if root.is_leaf() {
            leaf(root, m, &mut tmax, &mut done);
            return;
        }
        obvhs::fast_stack!(Pending, (96, 192), bvh.max_depth, stack, {
            let mut cur = Pending {
                node: root.first_index,
                mask: m,
                entry: [0.0; LANES],
            };
            loop {
                // `cur.node` and the next node are the two children of a node the lanes
                // `cur.mask` entered.
                let m = cur.mask & !done;
                let (left, right) = (
                    &bvh.nodes[cur.node as usize],
                    &bvh.nodes[cur.node as usize + 1],
                );
                let (ml, el) = p.hit(left, m, &tmax);
                let (mr, er) = p.hit(right, m, &tmax);
                // Leaves at once, nearer first; inner nodes: the nearer walked next, the other
                // pushed.
                let (mut near, mut far) = ((left, ml, el), (right, mr, er));
                if earliest(&er, mr) < earliest(&el, ml) {
                    std::mem::swap(&mut near, &mut far);
                }
                let mut next: Option<Pending> = None;
                for (node, mask, entry) in [near, far] {
                    // Lanes that were done or whose tmax shrank at the nearer leaf drop out.
                    let mask = mask & !done & lanes_where!(entry < tmax);
                    if mask == 0 {
                        continue;
                    }
                    if node.is_leaf() {
                        leaf(node, mask, &mut tmax, &mut done);
                        continue;
                    }
                    let pending = Pending {
                        node: node.first_index,
                        mask,
                        entry,
                    };
                    match next {
                        None => next = Some(pending),
                        Some(_) => stack.push(pending),
                    }
                }
                cur = match next {
                    Some(n) => n,
                    None => loop {
                        let Some(q) = stack.pop() else {
                            return;
                        };
                        let entry = q.entry;
                        let mask = q.mask & !done & lanes_where!(entry < tmax);
                        if mask != 0 {
                            break Pending { mask, ..q };
                        }
                    },
                };
            }
        });
    }
}
