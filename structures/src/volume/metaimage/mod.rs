//! MetaImage (ITK's MetaIO format): `.mha` (header and data in one file) and `.mhd` (a text
//! header naming a detached data file). Read and write.
//!
//! # The format (MetaIO's documentation) and what is supported
//!
//! The header is text, one `Key = Value` a line; `ElementDataFile` is the last key, and with
//! `ElementDataFile = LOCAL` the binary data starts right after its line. Keys are compared
//! case-insensitively here (MetaIO itself is case-sensitive; writers use the spellings below).
//! Unknown keys are ignored; a key given twice is an error.
//!
//! * `ObjectType = Image` (if given), `NDims = 3` (required; 2-D and 4-D images are refused),
//!   `DimSize = X Y Z` (required, each at least 2).
//! * `ElementType` (required): `MET_UCHAR` (u8), `MET_CHAR` (i8), `MET_USHORT` (u16),
//!   `MET_SHORT` (i16), `MET_UINT` (u32), `MET_INT` (i32), `MET_FLOAT` (f32), `MET_DOUBLE`
//!   (f64), converted on load as [`FileType`] says. Other types (64-bit integers, vectors) are
//!   [`VolumeError::UnknownType`]. `ElementNumberOfChannels` must be 1 when given.
//! * `ElementSpacing = SX SY SZ` (default 1; `ElementSize` is not used), absolute values, zero
//!   or non-finite is an error.
//! * `Offset` (aliases `Origin`, `Position`) = the world position of voxel (0, 0, 0);
//!   `TransformMatrix` (aliases `Rotation`, `Orientation`) = 9 numbers, the unit world
//!   directions of the i, j and k axes one after another (as ITK writes its direction
//!   matrix, column by column). Both go to [`VolumeMeta`]; `CenterOfRotation` and
//!   `AnatomicalOrientation` are ignored.
//! * `BinaryData = True` (ASCII data, `False`, is refused). Byte order:
//!   `BinaryDataByteOrderMSB` or `ElementByteOrderMSB` (`True`: big-endian; default
//!   little-endian).
//! * `CompressedData = True`: the data is one zlib stream (decoded with `flate2`), which must
//!   decompress to exactly the bytes the dims and type need; `CompressedDataSize` is not
//!   needed and not checked.
//! * `HeaderSize = N`: bytes skipped at the start of a detached data file (`-1`: the data ends
//!   the file). `ElementDataFile = LOCAL` or one file name relative to the header's folder;
//!   `LIST` and file-name patterns (several slice files) are refused.
//!
//! Uncompressed data must fill the rest of its file exactly ([`VolumeError::SizeMismatch`]
//! otherwise). The header is read with a bound of [`MAX_HEADER_BYTES`]; the data's size is
//! checked against the file's length before anything is allocated, and compressed data is
//! decoded into memory that grows with what was decoded.
//!
//! # The writer
//!
//! [`write_metaimage`] writes `.mha` (`ElementDataFile = LOCAL`) or `.mhd` (with the data in
//! a `.raw` beside it), uncompressed, little-endian, with the volume's spacing and, when the
//! volume was placed, its `Offset` and `TransformMatrix`. Samples are written in the file type
//! the volume was read from when that is `i8` or `i16` (the value offset taken back), else in
//! their stored type (u8, u16, f32). Each file is written to a temporary name and renamed.

mod header;
#[cfg(test)]
mod tests;

use super::error::{excerpt, format_err, three_sizes};
use header::{boolean, element_type, header_text, numbers, read_fields};
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use super::{
    check_dims_of, read_converted, AnyVolume, FileType, Volume, VolumeError, VolumeMeta, Voxel,
};

/// The longest MetaImage header [`read_metaimage`] accepts, in bytes.
pub const MAX_HEADER_BYTES: u64 = 1 << 16;

