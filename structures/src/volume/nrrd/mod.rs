//! NRRD (<https://teem.sourceforge.net/nrrd/format.html>): reader and streaming writer.
//!
//! The writer emits NRRD0004 with an attached header (`.nrrd`) padded to a whole 4 KiB page, so
//! the voxel data is page-aligned and can be memory-mapped for every voxel type; or, for a
//! `.nhdr` name, a detached header beside a `.raw` data file.
//!
//! # What [`read_nrrd`] supports
//!
//! * Magic `NRRD0001` to `NRRD0005`; `#` comment lines; `key:=value` key/value pairs (ignored);
//!   `field: value` lines (field names compared case-insensitively; fields not listed here,
//!   such as `content`, `kinds`, `space`, `labels` or `units`, are ignored).
//!   A field given twice is an error.
//! * `type`: every NRRD spelling of int8 (`signed char`, `int8`, `int8_t`), uint8 (`uchar`,
//!   `unsigned char`, `uint8`, `uint8_t`), int16 (`short`, `short int`, `signed short`,
//!   `signed short int`, `int16`, `int16_t`), uint16 (`ushort`, `unsigned short`,
//!   `unsigned short int`, `uint16`, `uint16_t`), int32 (`int`, `signed int`, `int32`,
//!   `int32_t`), uint32 (`uint`, `unsigned int`, `uint32`, `uint32_t`), `float` and `double`,
//!   converted on load as [`FileType`] says. 64-bit integers and `block` are
//!   [`VolumeError::UnknownType`] naming the type.
//! * `dimension: 3` only, with three `sizes` (each at least 2, see [`check_dims`]).
//! * `endian: little | big` (required for 16- and 32-bit types, as the format demands).
//! * `encoding: raw`, or `gzip`/`gz` (a single gzip member, decoded with `flate2`). `ascii`,
//!   `hex`, `bzip2` and other encodings are rejected.
//! * `spacings` (`nan` entries mean unknown → 1; negative values are taken as their absolute
//!   value, since a volume has no axis flips; zero is an error) and `space directions` (the
//!   spacing of an axis is the length of its vector; `none` → the axis's `spacings` entry or 1).
//!   When both are given, `space directions` wins. Without either, the spacing is 1.
//! * Placement ([`VolumeMeta`]): `space origin` `(x,y,z)` and, when all
//!   three `space directions` are 3-vectors, the directions matrix (its columns the vectors).
//!   The `space` (e.g. `left-posterior-superior`) is not interpreted: coordinates are taken as
//!   they are written.
//! * `data file` / `datafile`: one detached data file, relative to the header's folder (or
//!   absolute). The `LIST` form and the format-string form (several data files) are rejected.
//! * `line skip` (lines skipped in the data file before the data, before decompression) and
//!   `byte skip` (bytes skipped after the line skip; for gzip, in the decompressed stream).
//!   `byte skip: -1` (data at the end of the file) is accepted for raw encoding only.
//!
//! An attached header ends at the first empty line; the data follows it. The header is read
//! with a bound of [`MAX_HEADER_BYTES`]. Raw data must fill the rest of the file exactly
//! ([`VolumeError::SizeMismatch`] otherwise); gzip data must decompress to exactly the bytes the
//! sizes and type need ([`VolumeError::Truncated`] when shorter or damaged, [`VolumeError::Format`]
//! when longer).
//!
//! Raw data that is little-endian (or 8-bit) and aligned for its type is memory-mapped with
//! [`Volume::from_mmap`](super::Volume) — zero copy, as for every attached file [`NrrdWriter`]
//! writes. Big-endian, gzip, or misaligned data is decoded into an owned volume.

mod header;
mod write;

use std::io::{BufRead, Read, Seek, SeekFrom, Write};
use std::marker::PhantomData;
use std::path::{Path, PathBuf};

use super::{
    check_dims, check_dims_of, gzip_goes_on, map_file, read_converted, read_samples, skip_bytes,
    stream_err, temp_name, AnyVolume, FileType, Volume, VolumeError, VolumeMeta, Voxel, VoxelType,
};

use self::header::{parse_header, Encoding, Header};
pub use self::write::{header_text, write_nrrd, NrrdWriter};
use crate::volume::error::format_err;

const LIST_UNSUPPORTED: &str =
    "NRRD field `data file`: the `LIST` form (several data files) is not supported";

/// The longest NRRD header [`read_nrrd`] accepts, in bytes.
pub const MAX_HEADER_BYTES: u64 = 1 << 20;

/// Header bytes of an attached `.nrrd` written by [`NrrdWriter`]: one page.
pub const ATTACHED_HEADER_BYTES: usize = 4096;

/// Read a NRRD file (attached or detached header). See the [module docs](self) for what is
/// supported.
pub fn read_nrrd(path: &Path) -> Result<AnyVolume, VolumeError> {
    let header = parse_header(path)?;
    let mut volume = match header.voxel {
        _ if !header.file_type.is_native() => read_data::<f32>(path, &header, true)?,
        VoxelType::U8 => read_data::<u8>(path, &header, false)?,
        VoxelType::U16 => read_data::<u16>(path, &header, false)?,
        VoxelType::F32 => read_data::<f32>(path, &header, false)?,
    };
    volume.set_meta(header.meta.clone());
    Ok(volume)
}

