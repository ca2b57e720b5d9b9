//! Everything a ray touches: volumes, rays, the one cell solver, the [`Accelerator`] trait with
//! its statistics, and the acceleration structures themselves.
//!
//! Nothing in this crate depends on `harness`, `experiments` or `paper-figures`.

pub mod volume;

pub use volume::{AnyVolume, Volume, VolumeError, Voxel, VoxelType};
