//! What can go wrong with a volume, and the dims every reader checks.

use std::path::{Path, PathBuf};

use super::{FileType, VoxelType};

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
        /// The sample type of the file (before any conversion).
        voxel: FileType,
        expected: u64,
        actual: u64,
    },
    #[error("{path}: unsupported voxel type `{name}` (isoaccel reads u8, i8, u16, i16, u32, i32, f32 and f64)")]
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
    #[error("{path}: unsupported file type (expected .nrrd, .nhdr, .nii, .nii.gz, .mha, .mhd, .vtk, .vti, or .raw/.bin/.dat with --dims and --voxel)")]
    UnknownFormat { path: PathBuf },
}

impl VolumeError {
    /// [`VolumeError::SizeMismatch`] unless the `actual` bytes of voxel data in `path` are the
    /// `expected` bytes that `dims` × `voxel` need (`header`: the detached header the dims and
    /// type came from, when it is another file).
    pub(crate) fn check_size(
        path: &Path,
        header: Option<PathBuf>,
        dims: [usize; 3],
        voxel: FileType,
        expected: u64,
        actual: u64,
    ) -> Result<(), VolumeError> {
        if actual == expected {
            return Ok(());
        }
        Err(VolumeError::SizeMismatch {
            path: path.to_path_buf(),
            header,
            dims,
            voxel,
            expected,
            actual,
        })
    }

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

/// A format error naming the file.
pub(crate) fn format_err(path: &std::path::Path, why: impl Into<String>) -> VolumeError {
    VolumeError::Format {
        path: path.to_path_buf(),
        why: why.into(),
    }
}

/// A short, printable excerpt of a header line for error messages.
pub(crate) fn excerpt(line: &str) -> String {
    let mut s: String = line.chars().take(60).collect();
    if s.len() < line.len() {
        s.push('…');
    }
    s.escape_debug().to_string()
}

/// The `N` values of a header field, one a token, each parsed by `parse`: a count other than
/// `N` is the format error `count(tokens.len())`, a token that does not parse the format error
/// `bad(excerpt(token))`.
pub(crate) fn parse_values<V: Copy + Default, const N: usize>(
    path: &Path,
    tokens: &[&str],
    parse: impl Fn(&str) -> Option<V>,
    count: impl FnOnce(usize) -> String,
    bad: impl Fn(&str) -> String,
) -> Result<[V; N], VolumeError> {
    if tokens.len() != N {
        return Err(format_err(path, count(tokens.len())));
    }
    let mut out = [V::default(); N];
    for (o, t) in out.iter_mut().zip(tokens) {
        *o = parse(t).ok_or_else(|| format_err(path, bad(&excerpt(t))))?;
    }
    Ok(out)
}

/// A token as a finite number (`None` otherwise), for [`parse_values`].
pub(crate) fn finite(t: &str) -> Option<f64> {
    t.parse::<f64>().ok().filter(|v| v.is_finite())
}

/// The three sizes of a header's size field `text`, whole numbers: a count other than three is
/// the format error `{name} has N {unit} (`text`) but {because}`, a token that is not a whole
/// number `{name}: `token` is not a whole number`.
pub(crate) fn three_sizes(
    path: &Path,
    text: &str,
    name: &str,
    unit: &str,
    because: &str,
) -> Result<[u64; 3], VolumeError> {
    let tokens: Vec<&str> = text.split_whitespace().collect();
    parse_values(
        path,
        &tokens,
        |t| t.parse().ok(),
        |n| format!("{name} has {n} {unit} (`{}`) but {because}", excerpt(text)),
        |t| format!("{name}: `{t}` is not a whole number"),
    )
}
