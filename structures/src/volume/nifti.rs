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
//! * Before anything else the first 348 bytes are checked: `sizeof_hdr` must be 348 (either
//!   byte order; 540 is NIfTI-2, refused as such) and the magic at byte 344 `n+1` or `ni1`, and
//!   a `.nii.gz` must be gzip data; otherwise the error is "not a NIfTI file", whatever the
//!   name says.
//! * Datatypes `uint8` (2), `int8` (256), `uint16` (512), `int16` (4), `uint32` (768), `int32`
//!   (8), `float32` (16) and `float64` (64), converted on load as
//!   [`FileType`] says (`int16` → `u16` with the value offset 32768, exact:
//!   a CT in HU keeps its HU iso-values). Every other datatype is
//!   [`VolumeError::UnknownType`] naming it.
//! * Scaling: when `scl_slope` is neither 0 (NIfTI's "no scaling") nor 1, or `scl_inter` is not
//!   0, each value becomes `slope × stored + inter`, computed in f64 from the file's own value,
//!   and the volume is `f32` (file type reported as f32, no value offset). A non-finite slope or
//!   intercept is a format error.
//! * Spacing: `|pixdim[1..4]|`; an entry that is zero or not finite is taken as 1 (many writers
//!   leave pixdim unset). Samples are taken in file order.
//! * Placement ([`VolumeMeta`]): the sform (`srow_x/y/z`) when
//!   `sform_code > 0`, else the qform (quaternion `b, c, d`, `qoffset`, `qfac = pixdim[0]`, and the
//!   spacing, as the NIfTI-1 header documents it) when `qform_code > 0`, else none.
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

use super::error::format_err;
use std::io::Read;
use std::path::Path;

use nifti::{NiftiError, NiftiHeader};

use super::{
    check_dims_of, finish_gzip, map_file, read_converted, skip_bytes, AnyData, AnyVolume, FileType,
    Volume, VolumeError, VolumeMeta,
};

/// NIfTI datatype codes this reader accepts.
const DT_UINT8: i16 = 2;
const DT_INT16: i16 = 4;
const DT_INT32: i16 = 8;
const DT_FLOAT32: i16 = 16;
const DT_FLOAT64: i16 = 64;
const DT_INT8: i16 = 256;
const DT_UINT16: i16 = 512;
const DT_UINT32: i16 = 768;

fn file_type(datatype: i16) -> Option<FileType> {
    Some(match datatype {
        DT_UINT8 => FileType::U8,
        DT_INT8 => FileType::I8,
        DT_UINT16 => FileType::U16,
        DT_INT16 => FileType::I16,
        DT_UINT32 => FileType::U32,
        DT_INT32 => FileType::I32,
        DT_FLOAT32 => FileType::F32,
        DT_FLOAT64 => FileType::F64,
        _ => return None,
    })
}

/// Check the first bytes before the `nifti` crate sees the file: `sizeof_hdr` (348 in either
/// byte order; 540 is NIfTI-2) and the magic at byte 344 (`n+1` or `ni1`). A `.nii.gz` must be
/// gzip data. Anything else is "not a NIfTI file", whatever its name says.
fn check_magic(path: &Path, gz: bool) -> Result<(), VolumeError> {
    let not = |why: String| format_err(path, format!("not a NIfTI file: {why}"));
    let file = std::fs::File::open(path).map_err(|e| VolumeError::io(path, e))?;
    let mut head = Vec::with_capacity(348);
    let read = if gz {
        use std::io::BufRead;
        let mut f = std::io::BufReader::new(file);
        let buf = f.fill_buf().map_err(|e| VolumeError::io(path, e))?;
        if !buf.starts_with(&[0x1f, 0x8b]) {
            return Err(not(
                "a .nii.gz name, but the file is not gzip-compressed".into()
            ));
        }
        flate2::bufread::GzDecoder::new(f)
            .take(348)
            .read_to_end(&mut head)
    } else {
        file.take(348).read_to_end(&mut head)
    };
    if let Err(e) = read {
        return Err(VolumeError::Truncated {
            path: path.to_path_buf(),
            why: format!("in the NIfTI header: {e}"),
        });
    }
    if head.len() < 4 {
        return Err(not(format!(
            "{} bytes, shorter than a NIfTI header",
            head.len()
        )));
    }
    let size = [head[0], head[1], head[2], head[3]];
    let (le, be) = (i32::from_le_bytes(size), i32::from_be_bytes(size));
    if le == 540 || be == 540 {
        return Err(format_err(
            path,
            "NIfTI-2 (sizeof_hdr 540) is not supported; convert it to NIfTI-1",
        ));
    }
    if le != 348 && be != 348 {
        return Err(not(format!(
            "its first 4 bytes (sizeof_hdr) are {}, not 348",
            if head[..4].iter().all(|b| b.is_ascii_graphic() || *b == b' ') {
                format!("the text `{}`", String::from_utf8_lossy(&head[..4]))
            } else {
                format!("{le} (little-endian) / {be} (big-endian)")
            }
        )));
    }
    if head.len() < 348 {
        return Err(VolumeError::Truncated {
            path: path.to_path_buf(),
            why: format!("the NIfTI header has {} of its 348 bytes", head.len()),
        });
    }
    match &head[344..348] {
        b"n+1\0" | b"ni1\0" => Ok(()),
        m => Err(not(format!(
            "the magic at byte 344 is `{}`, not `n+1` or `ni1`",
            String::from_utf8_lossy(m).escape_debug()
        ))),
    }
}

