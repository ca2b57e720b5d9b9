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

use super::error::{excerpt, format_err};
use std::io::{BufRead, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use super::{
    check_dims_of, read_converted, AnyVolume, FileType, Volume, VolumeError, VolumeMeta, Voxel,
};

/// The longest MetaImage header [`read_metaimage`] accepts, in bytes.
pub const MAX_HEADER_BYTES: u64 = 1 << 16;

/// The header's keys (lower case) and values, and where the header ends.
struct Fields {
    fields: Vec<(String, String)>,
    /// Bytes up to and including the `ElementDataFile` line.
    len: u64,
}

impl Fields {
    fn get(&self, key: &str) -> Option<&str> {
        self.fields
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }
    /// The value of the first of `keys` given.
    fn any(&self, keys: &[&str]) -> Option<&str> {
        keys.iter().find_map(|k| self.get(k))
    }
}

fn read_fields(path: &Path) -> Result<Fields, VolumeError> {
    let file = std::fs::File::open(path).map_err(|e| VolumeError::io(path, e))?;
    let mut reader = std::io::BufReader::new(file).take(MAX_HEADER_BYTES);
    let mut fields = Fields {
        fields: Vec::new(),
        len: 0,
    };
    let mut line = Vec::new();
    for number in 1.. {
        line.clear();
        let n = reader
            .read_until(b'\n', &mut line)
            .map_err(|e| VolumeError::io(path, e))?;
        fields.len += n as u64;
        if n == 0 {
            if number == 1 {
                return Err(format_err(path, "not a MetaImage file: the file is empty"));
            }
            if fields.len >= MAX_HEADER_BYTES {
                return Err(format_err(
                    path,
                    format!(
                        "MetaImage header is longer than {MAX_HEADER_BYTES} bytes without an \
                         `ElementDataFile` line; refusing to read further"
                    ),
                ));
            }
            return Err(format_err(
                path,
                "MetaImage header ends without the `ElementDataFile` line (the last key, \
                 which says where the data is)",
            ));
        }
        let text = std::str::from_utf8(&line)
            .ok()
            .map(|t| t.trim_end_matches(['\n', '\r']));
        let Some((key, value)) = text.and_then(|t| t.split_once('=')) else {
            if number == 1 {
                return Err(format_err(
                    path,
                    "not a MetaImage file: the first line is not a `Key = Value` line",
                ));
            }
            if text.is_some_and(|t| t.trim().is_empty()) {
                continue;
            }
            return Err(format_err(
                path,
                format!(
                    "MetaImage header line {number} is not a `Key = Value` line (`{}`)",
                    excerpt(&String::from_utf8_lossy(&line))
                ),
            ));
        };
        let key = key.trim().to_ascii_lowercase();
        let value = value.trim().to_string();
        if number == 1 && (key.is_empty() || !key.chars().all(|c| c.is_ascii_alphanumeric())) {
            return Err(format_err(
                path,
                "not a MetaImage file: the first line is not a `Key = Value` line",
            ));
        }
        if fields.get(&key).is_some() {
            return Err(format_err(
                path,
                format!("MetaImage key `{key}` appears twice"),
            ));
        }
        let last = key == "elementdatafile";
        fields.fields.push((key, value));
        if last {
            return Ok(fields);
        }
    }
    unreachable!("the loop returns")
}

fn numbers<const N: usize>(path: &Path, key: &str, value: &str) -> Result<[f64; N], VolumeError> {
    let tokens: Vec<&str> = value.split_whitespace().collect();
    if tokens.len() != N {
        return Err(format_err(
            path,
            format!(
                "MetaImage `{key}` has {} values (`{}`), expected {N}",
                tokens.len(),
                excerpt(value)
            ),
        ));
    }
    let mut out = [0.0; N];
    for (o, t) in out.iter_mut().zip(&tokens) {
        *o = t
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| {
                format_err(
                    path,
                    format!("MetaImage `{key}`: `{}` is not a finite number", excerpt(t)),
                )
            })?;
    }
    Ok(out)
}

