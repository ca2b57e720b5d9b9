//! `bvh`: a bounding volume hierarchy over the *active bricks* of the cell grid, rebuilt for
//! every query with the [`obvhs`] crate.
//!
//! # What it is
//!
//! The cell grid is cut into bricks of `brick_cells³` cells (default 8³; the last brick along an
//! axis is smaller when the cell count is not a multiple). At build, each brick's value range
//! (min/max over its samples, the `+1` layer its cells need included) is computed once. In
//! [`Accelerator::prepare`] the bricks whose range spans an iso-value of the query (the
//! *active* bricks) are collected and a BVH is built over their boxes; that rebuild is what
//! [`PrepareReport::seconds`] measures. A ray traverses the BVH with obvhs's closest-hit
//! traversal; at a leaf, a 3D-DDA through each of the leaf's bricks hands the cells whose
//! corners span an iso-value to the one solver ([`crate::cell::intersect_cell_query`]) and
//! offers every crossing to one [`BestHit`] shared by the whole ray. The cell and normal are
//! recovered after traversal. Packets of up to 16 rays walk the binary BVH together
//! (`packet.rs`: each node's child boxes read once and tested for every lane, the brick DDA
//! per lane), with the same hits as ray by ray.
//!
//! # What obvhs provides
//!
//! * The builders: PLOC (Meister & Bittner 2018, with reinsertion and leaf collapsing) for a
//!   binary [`obvhs::bvh2::Bvh2`] ([`obvhs::bvh2::builder::build_bvh2`]), and the compressed
//!   8-wide CWBVH of Ylitie et al. 2017 ([`obvhs::cwbvh::builder::build_cwbvh`], PLOC followed by
//!   a conversion with 8-bit quantised child boxes, 80 bytes per node).
//! * The traversals: [`obvhs::bvh2::Bvh2::ray_traverse_dynamic`] (closest hit, front to back,
//!   leaf callback that may shorten the ray) and the [`obvhs::traverse`] macro for the CWBVH
//!   (SIMD test of 4 children at once).
//!
//! # Identical hits
//!
//! obvhs culls a box whose entry t is not below the ray's `tmax`. We never let it cull a box that
//! may hold a cell the contract says the ray passes through, starting no later than the best
//! crossing (the tie rule needs equal-t crossings of later bricks):
//!
//! * The obvhs ray gets *our* `1/dir` (obvhs's own `safe_inverse` clamps components below
//!   `f32::EPSILON`, which would move grazing rays' slabs); zero or non-finite components become
//!   `±1e30`, so an axis the ray does not move along never constrains a box it lies in (and
//!   never produces `0 · ∞`).
//! * Brick boxes are expanded by a small margin (at least 1e-3 voxel). For the binary BVH the box
//!   test is then the same formula as [`Ray::plane_t`] on a box containing the cell, and float
//!   rounding is monotone, so a box's entry t never exceeds any of its cells' `t0`; the ray's
//!   `tmax` is kept at the next float above `min(best t, t_max)`, so a box entered at exactly the
//!   best t is visited. For the CWBVH (quantised boxes, a different arithmetic order, entry
//!   clamped to ≥ 1e-4) the obvhs ray starts one unit of t earlier and its `tmax` carries a
//!   relative slack of 1e-5; the margin covers the rounding of its box tests for rays starting
//!   within a few thousand voxels of the volume (the margin grows with the volume).
//! * Rays whose range starts below 0 (obvhs drops boxes behind the origin) skip obvhs and test
//!   the active bricks one after another, and so do rays that pass through the volume at
//!   `|t| > 1e26` (directions of tiny normal components, origins very far away): `±1e30` for an
//!   axis the ray does not move along bounds a box it lies in by a margin `m` only to
//!   `|t| ≤ m · 1e30`, and such a ray's hit can lie beyond that.
//! * Inside a brick the walk is the shared exact DDA ([`crate::dda::Dda`], the one `reference`
//!   uses) over the brick's cells: a ray lying in a cell face inside the brick visits both cells
//!   sharing it (a face on a brick boundary belongs to both bricks, each visiting its own side),
//!   and the walk goes on while the next cell starts no later than the best t.
//!
//! # What was chosen
//!
//! * **Brick size** 8³ cells: 64³ = 262 144 bricks for a 512³ volume, few enough for a fast
//!   per-query rebuild, small enough that a DDA through a brick is short.
//! * **Builder**: the binary PLOC BVH with obvhs's `fastest_build` preset (search distance 1, no
//!   reinsertion, one brick per leaf) is the default; the CWBVH is [`BvhBuilder::Cwbvh`]. Measured
//!   on `rm` 512³ at iso 16 (39 748 of 262 144 bricks active, `examples/bvh_rebuild.rs`, one
//!   thread): PLOC rebuilds in 3–4 ms and traces as fast as or faster than the CWBVH
//!   (1.70 vs 1.51 Mrays/s overview, 0.51 vs 0.47 zoom), which takes 11–12 ms to rebuild;
//!   `very_fast_build` / `fast_build` (leaves of up to 8 bricks, reinsertion) give smaller trees
//!   (1.9 MB instead of 4.9 MB) but slower rebuilds and rays. With one brick per leaf the BVH
//!   front-to-back order matters more than the node count: the first brick entered usually
//!   holds the hit.
//! * **Leaf test**: the DDA above, not a test of every cell of the brick.
//! * **Counters**: a node visit is one brick entered at a BVH leaf or one DDA step inside a
//!   brick (obvhs's inner-node tests are not observable); a leaf is a brick entered.

