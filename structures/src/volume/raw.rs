//! Raw volumes: headerless samples, x fastest, whose dims and type are given by the caller.
//!
//! Supported: every [`FileType`] (`u8`, `i8`, `u16`, `i16`, `u32`, `i32`, `f32`, `f64`) in
//! either byte order, converted on load as the [`FileType`] docs say. After `header_skip`
//! bytes (a header of another program, skipped unread) the file must hold exactly
//! `dims[0] × dims[1] × dims[2] × size_of(voxel)` bytes (no trailing bytes), else
//! [`VolumeError::SizeMismatch`]. Little-endian (and all `u8`) native-type files whose data is
//! aligned are memory-mapped and viewed in place without a copy; others are decoded into an
//! owned volume. The spacing is the caller's (1 on every axis by default); a raw file has no
//! origin or orientation.

use std::io::{Seek, SeekFrom};
use std::path::Path;

use super::{
    check_dims_of, map_file, read_converted, AnyVolume, FileType, Volume, VolumeError, VolumeMeta,
    Voxel, VoxelType,
};

/// How a raw file is laid out: what its name cannot say.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RawLayout {
    pub dims: [usize; 3],
    pub voxel: FileType,
    pub big_endian: bool,
    /// Bytes before the samples.
    pub header_skip: u64,
    pub spacing: [f32; 3],
}

impl RawLayout {
    /// `dims` samples of `voxel`, little-endian, no header, unit spacing.
    pub fn new(dims: [usize; 3], voxel: FileType) -> RawLayout {
        RawLayout {
            dims,
            voxel,
            big_endian: false,
            header_skip: 0,
            spacing: [1.0; 3],
        }
    }
}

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
    let mut layout = RawLayout::new(dims, FileType::of(voxel));
    layout.big_endian = big_endian;
    read_raw_layout(path, &layout)
}

/// Read a raw file laid out as `layout` says (see the [module docs](self)).
pub fn read_raw_layout(path: &Path, layout: &RawLayout) -> Result<AnyVolume, VolumeError> {
    if crate::format::spacing_problem(layout.spacing).is_some() {
        return Err(VolumeError::BadSpacing {
            spacing: layout.spacing,
        });
    }
    let t = layout.voxel;
    let mut v = match t {
        _ if !t.is_native() => read_typed::<f32>(path, layout, true)?,
        FileType::U8 => read_typed::<u8>(path, layout, false)?,
        FileType::U16 => read_typed::<u16>(path, layout, false)?,
        _ => read_typed::<f32>(path, layout, false)?,
    };
    v.set_meta(VolumeMeta::unplaced(t, layout.spacing));
    Ok(v)
}

/// The samples of the file at `path` as `T` (a native file type), or with `convert` those of
/// the layout's file type converted to its stored type (`T` is then unused).
fn read_typed<T: Voxel>(
    path: &Path,
    layout: &RawLayout,
    convert: bool,
) -> Result<AnyVolume, VolumeError> {
    let RawLayout { dims, spacing, .. } = *layout;
    let t = layout.voxel;
    let n = check_dims_of(path, dims.map(|d| d as u64), t.stored())?;
    let expected = n as u64 * t.size() as u64;
    let file = std::fs::File::open(path).map_err(|e| VolumeError::io(path, e))?;
    let len = file.metadata().map_err(|e| VolumeError::io(path, e))?.len();
    if layout.header_skip > len {
        return Err(VolumeError::Format {
            path: path.to_path_buf(),
            why: format!(
                "--header-skip {} passes the end of the file ({len} bytes)",
                layout.header_skip
            ),
        });
    }
    let actual = len - layout.header_skip;
    VolumeError::check_size(path, None, dims, t, expected, actual)?;
    let le = !layout.big_endian;
    if !convert && (le || t.size() == 1) && usize::try_from(layout.header_skip).is_ok() {
        let map = map_file(path, &file)?;
        return Volume::<T>::from_mmap(path, map, layout.header_skip as usize, dims, spacing)
            .map(Into::into);
    }
    let mut file = std::io::BufReader::new(file);
    file.seek(SeekFrom::Start(layout.header_skip))
        .map_err(|e| VolumeError::io(path, e))?;
    let meta = VolumeMeta::unplaced(t, spacing);
    read_converted(path, &mut file, n, t, le, true)?.into_volume(path, dims, spacing, meta)
}
