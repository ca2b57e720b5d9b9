//! The one interface every acceleration structure implements, the query it answers, the hit it
//! returns and the counters it keeps.
//!
//! # The contract
//!
//! * **Space.** Rays are in voxel space (see [`crate::volume`]). The surface is where the
//!   trilinear field equals an iso-value; the faces of the volume's box are not a surface.
//! * **Directions.** A ray is what [`Ray::new`] makes of its arguments: a direction component
//!   whose magnitude is below `f32::MIN_POSITIVE` (`-0.0`, or a subnormal of either sign) is
//!   `+0.0`, so the ray does not move along that axis and lies in the planes of its origin's
//!   coordinate there. Every other component is normal and its `1 / d` finite, however tiny, so
//!   plane crossings are never NaN (they may be `±inf` far out, the same for every structure).
//!   The rest of the contract is about the ray so made.
//! * **t-range.** A ray covers the closed range `[t_min, t_max]`. A crossing exactly at `t_min`
//!   counts; a ray that starts inside the volume reports the first crossing in either direction
//!   (from below to above the iso-value or from above to below).
//! * **Cells passed through.** A ray passes through a cell when [`Ray::clip_box`] of the cell's
//!   box gives `t0 < t1`: a ray through an edge or corner passes through the cells on either
//!   side, not through those it touches in a single point; a ray lying in a cell face passes
//!   through both cells sharing that face.
//! * **The first hit (tie rule).** Over all cells the ray passes through and all iso-values of
//!   the query, the hit is the smallest `(t, k, j, i, iso index)` in lexicographic order, where
//!   `t` is what [`crate::cell`]'s solver returns for that cell and iso-value. So where several
//!   cells share the first crossing (a ray through an edge or corner, or a surface lying in a
//!   face), the cell with the smallest `(k, j, i)` wins. Every structure at full residency returns
//!   this same hit, bit for bit; [`Hit::precedes`] is the comparison.
//! * **Node visit.** One examination of one node of a structure's hierarchy (a kd-tree node, a
//!   macrocell, an octree node, a BVH node), counted whether or not it is culled. For
//!   `reference`, every DDA step into a cell is a node visit and a leaf.
//! * **Cell test.** A cell whose corner values span an iso-value, handed to the solver.
//! * **Outcomes.** [`Outcome::Missing`] is for non-blocking out-of-core structures: the data the
//!   ray needs next is not loaded yet (the renderer paints the pixel red). With everything
//!   loaded, no ray is missing.
//! * `intersect` is infallible; I/O errors surface when a structure is built, opened or prepared.

mod query;
mod stats;

pub use query::{BestHit, Hit, Outcome, Query, QueryError, Visibility, MAX_ISOS};
pub use stats::{NoStats, PerRay, RayCounters, Stats, Totals};

use crate::ray::Ray;

/// Memory a structure holds.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct MemoryReport {
    /// Bytes of the acceleration structure itself (nodes, tables), in core.
    pub structure_bytes: u64,
    /// Bytes of voxel data the structure holds or maps (for a mapped file: its size).
    pub voxel_bytes: u64,
    /// Bytes of the structure's file on disk, if it has one.
    pub disk_bytes: Option<u64>,
}

/// How much of what the current query needs is in core.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Residency {
    /// Nothing the query needs is missing any more: every ray gets its final answer.
    pub complete: bool,
    /// Bytes loaded so far.
    pub loaded_bytes: u64,
    /// Bytes the query needs, where the structure knows it in advance.
    pub needed_bytes: Option<u64>,
    /// LOD levels usable now, and in all (1 and 1 for structures without LOD).
    pub lod_loaded: u8,
    pub lod_levels: u8,
}

impl Residency {
    /// The residency of an in-core structure without LOD.
    pub fn in_core(bytes: u64) -> Residency {
        Residency {
            complete: true,
            loaded_bytes: bytes,
            needed_bytes: Some(bytes),
            lod_loaded: 1,
            lod_levels: 1,
        }
    }

    /// The residency of an out-of-core structure without LOD that does not know in advance
    /// what a query needs: `loaded_bytes` so far, `complete` when nothing is outstanding.
    pub fn paged(complete: bool, loaded_bytes: u64) -> Residency {
        Residency {
            complete,
            loaded_bytes,
            needed_bytes: None,
            lod_loaded: 1,
            lod_levels: 1,
        }
    }
}

/// What [`Accelerator::prepare`] did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PrepareReport {
    /// Wall time of the preparation (e.g. a BVH rebuild), seconds.
    pub seconds: f64,
    /// Named figures of what the preparation did, for reports (`mesh`: triangles, extraction
    /// and BVH build seconds, bytes); empty for most structures.
    pub details: Vec<(&'static str, f64)>,
}

