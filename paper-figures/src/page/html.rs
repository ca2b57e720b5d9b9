//! HTML of the results page that does not depend on results: escaping, relative URLs,
//! inline SVG, the figures' Markdown.

use std::fmt::Write as _;
use std::path::{Component, Path};

use super::cells::looks_numeric;

/// Escape text for HTML (element content and quoted attribute values).
pub fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// `target` relative to the folder `base` (both canonical), as a URL path with every segment
/// percent-encoded; `None` when it cannot be expressed (another drive).
pub(super) fn relative_url(base: &Path, target: &Path) -> Option<String> {
    let target = target.canonicalize().ok()?;
    let b: Vec<Component> = base.components().collect();
    let t: Vec<Component> = target.components().collect();
    let common = b.iter().zip(&t).take_while(|(x, y)| x == y).count();
    if common == 0 {
        return None;
    }
    let mut parts: Vec<String> = vec!["..".to_string(); b.len() - common];
    for c in &t[common..] {
        parts.push(encode_segment(&c.as_os_str().to_string_lossy()));
    }
    Some(parts.join("/"))
}

/// Percent-encode one path segment of a URL.
pub(super) fn encode_segment(s: &str) -> String {
    let mut out = String::new();
    for b in s.bytes() {
        if b.is_ascii_alphanumeric() || b"-._~".contains(&b) {
            out.push(b as char);
        } else {
            let _ = write!(out, "%{b:02X}");
        }
    }
    out
}

/// Decode a relative URL written by [`relative_url`] back to a path (for checking links).
pub fn decode_url(url: &str) -> String {
    let bytes = url.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' && i + 2 < bytes.len() {
            if let Ok(v) = u8::from_str_radix(&url[i + 1..i + 3], 16) {
                out.push(v);
                i += 3;
                continue;
            }
        }
        out.push(bytes[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// An SVG file's `<svg>` element for inlining: the XML prolog dropped, a `viewBox` added when
/// missing (so that CSS can scale it), anything that could run script removed.
pub(super) fn inline_svg(text: &str) -> String {
    let start = text.find("<svg").unwrap_or(0);
    let mut svg = text[start..].trim_end().to_string();
    if let Some(end) = svg.find('>') {
        let open = &svg[..end];
        if !open.contains("viewBox") {
            let attr = |name: &str| -> Option<String> {
                let k = format!("{name}=\"");
                let i = open.find(&k)? + k.len();
                let j = open[i..].find('"')? + i;
                Some(open[i..j].to_string())
            };
            if let (Some(w), Some(h)) = (attr("width"), attr("height")) {
                svg.insert_str(end, &format!(" viewBox=\"0 0 {w} {h}\""));
            }
        }
    }
    // The figures never hold script; make sure an altered file cannot add any.
    svg.replace("<script", "<!-- script")
        .replace("</script>", "-->")
}

/// The figures' Markdown (headings, paragraphs with `code`, pipe tables) as HTML; each `##`
/// part in a box of its own, so that ours and the paper's stand side by side.
pub(super) fn markdown(text: &str) -> String {
    let mut out = String::from("<div class=\"mdblock\">");
    let mut in_parts = false;
    let mut table: Vec<Vec<String>> = Vec::new();
    let mut para: Vec<String> = Vec::new();
    let flush_table = |out: &mut String, table: &mut Vec<Vec<String>>| {
        if table.is_empty() {
            return;
        }
        out.push_str("<div class=\"scroll\"><table>");
        for (i, row) in table.iter().enumerate() {
            out.push_str("<tr>");
            for c in row {
                let tag = if i == 0 { "th" } else { "td" };
                let class = if i > 0 && looks_numeric(c) {
                    " class=\"n\""
                } else {
                    ""
                };
                let _ = write!(out, "<{tag}{class}>{}</{tag}>", inline(c));
            }
            out.push_str("</tr>");
        }
        out.push_str("</table></div>\n");
        table.clear();
    };
    let flush_para = |out: &mut String, para: &mut Vec<String>| {
        if !para.is_empty() {
            let _ = writeln!(out, "<p>{}</p>", inline(&para.join(" ")));
            para.clear();
        }
    };
    for line in text.lines() {
        let l = line.trim();
        if l.starts_with('|') {
            flush_para(&mut out, &mut para);
            let cells: Vec<String> = l
                .trim_matches('|')
                .split('|')
                .map(|c| c.trim().to_string())
                .collect();
            if cells
                .iter()
                .all(|c| !c.is_empty() && c.chars().all(|x| "-: ".contains(x)))
            {
                continue; // the rule under the header
            }
            table.push(cells);
            continue;
        }
        flush_table(&mut out, &mut table);
        if let Some(h) = l.strip_prefix("## ") {
            flush_para(&mut out, &mut para);
            if in_parts {
                out.push_str("</div>");
            } else {
                out.push_str("<div class=\"md\">");
                in_parts = true;
            }
            let _ = write!(out, "<div class=\"part\"><h4>{}</h4>", inline(h));
        } else if let Some(h) = l.strip_prefix("# ") {
            flush_para(&mut out, &mut para);
            if in_parts {
                out.push_str("</div></div>");
                in_parts = false;
            }
            let _ = writeln!(out, "<h3>{}</h3>", inline(h));
        } else if l.is_empty() {
            flush_para(&mut out, &mut para);
        } else {
            para.push(l.to_string());
        }
    }
    flush_table(&mut out, &mut table);
    flush_para(&mut out, &mut para);
    if in_parts {
        out.push_str("</div></div>");
    }
    out.push_str("</div>\n");
    out
}

/// Escaped text with `code` spans.
pub(super) fn inline(s: &str) -> String {
    let mut out = String::new();
    for (i, part) in s.split('`').enumerate() {
        if i % 2 == 1 {
            let _ = write!(out, "<code>{}</code>", esc(part));
        } else {
            out.push_str(&esc(part));
        }
    }
    out
}
