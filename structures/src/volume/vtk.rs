//! VTK image data, read-only: legacy `.vtk` (`DATASET STRUCTURED_POINTS`) and XML `.vti`
//! (`ImageData`). A small reader of our own (no XML library): what the VTK file-format
//! documentation specifies, restricted to one scalar volume.
//!
//! # Legacy `.vtk`
//!
//! Line 1 `# vtk DataFile Version x.y`, line 2 a title, line 3 `ASCII` or `BINARY`, then
//! `DATASET STRUCTURED_POINTS` and, in any order, `DIMENSIONS nx ny nz` (required),
//! `SPACING sx sy sz` (or its old name `ASPECT_RATIO`; default 1) and `ORIGIN x y z`
//! (default 0); then `POINT_DATA n` (n must be nx·ny·nz), `SCALARS name type [1]` and
//! `LOOKUP_TABLE name`, then the samples. Types: `unsigned_char`, `char`, `unsigned_short`,
//! `short`, `unsigned_int`, `int`, `float`, `double` (converted on load as [`FileType`] says);
//! 64-bit integers, several components, other datasets (`STRUCTURED_GRID`, …) and other
//! attributes before the scalars (`FIELD`, `VECTORS`, `CELL_DATA`) are refused. `BINARY` data is
//! big-endian, as the format specifies; `ASCII` data is whitespace-separated numbers (integers
//! must be whole and within their type). Only the first scalar array is read.
//!
//! # XML `.vti`
//!
//! `<VTKFile type="ImageData" byte_order=… header_type="UInt32|UInt64" compressor=…>`,
//! `<ImageData WholeExtent="x0 x1 y0 y1 z0 z1" Origin=… Spacing=… [Direction=…]>` with one
//! `<Piece>` covering the whole extent, and in its `<PointData>` the array named by its
//! `Scalars` attribute (else the first `<DataArray>`), of one component and type `Int8`,
//! `UInt8`, `Int16`, `UInt16`, `Int32`, `UInt32`, `Float32` or `Float64`. Its `format`:
//!
//! * `ascii`: whitespace-separated numbers inside the element;
//! * `binary`: base64 inside the element: a header (one `header_type` integer, the byte count)
//!   then the data; with `compressor="vtkZLibDataCompressor"` the header is
//!   `[blocks, block size, last block size, compressed size of each block]` and the data is one
//!   zlib stream per block. Header and data may be base64-encoded together or separately (we
//!   decode quartet by quartet, so padding may end either);
//! * `appended`: the same header and data at byte `offset` after the `_` that starts the
//!   `<AppendedData encoding="raw|base64">` section.
//!
//! The world position of point `(i, j, k)` of the extent is `Origin + Direction · (Spacing ∘
//! (i, j, k))`, so voxel (0, 0, 0) of the volume is at the extent's first point. `.vti` files
//! are read into memory whole (the file's length bounds what is read; every size in the file is
//! checked against it before the samples are allocated).

use std::io::{BufRead, Read};
use std::path::Path;

use super::{check_dims_of, read_converted, AnyVolume, FileType, VolumeError, VolumeMeta};

/// The longest legacy header (before the samples) [`read_vtk`] accepts.
pub const MAX_HEADER_BYTES: u64 = 1 << 16;

fn format_err(path: &Path, why: impl Into<String>) -> VolumeError {
    VolumeError::Format {
        path: path.to_path_buf(),
        why: why.into(),
    }
}

fn excerpt(s: &str) -> String {
    let mut e: String = s.chars().take(60).collect();
    if e.len() < s.len() {
        e.push('…');
    }
    e.escape_debug().to_string()
}

fn legacy_type(path: &Path, name: &str) -> Result<FileType, VolumeError> {
    Ok(match name.to_ascii_lowercase().as_str() {
        "unsigned_char" => FileType::U8,
        "char" => FileType::I8,
        "unsigned_short" => FileType::U16,
        "short" => FileType::I16,
        "unsigned_int" => FileType::U32,
        "int" => FileType::I32,
        "float" => FileType::F32,
        "double" => FileType::F64,
        _ => {
            return Err(VolumeError::UnknownType {
                path: path.to_path_buf(),
                name: name.to_string(),
            })
        }
    })
}

fn xml_type(path: &Path, name: &str) -> Result<FileType, VolumeError> {
    Ok(match name {
        "UInt8" => FileType::U8,
        "Int8" => FileType::I8,
        "UInt16" => FileType::U16,
        "Int16" => FileType::I16,
        "UInt32" => FileType::U32,
        "Int32" => FileType::I32,
        "Float32" => FileType::F32,
        "Float64" => FileType::F64,
        _ => {
            return Err(VolumeError::UnknownType {
                path: path.to_path_buf(),
                name: name.to_string(),
            })
        }
    })
}

