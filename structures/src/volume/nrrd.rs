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
//!   such as `content`, `kinds`, `space`, `space origin`, `labels` or `units`, are ignored).
//!   A field given twice is an error.
//! * `type`: every NRRD spelling of uint8 (`uchar`, `unsigned char`, `uint8`, `uint8_t`),
//!   uint16 (`ushort`, `unsigned short`, `unsigned short int`, `uint16`, `uint16_t`) and `float`.
//!   Any other type (signed integers, 32/64-bit integers, `double`, `block`) is
//!   [`VolumeError::UnknownType`] naming it.
//! * `dimension: 3` only, with three `sizes` (each at least 2, see [`check_dims`]).
//! * `endian: little | big` (required for 16- and 32-bit types, as the format demands).
//! * `encoding: raw`, or `gzip`/`gz` (a single gzip member, decoded with `flate2`). `ascii`,
//!   `hex`, `bzip2` and other encodings are rejected.
//! * `spacings` (`nan` entries mean unknown → 1; negative values are taken as their absolute
//!   value, since a volume has no axis flips; zero is an error) and `space directions` (the
//!   spacing of an axis is the length of its vector; `none` → the axis's `spacings` entry or 1).
//!   When both are given, `space directions` wins. Without either, the spacing is 1.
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

use std::io::{BufRead, Read, Seek, SeekFrom, Write};
use std::marker::PhantomData;
use std::path::{Path, PathBuf};

use super::{
    check_dims, check_dims_of, finish_gzip, map_file, read_samples, skip_bytes, stream_err,
    temp_name, AnyVolume, Volume, VolumeError, Voxel, VoxelType,
};

const LIST_UNSUPPORTED: &str =
    "NRRD field `data file`: the `LIST` form (several data files) is not supported";

/// The longest NRRD header [`read_nrrd`] accepts, in bytes.
pub const MAX_HEADER_BYTES: u64 = 1 << 20;

/// Header bytes of an attached `.nrrd` written by [`NrrdWriter`]: one page.
pub const ATTACHED_HEADER_BYTES: usize = 4096;

fn nrrd_type(t: super::VoxelType) -> &'static str {
    match t {
        super::VoxelType::U8 => "uint8",
        super::VoxelType::U16 => "uint16",
        super::VoxelType::F32 => "float",
    }
}

/// Writes a volume slab by slab (x fastest), so a volume larger than memory can be made.
/// Data goes to a temporary name; [`NrrdWriter::finish`] checks the sample count and renames.
pub struct NrrdWriter<T: Voxel> {
    /// Final path of the file that holds the voxels.
    data_path: PathBuf,
    data_tmp: PathBuf,
    /// For a detached header: the final header path and its contents.
    detached: Option<(PathBuf, String)>,
    out: std::io::BufWriter<std::fs::File>,
    expected: u64,
    written: u64,
    buf: Vec<u8>,
    _t: PhantomData<T>,
}

/// The NRRD header text for a volume (without the blank line that ends it).
pub fn header_text(
    voxel: super::VoxelType,
    dims: [usize; 3],
    spacing: [f32; 3],
    data_file: Option<&str>,
) -> String {
    let mut h = String::from("NRRD0004\n# written by isoaccel\n");
    h += &format!("type: {}\n", nrrd_type(voxel));
    h += "dimension: 3\n";
    h += &format!("sizes: {} {} {}\n", dims[0], dims[1], dims[2]);
    h += &format!("spacings: {} {} {}\n", spacing[0], spacing[1], spacing[2]);
    if voxel.size() > 1 {
        h += "endian: little\n";
    }
    h += "encoding: raw\n";
    if let Some(f) = data_file {
        h += &format!("data file: {f}\n");
    }
    h
}