/// The placement: the sform when `sform_code > 0`, else the qform when `qform_code > 0`, else
/// none (origin 0, axes along x, y, z scaled by `pixdim`).
fn placement(h: &NiftiHeader, file_type: FileType, spacing: [f32; 3]) -> VolumeMeta {
    let mut meta = VolumeMeta::unplaced(file_type, spacing);
    let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
    if h.sform_code > 0 && finite(&h.srow_x) && finite(&h.srow_y) && finite(&h.srow_z) {
        for (r, row) in [h.srow_x, h.srow_y, h.srow_z].iter().enumerate() {
            for (d, v) in meta.directions[r].iter_mut().zip(row) {
                *d = *v as f64;
            }
            meta.origin[r] = row[3] as f64;
        }
        meta.placed = true;
    } else if h.qform_code > 0 {
        let (b, c, d) = (h.quatern_b as f64, h.quatern_c as f64, h.quatern_d as f64);
        let a = (1.0 - (b * b + c * c + d * d)).max(0.0).sqrt();
        let rot = [
            [
                a * a + b * b - c * c - d * d,
                2.0 * (b * c - a * d),
                2.0 * (b * d + a * c),
            ],
            [
                2.0 * (b * c + a * d),
                a * a + c * c - b * b - d * d,
                2.0 * (c * d - a * b),
            ],
            [
                2.0 * (b * d - a * c),
                2.0 * (c * d + a * b),
                a * a + d * d - b * b - c * c,
            ],
        ];
        let qfac = if h.pixdim[0] < 0.0 { -1.0 } else { 1.0 };
        let scale = [
            spacing[0] as f64,
            spacing[1] as f64,
            qfac * spacing[2] as f64,
        ];
        let origin = [h.quatern_x, h.quatern_y, h.quatern_z].map(|v| v as f64);
        if rot.iter().flatten().all(|v| v.is_finite()) && origin.iter().all(|v| v.is_finite()) {
            for (d, rot) in meta.directions.iter_mut().zip(&rot) {
                for ((d, r), s) in d.iter_mut().zip(rot).zip(&scale) {
                    *d = r * s;
                }
            }
            meta.origin = origin;
            meta.placed = true;
        }
    }
    meta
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
    file_type: FileType,
    meta: VolumeMeta,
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
    let file_type = match file_type(datatype) {
        Some(t) => t,
        None => {
            let code = datatype;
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
    check_dims_of(path, dims64, file_type.stored())?;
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
        file_type,
        meta: placement(h, file_type, spacing),
        little_endian: h.endianness == nifti::Endianness::Little,
        vox_offset: vox as usize,
        scaling,
    })
}

/// Read a NIfTI-1 file. See the [module docs](self) for what is supported.
pub fn read_nifti(path: &Path) -> Result<AnyVolume, VolumeError> {
    let gz = path
        .file_name()
        .is_some_and(|n| n.to_string_lossy().to_ascii_lowercase().ends_with(".gz"));
    check_magic(path, gz)?;
    let header = NiftiHeader::from_file(path).map_err(|e| nifti_err(path, e))?;
    let l = layout(path, &header)?;
    let n = l.dims.iter().product::<usize>();
    let expected = n * l.file_type.size();

    if gz {
        let file = std::fs::File::open(path).map_err(|e| VolumeError::io(path, e))?;
        let mut gz = flate2::bufread::GzDecoder::new(std::io::BufReader::new(file));
        skip_bytes(path, &mut gz, l.vox_offset as u64, "before the voxel data")?;
        let mut volume = decode(path, &l, &mut gz, false)?;
        // Bytes after the volume are allowed, but the stream must be intact (CRC).
        finish_gzip(path, &mut gz)?;
        volume.set_meta(l.meta.clone());
        return Ok(volume);
    }

    let file = std::fs::File::open(path).map_err(|e| VolumeError::io(path, e))?;
    let len = file.metadata().map_err(|e| VolumeError::io(path, e))?.len();
    let available = len.saturating_sub(l.vox_offset as u64);
    if available < expected as u64 {
        return Err(VolumeError::SizeMismatch {
            path: path.to_path_buf(),
            header: None,
            dims: l.dims,
            voxel: l.file_type,
            expected: expected as u64,
            actual: available,
        });
    }
    let map = map_file(path, &file)?;
    let zero_copy = available == expected as u64
        && l.scaling.is_none()
        && (l.little_endian || l.datatype == DT_UINT8);
    let mut volume = match l.datatype {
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
    }?;
    volume.set_meta(l.meta.clone());
    Ok(volume)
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
        None => read_converted(path, reader, n, l.file_type, le, length_known)?.into_volume(
            path,
            dims,
            spacing,
            l.meta.clone(),
        ),
        Some(s) => {
            let scale = |v: f64| (v * s.slope + s.inter) as f32;
            // Scaled in f64 from the file's own values (the offset of i8/i16 taken back).
            let offset = l.file_type.value_offset();
            let data: Vec<f32> =
                match read_converted(path, reader, n, l.file_type, le, length_known)? {
                    AnyData::U8(d) => d.into_iter().map(|v| scale(v as f64 - offset)).collect(),
                    AnyData::U16(d) => d.into_iter().map(|v| scale(v as f64 - offset)).collect(),
                    AnyData::F32(d) => d.into_iter().map(|v| scale(v as f64)).collect(),
                };
            let mut meta = l.meta.clone();
            meta.file_type = FileType::F32;
            AnyData::F32(data).into_volume(path, dims, spacing, meta)
        }
    }
}
