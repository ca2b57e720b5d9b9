//! Volumes: a regular grid of scalar samples, x fastest in memory.
//!
//! Sample `(i, j, k)` sits at voxel-space position `(i, j, k)`; the field is defined on
//! `[0, nx-1] × [0, ny-1] × [0, nz-1]` by trilinear interpolation and cell `(i, j, k)` spans
//! `[i, i+1] × [j, j+1] × [k, k+1]`. World space is voxel space times `spacing`.
//!
//! A [`Volume`] either owns its samples or is a [`memmap2`] view of a file, so a multi-GiB
//! volume is never copied. [`AnyVolume`] is the run-time choice between the three voxel types.
//!
//! Readers and writers live in the sub-modules: [`raw`], [`nrrd`] and [`nifti`]; [`open`] picks
//! one by the file name. Every reader validates what it returns: dimensions (at least 2 samples
//! per axis, no overflow, see [`check_dims`]), spacing (finite and positive) and, for `f32`,
//! that every sample is finite ([`VolumeError::NonFinite`] otherwise).
//!
//! The only `unsafe` code in this module is the `memmap2` mapping in `map_file`.

#![deny(unsafe_code)]

pub mod nifti;
pub mod nrrd;
pub mod raw;

use std::fmt;
use std::io::Read;
use std::path::{Path, PathBuf};

use memmap2::Mmap;

/// The scalar types a volume can hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum VoxelType {
    U8,
    U16,
    F32,
}

impl VoxelType {
    /// Bytes per sample.
    pub const fn size(self) -> usize {
        match self {
            VoxelType::U8 => 1,
            VoxelType::U16 => 2,
            VoxelType::F32 => 4,
        }
    }

    /// The short name used on the command line and in results (`u8`, `u16`, `f32`).
    pub const fn name(self) -> &'static str {
        match self {
            VoxelType::U8 => "u8",
            VoxelType::U16 => "u16",
            VoxelType::F32 => "f32",
        }
    }

    /// All voxel types, in the order used by tests and tables.
    pub const ALL: [VoxelType; 3] = [VoxelType::U8, VoxelType::U16, VoxelType::F32];
}

impl fmt::Display for VoxelType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for VoxelType {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "u8" | "uint8" => Ok(VoxelType::U8),
            "u16" | "uint16" => Ok(VoxelType::U16),
            "f32" | "float" | "float32" => Ok(VoxelType::F32),
            other => Err(format!(
                "unknown voxel type `{other}` (expected u8, u16 or f32)"
            )),
        }
    }
}

mod sealed {
    pub trait Sealed {}
    impl Sealed for u8 {}
    impl Sealed for u16 {}
    impl Sealed for f32 {}
}

/// A voxel type: `u8`, `u16` or `f32`. Structures are generic over it, so min/max per node are
/// stored in the voxel type and the hot loops are monomorphised.
pub trait Voxel:
    sealed::Sealed
    + bytemuck::Pod
    + Copy
    + Default
    + PartialOrd
    + Send
    + Sync
    + fmt::Debug
    + fmt::Display
    + 'static
{
    /// The run-time tag of this type.
    const TYPE: VoxelType;
    /// The smallest value of the type (`0` for integers, `-inf` is never stored for f32).
    const MIN: Self;
    /// The largest value of the type.
    const MAX: Self;
    /// The value as `f32`; exact for `u8` and `u16`.
    fn to_f32(self) -> f32;
    /// The nearest value of the type, clamped to its range (NaN maps to 0). Used by generators.
    fn from_f32_saturating(v: f32) -> Self;
    /// Decode from little-endian (`le == true`) or big-endian bytes of length `TYPE.size()`.
    fn from_bytes(bytes: &[u8], le: bool) -> Self;
    /// Encode as little-endian bytes into `out` (length `TYPE.size()`).
    fn write_le(self, out: &mut [u8]);
    /// The smaller of two values (for f32, NaN is never present: volumes are validated).
    #[inline]
    fn min_v(self, other: Self) -> Self {
        if other < self {
            other
        } else {
            self
        }
    }
    /// The larger of two values.
    #[inline]
    fn max_v(self, other: Self) -> Self {
        if other > self {
            other
        } else {
            self
        }
    }
}