/// An error a structure reports when it is built, opened or prepared.
#[derive(Debug, thiserror::Error)]
pub enum StructureError {
    #[error(transparent)]
    Volume(#[from] crate::volume::VolumeError),
    #[error("{path}: {source}")]
    Io {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {why}")]
    Format {
        path: std::path::PathBuf,
        why: String,
    },
    #[error("{0}")]
    Invalid(String),
}

/// Level of detail of a traversal (structures with [`LevelsOfDetail`]).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum Lod {
    /// Full resolution: hits identical to `reference`.
    #[default]
    Full,
    /// Stop `L` levels above the finest (`L ≥ 1`; clamped to the coarsest level): the octree's
    /// nodes of `2^L` voxels per axis, treelet's `L`-th coarser level of detail.
    Level(u8),
    /// Stop at a node once its size is below `angle · distance` (radians per pixel).
    Footprint { angle: f32 },
}

/// An iso-surface acceleration structure: what every structure shares.
///
/// A structure answers for the query it was last [`prepare`](Accelerator::prepare)d for; a
/// freshly built one is prepared for nothing and must be prepared before tracing. What only
/// some structures have is reached through [`Accelerator::out_of_core`] (loading after open)
/// and [`Accelerator::levels_of_detail`]; callers ask through [`Tracing`], which answers for
/// in-core structures too.
pub trait Accelerator: Send + Sync {
    /// The structure's name as used on the command line (`reference`, `kdtree`, …).
    fn name(&self) -> &'static str;

    /// Samples per axis of the volume (of the finest level).
    fn dims(&self) -> [usize; 3];

    /// World units per voxel along each axis (world space is voxel space × spacing).
    fn spacing(&self) -> [f32; 3];

    /// The voxel-space box the field is defined on: `[0, dims - 1]`.
    fn bounds(&self) -> ([f32; 3], [f32; 3]) {
        let d = self.dims();
        (
            [0.0; 3],
            [(d[0] - 1) as f32, (d[1] - 1) as f32, (d[2] - 1) as f32],
        )
    }

    /// Bytes held in core and on disk.
    fn memory(&self) -> MemoryReport;

    /// Get ready for `query`: start loading what it needs (out-of-core structures) or rebuild
    /// (structures without value ranges). Returns once rays may be traced, not once loading is
    /// complete; see [`Tracing::residency`].
    fn prepare(&mut self, query: &Query) -> Result<PrepareReport, StructureError>;

    /// The query the structure was last prepared for.
    fn query(&self) -> &Query;

    /// The first hit along `ray` (see the module docs for the tie rule).
    fn intersect<S: Stats>(&self, ray: &Ray, stats: &mut S) -> Outcome;

    /// Whether anything lies on `ray` within its range (shadow rays). The default traces the
    /// ray fully; structures may stop at the first crossing found in any order.
    fn occluded<S: Stats>(&self, ray: &Ray, stats: &mut S) -> Visibility {
        match self.intersect(ray, stats) {
            Outcome::Hit(_) => Visibility::Occluded,
            Outcome::Miss => Visibility::Clear,
            Outcome::Missing => Visibility::Missing,
        }
    }

    /// The first hits of a packet of rays, `out[i]` for `rays[i]` (`out` at least as long as
    /// `rays`). Each outcome must equal [`Accelerator::intersect`]'s for the same ray, bit for
    /// bit; the default traces the rays one by one.
    ///
    /// Packets are for coherent rays (neighbouring camera pixels, their shadow rays): a
    /// structure with a packet traversal reads each node once for all the rays that need it.
    /// With counting [`Stats`] structures may trace the rays one by one, since counters are
    /// per ray.
    fn intersect_packet<S: Stats>(&self, rays: &[Ray], out: &mut [Outcome], stats: &mut S) {
        each_ray(rays, out, |ray| self.intersect(ray, stats));
    }

    /// [`Accelerator::occluded`] of a packet of rays, `out[i]` for `rays[i]`, each equal to
    /// `occluded`'s for the same ray; the default traces the rays one by one.
    fn occluded_packet<S: Stats>(&self, rays: &[Ray], out: &mut [Visibility], stats: &mut S) {
        each_ray(rays, out, |ray| self.occluded(ray, stats));
    }

    /// The out-of-core part: loading after the structure is opened. `None` (the default) for
    /// structures that hold everything they need once built.
    fn out_of_core(&self) -> Option<&dyn OutOfCore> {
        None
    }

    /// The levels-of-detail part; `None` (the default) for structures without.
    fn levels_of_detail(&self) -> Option<&dyn LevelsOfDetail> {
        None
    }
}

/// `out[i] = trace(&rays[i])` for every ray (`out` at least as long as `rays`): the default
/// packet entry points ([`Accelerator::intersect`] or [`Accelerator::occluded`] of each ray in
/// turn), and what packet traversals fall back to.
#[inline]
pub fn each_ray<O>(rays: &[Ray], out: &mut [O], mut trace: impl FnMut(&Ray) -> O) {
    assert!(out.len() >= rays.len(), "one output per ray");
    for (ray, o) in rays.iter().zip(out.iter_mut()) {
        *o = trace(ray);
    }
}

/// What an out-of-core structure adds: data arrives after `prepare`, so rays may be
/// [`Outcome::Missing`] until it has.
pub trait OutOfCore: Send + Sync {
    /// How much of what the current query needs is loaded.
    fn residency(&self) -> Residency;

