//! NIfTI-1 volumes (`.nii`, `.nii.gz`), read with the `nifti` crate.
//!
//! # What [`read_nifti`] supports
//!
//! * Single-file NIfTI-1 (`n+1` magic), uncompressed (`.nii`) or gzip-compressed (`.nii.gz`,
//!   chosen by the name, as the `nifti` crate does), either byte order. The header is parsed
//!   by the `nifti` crate. Header-only pairs (`ni1`, `.hdr`/`.img`) and NIfTI-2 are rejected
//!   with [`VolumeError::Format`].
//! * Dimensions `dim[1..4]`: a 3-D image, or 4-D (up to 7-D) whose extra dimensions are all 1
//!   (one time point). 2-D images and several time points are rejected.
//! * Datatypes `uint8` (2), `uint16` (512) and `float32` (16). `int16` (4) is accepted when every
//!   value is ≥ 0 and becomes a `u16` volume (exact); an `int16` volume with a negative value is
//!   rejected with [`VolumeError::Format`] naming `int16` and the first negative voxel. Every
//!   other datatype is [`VolumeError::UnknownType`] naming it.
//! * Scaling: when `scl_slope` is neither 0 (NIfTI's "no scaling") nor 1, or `scl_inter` is not
//!   0, each value becomes `slope × stored + inter`, computed in f64, and the volume is `f32`
//!   (this also admits negative `int16` data, since the result is float). A non-finite slope or
//!   intercept is a format error.
//! * Spacing: `|pixdim[1..4]|`; an entry that is zero or not finite is taken as 1 (many writers
//!   leave pixdim unset). Orientation (qform/sform) is ignored: samples are taken in file order.
//! * Samples are stored x fastest (Fortran order over `[x, y, z]`), which is exactly the order of
//!   [`Volume`]; no transposition is needed.
//!
//! Uncompressed little-endian files without scaling are memory-mapped at `vox_offset` and viewed
//! without a copy (`vox_offset` is normally 352, aligned for every voxel type). Other files are
//! decoded into an owned volume: uncompressed ones straight from the mapped file, compressed
//! ones after the `nifti` crate has decompressed them into memory (so a `.nii.gz` briefly needs
//! room for both the decompressed bytes and the samples). The file may hold bytes after the
//! volume (they are ignored), but not fewer than it needs ([`VolumeError::SizeMismatch`] for
//! `.nii`, [`VolumeError::Truncated`] for a short or damaged `.nii.gz`).

use std::path::Path;

use nifti::{NiftiError, NiftiHeader, NiftiObject, ReaderOptions};

use super::{check_dims, decode_samples, map_file, AnyVolume, Volume, VolumeError};

/// NIfTI datatype codes this reader accepts.
const DT_UINT8: i16 = 2;
const DT_INT16: i16 = 4;
const DT_FLOAT32: i16 = 16;
const DT_UINT16: i16 = 512;

fn format_err(path: &Path, why: impl Into<String>) -> VolumeError {
    VolumeError::Format {
        path: path.to_path_buf(),
        why: why.into(),
    }
}

/// Translate an error of the `nifti` crate.
fn nifti_err(path: &Path, e: NiftiError) -> VolumeError {
    match e {
        NiftiError::Io(e) | NiftiError::MissingVolumeFile(e) => match e.kind() {
            std::io::ErrorKind::UnexpectedEof
            | std::io::ErrorKind::InvalidData
            | std::io::ErrorKind::InvalidInput => VolumeError::Truncated {
                path: path.to_path_buf(),
                why: e.to_string(),
            },
            _ => VolumeError::io(path, e),
        },
        NiftiError::IncompatibleLength(got, expected) => VolumeError::Truncated {
            path: path.to_path_buf(),
            why: format!("got {got} of {expected} bytes"),
        },
        NiftiError::InvalidFormat => format_err(
            path,
            "not a NIfTI-1 file (the header size is not 348; NIfTI-2 is not supported)",
        ),
        other => format_err(path, format!("cannot read NIfTI-1 file: {other}")),
    }
}

/// How stored values become samples.
#[derive(Clone, Copy, Debug)]
struct Scaling {
    slope: f64,
    inter: f64,
}

/// What the header says, validated.
struct Layout {
    dims: [usize; 3],
    spacing: [f32; 3],
    datatype: i16,
    little_endian: bool,
    vox_offset: usize,
    scaling: Option<Scaling>,
}