fn parse_numbers<const N: usize>(
    path: &Path,
    what: &str,
    tokens: &[&str],
) -> Result<[f64; N], VolumeError> {
    if tokens.len() != N {
        return Err(format_err(
            path,
            format!("VTK {what} has {} values, expected {N}", tokens.len()),
        ));
    }
    let mut out = [0.0; N];
    for (o, t) in out.iter_mut().zip(tokens) {
        *o = t
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| {
                format_err(
                    path,
                    format!("VTK {what}: `{}` is not a finite number", excerpt(t)),
                )
            })?;
    }
    Ok(out)
}

fn dims_of(
    path: &Path,
    what: &str,
    v: [f64; 3],
    t: FileType,
) -> Result<([usize; 3], usize), VolumeError> {
    let mut d = [0u64; 3];
    for (o, x) in d.iter_mut().zip(v) {
        if !(x >= 0.0 && x.fract() == 0.0 && x < 1e15) {
            return Err(format_err(
                path,
                format!("VTK {what}: `{x}` is not a whole number ≥ 0"),
            ));
        }
        *o = x as u64;
    }
    let n = check_dims_of(path, d, t.stored())?;
    Ok((d.map(|x| x as usize), n))
}

fn check_spacing(path: &Path, s: [f64; 3]) -> Result<[f32; 3], VolumeError> {
    let out = s.map(|v| v.abs() as f32);
    if out.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
        return Err(format_err(
            path,
            format!("VTK spacing {s:?} holds a zero or infinite spacing"),
        ));
    }
    Ok(out)
}

/// ASCII numbers as the little-endian bytes of `t` (integers must be whole and in range).
/// With `rest_ok`, what follows the `n` samples is not read (other arrays of a legacy file).
fn ascii_bytes(
    path: &Path,
    text: &str,
    n: usize,
    t: FileType,
    rest_ok: bool,
) -> Result<Vec<u8>, VolumeError> {
    let mut out = Vec::new();
    let mut count = 0usize;
    for tok in text.split_ascii_whitespace() {
        if count == n && rest_ok {
            break;
        }
        if count == n {
            return Err(format_err(
                path,
                format!("VTK ASCII data holds more than the {n} samples the dimensions need"),
            ));
        }
        let bad = || {
            format_err(
                path,
                format!(
                    "VTK ASCII sample {count}: `{}` is not a {t} value",
                    excerpt(tok)
                ),
            )
        };
        let v: f64 = tok.parse().map_err(|_| bad())?;
        let (lo, hi) = match t {
            FileType::U8 => (0.0, 255.0),
            FileType::I8 => (-128.0, 127.0),
            FileType::U16 => (0.0, 65535.0),
            FileType::I16 => (-32768.0, 32767.0),
            FileType::U32 => (0.0, u32::MAX as f64),
            FileType::I32 => (i32::MIN as f64, i32::MAX as f64),
            FileType::F32 | FileType::F64 => (f64::NEG_INFINITY, f64::INFINITY),
        };
        let integer = !matches!(t, FileType::F32 | FileType::F64);
        if integer && !(v.fract() == 0.0 && v >= lo && v <= hi) {
            return Err(bad());
        }
        match t {
            FileType::U8 => out.push(v as u8),
            FileType::I8 => out.push(v as i8 as u8),
            FileType::U16 => out.extend_from_slice(&(v as u16).to_le_bytes()),
            FileType::I16 => out.extend_from_slice(&(v as i16).to_le_bytes()),
            FileType::U32 => out.extend_from_slice(&(v as u32).to_le_bytes()),
            FileType::I32 => out.extend_from_slice(&(v as i32).to_le_bytes()),
            FileType::F32 => out.extend_from_slice(&(v as f32).to_le_bytes()),
            FileType::F64 => out.extend_from_slice(&v.to_le_bytes()),
        }
        count += 1;
    }
    if count < n {
        return Err(VolumeError::Truncated {
            path: path.to_path_buf(),
            why: format!("VTK ASCII data holds {count} of {n} samples"),
        });
    }
    Ok(out)
}