    /// Called by the renderer before each frame (pages age for LRU eviction here, levels of
    /// detail become visible).
    fn frame_start(&self);

    /// The trace of every read the structure made.
    fn io_trace(&self) -> &crate::ooc::IoTrace;

    /// Why loading stopped, if it did: a read that failed, a page failing its checksum (rays
    /// that need it stay missing), a budget too small.
    fn load_error(&self) -> Option<String>;

    /// Bytes of the structure's paged data resident in memory now, measured (the resident set
    /// of its page mappings, `crate::ooc::PagedFile::resident_bytes`): what `--memory`
    /// bounds, as opposed to the pages the structure counts in [`Residency::loaded_bytes`].
    /// `None` where it cannot be measured. Reads `/proc/self/smaps`: not for every frame.
    fn mapping_resident_bytes(&self) -> Option<u64> {
        None
    }

    /// Block until [`Residency::complete`] (or until `timeout` passes; returns whether
    /// complete).
    fn wait_complete(&self, timeout: std::time::Duration) -> bool;
}

/// What a structure with levels of detail adds (treelet, octree).
pub trait LevelsOfDetail: Send + Sync {
    /// Levels of detail in all, the finest included.
    fn levels(&self) -> u32;

    /// The level of detail later traversals use.
    fn lod(&self) -> Lod;

    /// Trace at `lod` from the next ray on; an error for a rule the structure does not have.
    fn set_lod(&self, lod: Lod) -> Result<(), StructureError>;
}

/// What callers ask of any structure about loading and levels of detail; in-core structures
/// answer "complete, one level". Implemented for every [`Accelerator`].
pub trait Tracing: Accelerator {
    /// How much of what the current query needs is in core.
    fn residency(&self) -> Residency {
        match self.out_of_core() {
            Some(o) => o.residency(),
            None => {
                let m = self.memory();
                let levels = self
                    .levels_of_detail()
                    .map_or(1, |l| l.levels().min(255) as u8);
                Residency {
                    lod_loaded: levels,
                    lod_levels: levels,
                    ..Residency::in_core(m.structure_bytes + m.voxel_bytes)
                }
            }
        }
    }

    /// See [`OutOfCore::frame_start`]; nothing for in-core structures.
    fn frame_start(&self) {
        if let Some(o) = self.out_of_core() {
            o.frame_start();
        }
    }

    /// See [`OutOfCore::io_trace`]; `None` for in-core structures.
    fn io_trace(&self) -> Option<&crate::ooc::IoTrace> {
        self.out_of_core().map(|o| o.io_trace())
    }

    /// See [`OutOfCore::load_error`]; `None` for in-core structures.
    fn load_error(&self) -> Option<String> {
        self.out_of_core().and_then(|o| o.load_error())
    }

    /// See [`OutOfCore::mapping_resident_bytes`]; `None` for in-core structures.
    fn mapping_resident_bytes(&self) -> Option<u64> {
        self.out_of_core().and_then(|o| o.mapping_resident_bytes())
    }

    /// See [`OutOfCore::wait_complete`]; in-core structures are always complete.
    fn wait_complete(&self, timeout: std::time::Duration) -> bool {
        self.out_of_core().is_none_or(|o| o.wait_complete(timeout))
    }

    /// Trace only the `levels` coarsest levels of detail from the next ray on (`None`: all of
    /// them). Returns whether the structure has levels of detail; the call does nothing when
    /// it has none.
    fn limit_levels(&self, levels: Option<u32>) -> bool {
        let Some(l) = self.levels_of_detail() else {
            return false;
        };
        let lod = match levels {
            None => Lod::Full,
            Some(cap) => match l.levels().saturating_sub(cap.max(1)) {
                0 => Lod::Full,
                above => Lod::Level(above.min(255) as u8),
            },
        };
        l.set_lod(lod).is_ok()
    }
}

impl<A: Accelerator + ?Sized> Tracing for A {}

/// The [`Accelerator`] methods that say what a structure is and what it is over: its `name`,
/// and the `dims` and `spacing` of its volume, as expressions of `$self` (the caller's `self`).
/// Used inside each structure's `impl Accelerator`.
macro_rules! identity_methods {
    ($self:ident, $name:literal, dims: $dims:expr, spacing: $spacing:expr $(,)?) => {
        fn name(&$self) -> &'static str {
            $name
        }

        fn dims(&$self) -> [usize; 3] {
            $dims
        }

        fn spacing(&$self) -> [f32; 3] {
            $spacing
        }
    };
}
pub(crate) use identity_methods;
