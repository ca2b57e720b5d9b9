//! The MetaImage header: reading its `Key = Value` lines and the typed values of its keys,
//! and the text [`write_metaimage`](super::write_metaimage) writes.

use super::MAX_HEADER_BYTES;
use crate::volume::error::{excerpt, finite, format_err, parse_values};
use crate::volume::{AnyVolume, FileType, VolumeError};
use std::io::{BufRead, Read};
use std::path::Path;

/// The header's keys (lower case) and values, and where the header ends.
pub(super) struct Fields {
    fields: Vec<(String, String)>,
    /// Bytes up to and including the `ElementDataFile` line.
    pub(super) len: u64,
}

impl Fields {
    pub(super) fn get(&self, key: &str) -> Option<&str> {
        self.fields
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }
    /// The value of the first of `keys` given.
    pub(super) fn any(&self, keys: &[&str]) -> Option<&str> {
        keys.iter().find_map(|k| self.get(k))
    }
}

pub(super) fn read_fields(path: &Path) -> Result<Fields, VolumeError> {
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

pub(super) fn numbers<const N: usize>(
    path: &Path,
    key: &str,
    value: &str,
) -> Result<[f64; N], VolumeError> {
    let tokens: Vec<&str> = value.split_whitespace().collect();
    parse_values(
        path,
        &tokens,
        finite,
        |n| {
            format!(
                "MetaImage `{key}` has {n} values (`{}`), expected {N}",
                excerpt(value)
            )
        },
        |t| format!("MetaImage `{key}`: `{t}` is not a finite number"),
    )
}

pub(super) fn boolean(path: &Path, key: &str, value: Option<&str>) -> Result<bool, VolumeError> {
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

pub(super) fn element_type(path: &Path, value: &str) -> Result<FileType, VolumeError> {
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

/// The header text of a volume (up to and including the `ElementDataFile` line).
pub(super) fn header_text(v: &AnyVolume, t: FileType, data_file: &str) -> String {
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