/// Skip `lines` lines of `reader`; returns the bytes skipped.
fn skip_lines(path: &Path, reader: &mut impl BufRead, lines: u64) -> Result<u64, VolumeError> {
    let mut skipped = 0u64;
    let mut left = lines;
    while left > 0 {
        let buf = reader
            .fill_buf()
            .map_err(|e| stream_err(path, e, "while applying `line skip`"))?;
        if buf.is_empty() {
            return Err(VolumeError::Truncated {
                path: path.to_path_buf(),
                why: format!("`line skip: {lines}` passes the end of the file"),
            });
        }
        let mut used = buf.len();
        for (i, &b) in buf.iter().enumerate() {
            if b == b'\n' {
                left -= 1;
                if left == 0 {
                    used = i + 1;
                    break;
                }
            }
        }
        reader.consume(used);
        skipped += used as u64;
    }
    Ok(skipped)
}

/// The samples of `T` (a native file type), or with `convert` those of the header's file type
/// converted to its stored type (`T` is then unused).
fn read_data<T: Voxel>(
    header_path: &Path,
    h: &Header,
    convert: bool,
) -> Result<AnyVolume, VolumeError> {
    let (path, mut offset) = match (&h.data_file, h.header_len) {
        (Some(p), _) => (p.as_path(), 0),
        (None, Some(len)) => (header_path, len),
        (None, None) => {
            return Err(format_err(
                header_path,
                "NRRD header ends without the empty line that separates it from the data",
            ))
        }
    };
    let n = check_dims_of(header_path, h.dims.map(|d| d as u64), h.voxel)?;
    let expected = n as u64 * h.file_type.size() as u64;
    let file = std::fs::File::open(path).map_err(|e| {
        if h.data_file.is_some() {
            // Name the header too: the data file's name may be what is wrong.
            let why = format!("the data file of {}: {e}", header_path.display());
            VolumeError::io(path, std::io::Error::new(e.kind(), why))
        } else {
            VolumeError::io(path, e)
        }
    })?;
    let file_len = file.metadata().map_err(|e| VolumeError::io(path, e))?.len();

    let mut reader = std::io::BufReader::new(file);
    if h.line_skip > 0 {
        reader
            .seek(SeekFrom::Start(offset))
            .map_err(|e| VolumeError::io(path, e))?;
        offset += skip_lines(path, &mut reader, h.line_skip)?;
    }

    match h.encoding {
        Encoding::Raw => {
            let available = file_len.saturating_sub(offset);
            let start = if h.byte_skip == -1 {
                offset + available.saturating_sub(expected)
            } else {
                offset.saturating_add(h.byte_skip as u64)
            };
            let actual = file_len.saturating_sub(start);
            let header = h.data_file.is_some().then(|| header_path.to_path_buf());
            VolumeError::check_size(path, header, h.dims, h.file_type, expected, actual)?;
            if convert {
                reader
                    .seek(SeekFrom::Start(start))
                    .map_err(|e| VolumeError::io(path, e))?;
                read_converted(path, &mut reader, n, h.file_type, h.little_endian, true)?
                    .into_volume(path, h.dims, h.spacing, h.meta.clone())
            } else if h.little_endian || T::TYPE.size() == 1 {
                let map = map_file(path, reader.get_ref())?;
                Volume::<T>::from_mmap(path, map, start as usize, h.dims, h.spacing).map(Into::into)
            } else {
                reader
                    .seek(SeekFrom::Start(start))
                    .map_err(|e| VolumeError::io(path, e))?;
                let data = read_samples::<T>(path, &mut reader, n, false, true)?;
                Volume::from_vec_at(path, h.dims, h.spacing, data).map(Into::into)
            }
        }
        Encoding::Gzip => {
            reader
                .seek(SeekFrom::Start(offset))
                .map_err(|e| VolumeError::io(path, e))?;
            let mut gz = flate2::bufread::GzDecoder::new(reader);
            skip_bytes(
                path,
                &mut gz,
                h.byte_skip as u64,
                "while applying `byte skip`",
            )?;
            let data = read_converted(path, &mut gz, n, h.file_type, h.little_endian, false)?;
            // The stream must end here: at its end the gzip CRC and length are checked (a
            // damaged stream may well decompress to the right number of bytes); a stream that
            // goes on is refused at its first extra byte, not inflated to its end.
            if gzip_goes_on(path, &mut gz)? {
                return Err(format_err(
                    path,
                    format!(
                        "the gzip data decompresses to more than the {expected} bytes that NRRD \
                         fields `sizes` and `type` describe"
                    ),
                ));
            }
            data.into_volume(path, h.dims, h.spacing, h.meta.clone())
        }
    }
}
