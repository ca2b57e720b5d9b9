//! Everything a ray touches: volumes, rays, the one cell solver, the [`Accelerator`] trait with
//! its statistics, and the acceleration structures themselves.
//!
//! Nothing in this crate depends on `harness`, `experiments` or `paper-figures`.

pub mod accel;
pub mod bvh;
pub mod catalog;
pub mod cell;
pub mod dda;
#[cfg(feature = "every-cell")]
pub mod every_cell;
#[cfg(feature = "fault-injection")]
pub mod fault;
pub mod format;
pub mod grid;
pub mod in_core;
pub mod kdtree;
pub mod mesh;
pub mod octree;
pub mod ooc;
pub mod part;
pub mod progress;
pub mod ray;
pub mod reference;
mod stack;
pub mod treelet;
pub mod volume;
pub mod wald;

pub use accel::{
    Accelerator, BestHit, Hit, LevelsOfDetail, Lod, MemoryReport, NoStats, OutOfCore, Outcome,
    PerRay, PrepareReport, Query, QueryError, RayCounters, Residency, Stats, StructureError,
    Totals, Tracing, Visibility,
};
pub use bvh::{BrickBvh, BvhBuilder, BvhParams};
pub use grid::{Grid, GridOptions, GridParams};
pub use kdtree::{KdParams, KdTree};
pub use mesh::{MeshBuilder, MeshBvh, MeshParams};
pub use octree::Octree;
pub use ray::Ray;
pub use reference::Reference;
pub use treelet::{Layout, Treelet, TreeletOptions, TreeletParams};
pub use volume::{AnyVolume, Volume, VolumeError, Voxel, VoxelType};
pub use wald::{Wald, WaldOptions, WaldParams};