fn layout(path: &Path, h: &NiftiHeader) -> Result<Layout, VolumeError> {
    match &h.magic {
        b"n+1\0" => {}
        b"ni1\0" => {
            return Err(format_err(
                path,
                "header-only NIfTI-1 (magic `ni1`, a .hdr/.img pair) is not supported; use a \
                 single .nii or .nii.gz file",
            ))
        }
        m => {
            return Err(format_err(
                path,
                format!(
                    "not a single-file NIfTI-1 image: magic is `{}`, expected `n+1`",
                    String::from_utf8_lossy(m).escape_debug()
                ),
            ))
        }
    }

    let rank = h.dim[0] as usize;
    if !(3..=7).contains(&rank) {
        return Err(format_err(
            path,
            format!(
                "NIfTI dim[0] is {}: only 3-D volumes (or 4-D with one time point) are supported",
                h.dim[0]
            ),
        ));
    }
    if let Some(extra) = (4..=rank).find(|&d| h.dim[d] != 1) {
        return Err(format_err(
            path,
            format!(
                "NIfTI dim[{extra}] is {}: only one time point (a single 3-D volume) is supported",
                h.dim[extra]
            ),
        ));
    }
    let dims64 = [h.dim[1], h.dim[2], h.dim[3]].map(u64::from);

    let datatype = h.datatype;
    let voxel = match datatype {
        DT_UINT8 => super::VoxelType::U8,
        DT_INT16 | DT_UINT16 => super::VoxelType::U16,
        DT_FLOAT32 => super::VoxelType::F32,
        code => {
            let name = match h.data_type() {
                Ok(t) => format!("{t:?} (NIfTI datatype {code})"),
                Err(_) => format!("NIfTI datatype {code}"),
            };
            return Err(VolumeError::UnknownType {
                path: path.to_path_buf(),
                name,
            });
        }
    };
    check_dims(dims64, voxel)?;
    let dims = dims64.map(|d| d as usize);

    let spacing = [h.pixdim[1], h.pixdim[2], h.pixdim[3]].map(|p| {
        let p = p.abs();
        if p.is_finite() && p > 0.0 {
            p
        } else {
            1.0
        }
    });

    let vox = h.vox_offset;
    if !(vox.is_finite() && vox >= 348.0 && vox.fract() == 0.0) {
        return Err(format_err(
            path,
            format!("NIfTI vox_offset is {vox}: it must be a whole number of bytes ≥ 348"),
        ));
    }

    let (slope, inter) = (h.scl_slope, h.scl_inter);
    let scaling = if slope == 0.0 || (slope == 1.0 && inter == 0.0) {
        None
    } else if slope.is_finite() && inter.is_finite() {
        Some(Scaling {
            slope: slope as f64,
            inter: inter as f64,
        })
    } else {
        return Err(format_err(
            path,
            format!("NIfTI scl_slope {slope} / scl_inter {inter} are not finite"),
        ));
    };

    Ok(Layout {
        dims,
        spacing,
        datatype,
        little_endian: h.endianness == nifti::Endianness::Little,
        vox_offset: vox as usize,
        scaling,
    })
}

fn sample_size(datatype: i16) -> usize {
    match datatype {
        DT_UINT8 => 1,
        DT_INT16 | DT_UINT16 => 2,
        _ => 4,
    }
}

