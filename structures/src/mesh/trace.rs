//! Tracing the mesh: the watertight ray–triangle test of Woop, Benthin and Wald (JCGT 2013)
//! and obvhs's traversals (binary BVH or CWBVH), with a test of every triangle for rays obvhs's
//! box tests cannot bound.

use glam::Vec3;
use obvhs::bvh2::node::Bvh2Node;
use obvhs::ray::RayHit;

use super::{MeshBvh, Tree};
use crate::accel::{BestHit, RayCounters};
// Rays that pass through the volume at a `|t|` above `LARGE_T` are tested against every
// triangle: obvhs's stand-in for an infinite `1/dir` bounds its box tests only that far.
use crate::bvh::{obvhs_ray, traverse_cwbvh, LARGE_T};
use crate::ray::Ray;
use crate::volume::Voxel;

/// A ray prepared for the watertight test: the axis of its largest direction component becomes
/// z, and the shear that makes the direction `(0, 0, 1)`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Sheared {
    origin: Vec3,
    k: [usize; 3],
    s: [f32; 3],
    t_min: f32,
    t_max: f32,
}

impl Sheared {
    pub(super) fn new(ray: &Ray) -> Sheared {
        let d = ray.dir.to_array();
        let a = ray.dir.abs();
        let kz = if a.x >= a.y && a.x >= a.z {
            0
        } else if a.y >= a.z {
            1
        } else {
            2
        };
        let mut kx = (kz + 1) % 3;
        let mut ky = (kx + 1) % 3;
        // Keep the winding: swap when looking down the negative axis.
        if d[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        Sheared {
            origin: ray.origin,
            k: [kx, ky, kz],
            s: [d[kx] / d[kz], d[ky] / d[kz], 1.0 / d[kz]],
            t_min: ray.t_min,
            t_max: ray.t_max,
        }
    }

    /// The ray parameter where the ray meets `tri` (edges and vertices included, from either
    /// side), if it does within the ray's range. A ray through an edge or vertex shared by
    /// triangles meets at least one of them (the test is watertight).
    #[inline(always)]
    pub(super) fn hit(&self, tri: &[Vec3; 3]) -> Option<f32> {
        let [kx, ky, kz] = self.k;
        let [sx, sy, sz] = self.s;
        let a = (tri[0] - self.origin).to_array();
        let b = (tri[1] - self.origin).to_array();
        let c = (tri[2] - self.origin).to_array();
        let (ax, ay) = (a[kx] - sx * a[kz], a[ky] - sy * a[kz]);
        let (bx, by) = (b[kx] - sx * b[kz], b[ky] - sy * b[kz]);
        let (cx, cy) = (c[kx] - sx * c[kz], c[ky] - sy * c[kz]);
        let mut u = cx * by - cy * bx;
        let mut v = ax * cy - ay * cx;
        let mut w = bx * ay - by * ax;
        if u == 0.0 || v == 0.0 || w == 0.0 {
            // On an edge in single precision: decide in double precision.
            let (ax, ay, bx, by, cx, cy) = (
                ax as f64, ay as f64, bx as f64, by as f64, cx as f64, cy as f64,
            );
            u = (cx * by - cy * bx) as f32;
            v = (ax * cy - ay * cx) as f32;
            w = (bx * ay - by * ax) as f32;
        }
        if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
            return None;
        }
        let det = u + v + w;
        if det == 0.0 {
            return None;
        }
        let t = (u * (sz * a[kz]) + v * (sz * b[kz]) + w * (sz * c[kz])) / det;
        (t >= self.t_min && t <= self.t_max).then_some(t)
    }
}

impl<T: Voxel> MeshBvh<T> {
    /// Whether `ray` passes through the volume's box at some `|t| > LARGE_T`.
    #[inline(always)]
    fn beyond_obvhs(&self, ray: &Ray) -> bool {
        use crate::accel::Accelerator;
        let (lo, hi) = self.bounds();
        let (t0, t1) = ray.clip_box(lo, hi);
        t0 < t1 && (t1 > LARGE_T || t0 < -LARGE_T)
    }

    #[inline(always)]
    fn test(&self, s: &Sheared, idx: usize, best: &mut BestHit, c: &mut RayCounters) {
        c.cells += 1;
        if let Some(t) = s.hit(&self.mesh.triangles[idx]) {
            c.cell_hits += 1;
            best.offer(t, self.mesh.cells[idx], self.mesh.isos[idx]);
        }
    }

    /// The first triangle along `ray` (tie rule of [`BestHit`] among triangles at the same t);
    /// with `any`, the first found in traversal order.
    pub(super) fn trace(&self, ray: &Ray, c: &mut RayCounters, any: bool) -> BestHit {
        let mut best = BestHit::new();
        if ray.t_min.is_nan() || ray.t_max.is_nan() {
            return best;
        }
        let s = Sheared::new(ray);
        if self.beyond_obvhs(ray) {
            for idx in 0..self.mesh.len() {
                self.test(&s, idx, &mut best, c);
                if any && best.found() {
                    break;
                }
            }
            return best;
        }
        // obvhs culls boxes behind its ray's origin: start it at t_min when that is negative
        // (the CWBVH one unit earlier still: it clamps box entries to at least 1e-4). The
        // ray's tmax in obvhs's frame gets a little slack for the rounding of the shift and of
        // the box tests (boxes are also expanded by a margin).
        let bound = |t: f32, shift: f32| {
            let r = t - shift;
            r + r.abs() * 1e-5 + 1e-4
        };
        match &self.tree {
            Tree::Empty => {}
            Tree::Bvh2(bvh) => {
                let shift = ray.t_min.min(0.0);
                let mut oray = obvhs_ray(ray, shift, 0.0);
                oray.tmax = bound(ray.t_max, shift);
                let mut hit = RayHit::none();
                let mut leaf = |node: &Bvh2Node, r: &mut obvhs::ray::Ray, _: &mut RayHit| {
                    // obvhs's inner-node tests are not observable: a node visit is a leaf.
                    c.nodes += 1;
                    c.leaves += 1;
                    let first = node.first_index as usize;
                    for idx in first..first + node.prim_count as usize {
                        self.test(&s, idx, &mut best, c);
                    }
                    if any && best.found() {
                        return false;
                    }
                    r.tmax = bound(best.t().min(ray.t_max), shift);
                    true
                };
                obvhs::fast_stack!(u32, (96, 192), bvh.max_depth, stack, {
                    bvh.ray_traverse_dynamic(&mut stack, oray, &mut hit, &mut leaf)
                });
            }
            Tree::Cwbvh(bvh) => {
                let shift = ray.t_min.min(0.0) - 1.0;
                let mut oray = obvhs_ray(ray, shift, 0.0);
                oray.tmax = bound(ray.t_max, shift);
                let mut nodes = 0;
                traverse_cwbvh(
                    bvh,
                    &mut oray,
                    || nodes += 1,
                    |p, oray| {
                        c.leaves += 1;
                        self.test(&s, p, &mut best, c);
                        if any && best.found() {
                            return true;
                        }
                        oray.tmax = bound(best.t().min(ray.t_max), shift);
                        false
                    },
                );
                c.nodes += nodes;
            }
        }
        best
    }
}
