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
//! The header is parsed by the `nifti` crate (`NiftiHeader::from_file`, which also decompresses
//! a `.nii.gz` for it). The voxel data is then read here rather than through the crate's
//! in-memory object, so that it is never held twice and gzip damage is caught:
//!
//! * Uncompressed little-endian files without scaling are memory-mapped and viewed at
//!   `vox_offset` without a copy (`vox_offset` is normally 352, aligned for every voxel type;
//!   a misaligned offset falls back to a copy). Other `.nii` files are decoded from the mapped
//!   file into an owned volume.
//! * `.nii.gz` files are decompressed as a stream straight into the samples, then read to the
//!   end so the gzip CRC is checked: a cut or damaged stream is [`VolumeError::Truncated`].
//!
//! The file may hold bytes after the volume (they are ignored), but not fewer than it needs
//! ([`VolumeError::SizeMismatch`] for `.nii`, [`VolumeError::Truncated`] for `.nii.gz`).
//! f32 results (stored or scaled) holding NaN or infinity are [`VolumeError::NonFinite`].

use std::io::Read;
use std::path::Path;

use nifti::{NiftiError, NiftiHeader};

use super::{
    check_dims_of, finish_gzip, map_file, read_samples, skip_bytes, AnyVolume, Volume, VolumeError,
};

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
    check_dims_of(path, dims64, voxel)?;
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
        let file = std::fs::File::open(path).map_err(|e| VolumeError::io(path, e))?;
        let mut gz = flate2::bufread::GzDecoder::new(std::io::BufReader::new(file));
        skip_bytes(path, &mut gz, l.vox_offset as u64, "before the voxel data")?;
        let volume = decode(path, &l, &mut gz, false)?;
        // Bytes after the volume are allowed, but the stream must be intact (CRC).
        finish_gzip(path, &mut gz)?;
        return Ok(volume);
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
            header: None,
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
        _ => {
            let mut bytes = &map[l.vox_offset..l.vox_offset + expected];
            decode(path, &l, &mut bytes, true)
        }
    }
}

/// Read the stored values from `reader` (positioned at the first voxel) into an owned volume,
/// applying the scaling.
fn decode(
    path: &Path,
    l: &Layout,
    reader: &mut impl Read,
    length_known: bool,
) -> Result<AnyVolume, VolumeError> {
    let n = l.dims.iter().product::<usize>();
    let le = l.little_endian;
    let (dims, spacing) = (l.dims, l.spacing);
    match l.scaling {
        None => match l.datatype {
            DT_UINT8 => {
                let data = read_samples::<u8>(path, reader, n, le, length_known)?;
                Volume::from_vec_at(path, dims, spacing, data).map(AnyVolume::U8)
            }
            DT_UINT16 => {
                let data = read_samples::<u16>(path, reader, n, le, length_known)?;
                Volume::from_vec_at(path, dims, spacing, data).map(AnyVolume::U16)
            }
            DT_INT16 => {
                // Read as u16: for values ≥ 0 the bits are the same number.
                let data = read_samples::<u16>(path, reader, n, le, length_known)?;
                if let Some(index) = data.iter().position(|&v| (v as i16) < 0) {
                    let [nx, ny, _] = dims;
                    return Err(format_err(
                        path,
                        format!(
                            "NIfTI datatype int16 holds a negative value ({} at voxel i={}, \
                             j={}, k={}); isoaccel reads unsigned data, so only int16 volumes \
                             with all values ≥ 0 (or with scl_slope/scl_inter scaling) are \
                             accepted",
                            data[index] as i16,
                            index % nx,
                            (index / nx) % ny,
                            index / (nx * ny)
                        ),
                    ));
                }
                Volume::from_vec_at(path, dims, spacing, data).map(AnyVolume::U16)
            }
            _ => {
                let data = read_samples::<f32>(path, reader, n, le, length_known)?;
                Volume::from_vec_at(path, dims, spacing, data).map(AnyVolume::F32)
            }
        },
        Some(s) => {
            let scale = |v: f64| (v * s.slope + s.inter) as f32;
            let data: Vec<f32> = match l.datatype {
                DT_UINT8 => read_samples::<u8>(path, reader, n, le, length_known)?
                    .into_iter()
                    .map(|v| scale(v.into()))
                    .collect(),
                DT_UINT16 => read_samples::<u16>(path, reader, n, le, length_known)?
                    .into_iter()
                    .map(|v| scale(v.into()))
                    .collect(),
                DT_INT16 => read_samples::<u16>(path, reader, n, le, length_known)?
                    .into_iter()
                    .map(|v| scale((v as i16).into()))
                    .collect(),
                _ => {
                    let mut data = read_samples::<f32>(path, reader, n, le, length_known)?;
                    for v in &mut data {
                        *v = scale((*v).into());
                    }
                    data
                }
            };
            Volume::from_vec_at(path, dims, spacing, data).map(AnyVolume::F32)
        }
    }
}