/// Read a NIfTI-1 file. See the [module docs](self) for what is supported.
pub fn read_nifti(path: &Path) -> Result<AnyVolume, VolumeError> {
    let gz = path
        .file_name()
        .is_some_and(|n| n.to_string_lossy().to_ascii_lowercase().ends_with(".gz"));
    let header = NiftiHeader::from_file(path).map_err(|e| nifti_err(path, e))?;
    let l = layout(path, &header)?;
    let n = l.dims.iter().product::<usize>();
    let expected = n * sample_size(l.datatype);

    if gz {
        let obj = ReaderOptions::new()
            .read_file(path)
            .map_err(|e| nifti_err(path, e))?;
        let bytes = obj.into_volume().into_raw_data();
        if bytes.len() < expected {
            return Err(VolumeError::Truncated {
                path: path.to_path_buf(),
                why: format!("got {} of {expected} bytes", bytes.len()),
            });
        }
        if l.datatype == DT_UINT8 && l.scaling.is_none() {
            // The decompressed bytes are the samples: no copy.
            let mut bytes = bytes;
            bytes.truncate(expected);
            return Volume::from_vec_at(path, l.dims, l.spacing, bytes).map(AnyVolume::U8);
        }
        return decode(path, &l, &bytes[..expected]);
    }

    let file = std::fs::File::open(path).map_err(|e| VolumeError::io(path, e))?;
    let len = file.metadata().map_err(|e| VolumeError::io(path, e))?.len();
    let available = len.saturating_sub(l.vox_offset as u64);
    if available < expected as u64 {
        let voxel = match l.datatype {
            DT_UINT8 => super::VoxelType::U8,
            DT_FLOAT32 => super::VoxelType::F32,
            _ => super::VoxelType::U16,
        };
        return Err(VolumeError::SizeMismatch {
            path: path.to_path_buf(),
            dims: l.dims,
            voxel,
            expected: expected as u64,
            actual: available,
        });
    }
    let map = map_file(path, &file)?;
    let zero_copy = available == expected as u64
        && l.scaling.is_none()
        && (l.little_endian || l.datatype == DT_UINT8);
    match l.datatype {
        DT_UINT8 if zero_copy => {
            Volume::from_mmap(path, map, l.vox_offset, l.dims, l.spacing).map(AnyVolume::U8)
        }
        DT_UINT16 if zero_copy => {
            Volume::from_mmap(path, map, l.vox_offset, l.dims, l.spacing).map(AnyVolume::U16)
        }
        DT_FLOAT32 if zero_copy => {
            Volume::from_mmap(path, map, l.vox_offset, l.dims, l.spacing).map(AnyVolume::F32)
        }
        _ => decode(path, &l, &map[l.vox_offset..l.vox_offset + expected]),
    }
}

/// Decode stored bytes (exactly the volume's) into an owned volume, applying the scaling.
fn decode(path: &Path, l: &Layout, bytes: &[u8]) -> Result<AnyVolume, VolumeError> {
    let le = l.little_endian;
    fn scaled<S: Copy>(s: Scaling, values: &[S], f: impl Fn(S) -> f64) -> Vec<f32> {
        values
            .iter()
            .map(|&v| (f(v) * s.slope + s.inter) as f32)
            .collect()
    }
    match (l.datatype, l.scaling) {
        (DT_UINT8, None) => {
            Volume::from_vec_at(path, l.dims, l.spacing, bytes.to_vec()).map(AnyVolume::U8)
        }
        (DT_UINT16, None) => {
            Volume::from_vec_at(path, l.dims, l.spacing, decode_samples::<u16>(bytes, le))
                .map(AnyVolume::U16)
        }
        (DT_FLOAT32, None) => {
            Volume::from_vec_at(path, l.dims, l.spacing, decode_samples::<f32>(bytes, le))
                .map(AnyVolume::F32)
        }
        (DT_INT16, None) => {
            let values = decode_i16(bytes, le);
            if let Some(index) = values.iter().position(|&v| v < 0) {
                let [nx, ny, _] = l.dims;
                return Err(format_err(
                    path,
                    format!(
                        "NIfTI datatype int16 holds a negative value ({} at voxel i={}, j={}, k={}); \
                         isoaccel reads unsigned data, so only int16 volumes with all values ≥ 0 \
                         (or with scl_slope/scl_inter scaling) are accepted",
                        values[index],
                        index % nx,
                        (index / nx) % ny,
                        index / (nx * ny)
                    ),
                ));
            }
            let data = values.into_iter().map(|v| v as u16).collect();
            Volume::from_vec_at(path, l.dims, l.spacing, data).map(AnyVolume::U16)
        }
        (dt, Some(s)) => {
            let data = match dt {
                DT_UINT8 => scaled(s, bytes, f64::from),
                DT_UINT16 => scaled(s, &decode_samples::<u16>(bytes, le), f64::from),
                DT_INT16 => scaled(s, &decode_i16(bytes, le), f64::from),
                _ => scaled(s, &decode_samples::<f32>(bytes, le), f64::from),
            };
            Volume::from_vec_at(path, l.dims, l.spacing, data).map(AnyVolume::F32)
        }
        (dt, None) => unreachable!("datatype {dt} was checked by layout()"),
    }
}

fn decode_i16(bytes: &[u8], le: bool) -> Vec<i16> {
    bytes
        .chunks_exact(2)
        .map(|c| {
            let b = [c[0], c[1]];
            if le {
                i16::from_le_bytes(b)
            } else {
                i16::from_be_bytes(b)
            }
        })
        .collect()
}
