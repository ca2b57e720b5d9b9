//! Reading and checking a NRRD header (the fields the module docs list).

use super::*;
use crate::volume::error::{excerpt, format_err, three_sizes};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Encoding {
    Raw,
    Gzip,
}

/// What a NRRD header says about its volume.
#[derive(Debug)]
pub(super) struct Header {
    /// The type of the samples in the file.
    pub(super) file_type: FileType,
    /// The type they are stored as.
    pub(super) voxel: VoxelType,
    /// The sample type and the placement (`space origin`, `space directions`).
    pub(super) meta: VolumeMeta,
    pub(super) dims: [usize; 3],
    pub(super) spacing: [f32; 3],
    pub(super) little_endian: bool,
    pub(super) encoding: Encoding,
    /// The detached data file, resolved against the header's folder.
    pub(super) data_file: Option<PathBuf>,
    pub(super) line_skip: u64,
    /// `-1`: the data ends the file.
    pub(super) byte_skip: i64,
    /// Bytes up to and including the empty line that ends the header (where attached data
    /// starts); `None` when the header ran to the end of the file.
    pub(super) header_len: Option<u64>,
}

/// The fields of a header, in file order, with their (1-based) line numbers.
pub(super) struct Fields {
    pub(super) fields: Vec<(String, String, usize)>,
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

/// The words of `text` joined by single spaces, in lower case (how field names and type names
/// are compared).
fn folded(text: &str) -> String {
    text.split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
        .to_ascii_lowercase()
}

/// Canonical name of a field identifier (lower case, single spaces, aliases merged).
pub(super) fn canonical_key(key: &str) -> String {
    let key = folded(key);
    match key.as_str() {
        "datafile" => "data file".to_string(),
        "lineskip" => "line skip".to_string(),
        "byteskip" => "byte skip".to_string(),
        _ => key,
    }
}

/// Read the header lines: at most [`MAX_HEADER_BYTES`], never the data.
pub(super) fn read_fields(path: &Path) -> Result<(Fields, Option<u64>), VolumeError> {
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

pub(super) fn voxel_type(path: &Path, value: &str) -> Result<FileType, VolumeError> {
    match folded(value).as_str() {
        "uchar" | "unsigned char" | "uint8" | "uint8_t" => Ok(FileType::U8),
        "signed char" | "int8" | "int8_t" => Ok(FileType::I8),
        "ushort" | "unsigned short" | "unsigned short int" | "uint16" | "uint16_t" => {
            Ok(FileType::U16)
        }
        "short" | "short int" | "signed short" | "signed short int" | "int16" | "int16_t" => {
            Ok(FileType::I16)
        }
        "uint" | "unsigned int" | "uint32" | "uint32_t" => Ok(FileType::U32),
        "int" | "signed int" | "int32" | "int32_t" => Ok(FileType::I32),
        "float" => Ok(FileType::F32),
        "double" => Ok(FileType::F64),
        _ => Err(VolumeError::UnknownType {
            path: path.to_path_buf(),
            name: value.to_string(),
        }),
    }
}

/// Parse one spacing entry of `spacings`: `None` for `nan` (unknown).
pub(super) fn parse_spacing(path: &Path, token: &str) -> Result<Option<f32>, VolumeError> {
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

/// That the per-axis field `name` has its three entries (it has `n`).
fn three_entries(path: &Path, name: &str, n: usize) -> Result<(), VolumeError> {
    if n == 3 {
        return Ok(());
    }
    Err(format_err(
        path,
        format!("NRRD field `{name}` has {n} entries but `dimension` is 3"),
    ))
}

/// Parse `space directions`: one vector `(a,b,c)` or `none` per axis; returns each vector's
/// length and components (`None` for `none`).
#[allow(clippy::type_complexity)]
pub(super) fn parse_directions(
    path: &Path,
    value: &str,
) -> Result<Vec<Option<(f32, Vec<f64>)>>, VolumeError> {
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
            let mut vector = Vec::new();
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
                vector.push(v);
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
            out.push(Some((len, vector)));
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

/// Parse `space origin`: one vector `(x,y,z)` of finite numbers.
pub(super) fn parse_origin(path: &Path, value: &str) -> Result<[f64; 3], VolumeError> {
    let bad = |why: String| format_err(path, format!("NRRD field `space origin`: {why}"));
    let inner = value
        .trim()
        .strip_prefix('(')
        .and_then(|v| v.strip_suffix(')'))
        .ok_or_else(|| bad(format!("`{}` is not a vector `(x,y,z)`", excerpt(value))))?;
    let parts: Vec<&str> = inner.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(bad(format!(
            "`{}` has {} components; only 3-D spaces are supported",
            excerpt(value),
            parts.len()
        )));
    }
    let mut out = [0.0f64; 3];
    for (o, p) in out.iter_mut().zip(&parts) {
        *o = p
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| bad(format!("`{}` is not a finite number", excerpt(p))))?;
    }
    Ok(out)
}

pub(super) fn parse_header(path: &Path) -> Result<Header, VolumeError> {
    let (fields, header_len) = read_fields(path)?;

    let file_type = voxel_type(path, fields.required(path, "type")?)?;
    let voxel = file_type.stored();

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
    let sizes = three_sizes(
        path,
        sizes_text,
        "NRRD field `sizes`",
        "entries",
        "`dimension` is 3",
    )?;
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
        None if file_type.size() == 1 => true,
        None => {
            return Err(format_err(
                path,
                format!("NRRD header lacks the field `endian`, required for type {file_type}"),
            ))
        }
    };

    let mut spacing = [1.0f32; 3];
    if let Some(text) = fields.get("spacings") {
        let tokens: Vec<&str> = text.split_whitespace().collect();
        three_entries(path, "spacings", tokens.len())?;
        for (s, t) in spacing.iter_mut().zip(tokens) {
            if let Some(v) = parse_spacing(path, t)? {
                *s = v;
            }
        }
    }
    let mut directions = None;
    if let Some(text) = fields.get("space directions") {
        let lengths = parse_directions(path, text)?;
        three_entries(path, "space directions", lengths.len())?;
        let mut matrix = [[0.0f64; 3]; 3];
        let mut full = true;
        for (axis, (s, l)) in spacing.iter_mut().zip(lengths).enumerate() {
            match l {
                Some((l, v)) => {
                    *s = l;
                    if v.len() == 3 {
                        for (r, c) in v.iter().enumerate() {
                            matrix[r][axis] = *c;
                        }
                    } else {
                        full = false;
                    }
                }
                None => full = false,
            }
        }
        if full {
            directions = Some(matrix);
        }
    }
    let origin = match fields.get("space origin") {
        None => None,
        Some(text) => Some(parse_origin(path, text)?),
    };
    let mut meta = VolumeMeta::unplaced(file_type, spacing);
    if let Some(d) = directions {
        meta.directions = d;
        meta.placed = true;
    }
    if let Some(o) = origin {
        meta.origin = o;
        meta.placed = true;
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
        file_type,
        voxel,
        meta,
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