/// Read a legacy `.vtk` STRUCTURED_POINTS file. See the [module docs](self).
pub fn read_vtk(path: &Path) -> Result<AnyVolume, VolumeError> {
    let file = std::fs::File::open(path).map_err(|e| VolumeError::io(path, e))?;
    let file_len = file.metadata().map_err(|e| VolumeError::io(path, e))?.len();
    let mut reader = std::io::BufReader::new(file);
    let mut consumed = 0u64;
    let mut line_no = 0usize;
    let mut next_line =
        |reader: &mut std::io::BufReader<std::fs::File>| -> Result<Option<String>, VolumeError> {
            loop {
                let mut line = Vec::new();
                let n = reader
                    .by_ref()
                    .take(MAX_HEADER_BYTES.saturating_sub(consumed))
                    .read_until(b'\n', &mut line)
                    .map_err(|e| VolumeError::io(path, e))?;
                consumed += n as u64;
                line_no += 1;
                if n == 0 {
                    if consumed >= MAX_HEADER_BYTES {
                        return Err(format_err(
                            path,
                            format!("VTK header is longer than {MAX_HEADER_BYTES} bytes"),
                        ));
                    }
                    return Ok(None);
                }
                let text = String::from_utf8(line).map_err(|_| {
                    if line_no == 1 {
                        format_err(
                            path,
                            "not a VTK file: the first line is not `# vtk DataFile Version`",
                        )
                    } else {
                        format_err(path, format!("VTK header line {line_no} is not text"))
                    }
                })?;
                let text = text.trim_end_matches(['\n', '\r']).to_string();
                // Blank lines between keywords are allowed (not before the title: line 2 is the title).
                if line_no > 2 && text.trim().is_empty() {
                    continue;
                }
                return Ok(Some(text));
            }
        };
    let eof = || format_err(path, "VTK header ends before the samples (truncated file?)");
    let first = next_line(&mut reader)?.unwrap_or_default();
    if !first
        .to_ascii_lowercase()
        .starts_with("# vtk datafile version")
    {
        return Err(format_err(
            path,
            format!(
                "not a VTK file: the first line is `{}`, not `# vtk DataFile Version x.y`",
                excerpt(&first)
            ),
        ));
    }
    let _title = next_line(&mut reader)?.ok_or_else(eof)?;
    let mode = next_line(&mut reader)?.ok_or_else(eof)?;
    let binary = match mode.trim().to_ascii_uppercase().as_str() {
        "ASCII" => false,
        "BINARY" => true,
        _ => {
            return Err(format_err(
                path,
                format!("VTK line 3 is `{}`, not ASCII or BINARY", excerpt(&mode)),
            ))
        }
    };
    let dataset = next_line(&mut reader)?.ok_or_else(eof)?;
    let words: Vec<&str> = dataset.split_whitespace().collect();
    if words.len() != 2 || !words[0].eq_ignore_ascii_case("DATASET") {
        return Err(format_err(
            path,
            format!(
                "VTK line 4 is `{}`, not `DATASET STRUCTURED_POINTS`",
                excerpt(&dataset)
            ),
        ));
    }
    if !words[1].eq_ignore_ascii_case("STRUCTURED_POINTS") {
        return Err(format_err(
            path,
            format!(
                "VTK dataset `{}` is not supported (only STRUCTURED_POINTS)",
                excerpt(words[1])
            ),
        ));
    }
    let (mut dims, mut spacing, mut origin) = (None, [1.0f64; 3], [0.0f64; 3]);
    let (t, n) = loop {
        let line = next_line(&mut reader)?.ok_or_else(eof)?;
        let w: Vec<&str> = line.split_whitespace().collect();
        match w[0].to_ascii_uppercase().as_str() {
            "DIMENSIONS" => dims = Some(parse_numbers::<3>(path, "DIMENSIONS", &w[1..])?),
            "SPACING" | "ASPECT_RATIO" => spacing = parse_numbers::<3>(path, "SPACING", &w[1..])?,
            "ORIGIN" => origin = parse_numbers::<3>(path, "ORIGIN", &w[1..])?,
            "POINT_DATA" => {
                let d = dims.ok_or_else(|| format_err(path, "VTK POINT_DATA comes before DIMENSIONS"))?;
                let count = parse_numbers::<1>(path, "POINT_DATA", &w[1..])?[0];
                let scalars = next_line(&mut reader)?.ok_or_else(eof)?;
                let s: Vec<&str> = scalars.split_whitespace().collect();
                if s.is_empty() || !s[0].eq_ignore_ascii_case("SCALARS") || s.len() < 3 {
                    return Err(format_err(path, format!("VTK point data `{}` is not `SCALARS name type`: only scalar data is supported", excerpt(&scalars))));
                }
                if s.len() > 3 && s[3] != "1" {
                    return Err(format_err(path, format!("VTK SCALARS has {} components: only 1 is supported", s[3])));
                }
                let t = legacy_type(path, s[2])?;
                let (dims, n) = dims_of(path, "DIMENSIONS", d, t)?;
                if count != n as f64 {
                    return Err(format_err(path, format!("VTK POINT_DATA {count} is not the {n} points of DIMENSIONS {dims:?}")));
                }
                let lut = next_line(&mut reader)?.ok_or_else(eof)?;
                if !lut.trim_start().to_ascii_uppercase().starts_with("LOOKUP_TABLE") {
                    return Err(format_err(path, format!("VTK SCALARS is followed by `{}`, not LOOKUP_TABLE", excerpt(&lut))));
                }
                break (t, (dims, n));
            }
            _ => {
                return Err(format_err(path, format!("VTK keyword `{}` is not supported in STRUCTURED_POINTS (expected DIMENSIONS, SPACING, ORIGIN or POINT_DATA)", excerpt(w[0]))))
            }
        }
    };
    let (dims, n) = n;
    let spacing32 = check_spacing(path, spacing)?;
    let mut meta = VolumeMeta::unplaced(t, spacing32);
    if origin != [0.0; 3] {
        meta.origin = origin;
        meta.placed = true;
    }
    let expected = n as u64 * t.size() as u64;
    let data = if binary {
        let available = file_len.saturating_sub(consumed);
        // Writers end the data with a newline; more than that is other data we do not read.
        if available < expected {
            return Err(VolumeError::SizeMismatch {
                path: path.to_path_buf(),
                header: None,
                dims,
                voxel: t,
                expected,
                actual: available,
            });
        }
        read_converted(path, &mut reader, n, t, false, true)?
    } else {
        let mut text = String::new();
        reader
            .read_to_string(&mut text)
            .map_err(|_| format_err(path, "VTK ASCII data is not text"))?;
        // Only the first array is read: what follows its samples is not.
        let bytes = ascii_bytes(path, &text, n, t, true)?;
        read_converted(path, &mut bytes.as_slice(), n, t, true, true)?
    };
    data.into_volume(path, dims, spacing32, meta)
}