impl Voxel for u8 {
    const TYPE: VoxelType = VoxelType::U8;
    const MIN: Self = 0;
    const MAX: Self = u8::MAX;
    #[inline]
    fn to_f32(self) -> f32 {
        self as f32
    }
    #[inline]
    fn from_f32_saturating(v: f32) -> Self {
        v.round().clamp(0.0, 255.0) as u8
    }
    #[inline]
    fn from_bytes(bytes: &[u8], _le: bool) -> Self {
        bytes[0]
    }
    #[inline]
    fn write_le(self, out: &mut [u8]) {
        out[0] = self;
    }
}

impl Voxel for u16 {
    const TYPE: VoxelType = VoxelType::U16;
    const MIN: Self = 0;
    const MAX: Self = u16::MAX;
    #[inline]
    fn to_f32(self) -> f32 {
        self as f32
    }
    #[inline]
    fn from_f32_saturating(v: f32) -> Self {
        v.round().clamp(0.0, 65535.0) as u16
    }
    #[inline]
    fn from_bytes(bytes: &[u8], le: bool) -> Self {
        let b = [bytes[0], bytes[1]];
        if le {
            u16::from_le_bytes(b)
        } else {
            u16::from_be_bytes(b)
        }
    }
    #[inline]
    fn write_le(self, out: &mut [u8]) {
        out.copy_from_slice(&self.to_le_bytes());
    }
}

impl Voxel for f32 {
    const TYPE: VoxelType = VoxelType::F32;
    const MIN: Self = f32::MIN;
    const MAX: Self = f32::MAX;
    #[inline]
    fn to_f32(self) -> f32 {
        self
    }
    #[inline]
    fn from_f32_saturating(v: f32) -> Self {
        if v.is_nan() {
            0.0
        } else {
            v.clamp(f32::MIN, f32::MAX)
        }
    }
    #[inline]
    fn from_bytes(bytes: &[u8], le: bool) -> Self {
        let b = [bytes[0], bytes[1], bytes[2], bytes[3]];
        if le {
            f32::from_le_bytes(b)
        } else {
            f32::from_be_bytes(b)
        }
    }
    #[inline]
    fn write_le(self, out: &mut [u8]) {
        out.copy_from_slice(&self.to_le_bytes());
    }
}

/// Why a volume could not be made, read or written. Every variant names the file (where there
/// is one) and the problem.
#[derive(Debug, thiserror::Error)]
pub enum VolumeError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}invalid dimensions {dims:?}: {why}", .path.as_ref().map(|p| format!("{}: ", p.display())).unwrap_or_default())]
    BadDims {
        /// The file whose header gave the dims, if any.
        path: Option<PathBuf>,
        dims: [u64; 3],
        why: String,
    },
    #[error(
        "{path}: file holds {actual} bytes of voxel data but {dims:?} × {voxel} needs {expected}{}",
        header.as_ref().map_or(String::new(), |h| format!(" (as its header {} says)", h.display()))
    )]
    SizeMismatch {
        path: PathBuf,
        /// The detached header the dims and type came from, when it is another file than
        /// `path` (a `.nhdr`): the field that is wrong may be there.
        header: Option<PathBuf>,
        dims: [usize; 3],
        voxel: VoxelType,
        expected: u64,
        actual: u64,
    },
    #[error("{path}: unsupported voxel type `{name}` (isoaccel reads u8, u16 and f32)")]
    UnknownType { path: PathBuf, name: String },
    #[error("{path}: {why}")]
    Format { path: PathBuf, why: String },
    #[error("{path}: voxel data ends early ({why}); the file is truncated or its compressed stream is damaged")]
    Truncated { path: PathBuf, why: String },
    #[error("{path}: voxel {index} (i={i}, j={j}, k={k}) is {value}; f32 volumes must hold finite values only")]
    NonFinite {
        path: PathBuf,
        index: usize,
        i: usize,
        j: usize,
        k: usize,
        value: f32,
    },
    #[error("invalid spacing {spacing:?}: spacings must be finite and positive")]
    BadSpacing { spacing: [f32; 3] },
    #[error("{path}: unsupported file type (expected .raw, .nrrd, .nhdr, .nii or .nii.gz)")]
    UnknownFormat { path: PathBuf },
}