use std::sync::Arc;
use std::time::{Duration, Instant};

use glam::{UVec2, Vec3, Vec3A};
use obvhs::aabb::Aabb;
use obvhs::bvh2::node::Bvh2Node;
use obvhs::bvh2::Bvh2;
use obvhs::cwbvh::node::CwBvhNode;
use obvhs::cwbvh::CwBvh;
use obvhs::ray::RayHit;
pub use obvhs::BvhBuildParams;
use rayon::prelude::*;

use crate::accel::{
    each_ray, Accelerator, BestHit, MemoryReport, Outcome, PrepareReport, Query, RayCounters,
    Stats, StructureError, Visibility,
};
use crate::cell::{test_cell, volume_normal_at};
use crate::dda::{with_duals, Dda};
use crate::kdtree::packet::for_packets;
use crate::ray::Ray;
use crate::volume::{Volume, Voxel};

/// Which obvhs hierarchy is built over the active bricks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BvhBuilder {
    /// Binary BVH built by PLOC (`obvhs::bvh2`).
    Ploc,
    /// Compressed 8-wide BVH (`obvhs::cwbvh`), built from the PLOC BVH.
    Cwbvh,
}

impl BvhBuilder {
    /// The `builder` parameter of the structures traced through an obvhs BVH.
    pub(crate) const PARAM: crate::catalog::ParamDoc = crate::catalog::ParamDoc::new(
        "builder",
        "ploc",
        "ploc (binary BVH by PLOC) or cwbvh (compressed 8-wide)",
    );

    /// The `builder` parameter of `params` (`default` when not given).
    pub(crate) fn of(
        params: &crate::catalog::Params,
        default: BvhBuilder,
    ) -> Result<BvhBuilder, StructureError> {
        params.either(
            "builder",
            default,
            [("ploc", BvhBuilder::Ploc), ("cwbvh", BvhBuilder::Cwbvh)],
        )
    }
}

/// Parameters of the brick BVH.
#[derive(Clone, Copy, Debug)]
pub struct BvhParams {
    /// Cells per brick per axis (≥ 1).
    pub brick_cells: u32,
    /// The hierarchy built in `prepare`.
    pub builder: BvhBuilder,
    /// obvhs build parameters (search distance, reinsertion, leaf size).
    pub build: BvhBuildParams,
}

impl Default for BvhParams {
    fn default() -> Self {
        BvhParams {
            brick_cells: 8,
            builder: BvhBuilder::Ploc,
            build: BvhBuildParams::fastest_build(),
        }
    }
}

/// The cell box `[lo, hi)` of one active brick.
#[derive(Clone, Copy, Debug)]
struct Brick {
    lo: [u32; 3],
    hi: [u32; 3],
}

enum Tree {
    /// No active brick: every ray misses.
    Empty,
    Bvh2(Bvh2),
    Cwbvh(CwBvh),
}

/// What the last [`Accelerator::prepare`] built.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RebuildReport {
    /// Active bricks (range spans an iso-value).
    pub active_bricks: usize,
    /// All bricks.
    pub bricks: usize,
    /// Bytes of the BVH (nodes and primitive indices) plus the active-brick table.
    pub bvh_bytes: u64,
    /// Seconds to collect the active bricks.
    pub collect_seconds: f64,
    /// Seconds obvhs took to build the hierarchy.
    pub build_seconds: f64,
}

