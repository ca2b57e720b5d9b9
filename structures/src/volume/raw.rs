//! Raw volumes: headerless samples, x fastest, whose dims and type are given by the caller.
//!
//! Supported: `u8`, `u16` and `f32` samples in either byte order. The file must hold exactly
//! `dims[0] × dims[1] × dims[2] × size_of(voxel)` bytes (no header, no trailing bytes), else
//! [`VolumeError::SizeMismatch`]. Little-endian (and all `u8`) files are memory-mapped and viewed
//! in place without a copy; big-endian files are decoded into an owned volume. The spacing of
//! a raw volume is 1 on every axis (use [`Volume::set_spacing`](super::Volume::set_spacing)).

use std::path::Path;

use super::{
    check_dims_of, map_file, read_samples, AnyVolume, Volume, VolumeError, Voxel, VoxelType,
};

/// Read a raw file of `dims` samples of `voxel` (little-endian unless `big_endian`).
///
/// Errors: [`VolumeError::BadDims`] for zero, 1-voxel-thin or overflowing dims (checked before
/// the file is touched), [`VolumeError::Io`] when the file cannot be opened or mapped,
/// [`VolumeError::SizeMismatch`] when its size is not what the dims need, and
/// [`VolumeError::NonFinite`] for an `f32` file holding NaN or infinity.
pub fn read_raw(
    path: &Path,
    dims: [usize; 3],
    voxel: VoxelType,
    big_endian: bool,
) -> Result<AnyVolume, VolumeError> {
    match voxel {
        VoxelType::U8 => read_typed::<u8>(path, dims, big_endian).map(AnyVolume::U8),
        VoxelType::U16 => read_typed::<u16>(path, dims, big_endian).map(AnyVolume::U16),
        VoxelType::F32 => read_typed::<f32>(path, dims, big_endian).map(AnyVolume::F32),
    }
}

fn read_typed<T: Voxel>(
    path: &Path,
    dims: [usize; 3],
    big_endian: bool,
) -> Result<Volume<T>, VolumeError> {
    let n = check_dims_of(path, dims.map(|d| d as u64), T::TYPE)?;
    let expected = n as u64 * T::TYPE.size() as u64;
    let file = std::fs::File::open(path).map_err(|e| VolumeError::io(path, e))?;
    let actual = file.metadata().map_err(|e| VolumeError::io(path, e))?.len();
    VolumeError::check_size(path, None, dims, T::TYPE, expected, actual)?;
    if big_endian && T::TYPE.size() > 1 {
        let mut file = file;
        let data = read_samples::<T>(path, &mut file, n, false, true)?;
        Volume::from_vec_at(path, dims, [1.0; 3], data)
    } else {
        let map = map_file(path, &file)?;
        Volume::from_mmap(path, map, 0, dims, [1.0; 3])
    }
}