fn boolean(path: &Path, key: &str, value: Option<&str>) -> Result<bool, VolumeError> {
    match value.map(str::to_ascii_lowercase).as_deref() {
        None | Some("false") | Some("0") => Ok(false),
        Some("true") | Some("1") => Ok(true),
        Some(v) => Err(format_err(
            path,
            format!(
                "MetaImage `{key}`: `{}` is neither True nor False",
                excerpt(v)
            ),
        )),
    }
}

fn element_type(path: &Path, value: &str) -> Result<FileType, VolumeError> {
    Ok(match value.to_ascii_uppercase().as_str() {
        "MET_UCHAR" => FileType::U8,
        "MET_CHAR" => FileType::I8,
        "MET_USHORT" => FileType::U16,
        "MET_SHORT" => FileType::I16,
        "MET_UINT" => FileType::U32,
        "MET_INT" => FileType::I32,
        "MET_FLOAT" => FileType::F32,
        "MET_DOUBLE" => FileType::F64,
        _ => {
            return Err(VolumeError::UnknownType {
                path: path.to_path_buf(),
                name: value.to_string(),
            })
        }
    })
}

fn met_name(t: FileType) -> &'static str {
    match t {
        FileType::U8 => "MET_UCHAR",
        FileType::I8 => "MET_CHAR",
        FileType::U16 => "MET_USHORT",
        FileType::I16 => "MET_SHORT",
        FileType::U32 => "MET_UINT",
        FileType::I32 => "MET_INT",
        FileType::F32 => "MET_FLOAT",
        FileType::F64 => "MET_DOUBLE",
    }
}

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
    let tokens: Vec<&str> = size_text.split_whitespace().collect();
    if tokens.len() != 3 {
        return Err(format_err(
            path,
            format!(
                "MetaImage `DimSize` has {} values (`{}`) but NDims is 3",
                tokens.len(),
                excerpt(size_text)
            ),
        ));
    }
    let mut sizes = [0u64; 3];
    for (s, tok) in sizes.iter_mut().zip(&tokens) {
        *s = tok.parse().map_err(|_| {
            format_err(
                path,
                format!(
                    "MetaImage `DimSize`: `{}` is not a whole number",
                    excerpt(tok)
                ),
            )
        })?;
    }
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

