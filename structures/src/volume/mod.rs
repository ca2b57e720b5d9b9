//! Volumes: a regular grid of scalar samples, x fastest in memory.
//!
//! Sample `(i, j, k)` sits at voxel-space position `(i, j, k)`; the field is defined on
//! `[0, nx-1] × [0, ny-1] × [0, nz-1]` by trilinear interpolation and cell `(i, j, k)` spans
//! `[i, i+1] × [j, j+1] × [k, k+1]`. World space is voxel space times `spacing`.
//!
//! A [`Volume`] either owns its samples or is a [`memmap2`] view of a file, so a multi-GiB
//! volume is never copied. [`AnyVolume`] is the run-time choice between the three voxel types.
//!
//! Readers and writers live in the sub-modules: [`raw`], [`nrrd`], [`nifti`], [`metaimage`]
//! and [`vtk`]; [`open`] picks one by the file name. Files may hold more sample types than the
//! structures (see [`FileType`]): readers convert on load, and the volume's [`VolumeMeta`] keeps
//! the file's type (its value offset, for iso-values in the file's units) and where the volume
//! sits in world space. Every reader validates what it returns: dimensions (at least 2 samples
//! per axis, no overflow, see [`check_dims`]), spacing (finite and positive) and, for `f32`,
//! that every sample is finite ([`VolumeError::NonFinite`] otherwise).
//!
//! The only `unsafe` code in this module is the `memmap2` mapping in `map_file`.

#![deny(unsafe_code)]

mod convert;
mod error;
pub mod metaimage;
pub mod nifti;
pub mod nrrd;
pub mod raw;
mod samples;
mod voxel;
pub mod vtk;

pub use self::convert::{FileType, VolumeMeta};
pub(crate) use self::error::check_dims_of;
pub use self::error::{check_dims, VolumeError};
pub(crate) use self::samples::{
    decode_samples, finish_gzip, gzip_goes_on, read_converted, read_samples, skip_bytes,
    stream_err, AnyData,
};
pub use self::voxel::{Voxel, VoxelType};
pub use crate::format::{remove_stale_temps, temp_name, write_atomically};

use std::fmt;
use std::path::Path;

use memmap2::Mmap;

/// Where a volume's samples live.
enum Storage<T> {
    Owned(Vec<T>),
    /// A memory map of a file; the samples are `len` values starting `offset` bytes in,
    /// little-endian and aligned for `T` (checked when the view is made).
    Mapped {
        map: Mmap,
        offset: usize,
        len: usize,
    },
}

/// A scalar volume of voxel type `T`.
pub struct Volume<T: Voxel> {
    dims: [usize; 3],
    spacing: [f32; 3],
    storage: Storage<T>,
    meta: VolumeMeta,
}

impl<T: Voxel> fmt::Debug for Volume<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Volume")
            .field("dims", &self.dims)
            .field("spacing", &self.spacing)
            .field("voxel", &T::TYPE)
            .field("mapped", &self.is_mapped())
            .finish()
    }
}

impl<T: Voxel> Clone for Volume<T> {
    /// Cloning copies the samples into an owned volume (a mapped volume is read once).
    fn clone(&self) -> Self {
        Volume {
            dims: self.dims,
            spacing: self.spacing,
            storage: Storage::Owned(self.data().to_vec()),
            meta: self.meta.clone(),
        }
    }
}

fn check_spacing(spacing: [f32; 3]) -> Result<(), VolumeError> {
    match crate::format::spacing_problem(spacing) {
        None => Ok(()),
        Some(_) => Err(VolumeError::BadSpacing { spacing }),
    }
}

fn check_finite<T: Voxel>(path: &Path, dims: [usize; 3], data: &[T]) -> Result<(), VolumeError> {
    if T::TYPE != VoxelType::F32 {
        return Ok(());
    }
    if let Some(index) = data.iter().position(|v| !v.to_f32().is_finite()) {
        let (i, j, k) = (
            index % dims[0],
            (index / dims[0]) % dims[1],
            index / (dims[0] * dims[1]),
        );
        return Err(VolumeError::NonFinite {
            path: path.to_path_buf(),
            index,
            i,
            j,
            k,
            value: data[index].to_f32(),
        });
    }
    Ok(())
}