// ---- XML .vti ----

/// An element's attributes, where it starts, where its start tag ends, and whether it is empty.
type Element<'a> = (Vec<(&'a str, &'a str)>, usize, usize, bool);

/// The attributes of the first element `<name …>` at or after `from`, and where its start tag
/// ends (after `>`), and whether it is empty (`/>`).
fn element<'a>(text: &'a str, name: &str, from: usize) -> Option<Element<'a>> {
    let mut at = from;
    loop {
        let i = text[at..].find(&format!("<{name}"))? + at;
        let after = i + 1 + name.len();
        let next = text[after..].chars().next()?;
        if !(next.is_whitespace() || next == '>' || next == '/') {
            at = after;
            continue;
        }
        let close = text[after..].find('>')? + after;
        let inner = &text[after..close];
        let empty = inner.ends_with('/');
        let inner = inner.trim_end_matches('/');
        let mut attrs = Vec::new();
        let mut rest = inner;
        while let Some(eq) = rest.find('=') {
            let key = rest[..eq].trim();
            let v = rest[eq + 1..].trim_start();
            let q = v.chars().next()?;
            if q != '"' && q != '\'' {
                return None;
            }
            let end = v[1..].find(q)? + 1;
            attrs.push((key, &v[1..end]));
            rest = &v[end + 1..];
        }
        return Some((attrs, i, close + 1, empty));
    }
}

fn attr<'a>(attrs: &[(&'a str, &'a str)], key: &str) -> Option<&'a str> {
    attrs.iter().find(|(k, _)| *k == key).map(|(_, v)| *v)
}

/// Base64 decoded quartet by quartet (padding may end any quartet; whitespace is skipped).
fn base64(path: &Path, text: &[u8], limit: usize) -> Result<Vec<u8>, VolumeError> {
    let val = |c: u8| -> Option<u8> {
        Some(match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            _ => return None,
        })
    };
    let mut out = Vec::new();
    let mut quad = [0u8; 4];
    let mut k = 0;
    for &c in text {
        if c.is_ascii_whitespace() {
            continue;
        }
        if out.len() >= limit {
            break;
        }
        quad[k] = c;
        k += 1;
        if k == 4 {
            k = 0;
            let pads = quad.iter().rev().take_while(|&&c| c == b'=').count();
            if pads > 2 {
                return Err(format_err(
                    path,
                    "VTK base64 data is damaged (a group of padding)",
                ));
            }
            let mut v = 0u32;
            for &c in &quad[..4 - pads] {
                let d = val(c).ok_or_else(|| {
                    format_err(
                        path,
                        format!("VTK base64 data holds `{}`", (c as char).escape_debug()),
                    )
                })?;
                v = (v << 6) | d as u32;
            }
            v <<= 6 * pads as u32;
            let b = v.to_be_bytes();
            out.extend_from_slice(&b[1..4 - pads]);
        }
    }
    Ok(out)
}

/// Little bytes reader for the headers of binary data arrays.
fn uint(bytes: &[u8], at: usize, wide: bool, le: bool) -> Option<u64> {
    let w = if wide { 8 } else { 4 };
    let b = bytes.get(at..at + w)?;
    Some(if wide {
        let a: [u8; 8] = b.try_into().ok()?;
        if le {
            u64::from_le_bytes(a)
        } else {
            u64::from_be_bytes(a)
        }
    } else {
        let a: [u8; 4] = b.try_into().ok()?;
        (if le {
            u32::from_le_bytes(a)
        } else {
            u32::from_be_bytes(a)
        }) as u64
    })
}