/// The BVH over active bricks.
pub struct BrickBvh<T: Voxel> {
    volume: Arc<Volume<T>>,
    params: BvhParams,
    /// Bricks per axis.
    grid: [u32; 3],
    /// Value range `[min, max]` of each brick (x fastest).
    ranges: Vec<[f32; 2]>,
    /// Active bricks in the BVH's primitive order.
    active: Vec<Brick>,
    tree: Tree,
    /// Margin by which brick boxes are expanded (voxels).
    margin: f32,
    query: Query,
    build_seconds: f64,
    rebuild: RebuildReport,
}

/// Stand-in for an infinite or undefined `1/dir` component in obvhs's box tests.
const BIG: f32 = 1e30;

/// Walk the CWBVH `bvh` along `oray` nearest node first: `node()` before each node's boxes are
/// intersected (for counting), `leaf(primitive, oray)` at each primitive reached, which may
/// shorten `oray.tmax` and returns whether to stop. `bvh` and `mesh` trace with it.
#[inline(always)]
pub(crate) fn traverse_cwbvh(
    bvh: &CwBvh,
    oray: &mut obvhs::ray::Ray,
    mut node: impl FnMut(),
    mut leaf: impl FnMut(usize, &mut obvhs::ray::Ray) -> bool,
) {
    let mut state = bvh.new_traversal(oray.direction);
    let mut n;
    'traversal: {
        obvhs::traverse!(
            bvh,
            n,
            state,
            {
                node();
                n.intersect_ray(oray, state.oct_inv4)
            },
            {
                if leaf(state.primitive_id as usize, oray) {
                    break 'traversal;
                }
            }
        );
    }
}

/// The obvhs ray for `ray` with its origin moved to the point at `t = at` (so obvhs's `t` is
/// `t - at`) and obvhs's `tmin`; an infinite or undefined `1/dir` component becomes `±BIG`.
/// `bvh` and `mesh` trace with it.
#[inline(always)]
pub(crate) fn obvhs_ray(ray: &Ray, at: f32, tmin: f32) -> obvhs::ray::Ray {
    let inv = ray.inv_dir();
    let fix = |d: f32, i: f32| {
        if d != 0.0 && i.is_finite() {
            i
        } else if d < 0.0 {
            -BIG
        } else {
            BIG
        }
    };
    let inv = Vec3A::new(
        fix(ray.dir.x, inv.x),
        fix(ray.dir.y, inv.y),
        fix(ray.dir.z, inv.z),
    );
    let origin = if at == 0.0 {
        ray.origin
    } else {
        ray.origin + ray.dir * at
    };
    obvhs::ray::Ray {
        origin: origin.into(),
        direction: ray.dir.into(),
        inv_direction: inv,
        tmin,
        tmax: f32::INFINITY,
    }
}

/// Rays that pass through the volume at a `|t|` above this skip obvhs (see the module docs):
/// along an axis the ray does not move along, a box the ray lies in (by at least the margin,
/// ≥ 1e-3) spans only `|t| ≤ margin · BIG` (≥ 1e27) in obvhs's test.
pub(crate) const LARGE_T: f32 = 1e26;

/// The next float above `x` (`x` itself for `+inf` and NaN).
#[inline(always)]
fn next_up(x: f32) -> f32 {
    if x.is_nan() || x == f32::INFINITY {
        return x;
    }
    if x == 0.0 {
        return f32::from_bits(1);
    }
    let b = x.to_bits();
    f32::from_bits(if x > 0.0 { b + 1 } else { b - 1 })
}

impl<T: Voxel> BrickBvh<T> {
    /// Compute the brick ranges of `volume`; prepared for nothing yet.
    pub fn build(volume: Arc<Volume<T>>, params: BvhParams) -> Result<BrickBvh<T>, StructureError> {
        let start = Instant::now();
        if params.brick_cells == 0 {
            return Err(StructureError::Invalid(
                "bricks need at least one cell per axis".into(),
            ));
        }
        let cells = volume.cell_dims();
        let b = params.brick_cells as usize;
        let grid = cells.map(|n| n.div_ceil(b) as u32);
        if grid.contains(&0) {
            return Err(StructureError::Invalid("the volume has no cells".into()));
        }
        let ranges = brick_ranges(&volume, b, grid);
        let maxdim = volume.dims().iter().copied().max().unwrap_or(1) as f32;
        Ok(BrickBvh {
            volume,
            params,
            grid,
            ranges,
            active: Vec::new(),
            tree: Tree::Empty,
            margin: (4e-6 * maxdim).max(1e-3),
            query: Query::single(0.0),
            build_seconds: start.elapsed().as_secs_f64(),
            rebuild: RebuildReport::default(),
        })
    }