impl<T: Voxel> Volume<T> {
    /// An owned volume from samples in x-fastest order.
    pub fn from_vec(
        dims: [usize; 3],
        spacing: [f32; 3],
        data: Vec<T>,
    ) -> Result<Self, VolumeError> {
        Self::from_vec_at(Path::new("<memory>"), dims, spacing, data)
    }

    /// [`Volume::from_vec`] for samples read from `path`, which errors name.
    pub(crate) fn from_vec_at(
        path: &Path,
        dims: [usize; 3],
        spacing: [f32; 3],
        data: Vec<T>,
    ) -> Result<Self, VolumeError> {
        let n = check_dims(dims.map(|d| d as u64), T::TYPE)?;
        check_spacing(spacing)?;
        if data.len() != n {
            return Err(VolumeError::BadDims {
                path: Some(path.to_path_buf()),
                dims: dims.map(|d| d as u64),
                why: format!("{} samples given, {} needed", data.len(), n),
            });
        }
        check_finite(path, dims, &data)?;
        Ok(Volume {
            dims,
            spacing,
            storage: Storage::Owned(data),
            meta: VolumeMeta::unplaced(FileType::of(T::TYPE), spacing),
        })
    }

    /// An owned volume with unit spacing whose sample `(i, j, k)` is `f(i, j, k)`.
    pub fn from_fn(
        dims: [usize; 3],
        mut f: impl FnMut(usize, usize, usize) -> T,
    ) -> Result<Self, VolumeError> {
        let n = check_dims(dims.map(|d| d as u64), T::TYPE)?;
        let mut data = Vec::with_capacity(n);
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    data.push(f(i, j, k));
                }
            }
        }
        Self::from_vec(dims, [1.0; 3], data)
    }

    /// A view of `map` holding little-endian samples from byte `offset`. When the bytes are not
    /// aligned for `T`, they are copied into an owned volume instead (the result is the same).
    pub(crate) fn from_mmap(
        path: &Path,
        map: Mmap,
        offset: usize,
        dims: [usize; 3],
        spacing: [f32; 3],
    ) -> Result<Self, VolumeError> {
        let n = check_dims(dims.map(|d| d as u64), T::TYPE)?;
        check_spacing(spacing)?;
        let expected = n as u64 * T::TYPE.size() as u64;
        let actual = (map.len() as u64).saturating_sub(offset as u64);
        VolumeError::check_size(path, None, dims, FileType::of(T::TYPE), expected, actual)?;
        let bytes = &map[offset..offset + expected as usize];
        let volume = match bytemuck::try_cast_slice::<u8, T>(bytes) {
            Ok(_) if cfg!(target_endian = "little") => Volume {
                dims,
                spacing,
                storage: Storage::Mapped {
                    map,
                    offset,
                    len: n,
                },
                meta: VolumeMeta::unplaced(FileType::of(T::TYPE), spacing),
            },
            _ => {
                let data = decode_samples::<T>(bytes, true);
                Volume {
                    dims,
                    spacing,
                    storage: Storage::Owned(data),
                    meta: VolumeMeta::unplaced(FileType::of(T::TYPE), spacing),
                }
            }
        };
        check_finite(path, dims, volume.data())?;
        Ok(volume)
    }

    /// Samples per axis.
    #[inline]
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Cells per axis (`dims - 1`).
    #[inline]
    pub fn cell_dims(&self) -> [usize; 3] {
        [self.dims[0] - 1, self.dims[1] - 1, self.dims[2] - 1]
    }

    /// World-space size of one voxel step per axis.
    #[inline]
    pub fn spacing(&self) -> [f32; 3] {
        self.spacing
    }

    /// Replace the spacing (must be finite and positive).
    pub fn set_spacing(&mut self, spacing: [f32; 3]) -> Result<(), VolumeError> {
        check_spacing(spacing)?;
        self.spacing = spacing;
        if !self.meta.placed {
            self.meta = VolumeMeta::unplaced(self.meta.file_type, spacing);
        }
        Ok(())
    }

    /// What the file said beyond the samples: its sample type, origin and orientation.
    pub fn meta(&self) -> &VolumeMeta {
        &self.meta
    }

    /// Replace the metadata (readers: the file's type and placement).
    pub fn set_meta(&mut self, meta: VolumeMeta) {
        self.meta = meta;
    }

    /// Whether the samples are a view of a file rather than owned memory.
    pub fn is_mapped(&self) -> bool {
        matches!(self.storage, Storage::Mapped { .. })
    }

    /// All samples, x fastest.
    #[inline]
    pub fn data(&self) -> &[T] {
        match &self.storage {
            Storage::Owned(v) => v,
            Storage::Mapped { map, offset, len } => {
                let bytes = &map[*offset..*offset + *len * T::TYPE.size()];
                // Alignment and length were checked when the view was made.
                bytemuck::cast_slice(bytes)
            }
        }
    }

    /// Bytes of sample data.
    pub fn byte_len(&self) -> u64 {
        self.data().len() as u64 * T::TYPE.size() as u64
    }

    /// Linear index of sample `(i, j, k)`.
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.dims[0] * (j + self.dims[1] * k)
    }

    /// Sample `(i, j, k)`.
    #[inline]
    pub fn get(&self, i: usize, j: usize, k: usize) -> T {
        self.data()[self.index(i, j, k)]
    }

    /// The eight corner values of cell `(i, j, k)` as f32, in the order of
    /// [`crate::cell::CellCorners`]: bit 0 is +x, bit 1 is +y, bit 2 is +z.
    #[inline(always)]
    pub fn cell_corners(&self, cell: [u32; 3]) -> [f32; 8] {
        let d = self.data();
        let (i, j, k) = (cell[0] as usize, cell[1] as usize, cell[2] as usize);
        let sx = 1;
        let sy = self.dims[0];
        let sz = self.dims[0] * self.dims[1];
        let b = i + sy * j + sz * k;
        [
            d[b].to_f32(),
            d[b + sx].to_f32(),
            d[b + sy].to_f32(),
            d[b + sx + sy].to_f32(),
            d[b + sz].to_f32(),
            d[b + sx + sz].to_f32(),
            d[b + sy + sz].to_f32(),
            d[b + sx + sy + sz].to_f32(),
        ]
    }

    /// Smallest and largest sample of the box of samples `lo..=hi` (`[T::MAX, T::MIN]` for an
    /// empty box).
    pub(crate) fn box_range(&self, lo: [u64; 3], hi: [u64; 3]) -> [T; 2] {
        let (data, [nx, ny, _]) = (self.data(), self.dims());
        let (mut mn, mut mx) = (T::MAX, T::MIN);
        for k in lo[2]..=hi[2] {
            for j in lo[1]..=hi[1] {
                let row = (k as usize * ny + j as usize) * nx;
                for &v in &data[row + lo[0] as usize..=row + hi[0] as usize] {
                    mn = mn.min_v(v);
                    mx = mx.max_v(v);
                }
            }
        }
        [mn, mx]
    }

    /// Smallest and largest sample.
    pub fn value_range(&self) -> (T, T) {
        let d = self.data();
        let mut lo = d[0];
        let mut hi = d[0];
        for &v in d {
            lo = lo.min_v(v);
            hi = hi.max_v(v);
        }
        (lo, hi)
    }
}