/// The data bytes of a binary array whose header starts `bytes` (raw bytes, already decoded
/// from base64 if it was).
fn binary_payload(
    path: &Path,
    bytes: &[u8],
    wide: bool,
    le: bool,
    zlib: bool,
    expected: u64,
) -> Result<Vec<u8>, VolumeError> {
    let w = if wide { 8 } else { 4 };
    let short = |what: &str| VolumeError::Truncated {
        path: path.to_path_buf(),
        why: format!("VTK binary data ends in its {what}"),
    };
    if !zlib {
        let len = uint(bytes, 0, wide, le).ok_or_else(|| short("header"))?;
        if len != expected {
            return Err(format_err(
                path,
                format!("VTK data array holds {len} bytes but the extent and type need {expected}"),
            ));
        }
        let data = bytes
            .get(w..w + len as usize)
            .ok_or_else(|| short("samples"))?;
        return Ok(data.to_vec());
    }
    let blocks = uint(bytes, 0, wide, le).ok_or_else(|| short("header"))?;
    let block = uint(bytes, w, wide, le).ok_or_else(|| short("header"))?;
    let last = uint(bytes, 2 * w, wide, le).ok_or_else(|| short("header"))?;
    let total = if blocks == 0 {
        0
    } else if last == 0 {
        blocks.saturating_mul(block)
    } else {
        (blocks - 1).saturating_mul(block).saturating_add(last)
    };
    if total != expected {
        return Err(format_err(path, format!("VTK compressed data array holds {total} bytes but the extent and type need {expected}")));
    }
    if blocks > bytes.len() as u64 {
        return Err(short("block table"));
    }
    let mut at = 3 * w + blocks as usize * w;
    let mut out = Vec::new();
    for b in 0..blocks as usize {
        let c = uint(bytes, 3 * w + b * w, wide, le).ok_or_else(|| short("block table"))?;
        let chunk = bytes
            .get(at..at.saturating_add(c as usize))
            .ok_or_else(|| short("compressed blocks"))?;
        at += c as usize;
        let want = if b + 1 == blocks as usize && last != 0 {
            last
        } else {
            block
        };
        let mut z = flate2::read::ZlibDecoder::new(chunk).take(want + 1);
        let before = out.len();
        z.read_to_end(&mut out)
            .map_err(|e| super::stream_err(path, e, &format!("in compressed block {b}")))?;
        if (out.len() - before) as u64 != want {
            return Err(VolumeError::Truncated {
                path: path.to_path_buf(),
                why: format!(
                    "compressed block {b} decompresses to {} of {want} bytes",
                    out.len() - before
                ),
            });
        }
    }
    Ok(out)
}