    /// Seconds the brick ranges took.
    pub fn build_seconds(&self) -> f64 {
        self.build_seconds
    }

    /// Bricks per axis.
    pub fn brick_grid(&self) -> [u32; 3] {
        self.grid
    }

    /// The parameters.
    pub fn params(&self) -> &BvhParams {
        &self.params
    }

    /// What the last `prepare` built.
    pub fn rebuild_report(&self) -> &RebuildReport {
        &self.rebuild
    }

    fn brick_box(&self, idx: usize) -> Brick {
        let g = self.grid;
        let b = [
            (idx % g[0] as usize) as u32,
            ((idx / g[0] as usize) % g[1] as usize) as u32,
            (idx / (g[0] as usize * g[1] as usize)) as u32,
        ];
        let cells = self.volume.cell_dims();
        let s = self.params.brick_cells;
        Brick {
            lo: std::array::from_fn(|a| b[a] * s),
            hi: std::array::from_fn(|a| ((b[a] + 1) * s).min(cells[a] as u32)),
        }
    }

    fn tree_bytes(&self) -> u64 {
        let tree = match &self.tree {
            Tree::Empty => 0,
            Tree::Bvh2(t) => {
                t.nodes.len() * std::mem::size_of::<Bvh2Node>() + t.primitive_indices.len() * 4
            }
            Tree::Cwbvh(t) => {
                t.nodes.len() * std::mem::size_of::<CwBvhNode>() + t.primitive_indices.len() * 4
            }
        };
        (tree + self.active.len() * std::mem::size_of::<Brick>()) as u64
    }
}

/// Value range of every brick over its samples (cells `[lo, hi)` read samples `[lo, hi]`),
/// bricks x fastest; slabs of bricks along z in parallel.
fn brick_ranges<T: Voxel>(volume: &Volume<T>, b: usize, grid: [u32; 3]) -> Vec<[f32; 2]> {
    let dims = volume.dims();
    let data = volume.data();
    let [gx, gy, gz] = grid.map(|g| g as usize);
    let mut ranges = vec![[0.0f32; 2]; gx * gy * gz];
    ranges
        .par_chunks_mut(gx * gy)
        .enumerate()
        .for_each(|(bz, slab)| {
            let z0 = bz * b;
            let z1 = ((bz + 1) * b).min(dims[2] - 1);
            // Per brick column (bx, by): min/max accumulated over the slab's samples.
            let mut lo = vec![T::MAX; gx * gy];
            let mut hi = vec![T::MIN; gx * gy];
            for z in z0..=z1 {
                for y in 0..dims[1] {
                    // Sample row y belongs to brick row y / b, and also to the one below when it
                    // is that row's +1 layer.
                    let by_a = (y / b).min(gy - 1);
                    let by_b = if y % b == 0 && y > 0 {
                        Some(y / b - 1)
                    } else {
                        None
                    };
                    let row = &data[volume.index(0, y, z)..volume.index(0, y, z) + dims[0]];
                    for bx in 0..gx {
                        let x0 = bx * b;
                        let x1 = ((bx + 1) * b).min(dims[0] - 1);
                        let mut l = row[x0];
                        let mut h = row[x0];
                        for &v in &row[x0..=x1] {
                            l = l.min_v(v);
                            h = h.max_v(v);
                        }
                        for by in std::iter::once(by_a).chain(by_b) {
                            let i = bx + gx * by;
                            lo[i] = lo[i].min_v(l);
                            hi[i] = hi[i].max_v(h);
                        }
                    }
                }
            }
            for (i, r) in slab.iter_mut().enumerate() {
                *r = [lo[i].to_f32(), hi[i].to_f32()];
            }
        });
    ranges
}

impl<T: Voxel> Accelerator for BrickBvh<T> {
    crate::in_core::in_core_methods!("bvh", volume: volume, query: query);

    fn memory(&self) -> MemoryReport {
        crate::in_core::memory(
            &self.volume,
            std::mem::size_of_val(self.ranges.as_slice()) as u64 + self.tree_bytes(),
        )
    }