/// Read a MetaImage file (`.mha` or `.mhd`). See the [module docs](self).
pub fn read_metaimage(path: &Path) -> Result<AnyVolume, VolumeError> {
    let f = read_fields(path)?;
    if let Some(t) = f.get("objecttype") {
        if !t.eq_ignore_ascii_case("image") {
            return Err(format_err(
                path,
                format!("MetaImage `ObjectType` is `{}`, not Image", excerpt(t)),
            ));
        }
    }
    let required = |key: &str, name: &str| {
        f.get(key).ok_or_else(|| {
            format_err(
                path,
                format!("MetaImage header lacks the required key `{name}`"),
            )
        })
    };
    let ndims = required("ndims", "NDims")?;
    if ndims != "3" {
        return Err(format_err(
            path,
            format!(
                "MetaImage `NDims` is `{}`: only 3-D images are supported",
                excerpt(ndims)
            ),
        ));
    }
    let t = element_type(path, required("elementtype", "ElementType")?)?;
    if let Some(c) = f.get("elementnumberofchannels") {
        if c != "1" {
            return Err(format_err(
                path,
                format!(
                    "MetaImage `ElementNumberOfChannels` is `{}`: only scalar images (1) are \
                     supported",
                    excerpt(c)
                ),
            ));
        }
    }
    let size_text = required("dimsize", "DimSize")?;
    let sizes = three_sizes(
        path,
        size_text,
        "MetaImage `DimSize`",
        "values",
        "NDims is 3",
    )?;
    let n = check_dims_of(path, sizes, t.stored())?;
    let dims = sizes.map(|s| s as usize);

    let mut spacing = [1.0f32; 3];
    if let Some(v) = f.get("elementspacing") {
        let s = numbers::<3>(path, "ElementSpacing", v)?;
        for (o, s) in spacing.iter_mut().zip(s) {
            let s = s.abs() as f32;
            if !(s.is_finite() && s > 0.0) {
                return Err(format_err(
                    path,
                    format!(
                        "MetaImage `ElementSpacing` `{}` holds a zero spacing",
                        excerpt(v)
                    ),
                ));
            }
            *o = s;
        }
    }
    let mut meta = VolumeMeta::unplaced(t, spacing);
    if let Some(v) = f.any(&["offset", "origin", "position"]) {
        meta.origin = numbers::<3>(path, "Offset", v)?;
        meta.placed = true;
    }
    if let Some(v) = f.any(&["transformmatrix", "rotation", "orientation"]) {
        let m = numbers::<9>(path, "TransformMatrix", v)?;
        for c in 0..3 {
            for r in 0..3 {
                meta.directions[r][c] = m[3 * c + r] * spacing[c] as f64;
            }
        }
        if meta.world_to_voxel([0.0; 3]).is_none() {
            return Err(format_err(
                path,
                format!("MetaImage `TransformMatrix` `{}` is singular", excerpt(v)),
            ));
        }
        meta.placed = true;
    }

    if !boolean(path, "BinaryData", f.get("binarydata").or(Some("true")))? {
        return Err(format_err(
            path,
            "MetaImage `BinaryData = False` (ASCII data) is not supported",
        ));
    }
    let msb = match f.get("binarydatabyteordermsb") {
        Some(v) => boolean(path, "BinaryDataByteOrderMSB", Some(v))?,
        None => boolean(path, "ElementByteOrderMSB", f.get("elementbyteordermsb"))?,
    };
    let compressed = boolean(path, "CompressedData", f.get("compresseddata"))?;
    let header_size: i64 = match f.get("headersize") {
        None => 0,
        Some(v) => v.parse().ok().filter(|h| *h >= -1).ok_or_else(|| {
            format_err(
                path,
                format!(
                    "MetaImage `HeaderSize`: `{}` is not -1 or a whole number ≥ 0",
                    excerpt(v)
                ),
            )
        })?,
    };
    let data_file = required("elementdatafile", "ElementDataFile")?;
    let (data_path, mut offset): (PathBuf, u64) = if data_file.eq_ignore_ascii_case("local") {
        (path.to_path_buf(), f.len)
    } else if data_file
        .split_whitespace()
        .next()
        .is_some_and(|w| w.eq_ignore_ascii_case("list"))
        || data_file.contains('%')
    {
        return Err(format_err(
            path,
            format!(
                "MetaImage `ElementDataFile = {}`: several data files are not supported",
                excerpt(data_file)
            ),
        ));
    } else {
        let folder = path.parent().unwrap_or(Path::new(""));
        (folder.join(data_file), 0)
    };
    let detached = data_path != path;
    let file = std::fs::File::open(&data_path).map_err(|e| {
        if detached {
            let why = format!("the data file of {}: {e}", path.display());
            VolumeError::io(&data_path, std::io::Error::new(e.kind(), why))
        } else {
            VolumeError::io(path, e)
        }
    })?;
    let file_len = file
        .metadata()
        .map_err(|e| VolumeError::io(&data_path, e))?
        .len();
    let expected = n as u64 * t.size() as u64;
    if header_size == -1 {
        if compressed {
            return Err(format_err(
                path,
                "MetaImage `HeaderSize = -1` is only valid for uncompressed data",
            ));
        }
        offset = offset.max(file_len.saturating_sub(expected));
    } else {
        offset = offset.saturating_add(header_size as u64);
    }
    let le = !msb;
    let mut reader = std::io::BufReader::new(file);
    reader
        .seek(SeekFrom::Start(offset.min(file_len)))
        .map_err(|e| VolumeError::io(&data_path, e))?;
    let data = if compressed {
        let mut z = flate2::bufread::ZlibDecoder::new(reader);
        let data = read_converted(&data_path, &mut z, n, t, le, false)?;
        if super::gzip_goes_on(&data_path, &mut z)? {
            return Err(format_err(
                &data_path,
                format!(
                    "the compressed data decompresses to more than the {expected} bytes that \
                     DimSize and ElementType describe"
                ),
            ));
        }
        data
    } else {
        let actual = file_len.saturating_sub(offset);
        let header = detached.then(|| path.to_path_buf());
        VolumeError::check_size(&data_path, header, dims, t, expected, actual)?;
        read_converted(&data_path, &mut reader, n, t, le, true)?
    };
    data.into_volume(&data_path, dims, spacing, meta)
}