/// Memory-map `file` (opened from `path`) read-only.
pub(crate) fn map_file(path: &Path, file: &std::fs::File) -> Result<Mmap, VolumeError> {
    // SAFETY: the file was opened read-only and the map is never written through. Memory-mapping
    // is only unsound if another process modifies or truncates the file while the map lives;
    // as in every mmap-based reader, that is documented as undefined for the volume's view
    // (samples may change underneath, or a truncation may raise SIGBUS) and is the caller's
    // responsibility to avoid.
    #[allow(unsafe_code)]
    let map = unsafe { Mmap::map(file) };
    map.map_err(|e| VolumeError::io(path, e))
}

/// The `.raw` data file beside a detached header at `path`, and its name (as the header names
/// it).
pub(crate) fn raw_beside(path: &Path) -> (std::path::PathBuf, String) {
    let raw = path.with_extension("raw");
    let name = raw
        .file_name()
        .unwrap_or_default()
        .to_string_lossy()
        .into_owned();
    (raw, name)
}

/// A volume of any voxel type, as read from a file.
#[derive(Debug, Clone)]
pub enum AnyVolume {
    U8(Volume<u8>),
    U16(Volume<u16>),
    F32(Volume<f32>),
}

/// Run an expression on the typed volume inside an [`AnyVolume`]: `with_volume!(any, v => expr)`.
#[macro_export]
macro_rules! with_volume {
    ($any:expr, $v:ident => $body:expr) => {
        match $any {
            $crate::volume::AnyVolume::U8($v) => $body,
            $crate::volume::AnyVolume::U16($v) => $body,
            $crate::volume::AnyVolume::F32($v) => $body,
        }
    };
}