    fn prepare(&mut self, query: &Query) -> Result<PrepareReport, StructureError> {
        let start = Instant::now();
        self.query = *query;
        let mut active: Vec<Brick> = Vec::new();
        for (idx, r) in self.ranges.iter().enumerate() {
            if query.any_in(r[0], r[1]) {
                active.push(self.brick_box(idx));
            }
        }
        let collected = Instant::now();
        let m = self.margin;
        let aabbs: Vec<Aabb> = active
            .iter()
            .map(|b| {
                let lo = Vec3::from(b.lo.map(|v| v as f32)) - m;
                let hi = Vec3::from(b.hi.map(|v| v as f32)) + m;
                Aabb::new(lo.into(), hi.into())
            })
            .collect();
        let mut core = Duration::ZERO;
        let (tree, order) = if active.is_empty() {
            (Tree::Empty, Vec::new())
        } else {
            match self.params.builder {
                BvhBuilder::Ploc => {
                    let t = obvhs::bvh2::builder::build_bvh2(&aabbs, self.params.build, &mut core);
                    let order = t.primitive_indices.clone();
                    (Tree::Bvh2(t), order)
                }
                BvhBuilder::Cwbvh => {
                    let t =
                        obvhs::cwbvh::builder::build_cwbvh(&aabbs, self.params.build, &mut core);
                    let order = t.primitive_indices.clone();
                    (Tree::Cwbvh(t), order)
                }
            }
        };
        // Active bricks in primitive order, so that a leaf's bricks are indexed directly.
        self.active = order.iter().map(|&i| active[i as usize]).collect();
        self.tree = tree;
        let seconds = start.elapsed().as_secs_f64();
        self.rebuild = RebuildReport {
            active_bricks: active.len(),
            bricks: self.ranges.len(),
            bvh_bytes: self.tree_bytes(),
            collect_seconds: (collected - start).as_secs_f64(),
            build_seconds: (Instant::now() - collected).as_secs_f64(),
        };
        Ok(PrepareReport {
            seconds,
            ..PrepareReport::default()
        })
    }

    fn intersect<S: Stats>(&self, ray: &Ray, stats: &mut S) -> Outcome {
        let best = stats.counted(|c| self.trace(ray, c, false));
        self.hit(ray, &best)
    }

    fn occluded<S: Stats>(&self, ray: &Ray, stats: &mut S) -> Visibility {
        let best = stats.counted(|c| self.trace(ray, c, true));
        best.visibility()
    }

    fn intersect_packet<S: Stats>(&self, rays: &[Ray], out: &mut [Outcome], stats: &mut S) {
        if S::ENABLED {
            return each_ray(rays, out, |ray| self.intersect(ray, stats));
        }
        for_packets(rays, out, |rs, os| {
            let best = self.trace_packet(rs, false);
            for ((ray, o), best) in rs.iter().zip(os).zip(&best) {
                *o = self.hit(ray, best);
            }
        });
    }

    fn occluded_packet<S: Stats>(&self, rays: &[Ray], out: &mut [Visibility], stats: &mut S) {
        if S::ENABLED {
            return each_ray(rays, out, |ray| self.occluded(ray, stats));
        }
        for_packets(rays, out, |rs, os| {
            let best = self.trace_packet(rs, true);
            for (o, best) in os.iter_mut().zip(&best) {
                *o = best.visibility();
            }
        });
    }
}

crate::catalog::in_core_entry! {
    /// The catalog's entry for [`BrickBvh`].
    BvhKind for BrickBvh,
    crate::catalog::Descriptor {
        name: "bvh",
        summary: "a BVH (obvhs) over the bricks active for the query, rebuilt in prepare",
        params: &[
            crate::catalog::ParamDoc::new("brick", "8", "cells per brick per axis"),
            BvhBuilder::PARAM,
        ],
        variants: &[
            crate::catalog::Variant::params("small_bricks", "brick=2"),
            crate::catalog::Variant::params("cwbvh", "builder=cwbvh"),
        ],
        ..crate::catalog::Descriptor::DEFAULT
    },
    |volume, s| {
        let d = BvhParams::default();
        let builder = BvhBuilder::of(&s.params, d.builder)?;
        let params = BvhParams {
            brick_cells: s.params.get("brick", d.brick_cells)?,
            builder,
            ..d
        };
        BrickBvh::build(volume.clone(), params)
    },
}

mod packet;
#[cfg(test)]
mod tests;
mod walk;