/// Read an XML `.vti` ImageData file. See the [module docs](self).
pub fn read_vti(path: &Path) -> Result<AnyVolume, VolumeError> {
    let bytes = std::fs::read(path).map_err(|e| VolumeError::io(path, e))?;
    // The XML part is text; appended raw data after `_` need not be.
    let text_end = find_bytes(&bytes, b"<AppendedData")
        .map(|i| find_bytes(&bytes[i..], b">").map_or(bytes.len(), |j| i + j + 1));
    let xml_len = text_end.unwrap_or(bytes.len());
    let text = std::str::from_utf8(&bytes[..xml_len])
        .map_err(|_| format_err(path, "not a VTK XML file: the XML is not text"))?;
    let not = || {
        format_err(
            path,
            "not a VTK XML ImageData file: no `<VTKFile type=\"ImageData\">` element",
        )
    };
    let (file_attrs, _, _, _) = element(text, "VTKFile", 0).ok_or_else(not)?;
    if attr(&file_attrs, "type") != Some("ImageData") {
        return Err(format_err(
            path,
            format!(
                "VTK XML file of type `{}`: only ImageData is supported",
                excerpt(attr(&file_attrs, "type").unwrap_or(""))
            ),
        ));
    }
    let le = match attr(&file_attrs, "byte_order") {
        None | Some("LittleEndian") => true,
        Some("BigEndian") => false,
        Some(o) => {
            return Err(format_err(
                path,
                format!(
                    "VTK byte_order `{}` is neither LittleEndian nor BigEndian",
                    excerpt(o)
                ),
            ))
        }
    };
    let wide = match attr(&file_attrs, "header_type") {
        None | Some("UInt32") => false,
        Some("UInt64") => true,
        Some(h) => {
            return Err(format_err(
                path,
                format!("VTK header_type `{}` is not UInt32 or UInt64", excerpt(h)),
            ))
        }
    };
    let zlib = match attr(&file_attrs, "compressor") {
        None | Some("") => false,
        Some("vtkZLibDataCompressor") => true,
        Some(c) => {
            return Err(format_err(
                path,
                format!(
                    "VTK compressor `{}` is not supported (only vtkZLibDataCompressor)",
                    excerpt(c)
                ),
            ))
        }
    };
    let (image, _, image_end, _) = element(text, "ImageData", 0)
        .ok_or_else(|| format_err(path, "VTK file has no <ImageData> element"))?;
    let tokens = |key: &str| attr(&image, key).map(|v| v.split_whitespace().collect::<Vec<_>>());
    let extent = parse_numbers::<6>(
        path,
        "WholeExtent",
        &tokens("WholeExtent")
            .ok_or_else(|| format_err(path, "VTK <ImageData> lacks WholeExtent"))?,
    )?;
    let origin = match tokens("Origin") {
        Some(t) => parse_numbers::<3>(path, "Origin", &t)?,
        None => [0.0; 3],
    };
    let spacing = match tokens("Spacing") {
        Some(t) => parse_numbers::<3>(path, "Spacing", &t)?,
        None => [1.0; 3],
    };
    let direction = match tokens("Direction") {
        Some(t) => Some(parse_numbers::<9>(path, "Direction", &t)?),
        None => None,
    };
    if let Some((piece, _, _, _)) = element(text, "Piece", image_end) {
        if let Some(e) = attr(&piece, "Extent") {
            let pe = parse_numbers::<6>(
                path,
                "Piece Extent",
                &e.split_whitespace().collect::<Vec<_>>(),
            )?;
            if pe != extent {
                return Err(format_err(path, "VTK file has a piece smaller than the whole extent: only one piece covering it is supported"));
            }
        }
    }
    let (pd, _, pd_end, pd_empty) = element(text, "PointData", image_end).ok_or_else(|| {
        format_err(
            path,
            "VTK file has no <PointData>: only point scalars are read",
        )
    })?;
    if pd_empty {
        return Err(format_err(path, "VTK <PointData> is empty"));
    }
    let wanted = attr(&pd, "Scalars");
    let pd_close = text[pd_end..]
        .find("</PointData>")
        .map_or(text.len(), |i| pd_end + i);
    let mut at = pd_end;
    let (arr, arr_end) = loop {
        let (a, start, end, _) = element(text, "DataArray", at)
            .filter(|(_, s, _, _)| *s < pd_close)
            .ok_or_else(|| {
                format_err(
                    path,
                    match wanted {
                        Some(w) => {
                            format!("VTK <PointData> has no DataArray named `{}`", excerpt(w))
                        }
                        None => "VTK <PointData> has no DataArray".to_string(),
                    },
                )
            })?;
        let _ = start;
        if wanted.is_none() || attr(&a, "Name") == wanted {
            break (a, end);
        }
        at = end;
    };
    let t = xml_type(path, attr(&arr, "type").unwrap_or("(none)"))?;
    if let Some(c) = attr(&arr, "NumberOfComponents") {
        if c != "1" {
            return Err(format_err(
                path,
                format!("VTK DataArray has {c} components: only 1 is supported"),
            ));
        }
    }
    let d = [
        extent[1] - extent[0] + 1.0,
        extent[3] - extent[2] + 1.0,
        extent[5] - extent[4] + 1.0,
    ];
    let (dims, n) = dims_of(path, "WholeExtent", d, t)?;
    let expected = n as u64 * t.size() as u64;
    let body = |end: usize| -> &str {
        let close = text[end..]
            .find("</DataArray>")
            .map_or(text.len(), |i| end + i);
        &text[end..close]
    };
    let (data, data_le) = match attr(&arr, "format").unwrap_or("ascii") {
        "ascii" => (ascii_bytes(path, body(arr_end), n, t, false)?, true),
        "binary" => {
            let raw = base64(path, body(arr_end).as_bytes(), usize::MAX)?;
            (binary_payload(path, &raw, wide, le, zlib, expected)?, le)
        }
        "appended" => {
            let offset: usize = attr(&arr, "offset")
                .and_then(|o| o.trim().parse().ok())
                .ok_or_else(|| {
                    format_err(path, "VTK appended DataArray lacks a whole-number offset")
                })?;
            let (app, _, app_end, _) = element(text, "AppendedData", 0).ok_or_else(|| {
                format_err(
                    path,
                    "VTK DataArray is appended but the file has no <AppendedData>",
                )
            })?;
            let start = bytes[app_end..]
                .iter()
                .position(|&b| b == b'_')
                .map(|i| app_end + i + 1)
                .ok_or_else(|| format_err(path, "VTK <AppendedData> lacks its `_` marker"))?;
            let from = start
                .checked_add(offset)
                .filter(|&f| f <= bytes.len())
                .ok_or_else(|| VolumeError::Truncated {
                    path: path.to_path_buf(),
                    why: format!("the appended offset {offset} passes the end of the file"),
                })?;
            match attr(&app, "encoding").unwrap_or("raw") {
                "raw" => (
                    binary_payload(path, &bytes[from..], wide, le, zlib, expected)?,
                    le,
                ),
                "base64" => {
                    let raw = base64(path, &bytes[from..], usize::MAX)?;
                    (binary_payload(path, &raw, wide, le, zlib, expected)?, le)
                }
                e => {
                    return Err(format_err(
                        path,
                        format!(
                            "VTK AppendedData encoding `{}` is not raw or base64",
                            excerpt(e)
                        ),
                    ))
                }
            }
        }
        f => {
            return Err(format_err(
                path,
                format!(
                    "VTK DataArray format `{}` is not ascii, binary or appended",
                    excerpt(f)
                ),
            ))
        }
    };
    let spacing32 = check_spacing(path, spacing)?;
    let mut meta = VolumeMeta::unplaced(t, spacing32);
    let m = direction.unwrap_or([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    // Direction is row-major: row r, column c at 3r + c; column c is the world direction of axis c.
    for r in 0..3 {
        for c in 0..3 {
            meta.directions[r][c] = m[3 * r + c] * spacing[c].abs();
        }
    }
    let first = [extent[0], extent[2], extent[4]];
    for ((o, start), row) in meta.origin.iter_mut().zip(origin).zip(meta.directions) {
        *o = start + (0..3).map(|c| row[c] * first[c]).sum::<f64>();
    }
    meta.placed = direction.is_some() || meta.origin != [0.0; 3];
    if meta.world_to_voxel([0.0; 3]).is_none() {
        return Err(format_err(path, "VTK Direction is singular"));
    }
    read_converted(path, &mut data.as_slice(), n, t, data_le, true)?
        .into_volume(path, dims, spacing32, meta)
}

fn find_bytes(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    const DIMS: [usize; 3] = [3, 2, 4];

    fn values() -> Vec<i16> {
        (0..24).map(|i| i * 37 - 400).collect()
    }

    fn stored(v: &AnyVolume) -> Vec<f64> {
        crate::with_volume!(v, v => v.data().iter().map(|x| crate::Voxel::to_f32(*x) as f64).collect())
    }

    fn want() -> Vec<f64> {
        values().iter().map(|&v| v as f64 + 32768.0).collect()
    }

    fn b64(bytes: &[u8]) -> String {
        const A: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
        let mut s = String::new();
        for c in bytes.chunks(3) {
            let v = (c[0] as u32) << 16
                | (*c.get(1).unwrap_or(&0) as u32) << 8
                | *c.get(2).unwrap_or(&0) as u32;
            for k in 0..4 {
                if k <= c.len() {
                    s.push(A[(v >> (18 - 6 * k) & 63) as usize] as char);
                } else {
                    s.push('=');
                }
            }
        }
        s
    }

    fn le_data() -> Vec<u8> {
        values().iter().flat_map(|v| v.to_le_bytes()).collect()
    }

    fn legacy(binary: bool) -> Vec<u8> {
        let mut b = format!(
            "# vtk DataFile Version 3.0\na test\n{}\nDATASET STRUCTURED_POINTS\nDIMENSIONS 3 2 4\n\
             ORIGIN 1 -2 3.5\nSPACING 0.5 1 2\nPOINT_DATA 24\nSCALARS ct short 1\nLOOKUP_TABLE default\n",
            if binary { "BINARY" } else { "ASCII" }
        )
        .into_bytes();
        if binary {
            for v in values() {
                b.extend_from_slice(&v.to_be_bytes());
            }
            b.push(b'\n');
        } else {
            let t: Vec<String> = values().iter().map(|v| v.to_string()).collect();
            b.extend_from_slice(t.join(" ").as_bytes());
            b.extend_from_slice(b"\nSCALARS other float\nLOOKUP_TABLE default\n1 2 3\n");
        }
        b
    }

    #[test]
    fn legacy_ascii_and_binary() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("v.vtk");
        for binary in [false, true] {
            std::fs::write(&p, legacy(binary)).unwrap();
            let v = read_vtk(&p).unwrap();
            assert_eq!(v.dims(), DIMS);
            assert_eq!(v.spacing(), [0.5, 1.0, 2.0]);
            assert_eq!(v.meta().file_type, FileType::I16);
            assert_eq!(v.meta().origin, [1.0, -2.0, 3.5]);
            assert_eq!(stored(&v), want());
        }
        // Cut anywhere: an error naming the file.
        let good = legacy(true);
        for cut in [0, 10, 30, 60, 120, good.len() - 5] {
            std::fs::write(&p, &good[..cut]).unwrap();
            let e = read_vtk(&p).unwrap_err().to_string();
            assert!(e.contains("v.vtk"), "{cut}: {e}");
        }
        for (from, to, needle) in [
            ("# vtk DataFile", "# xyz DataFile", "not a VTK file"),
            ("STRUCTURED_POINTS", "STRUCTURED_GRID", "STRUCTURED_GRID"),
            ("short 1", "long 1", "`long`"),
            ("short 1", "short 3", "components"),
            ("POINT_DATA 24", "POINT_DATA 25", "POINT_DATA"),
            ("DIMENSIONS 3 2 4", "DIMENSIONS 3 1 4", "at least 2"),
            ("SPACING 0.5 1 2", "SPACING 0 1 2", "spacing"),
            ("LOOKUP_TABLE", "COLOR_TABLE", "LOOKUP_TABLE"),
        ] {
            let text = String::from_utf8_lossy(&legacy(false)).replace(from, to);
            std::fs::write(&p, text).unwrap();
            let e = read_vtk(&p).unwrap_err().to_string();
            assert!(e.contains("v.vtk") && e.contains(needle), "{to}: {e}");
        }
    }

    fn vti(
        format: &str,
        payload: &str,
        compressor: &str,
        header: &str,
        appended: &[u8],
    ) -> Vec<u8> {
        let mut b = format!(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"LittleEndian\" \
             header_type=\"{header}\"{compressor}>\n  <ImageData WholeExtent=\"0 2 1 2 0 3\" Origin=\"10 0 0\" Spacing=\"1 2 3\">\n\
             <Piece Extent=\"0 2 1 2 0 3\">\n<PointData Scalars=\"ct\">\n\
             <DataArray type=\"Float32\" Name=\"other\" format=\"ascii\">1 2</DataArray>\n\
             <DataArray type=\"Int16\" Name=\"ct\" format=\"{format}\" offset=\"0\">{payload}</DataArray>\n\
             </PointData>\n</Piece>\n</ImageData>\n"
        )
        .into_bytes();
        if !appended.is_empty() {
            b.extend_from_slice(b"<AppendedData encoding=\"raw\">\n_");
            b.extend_from_slice(appended);
            b.extend_from_slice(b"\n</AppendedData>\n");
        }
        b.extend_from_slice(b"</VTKFile>\n");
        b
    }

    fn zlib(bytes: &[u8]) -> Vec<u8> {
        let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
        z.write_all(bytes).unwrap();
        z.finish().unwrap()
    }

    #[test]
    fn xml_ascii_binary_compressed_and_appended() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("v.vti");
        let data = le_data();
        let ascii: Vec<String> = values().iter().map(|v| v.to_string()).collect();
        let mut plain32 = (data.len() as u32).to_le_bytes().to_vec();
        plain32.extend_from_slice(&data);
        let mut plain64 = (data.len() as u64).to_le_bytes().to_vec();
        plain64.extend_from_slice(&data);
        // Two zlib blocks of 32 and 16 bytes.
        let (z1, z2) = (zlib(&data[..32]), zlib(&data[32..]));
        let mut zhead = Vec::new();
        for v in [2u32, 32, 16, z1.len() as u32, z2.len() as u32] {
            zhead.extend_from_slice(&v.to_le_bytes());
        }
        let zbody = [z1.clone(), z2.clone()].concat();
        let zc = " compressor=\"vtkZLibDataCompressor\"";
        let files = [
            vti("ascii", &ascii.join(" "), "", "UInt32", &[]),
            vti("binary", &b64(&plain32), "", "UInt32", &[]),
            // Header and data encoded separately, as VTK writes them.
            vti(
                "binary",
                &(b64(&plain64[..8]) + &b64(&data)),
                "",
                "UInt64",
                &[],
            ),
            vti("binary", &(b64(&zhead) + &b64(&zbody)), zc, "UInt32", &[]),
            vti("appended", "", "", "UInt32", &plain32),
            vti(
                "appended",
                "",
                zc,
                "UInt32",
                &[zhead.clone(), zbody.clone()].concat(),
            ),
        ];
        for (n, f) in files.iter().enumerate() {
            std::fs::write(&p, f).unwrap();
            let v = read_vti(&p).unwrap_or_else(|e| panic!("file {n}: {e}"));
            assert_eq!(v.dims(), DIMS, "file {n}");
            assert_eq!(v.spacing(), [1.0, 2.0, 3.0]);
            assert_eq!(stored(&v), want(), "file {n}");
            // The extent starts at j = 1: voxel (0,0,0) is one y step from Origin.
            assert_eq!(v.meta().origin, [10.0, 2.0, 0.0]);
            // Cut anywhere: an error naming the file, never a panic (a cut of closing tags
            // only leaves the same samples).
            for cut in (0..f.len()).step_by(37) {
                std::fs::write(&p, &f[..cut]).unwrap();
                match read_vti(&p) {
                    Ok(v) => assert_eq!(stored(&v), want(), "file {n} cut {cut}"),
                    Err(e) => assert!(e.to_string().contains("v.vti"), "file {n} cut {cut}: {e}"),
                }
            }
        }
        for (file, needle) in [
            (vti("ascii", "1 2 3", "", "UInt32", &[]), "of 24 samples"),
            (
                vti(
                    "ascii",
                    &ascii.join(" "),
                    " compressor=\"lz4\"",
                    "UInt32",
                    &[],
                ),
                "lz4",
            ),
            (
                vti("binary", &b64(&plain32[..20]), "", "UInt32", &[]),
                "ends",
            ),
            (vti("binary", "!!!!", "", "UInt32", &[]), "base64"),
            (vti("appended", "", "", "UInt32", &[1, 0, 0, 0]), "need 48"),
            (b"<html>hello</html>".to_vec(), "not a VTK XML"),
        ] {
            std::fs::write(&p, &file).unwrap();
            let e = read_vti(&p).unwrap_err().to_string();
            assert!(e.contains("v.vti") && e.contains(needle), "{needle}: {e}");
        }
    }
}