impl AnyVolume {
    pub fn voxel_type(&self) -> VoxelType {
        match self {
            AnyVolume::U8(_) => VoxelType::U8,
            AnyVolume::U16(_) => VoxelType::U16,
            AnyVolume::F32(_) => VoxelType::F32,
        }
    }
    pub fn dims(&self) -> [usize; 3] {
        with_volume!(self, v => v.dims())
    }
    pub fn spacing(&self) -> [f32; 3] {
        with_volume!(self, v => v.spacing())
    }
    pub fn is_mapped(&self) -> bool {
        with_volume!(self, v => v.is_mapped())
    }
    /// What the file said beyond the samples (see [`VolumeMeta`]).
    pub fn meta(&self) -> &VolumeMeta {
        with_volume!(self, v => v.meta())
    }
    /// Replace the metadata.
    pub fn set_meta(&mut self, meta: VolumeMeta) {
        with_volume!(self, v => v.set_meta(meta))
    }
    /// Smallest and largest sample as f32.
    pub fn value_range_f32(&self) -> (f32, f32) {
        with_volume!(self, v => {
            let (lo, hi) = v.value_range();
            (lo.to_f32(), hi.to_f32())
        })
    }
}

impl<T: Voxel> From<Volume<T>> for AnyVolume {
    fn from(v: Volume<T>) -> Self {
        T::into_any(v)
    }
}

/// Open a volume file, choosing the reader by its name: `.nrrd`/`.nhdr` (NRRD), `.nii`/`.nii.gz`
/// (NIfTI-1), `.mha`/`.mhd` (MetaImage), `.vtk` (legacy VTK) and `.vti` (VTK XML ImageData). Raw files need their dims and type: use
/// [`raw::read_raw_layout`].
pub fn open(path: &Path) -> Result<AnyVolume, VolumeError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    if name.ends_with(".nrrd") || name.ends_with(".nhdr") {
        nrrd::read_nrrd(path)
    } else if name.ends_with(".nii") || name.ends_with(".nii.gz") {
        nifti::read_nifti(path)
    } else if name.ends_with(".mha") || name.ends_with(".mhd") {
        metaimage::read_metaimage(path)
    } else if name.ends_with(".vtk") {
        vtk::read_vtk(path)
    } else if name.ends_with(".vti") {
        vtk::read_vti(path)
    } else {
        Err(VolumeError::UnknownFormat {
            path: path.to_path_buf(),
        })
    }
}