impl VolumeError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        VolumeError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// Check that dimensions describe at least one cell and that the sample count and byte count
/// fit in memory addresses. Returns the number of samples.
pub fn check_dims(dims: [u64; 3], voxel: VoxelType) -> Result<usize, VolumeError> {
    let bad = |why: &str| VolumeError::BadDims {
        path: None,
        dims,
        why: why.to_string(),
    };
    if dims.contains(&0) {
        return Err(bad(
            "every dimension must be at least 2 (a zero dimension holds no sample)",
        ));
    }
    if dims.iter().any(|&d| d < 2) {
        return Err(bad(
            "every dimension must be at least 2: a 1-voxel-thin slab has no cells and no iso-surface",
        ));
    }
    if dims.iter().any(|&d| d > u32::MAX as u64) {
        return Err(bad("a dimension exceeds 2^32 - 1"));
    }
    let n = dims[0]
        .checked_mul(dims[1])
        .and_then(|v| v.checked_mul(dims[2]))
        .ok_or_else(|| bad("the number of samples overflows 64 bits"))?;
    let bytes = n
        .checked_mul(voxel.size() as u64)
        .ok_or_else(|| bad("the number of bytes overflows 64 bits"))?;
    if bytes > isize::MAX as u64 {
        return Err(bad("the volume is larger than the address space"));
    }
    Ok(n as usize)
}

/// [`check_dims`] for dims read from `path`, which the error names.
pub(crate) fn check_dims_of(
    path: &Path,
    dims: [u64; 3],
    voxel: VoxelType,
) -> Result<usize, VolumeError> {
    check_dims(dims, voxel).map_err(|e| match e {
        VolumeError::BadDims { dims, why, .. } => VolumeError::BadDims {
            path: Some(path.to_path_buf()),
            dims,
            why,
        },
        e => e,
    })
}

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
        if actual != expected {
            return Err(VolumeError::SizeMismatch {
                path: path.to_path_buf(),
                header: None,
                dims,
                voxel: T::TYPE,
                expected,
                actual,
            });
        }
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
            },
            _ => {
                let data = decode_samples::<T>(bytes, true);
                Volume {
                    dims,
                    spacing,
                    storage: Storage::Owned(data),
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
        Ok(())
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
    const CHUNK: usize = 1 << 20;
    let size = T::TYPE.size();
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
    let mut out: Vec<T> = Vec::new();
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
        out.extend(chunk.chunks_exact(size).map(|c| T::from_bytes(c, le)));
    }
    out.shrink_to_fit();
    Ok(out)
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
/// (NIfTI-1). Raw files need their dims and type: use [`raw::read_raw`].
pub fn open(path: &Path) -> Result<AnyVolume, VolumeError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    if name.ends_with(".nrrd") || name.ends_with(".nhdr") {
        nrrd::read_nrrd(path)
    } else if name.ends_with(".nii") || name.ends_with(".nii.gz") {
        nifti::read_nifti(path)
    } else {
        Err(VolumeError::UnknownFormat {
            path: path.to_path_buf(),
        })
    }
}

/// Write `data` to `path` atomically: to a temporary name in the same folder, then renamed, so
/// an interrupted write never leaves a partial file under the final name.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<(), VolumeError> {
    let tmp = temp_name(path);
    let result = (|| {
        let file = std::fs::File::create(&tmp)?;
        let mut w = std::io::BufWriter::with_capacity(1 << 20, file);
        write(&mut w)?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(VolumeError::io(path, e));
    }
    Ok(())
}

/// Remove the temporary files of `path` (see [`temp_name`]) left by writers that no longer
/// run (a build killed part way cannot remove its own), and return their names. A temporary
/// file of a process still alive (`/proc/PID` exists) is left alone, and so is every one where
/// there is no `/proc` to ask.
pub fn remove_stale_temps(path: &Path) -> Vec<PathBuf> {
    let Some(name) = path.file_name().map(|n| n.to_string_lossy().into_owned()) else {
        return Vec::new();
    };
    // Without /proc (not Linux) nobody can tell a dead writer from a live one: keep all.
    if !Path::new("/proc/self").exists() {
        return Vec::new();
    }
    let prefix = format!("{name}.tmp-");
    let dir = match path.parent().filter(|p| !p.as_os_str().is_empty()) {
        Some(d) => d.to_path_buf(),
        None => PathBuf::from("."),
    };
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Vec::new();
    };
    let mut removed = Vec::new();
    for e in entries.flatten() {
        let file = e.file_name().to_string_lossy().into_owned();
        let Some(pid) = file
            .strip_prefix(&prefix)
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        let alive = pid == std::process::id() || Path::new(&format!("/proc/{pid}")).exists();
        if !alive && std::fs::remove_file(e.path()).is_ok() {
            removed.push(e.path());
        }
    }
    removed
}

/// The temporary name a file is written under before it is renamed to `path`.
pub fn temp_name(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(format!(".tmp-{}", std::process::id()));
    path.with_file_name(name)
}