/// The header text of a volume (up to and including the `ElementDataFile` line).
fn header_text(v: &AnyVolume, t: FileType, data_file: &str) -> String {
    let d = v.dims();
    let s = v.spacing();
    let meta = v.meta();
    let mut h = String::from("ObjectType = Image\nNDims = 3\n");
    h += &format!("DimSize = {} {} {}\n", d[0], d[1], d[2]);
    h += &format!("ElementType = {}\n", met_name(t));
    h += &format!("ElementSpacing = {} {} {}\n", s[0], s[1], s[2]);
    if meta.placed {
        let o = meta.origin;
        h += &format!("Offset = {} {} {}\n", o[0], o[1], o[2]);
        let len = meta.spacing();
        let m = &meta.directions;
        let mut tm = Vec::new();
        for c in 0..3 {
            for row in m {
                tm.push(format!("{}", row[c] / len[c]));
            }
        }
        h += &format!("TransformMatrix = {}\n", tm.join(" "));
    }
    h += "BinaryData = True\nBinaryDataByteOrderMSB = False\nCompressedData = False\n";
    h += &format!("ElementDataFile = {data_file}\n");
    h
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
        let raw = path.with_extension("raw");
        let raw_name = raw
            .file_name()
            .unwrap_or_default()
            .to_string_lossy()
            .into_owned();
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

#[cfg(test)]
mod tests {
    use super::*;

    fn volume_u16() -> AnyVolume {
        let mut v =
            Volume::<u16>::from_fn([5, 4, 3], |i, j, k| (i * 300 + j * 70 + k * 9000) as u16)
                .unwrap();
        v.set_spacing([0.5, 1.0, 2.5]).unwrap();
        v.into()
    }

    fn samples(v: &AnyVolume) -> Vec<f32> {
        crate::with_volume!(v, v => v.data().iter().map(|x| x.to_f32()).collect())
    }

    #[test]
    fn round_trip_mha_and_mhd_for_every_stored_type() {
        let dir = tempfile::tempdir().unwrap();
        let u16v = volume_u16();
        let u8v: AnyVolume = Volume::<u8>::from_fn([3, 3, 2], |i, j, k| (i + 3 * j + 9 * k) as u8)
            .unwrap()
            .into();
        let f32v: AnyVolume =
            Volume::<f32>::from_fn([2, 3, 4], |i, j, k| i as f32 - 0.25 * (j * k) as f32)
                .unwrap()
                .into();
        for v in [u8v, u16v, f32v] {
            for name in ["v.mha", "v.mhd"] {
                let p = dir.path().join(name);
                write_metaimage(&p, &v).unwrap();
                let back = read_metaimage(&p).unwrap();
                assert_eq!(back.voxel_type(), v.voxel_type());
                assert_eq!(back.dims(), v.dims());
                assert_eq!(back.spacing(), v.spacing());
                assert_eq!(samples(&back), samples(&v));
                assert!(!back.meta().placed);
            }
        }
        assert!(dir.path().join("v.raw").exists());
    }

    #[test]
    fn signed_and_placed_volumes_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("ct.mha");
        // Hand-written: MET_SHORT big-endian, an offset and a rotation.
        let values: Vec<i16> = (0..24).map(|i| i * 100 - 1000).collect();
        let mut bytes =
            b"ObjectType = Image\nNDims = 3\nDimSize = 2 3 4\nElementType = MET_SHORT\n\
            ElementSpacing = 1 2 3\nOffset = -5 6.5 7\nTransformMatrix = 0 1 0 -1 0 0 0 0 1\n\
            BinaryData = True\nBinaryDataByteOrderMSB = True\nElementDataFile = LOCAL\n"
                .to_vec();
        for v in &values {
            bytes.extend_from_slice(&v.to_be_bytes());
        }
        std::fs::write(&p, &bytes).unwrap();
        let v = read_metaimage(&p).unwrap();
        assert_eq!(v.meta().file_type, FileType::I16);
        let want: Vec<f32> = values.iter().map(|&x| x as f32 + 32768.0).collect();
        assert_eq!(samples(&v), want);
        let m = v.meta().clone();
        assert_eq!(m.origin, [-5.0, 6.5, 7.0]);
        assert_eq!(
            m.directions,
            [[0.0, -2.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 3.0]]
        );
        // Written back: still MET_SHORT, the same values and placement.
        let q = dir.path().join("back.mha");
        write_metaimage(&q, &v).unwrap();
        let text = std::fs::read(&q).unwrap();
        assert!(String::from_utf8_lossy(&text).contains("ElementType = MET_SHORT"));
        let back = read_metaimage(&q).unwrap();
        assert_eq!(samples(&back), want);
        assert_eq!(back.meta(), &m);
    }

    #[test]
    fn compressed_and_header_size() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("z.mha");
        let data: Vec<u8> = (0..24u8).collect();
        let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
        z.write_all(&data).unwrap();
        let stream = z.finish().unwrap();
        let head = "NDims = 3\nDimSize = 2 3 4\nElementType = MET_UCHAR\nCompressedData = True\n\
                    CompressedDataSize = 10\nElementDataFile = LOCAL\n";
        let mut bytes = head.as_bytes().to_vec();
        bytes.extend_from_slice(&stream);
        std::fs::write(&p, &bytes).unwrap();
        assert_eq!(
            samples(&read_metaimage(&p).unwrap()),
            data.iter().map(|&x| x as f32).collect::<Vec<_>>()
        );
        // Cut or too long: errors naming the file.
        std::fs::write(&p, &bytes[..bytes.len() - 3]).unwrap();
        let e = read_metaimage(&p).unwrap_err().to_string();
        assert!(e.contains("z.mha") && e.contains("ends early"), "{e}");
        let mut long = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
        long.write_all(&[0u8; 25]).unwrap();
        let mut bytes = head.as_bytes().to_vec();
        bytes.extend_from_slice(&long.finish().unwrap());
        std::fs::write(&p, &bytes).unwrap();
        let e = read_metaimage(&p).unwrap_err().to_string();
        assert!(e.contains("more than the 24 bytes"), "{e}");
        // A detached file with a header of its own, skipped by HeaderSize.
        let h = dir.path().join("d.mhd");
        std::fs::write(
            &h,
            "NDims = 3\nDimSize = 2 3 4\nElementType = MET_UCHAR\nHeaderSize = 5\nElementDataFile = d.dat\n",
        )
        .unwrap();
        let mut raw = vec![9u8; 5];
        raw.extend_from_slice(&data);
        std::fs::write(dir.path().join("d.dat"), &raw).unwrap();
        assert_eq!(samples(&read_metaimage(&h).unwrap())[23], 23.0);
        std::fs::write(dir.path().join("d.dat"), &raw[..20]).unwrap();
        let e = read_metaimage(&h).unwrap_err().to_string();
        assert!(
            e.contains("d.dat") && e.contains("d.mhd") && e.contains("needs"),
            "{e}"
        );
    }

    #[test]
    fn bad_headers_are_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("b.mha");
        let ok = "NDims = 3\nDimSize = 2 3 4\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n";
        for (text, needle) in [
            ("", "not a MetaImage file"),
            ("\u{1}\u{2}binary junk\n", "not a MetaImage file"),
            ("NRRD0004\ntype: uchar\n", "not a MetaImage file"),
            ("NDims = 3\nDimSize = 2 3 4\n", "ElementDataFile"),
            ("NDims = 2\nDimSize = 2 3\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n", "only 3-D"),
            ("NDims = 3\nDimSize = 2 3 4\nElementType = MET_LONG_LONG\nElementDataFile = LOCAL\n", "MET_LONG_LONG"),
            ("NDims = 3\nDimSize = 2 1 4\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n", "at least 2"),
            ("NDims = 3\nDimSize = 99999 99999 99999\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n", "needs"),
            ("NDims = 3\nNDims = 3\nElementDataFile = LOCAL\n", "twice"),
            ("NDims = 3\nDimSize = 2 3 4\nElementType = MET_UCHAR\nElementSpacing = 1 0 1\nElementDataFile = LOCAL\n", "zero"),
            ("NDims = 3\nDimSize = 2 3 4\nElementType = MET_UCHAR\nBinaryData = False\nElementDataFile = LOCAL\n", "ASCII"),
            ("NDims = 3\nDimSize = 2 3 4\nElementType = MET_UCHAR\nTransformMatrix = 0 0 0 0 0 0 0 0 0\nElementDataFile = LOCAL\n", "singular"),
            ("NDims = 3\nDimSize = 2 3 4\nElementType = MET_UCHAR\nElementDataFile = LIST\n", "several"),
            ("NDims = 3\nDimSize = 2 3 4\nElementType = MET_UCHAR\nElementDataFile = missing.raw\n", "missing.raw"),
            (ok, "needs"),
        ] {
            std::fs::write(&p, text).unwrap();
            let e = read_metaimage(&p).unwrap_err().to_string();
            assert!(e.contains("b.mha") || e.contains("missing.raw"), "{e}");
            assert!(e.contains(needle), "{text:?}: {e}");
        }
        // A header without an end, longer than the bound.
        let endless: String = (0..10_000).map(|i| format!("Key{i} = x\n")).collect();
        std::fs::write(&p, endless).unwrap();
        let e = read_metaimage(&p).unwrap_err().to_string();
        assert!(e.contains("longer than"), "{e}");
    }
}
