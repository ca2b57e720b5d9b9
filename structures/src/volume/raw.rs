//! Raw volumes: headerless samples, x fastest, whose dims and type are given by the caller.

use std::path::Path;

use super::{AnyVolume, VolumeError, VoxelType};

/// Read a raw file of `dims` samples of `voxel` (little-endian unless `big_endian`).
pub fn read_raw(
    path: &Path,
    dims: [usize; 3],
    voxel: VoxelType,
    big_endian: bool,
) -> Result<AnyVolume, VolumeError> {
    let _ = (path, dims, voxel, big_endian);
    todo!("raw reader")
}