impl<T: Voxel> NrrdWriter<T> {
    /// Start writing a volume of `dims` to `path` (`.nrrd`: attached header; `.nhdr`: detached
    /// header and a `.raw` file beside it).
    pub fn create(path: &Path, dims: [usize; 3], spacing: [f32; 3]) -> Result<Self, VolumeError> {
        let n = check_dims(dims.map(|d| d as u64), T::TYPE)? as u64;
        if !spacing.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(VolumeError::BadSpacing { spacing });
        }
        let is_detached = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("nhdr"));
        let (data_path, detached, prefix) = if is_detached {
            let data_path = path.with_extension("raw");
            let data_name = data_path
                .file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .into_owned();
            let text = header_text(T::TYPE, dims, spacing, Some(&data_name)) + "\n";
            (data_path, Some((path.to_path_buf(), text)), Vec::new())
        } else {
            let mut text = header_text(T::TYPE, dims, spacing, None);
            // A comment line of spaces pads the header, and the empty line that ends a NRRD
            // header follows it, so that the data starts exactly on a page boundary.
            let pad = ATTACHED_HEADER_BYTES - text.len() - 3;
            text.push('#');
            text.push_str(&" ".repeat(pad));
            text.push_str("\n\n");
            debug_assert_eq!(text.len(), ATTACHED_HEADER_BYTES);
            let bytes = text.into_bytes();
            (path.to_path_buf(), None, bytes)
        };
        let data_tmp = temp_name(&data_path);
        let file = std::fs::File::create(&data_tmp).map_err(|e| VolumeError::io(&data_tmp, e))?;
        let mut out = std::io::BufWriter::with_capacity(4 << 20, file);
        out.write_all(&prefix)
            .map_err(|e| VolumeError::io(&data_tmp, e))?;
        Ok(NrrdWriter {
            data_path,
            data_tmp,
            detached,
            out,
            expected: n,
            written: 0,
            buf: Vec::new(),
            _t: PhantomData,
        })
    }

    /// Append samples (x fastest). Writing more than the volume holds is an error.
    pub fn write(&mut self, samples: &[T]) -> Result<(), VolumeError> {
        if self.written + samples.len() as u64 > self.expected {
            return Err(VolumeError::Format {
                path: self.data_path.clone(),
                why: format!(
                    "writer given {} samples, the volume holds {}",
                    self.written + samples.len() as u64,
                    self.expected
                ),
            });
        }
        let s = T::TYPE.size();
        self.buf.resize(samples.len() * s, 0);
        for (v, out) in samples.iter().zip(self.buf.chunks_exact_mut(s)) {
            v.write_le(out);
        }
        self.out
            .write_all(&self.buf)
            .map_err(|e| VolumeError::io(&self.data_tmp, e))?;
        self.written += samples.len() as u64;
        Ok(())
    }

    /// Samples written so far.
    pub fn written(&self) -> u64 {
        self.written
    }

    /// Check that every sample was written, flush, and rename into place.
    pub fn finish(self) -> Result<(), VolumeError> {
        let NrrdWriter {
            data_path,
            data_tmp,
            detached,
            out,
            expected,
            written,
            ..
        } = self;
        let fail = |e: VolumeError| {
            let _ = std::fs::remove_file(&data_tmp);
            e
        };
        if written != expected {
            return Err(fail(VolumeError::Format {
                path: data_path.clone(),
                why: format!("writer finished after {written} of {expected} samples"),
            }));
        }
        let file = out
            .into_inner()
            .map_err(|e| fail(VolumeError::io(&data_tmp, e.into_error())))?;
        file.sync_all()
            .map_err(|e| fail(VolumeError::io(&data_tmp, e)))?;
        drop(file);
        std::fs::rename(&data_tmp, &data_path).map_err(|e| fail(VolumeError::io(&data_path, e)))?;
        if let Some((header_path, text)) = detached {
            super::write_atomically(&header_path, |w| w.write_all(text.as_bytes()))?;
        }
        Ok(())
    }
}

/// Write a whole volume as NRRD (see [`NrrdWriter`] for the layout).
pub fn write_nrrd<T: Voxel>(path: &Path, volume: &super::Volume<T>) -> Result<(), VolumeError> {
    let mut w = NrrdWriter::<T>::create(path, volume.dims(), volume.spacing())?;
    for chunk in volume.data().chunks(1 << 20) {
        w.write(chunk)?;
    }
    w.finish()
}

