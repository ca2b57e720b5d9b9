//! The XML `.vti` reader (see the parent module for what it reads).

use super::*;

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
            .map_err(|e| crate::volume::stream_err(path, e, &format!("in compressed block {b}")))?;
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

/// Read an XML `.vti` ImageData file (what is read of the format: the notes at the top of
/// `structures/src/volume/vtk/xml.rs`).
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
    let attr_is =
        |key: &str, no: &[&str], yes: &str, why: fn(&str) -> String| match attr(&file_attrs, key) {
            None => Ok(false),
            Some(v) if no.contains(&v) => Ok(false),
            Some(v) if v == yes => Ok(true),
            Some(v) => Err(format_err(path, why(&excerpt(v)))),
        };
    let le = !attr_is("byte_order", &["LittleEndian"], "BigEndian", |o| {
        format!("VTK byte_order `{o}` is neither LittleEndian nor BigEndian")
    })?;
    let wide = attr_is("header_type", &["UInt32"], "UInt64", |h| {
        format!("VTK header_type `{h}` is not UInt32 or UInt64")
    })?;
    let zlib = attr_is("compressor", &[""], "vtkZLibDataCompressor", |c| {
        format!("VTK compressor `{c}` is not supported (only vtkZLibDataCompressor)")
    })?;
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