/// The samples little-endian; with `signed`, the sign bit flipped back (stored `v + 2^(n-1)`
/// becomes the two's complement `v`).
fn write_samples<T: Voxel>(w: &mut impl Write, v: &Volume<T>, signed: bool) -> std::io::Result<()> {
    let size = T::TYPE.size();
    let mut buf = vec![0u8; size * (1 << 16)];
    for chunk in v.data().chunks(1 << 16) {
        let out = &mut buf[..chunk.len() * size];
        for (x, o) in chunk.iter().zip(out.chunks_exact_mut(size)) {
            x.write_le(o);
        }
        if signed {
            for o in out.chunks_exact_mut(size) {
                o[size - 1] ^= 0x80;
            }
        }
        w.write_all(out)?;
    }
    Ok(())
}

/// Write `volume` as MetaImage: `.mha` (one file) or `.mhd` (header, and the data in a `.raw`
/// beside it). See the [module docs](self).
pub fn write_metaimage(path: &Path, volume: &AnyVolume) -> Result<(), VolumeError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let detached = if name.ends_with(".mhd") {
        true
    } else if name.ends_with(".mha") {
        false
    } else {
        return Err(format_err(
            path,
            "a MetaImage file must be named .mha (one file) or .mhd (header and .raw)",
        ));
    };
    let t = match volume.meta().file_type {
        FileType::I8 => FileType::I8,
        FileType::I16 => FileType::I16,
        _ => FileType::of(volume.voxel_type()),
    };
    let flip = matches!(t, FileType::I8 | FileType::I16);
    let data = |w: &mut std::io::BufWriter<std::fs::File>| crate::with_volume!(volume, v => write_samples(w, v, flip));
    if detached {
        let (raw, raw_name) = super::raw_beside(path);
        super::write_atomically(&raw, data)?;
        let text = header_text(volume, t, &raw_name);
        super::write_atomically(path, |w| w.write_all(text.as_bytes()))
    } else {
        let text = header_text(volume, t, "LOCAL");
        super::write_atomically(path, |w| {
            w.write_all(text.as_bytes())?;
            data(w)
        })
    }
}
