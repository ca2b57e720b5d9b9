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

use super::error::{excerpt, finite, format_err, parse_values};
use std::io::{BufRead, Read};
use std::path::Path;

use super::{check_dims_of, read_converted, AnyVolume, FileType, VolumeError, VolumeMeta};

/// The longest legacy header (before the samples) [`read_vtk`] accepts.
pub const MAX_HEADER_BYTES: u64 = 1 << 16;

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
    parse_values(
        path,
        tokens,
        finite,
        |n| format!("VTK {what} has {n} values, expected {N}"),
        |t| format!("VTK {what}: `{t}` is not a finite number"),
    )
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

#[cfg(test)]
mod tests;
mod xml;

pub use self::xml::read_vti;
