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
mod voxel;
pub mod vtk;

pub use self::convert::{FileType, VolumeMeta};
pub(crate) use self::error::check_dims_of;
pub use self::error::{check_dims, VolumeError};
pub use self::voxel::{Voxel, VoxelType};
pub use crate::format::{remove_stale_temps, temp_name, write_atomically};

use std::fmt;
use std::io::Read;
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
    #[inline]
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

/// Decode `bytes` as samples of `T` in the given byte order.
pub(crate) fn decode_samples<T: Voxel>(bytes: &[u8], le: bool) -> Vec<T> {
    bytes
        .chunks_exact(T::TYPE.size())
        .map(|c| T::from_bytes(c, le))
        .collect()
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

/// Read exactly `n` samples of `T` from `reader` (little-endian when `le`), decoding chunk by
/// chunk so no second copy of the bytes is held. With `length_known` (the stream was checked to
/// hold the bytes, e.g. a raw file of the right size) the samples are allocated at once;
/// otherwise (a compressed stream) memory grows with what was actually decoded, so a header
/// claiming a huge volume over a short stream fails with [`VolumeError::Truncated`] rather than
/// allocating it all up front. A stream that ends early or fails to decompress
/// (`UnexpectedEof`, `InvalidData`, `InvalidInput`) is reported as `Truncated`; other I/O
/// errors as [`VolumeError::Io`].
pub(crate) fn read_samples<T: Voxel>(
    path: &Path,
    reader: &mut impl Read,
    n: usize,
    le: bool,
    length_known: bool,
) -> Result<Vec<T>, VolumeError> {
    read_decoded(path, reader, n, T::TYPE.size(), length_known, |c| {
        T::from_bytes(c, le)
    })
}

/// [`read_samples`]' loop over samples of `size` bytes, each decoded by `decode`.
fn read_decoded<O>(
    path: &Path,
    reader: &mut impl Read,
    n: usize,
    size: usize,
    length_known: bool,
    decode: impl Fn(&[u8]) -> O,
) -> Result<Vec<O>, VolumeError> {
    const CHUNK: usize = 1 << 20;
    let total = n as u64 * size as u64;
    let oom = || {
        VolumeError::io(
            path,
            std::io::Error::new(
                std::io::ErrorKind::OutOfMemory,
                format!("cannot allocate memory for {total} bytes of samples"),
            ),
        )
    };
    let mut out: Vec<O> = Vec::new();
    if length_known {
        out.try_reserve_exact(n).map_err(|_| oom())?;
    }
    let mut buf = vec![0u8; n.min(CHUNK) * size];
    let mut got: u64 = 0;
    while out.len() < n {
        let want = (n - out.len()).min(CHUNK);
        let chunk = &mut buf[..want * size];
        let mut filled = 0;
        while filled < chunk.len() {
            match reader.read(&mut chunk[filled..]) {
                Ok(0) => {
                    return Err(VolumeError::Truncated {
                        path: path.to_path_buf(),
                        why: format!("got {} of {total} bytes", got + filled as u64),
                    })
                }
                Ok(k) => filled += k,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => {
                    let at = got + filled as u64;
                    return Err(stream_err(path, e, &format!("after {at} of {total} bytes")));
                }
            }
        }
        got += filled as u64;
        out.try_reserve(want).map_err(|_| oom())?;
        out.extend(chunk.chunks_exact(size).map(&decode));
    }
    out.shrink_to_fit();
    Ok(out)
}

/// Read exactly `n` samples of file type `t` from `reader` and convert them to their stored
/// type ([`FileType::stored`]), as [`read_samples`] does for the native types (the same
/// errors; memory grows with what was decoded unless `length_known`).
pub(crate) fn read_converted(
    path: &Path,
    reader: &mut impl Read,
    n: usize,
    t: FileType,
    le: bool,
    length_known: bool,
) -> Result<AnyData, VolumeError> {
    Ok(match t {
        FileType::U8 => AnyData::U8(read_samples(path, reader, n, le, length_known)?),
        FileType::U16 => AnyData::U16(read_samples(path, reader, n, le, length_known)?),
        FileType::F32 => AnyData::F32(read_samples(path, reader, n, le, length_known)?),
        FileType::I8 => {
            let mut d: Vec<u8> = read_samples(path, reader, n, le, length_known)?;
            // Two's complement plus 128 is the sign bit flipped.
            d.iter_mut().for_each(|v| *v ^= 0x80);
            AnyData::U8(d)
        }
        FileType::I16 => {
            let mut d: Vec<u16> = read_samples(path, reader, n, le, length_known)?;
            // Two's complement plus 32768 is the sign bit flipped.
            d.iter_mut().for_each(|v| *v ^= 0x8000);
            AnyData::U16(d)
        }
        FileType::U32 | FileType::I32 | FileType::F64 => {
            AnyData::F32(read_wide(path, reader, n, t, le, length_known)?)
        }
    })
}

/// Samples converted to their stored type, before they become a volume.
pub(crate) enum AnyData {
    U8(Vec<u8>),
    U16(Vec<u16>),
    F32(Vec<f32>),
}

impl AnyData {
    /// The volume of these samples, carrying `meta` (its spacing is the volume's).
    pub(crate) fn into_volume(
        self,
        path: &Path,
        dims: [usize; 3],
        spacing: [f32; 3],
        meta: VolumeMeta,
    ) -> Result<AnyVolume, VolumeError> {
        let mut v: AnyVolume = match self {
            AnyData::U8(d) => Volume::from_vec_at(path, dims, spacing, d)?.into(),
            AnyData::U16(d) => Volume::from_vec_at(path, dims, spacing, d)?.into(),
            AnyData::F32(d) => Volume::from_vec_at(path, dims, spacing, d)?.into(),
        };
        v.set_meta(meta);
        Ok(v)
    }
}

/// `u32`, `i32` or `f64` samples read chunk by chunk and rounded to f32.
fn read_wide(
    path: &Path,
    reader: &mut impl Read,
    n: usize,
    t: FileType,
    le: bool,
    length_known: bool,
) -> Result<Vec<f32>, VolumeError> {
    read_decoded(path, reader, n, t.size(), length_known, |c| {
        convert::decode_one(t, c, le) as f32
    })
}

/// Map an I/O error met while reading voxel data: a stream that ends early or does not
/// decompress (`UnexpectedEof`, `InvalidData`, `InvalidInput`, as `flate2` reports a damaged
/// stream or a CRC mismatch) is [`VolumeError::Truncated`]; anything else is
/// [`VolumeError::Io`]. `what` says where the reader was.
pub(crate) fn stream_err(path: &Path, e: std::io::Error, what: &str) -> VolumeError {
    match e.kind() {
        std::io::ErrorKind::UnexpectedEof
        | std::io::ErrorKind::InvalidData
        | std::io::ErrorKind::InvalidInput => VolumeError::Truncated {
            path: path.to_path_buf(),
            why: format!("{what}: {e}"),
        },
        _ => VolumeError::io(path, e),
    }
}

/// Skip `n` bytes of a (decompressing) stream; fewer available is [`VolumeError::Truncated`].
pub(crate) fn skip_bytes(
    path: &Path,
    reader: &mut impl Read,
    n: u64,
    what: &str,
) -> Result<(), VolumeError> {
    let skipped = std::io::copy(&mut reader.take(n), &mut std::io::sink())
        .map_err(|e| stream_err(path, e, what))?;
    if skipped < n {
        return Err(VolumeError::Truncated {
            path: path.to_path_buf(),
            why: format!("{what}: the stream ends after {skipped} of {n} bytes"),
        });
    }
    Ok(())
}

/// Read a gzip stream to its end, so that `flate2` checks its CRC and length: a damaged stream
/// is [`VolumeError::Truncated`]. Returns how many bytes followed what was already read.
pub(crate) fn finish_gzip(path: &Path, reader: &mut impl Read) -> Result<u64, VolumeError> {
    std::io::copy(reader, &mut std::io::sink())
        .map_err(|e| stream_err(path, e, "at the end of the gzip stream"))
}

/// Whether a gzip stream has more bytes after what was read, reading at most one of them: at
/// its end `flate2` has checked the CRC and length (a damaged stream is
/// [`VolumeError::Truncated`]); a stream that goes on is refused by the caller without being
/// inflated to its end (it may inflate to far more than the header said).
pub(crate) fn gzip_goes_on(path: &Path, reader: &mut impl Read) -> Result<bool, VolumeError> {
    let mut one = [0u8; 1];
    loop {
        match reader.read(&mut one) {
            Ok(n) => return Ok(n > 0),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(stream_err(path, e, "at the end of the gzip stream")),
        }
    }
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

impl From<Volume<u8>> for AnyVolume {
    fn from(v: Volume<u8>) -> Self {
        AnyVolume::U8(v)
    }
}
impl From<Volume<u16>> for AnyVolume {
    fn from(v: Volume<u16>) -> Self {
        AnyVolume::U16(v)
    }
}
impl From<Volume<f32>> for AnyVolume {
    fn from(v: Volume<f32>) -> Self {
        AnyVolume::F32(v)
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