/// Read a NRRD file (attached or detached header). See the [module docs](self) for what is
/// supported.
pub fn read_nrrd(path: &Path) -> Result<AnyVolume, VolumeError> {
    let header = parse_header(path)?;
    match header.voxel {
        VoxelType::U8 => read_data::<u8>(path, &header).map(AnyVolume::U8),
        VoxelType::U16 => read_data::<u16>(path, &header).map(AnyVolume::U16),
        VoxelType::F32 => read_data::<f32>(path, &header).map(AnyVolume::F32),
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Encoding {
    Raw,
    Gzip,
}

/// What a NRRD header says about its volume.
#[derive(Debug)]
struct Header {
    voxel: VoxelType,
    dims: [usize; 3],
    spacing: [f32; 3],
    little_endian: bool,
    encoding: Encoding,
    /// The detached data file, resolved against the header's folder.
    data_file: Option<PathBuf>,
    line_skip: u64,
    /// `-1`: the data ends the file.
    byte_skip: i64,
    /// Bytes up to and including the empty line that ends the header (where attached data
    /// starts); `None` when the header ran to the end of the file.
    header_len: Option<u64>,
}

fn format_err(path: &Path, why: impl Into<String>) -> VolumeError {
    VolumeError::Format {
        path: path.to_path_buf(),
        why: why.into(),
    }
}

/// A short, printable excerpt of a header line for error messages.
fn excerpt(line: &str) -> String {
    let mut s: String = line.chars().take(60).collect();
    if s.len() < line.len() {
        s.push('…');
    }
    s.escape_debug().to_string()
}

/// The fields of a header, in file order, with their (1-based) line numbers.
struct Fields {
    fields: Vec<(String, String, usize)>,
}

impl Fields {
    fn get(&self, key: &str) -> Option<&str> {
        self.fields
            .iter()
            .find(|(k, _, _)| k == key)
            .map(|(_, v, _)| v.as_str())
    }

    fn required(&self, path: &Path, key: &str) -> Result<&str, VolumeError> {
        self.get(key).ok_or_else(|| {
            format_err(
                path,
                format!("NRRD header lacks the required field `{key}`"),
            )
        })
    }
}

/// Canonical name of a field identifier (lower case, single spaces, aliases merged).
fn canonical_key(key: &str) -> String {
    let key = key
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
        .to_ascii_lowercase();
    match key.as_str() {
        "datafile" => "data file".to_string(),
        "lineskip" => "line skip".to_string(),
        "byteskip" => "byte skip".to_string(),
        _ => key,
    }
}

/// Read the header lines: at most [`MAX_HEADER_BYTES`], never the data.
fn read_fields(path: &Path) -> Result<(Fields, Option<u64>), VolumeError> {
    let file = std::fs::File::open(path).map_err(|e| VolumeError::io(path, e))?;
    let mut reader = std::io::BufReader::new(file);
    let mut consumed: u64 = 0;
    let mut fields = Fields { fields: Vec::new() };
    let mut line = Vec::new();
    let mut number = 0usize;
    loop {
        let too_long = || {
            format_err(
                path,
                format!(
                    "NRRD header is longer than {MAX_HEADER_BYTES} bytes without ending \
                     (no empty line found); refusing to read further"
                ),
            )
        };
        if consumed >= MAX_HEADER_BYTES {
            return Err(too_long());
        }
        line.clear();
        let limit = MAX_HEADER_BYTES - consumed;
        let n = (&mut reader)
            .take(limit)
            .read_until(b'\n', &mut line)
            .map_err(|e| VolumeError::io(path, e))?;
        consumed += n as u64;
        number += 1;
        let complete = line.last() == Some(&b'\n');
        if !complete && consumed >= MAX_HEADER_BYTES {
            return Err(too_long());
        }
        if n == 0 {
            if number == 1 {
                return Err(format_err(path, "empty file: no NRRD magic line"));
            }
            // End of file without the empty line.
            return Ok((fields, None));
        }
        if complete {
            line.pop();
        }
        if line.last() == Some(&b'\r') {
            line.pop();
        }
        let text = std::str::from_utf8(&line).map_err(|_| {
            if number == 1 {
                format_err(
                    path,
                    "not a NRRD file: the first line is not the NRRD000x magic",
                )
            } else {
                format_err(
                    path,
                    format!(
                        "NRRD header line {number} is not text (is the empty line that ends \
                         the header missing?)"
                    ),
                )
            }
        })?;
        if number == 1 {
            let ok = text.len() == 8
                && text.starts_with("NRRD000")
                && text.as_bytes()[7].is_ascii_digit()
                && text.as_bytes()[7] != b'0';
            if !ok {
                return Err(format_err(
                    path,
                    format!(
                        "not a NRRD file: the first line is `{}`, not the NRRD000x magic",
                        excerpt(text)
                    ),
                ));
            }
        } else if text.is_empty() {
            return Ok((fields, Some(consumed)));
        } else if text.starts_with('#') {
            // A comment.
        } else {
            let pair = text.find(":=");
            let field = text
                .find(": ")
                .or_else(|| text.ends_with(':').then(|| text.len() - 1));
            match (field, pair) {
                (Some(f), p) if p.is_none_or(|p| f < p) => {
                    let key = canonical_key(&text[..f]);
                    let value = text[f + 1..].trim().to_string();
                    if let Some((_, _, first)) = fields.fields.iter().find(|(k, _, _)| *k == key) {
                        return Err(format_err(
                            path,
                            format!(
                                "NRRD field `{key}` appears twice (lines {first} and {number})"
                            ),
                        ));
                    }
                    if key == "data file" && value.split_whitespace().next() == Some("LIST") {
                        // The file names follow, one a line: stop before reading them.
                        return Err(format_err(path, LIST_UNSUPPORTED));
                    }
                    fields.fields.push((key, value, number));
                }
                (_, Some(_)) => {
                    // A key/value pair: not needed for the volume.
                }
                _ => {
                    return Err(format_err(
                        path,
                        format!(
                            "NRRD header line {number} (`{}`) is neither a `field: value` line, \
                             a `key:=value` pair nor a comment (is the empty line that ends \
                             the header missing?)",
                            excerpt(text)
                        ),
                    ))
                }
            }
        }
        if !complete {
            return Ok((fields, None));
        }
    }
}

fn voxel_type(path: &Path, value: &str) -> Result<VoxelType, VolumeError> {
    let norm = value
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
        .to_ascii_lowercase();
    match norm.as_str() {
        "uchar" | "unsigned char" | "uint8" | "uint8_t" => Ok(VoxelType::U8),
        "ushort" | "unsigned short" | "unsigned short int" | "uint16" | "uint16_t" => {
            Ok(VoxelType::U16)
        }
        "float" => Ok(VoxelType::F32),
        _ => Err(VolumeError::UnknownType {
            path: path.to_path_buf(),
            name: value.to_string(),
        }),
    }
}

/// Parse one spacing entry of `spacings`: `None` for `nan` (unknown).
fn parse_spacing(path: &Path, token: &str) -> Result<Option<f32>, VolumeError> {
    if token.eq_ignore_ascii_case("nan") {
        return Ok(None);
    }
    let v: f64 = token.parse().map_err(|_| {
        format_err(
            path,
            format!(
                "NRRD field `spacings`: `{}` is not a number",
                excerpt(token)
            ),
        )
    })?;
    let v = v.abs() as f32;
    if !(v.is_finite() && v > 0.0) {
        return Err(format_err(
            path,
            format!("NRRD field `spacings`: `{token}` is not a usable spacing (zero or infinite)"),
        ));
    }
    Ok(Some(v))
}

/// Parse `space directions`: one vector `(a,b,c)` or `none` per axis; returns each vector's
/// length (`None` for `none`).
fn parse_directions(path: &Path, value: &str) -> Result<Vec<Option<f32>>, VolumeError> {
    let bad = |why: String| format_err(path, format!("NRRD field `space directions`: {why}"));
    let mut out = Vec::new();
    let mut components = None;
    let mut rest = value.trim_start();
    while !rest.is_empty() {
        if let Some(after) = rest.strip_prefix('(') {
            let close = after
                .find(')')
                .ok_or_else(|| bad(format!("`{}` lacks its closing `)`", excerpt(rest))))?;
            let inner = &after[..close];
            let mut sum = 0.0f64;
            let mut count = 0;
            for c in inner.split(',') {
                let c = c.trim();
                let v: f64 = c
                    .parse()
                    .map_err(|_| bad(format!("`{}` is not a number", excerpt(c))))?;
                if !v.is_finite() {
                    return Err(bad(format!("component `{c}` is not finite")));
                }
                sum += v * v;
                count += 1;
            }
            if *components.get_or_insert(count) != count {
                return Err(bad(
                    "vectors have different numbers of components".to_string()
                ));
            }
            let len = sum.sqrt() as f32;
            if !(len.is_finite() && len > 0.0) {
                return Err(bad(format!("vector `({inner})` has zero length")));
            }
            out.push(Some(len));
            rest = after[close + 1..].trim_start();
        } else if rest.len() >= 4 && rest[..4].eq_ignore_ascii_case("none") {
            out.push(None);
            rest = rest[4..].trim_start();
        } else {
            return Err(bad(format!(
                "expected `(x,y,z)` or `none`, found `{}`",
                excerpt(rest)
            )));
        }
    }
    Ok(out)
}

fn parse_header(path: &Path) -> Result<Header, VolumeError> {
    let (fields, header_len) = read_fields(path)?;

    let voxel = voxel_type(path, fields.required(path, "type")?)?;

    let dimension = fields.required(path, "dimension")?;
    let dimension: u64 = dimension.parse().map_err(|_| {
        format_err(
            path,
            format!(
                "NRRD field `dimension`: `{}` is not a whole number",
                excerpt(dimension)
            ),
        )
    })?;
    if dimension != 3 {
        return Err(format_err(
            path,
            format!(
                "NRRD field `dimension` is {dimension}: only 3-dimensional scalar volumes are \
                 supported"
            ),
        ));
    }

    let sizes_text = fields.required(path, "sizes")?;
    let tokens: Vec<&str> = sizes_text.split_whitespace().collect();
    if tokens.len() != 3 {
        return Err(format_err(
            path,
            format!(
                "NRRD field `sizes` has {} entries (`{}`) but `dimension` is 3",
                tokens.len(),
                excerpt(sizes_text)
            ),
        ));
    }
    let mut sizes = [0u64; 3];
    for (s, t) in sizes.iter_mut().zip(&tokens) {
        *s = t.parse().map_err(|_| {
            format_err(
                path,
                format!("NRRD field `sizes`: `{}` is not a whole number", excerpt(t)),
            )
        })?;
    }
    check_dims_of(path, sizes, voxel)?;
    let dims = sizes.map(|s| s as usize);

    let encoding = fields.required(path, "encoding")?;
    let encoding = match encoding.to_ascii_lowercase().as_str() {
        "raw" => Encoding::Raw,
        "gzip" | "gz" => Encoding::Gzip,
        "ascii" | "text" | "txt" | "hex" | "bzip2" | "bz2" | "zrl" => {
            return Err(format_err(
                path,
                format!(
                    "NRRD field `encoding`: `{encoding}` is not supported (isoaccel reads raw \
                     and gzip)"
                ),
            ))
        }
        _ => {
            return Err(format_err(
                path,
                format!(
                    "NRRD field `encoding`: unknown encoding `{}`",
                    excerpt(encoding)
                ),
            ))
        }
    };

    let little_endian = match fields.get("endian") {
        Some(e) if e.eq_ignore_ascii_case("little") => true,
        Some(e) if e.eq_ignore_ascii_case("big") => false,
        Some(e) => {
            return Err(format_err(
                path,
                format!(
                    "NRRD field `endian`: `{}` is neither little nor big",
                    excerpt(e)
                ),
            ))
        }
        None if voxel.size() == 1 => true,
        None => {
            return Err(format_err(
                path,
                format!("NRRD header lacks the field `endian`, required for type {voxel}"),
            ))
        }
    };

    let mut spacing = [1.0f32; 3];
    if let Some(text) = fields.get("spacings") {
        let tokens: Vec<&str> = text.split_whitespace().collect();
        if tokens.len() != 3 {
            return Err(format_err(
                path,
                format!(
                    "NRRD field `spacings` has {} entries but `dimension` is 3",
                    tokens.len()
                ),
            ));
        }
        for (s, t) in spacing.iter_mut().zip(tokens) {
            if let Some(v) = parse_spacing(path, t)? {
                *s = v;
            }
        }
    }
    if let Some(text) = fields.get("space directions") {
        let lengths = parse_directions(path, text)?;
        if lengths.len() != 3 {
            return Err(format_err(
                path,
                format!(
                    "NRRD field `space directions` has {} entries but `dimension` is 3",
                    lengths.len()
                ),
            ));
        }
        for (s, l) in spacing.iter_mut().zip(lengths) {
            if let Some(l) = l {
                *s = l;
            }
        }
    }

    let data_file = match fields.get("data file") {
        None => None,
        Some(value) => {
            let tokens: Vec<&str> = value.split_whitespace().collect();
            if value.is_empty() {
                return Err(format_err(path, "NRRD field `data file` is empty"));
            }
            if tokens.len() >= 4 && tokens[0].contains('%') {
                return Err(format_err(
                    path,
                    format!(
                        "NRRD field `data file`: `{}` is a format string for several data files, \
                         which is not supported",
                        excerpt(value)
                    ),
                ));
            }
            let folder = path.parent().unwrap_or(Path::new(""));
            Some(folder.join(value))
        }
    };

    let line_skip = match fields.get("line skip") {
        None => 0,
        Some(v) => v.parse::<u64>().map_err(|_| {
            format_err(
                path,
                format!(
                    "NRRD field `line skip`: `{}` is not a whole number ≥ 0",
                    excerpt(v)
                ),
            )
        })?,
    };
    let byte_skip = match fields.get("byte skip") {
        None => 0,
        Some(v) => match v.parse::<i64>() {
            Ok(b) if b >= -1 => b,
            _ => {
                return Err(format_err(
                    path,
                    format!(
                        "NRRD field `byte skip`: `{}` is not -1 or a whole number ≥ 0",
                        excerpt(v)
                    ),
                ))
            }
        },
    };
    if byte_skip == -1 && encoding != Encoding::Raw {
        return Err(format_err(
            path,
            "NRRD field `byte skip` is -1, which is only valid with raw encoding",
        ));
    }

    if data_file.is_none() && header_len.is_none() {
        return Err(format_err(
            path,
            "NRRD header ends without the empty line that separates it from the data, and names \
             no `data file`",
        ));
    }

    Ok(Header {
        voxel,
        dims,
        spacing,
        little_endian,
        encoding,
        data_file,
        line_skip,
        byte_skip,
        header_len,
    })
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

fn read_data<T: Voxel>(header_path: &Path, h: &Header) -> Result<Volume<T>, VolumeError> {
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
    let n = check_dims_of(header_path, h.dims.map(|d| d as u64), T::TYPE)?;
    let expected = n as u64 * T::TYPE.size() as u64;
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
            if actual != expected {
                return Err(VolumeError::SizeMismatch {
                    path: path.to_path_buf(),
                    header: h.data_file.is_some().then(|| header_path.to_path_buf()),
                    dims: h.dims,
                    voxel: T::TYPE,
                    expected,
                    actual,
                });
            }
            if h.little_endian || T::TYPE.size() == 1 {
                let map = map_file(path, reader.get_ref())?;
                Volume::from_mmap(path, map, start as usize, h.dims, h.spacing)
            } else {
                reader
                    .seek(SeekFrom::Start(start))
                    .map_err(|e| VolumeError::io(path, e))?;
                let data = read_samples::<T>(path, &mut reader, n, false, true)?;
                Volume::from_vec_at(path, h.dims, h.spacing, data)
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
            let data = read_samples::<T>(path, &mut gz, n, h.little_endian, false)?;
            // Read on to the end of the stream: this checks the gzip CRC and length (a damaged
            // stream may well decompress to the right number of bytes, or to more).
            let extra = finish_gzip(path, &mut gz)?;
            if extra > 0 {
                return Err(format_err(
                    path,
                    format!(
                        "the gzip data decompresses to more than the {expected} bytes that NRRD \
                         fields `sizes` and `type` describe ({extra} more)"
                    ),
                ));
            }
            Volume::from_vec_at(path, h.dims, h.spacing, data)
        }
    }
}
