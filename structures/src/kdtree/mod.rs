//! `kdtree`: the implicit min/max kd-tree of Wald et al. ("Faster Isosurface Ray Tracing Using
//! Implicit KD-Trees", IEEE TVCG 2005), in core.
//!
//! The tree itself ([`core`]) is shared with `wald` (the same tree out of core) and `treelet`.
//! Here the node ranges live in one in-core array and the voxels are the volume's (owned or
//! memory-mapped); the walk never meets missing data. See [`core`] for what the papers say and
//! what was chosen where they are silent.

pub mod core;
pub mod packet;
pub mod walk;

use std::sync::Arc;
use std::time::Instant;

use crate::accel::{
    each_ray, Accelerator, BestHit, MemoryReport, Outcome, RayCounters, Stats, StructureError,
    Visibility,
};
use crate::cell::CellCorners;
use crate::in_core::Traced;
use crate::ray::Ray;
use crate::volume::{Volume, Voxel};

pub use self::core::{
    build_ranges, build_ranges_to, heap_index, preorder_index, Leaf, LeafWork, NodeSource, Schedule,
};
pub use self::packet::{for_packets, walk_packet_to, Lanes, PacketWork, LANES};
pub use self::walk::{test_leaf_cells, walk, walk_to, MissingData, WalkResult};

/// Parameters of the in-core kd-tree.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct KdParams {
    /// Most cells per leaf per axis: 1 (a leaf is a cell, as in the papers) or 2 (2³ bricks).
    pub leaf_cells: u32,
}

impl Default for KdParams {
    fn default() -> Self {
        KdParams { leaf_cells: 1 }
    }
}

/// The in-core implicit min/max kd-tree.
pub struct KdTree<T: Voxel> {
    traced: Traced<T>,
    schedule: Schedule,
    ranges: Vec<[T; 2]>,
    build_seconds: f64,
}

impl<T: Voxel> KdTree<T> {
    /// Build the tree over `volume`.
    pub fn build(volume: Arc<Volume<T>>, params: KdParams) -> Result<KdTree<T>, StructureError> {
        let start = Instant::now();
        let schedule = Schedule::new(volume.cell_dims(), params.leaf_cells)?;
        let ranges = build_ranges(&volume, &schedule);
        Ok(KdTree {
            traced: Traced::new(volume),
            schedule,
            ranges,
            build_seconds: start.elapsed().as_secs_f64(),
        })
    }

    /// The split schedule.
    pub fn schedule(&self) -> &Schedule {
        &self.schedule
    }

    /// Seconds the build took.
    pub fn build_seconds(&self) -> f64 {
        self.build_seconds
    }
}

impl<T: Voxel> KdTree<T> {
    /// The packet walk of `rs` (`any_hit`: shadow rays), down to the leaves.
    #[inline(always)]
    fn walk_packet(&self, rs: &[Ray], any_hit: bool) -> [WalkResult; LANES] {
        let mut w = [Ok(BestHit::new()); LANES];
        let levels = self.schedule.levels() as u32;
        walk_packet_to(
            &self.schedule,
            levels,
            self,
            &self.traced.query,
            rs,
            any_hit,
            &mut w,
        );
        w
    }
}

impl<T: Voxel> NodeSource<T> for KdTree<T> {
    type Cursor = ();
    #[inline(always)]
    fn root(&self) {}
    #[inline(always)]
    fn node(&self, _: (), level: u32, index: u64, _: &mut RayCounters) -> Option<[f32; 2]> {
        let [mn, mx] = self.ranges[heap_index(level, index)];
        Some([mn.to_f32(), mx.to_f32()])
    }
    #[inline(always)]
    fn corners(&self, _: &Leaf<()>, cell: [u32; 3], _: &mut RayCounters) -> Option<CellCorners> {
        Some(self.traced.volume.cell_corners(cell))
    }
}

impl<T: Voxel> Accelerator for KdTree<T> {
    crate::in_core::in_core_methods!("kdtree", traced: traced);

    fn memory(&self) -> MemoryReport {
        self.traced
            .memory(std::mem::size_of_val(self.ranges.as_slice()) as u64)
    }

    fn intersect<S: Stats>(&self, ray: &Ray, stats: &mut S) -> Outcome {
        let best = stats.counted(|c| walk(&self.schedule, self, &self.traced.query, ray, c, false));
        match best {
            Ok(best) => self.traced.outcome(ray, &best),
            Err(MissingData) => unreachable!("the in-core tree has every node"),
        }
    }

    fn occluded<S: Stats>(&self, ray: &Ray, stats: &mut S) -> Visibility {
        let best = stats.counted(|c| walk(&self.schedule, self, &self.traced.query, ray, c, true));
        match best {
            Ok(b) if b.found() => Visibility::Occluded,
            _ => Visibility::Clear,
        }
    }

    fn intersect_packet<S: Stats>(&self, rays: &[Ray], out: &mut [Outcome], stats: &mut S) {
        if S::ENABLED {
            return each_ray(rays, out, |ray| self.intersect(ray, stats));
        }
        for_packets(rays, out, |rs, os| {
            let w = self.walk_packet(rs, false);
            for ((r, o), w) in rs.iter().zip(os).zip(w) {
                *o = match w {
                    Ok(best) => self.traced.outcome(r, &best),
                    Err(MissingData) => unreachable!("the in-core tree has every node"),
                };
            }
        });
    }

    fn occluded_packet<S: Stats>(&self, rays: &[Ray], out: &mut [Visibility], stats: &mut S) {
        if S::ENABLED {
            return each_ray(rays, out, |ray| self.occluded(ray, stats));
        }
        for_packets(rays, out, |rs, os| {
            let w = self.walk_packet(rs, true);
            for (o, w) in os.iter_mut().zip(w) {
                *o = match w {
                    Ok(b) if b.found() => Visibility::Occluded,
                    _ => Visibility::Clear,
                };
            }
        });
    }
}

crate::catalog::in_core_entry! {
    /// The catalog's entry for [`KdTree`].
    KdTreeKind for KdTree,
    crate::catalog::Descriptor {
        name: "kdtree",
        summary: "Wald et al. 2005: the implicit min/max kd-tree, in core",
        params: &[crate::catalog::ParamDoc::new(
            "leaf",
            "1",
            "most cells per leaf per axis: 1 (a leaf is a cell) or 2 (2³ bricks)",
        )],
        variants: &[crate::catalog::Variant::params("bricks", "leaf=2")],
        ..crate::catalog::Descriptor::DEFAULT
    },
    |volume, s| {
        let leaf_cells = s.params.get("leaf", KdParams::default().leaf_cells)?;
        KdTree::build(volume.clone(), KdParams { leaf_cells })
    },
}
