//! A CSV file as HTML tables: how a cell's number is shown, and read back.

use std::fmt::Write as _;

use super::html::esc;
use super::MAX_ROWS;
use crate::input::Table;

pub(super) fn looks_numeric(s: &str) -> bool {
    let t = s.trim().trim_end_matches(['k', 'M', 'G', '%']);
    !t.is_empty() && t.parse::<f64>().is_ok() || s == "–"
}

/// A CSV cell as shown: numbers to 4 significant digits (integers whole, digits grouped),
/// empty and NaN cells as "–", text as it is. Also whether it is a number.
pub fn show_cell(raw: &str) -> (String, bool) {
    let t = raw.trim();
    if t.is_empty() || t.eq_ignore_ascii_case("nan") {
        return ("–".into(), true);
    }
    if let Ok(i) = t.parse::<i64>() {
        return (group(&i.to_string()), true);
    }
    match t.parse::<f64>() {
        Ok(x) if x.is_finite() => (show_float(x), true),
        Ok(x) => (if x > 0.0 { "∞" } else { "−∞" }.into(), true),
        Err(_) => (t.to_string(), false),
    }
}

pub(super) fn show_float(x: f64) -> String {
    let a = x.abs();
    if a == 0.0 {
        "0".into()
    } else if a >= 1e4 {
        group(&format!("{x:.0}"))
    } else if a >= 1e-3 {
        let digits = (3 - a.log10().floor() as i32).clamp(0, 6) as usize;
        format!("{x:.digits$}")
    } else {
        format!("{x:.3e}")
    }
}

/// Digits grouped in threes with narrow no-break spaces (a leading sign kept).
pub(super) fn group(s: &str) -> String {
    let (sign, digits) = match s.strip_prefix('-') {
        Some(d) => ("-", d),
        None => ("", s),
    };
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i) % 3 == 0 {
            out.push('\u{202f}');
        }
        out.push(c);
    }
    format!("{sign}{out}")
}

/// Parse a number as [`show_cell`] shows it (for checking a page against its CSV files).
pub fn parse_shown(s: &str) -> Option<f64> {
    let t: String = s.chars().filter(|&c| c != '\u{202f}').collect();
    match t.as_str() {
        "–" => Some(f64::NAN),
        "∞" => Some(f64::INFINITY),
        "−∞" => Some(f64::NEG_INFINITY),
        t => t.parse().ok(),
    }
}

/// A CSV file as one or more HTML tables of at most `per_table` value columns, each
/// repeating the key columns (the leading text columns). Every table names its file and its
/// columns (`data-csv`, `data-columns`) and every number cell holds its exact text in
/// `title`.
pub(super) fn csv_tables(t: &Table, file: &str, per_table: usize, id: Option<&str>) -> String {
    let numeric = |c: usize| {
        t.rows.iter().all(|r| {
            let v = r.get(c).map_or("", |s| s.trim());
            v.is_empty() || v.parse::<f64>().is_ok() || v.eq_ignore_ascii_case("nan")
        })
    };
    let keys = (0..t.header.len())
        .take_while(|&c| !numeric(c))
        .count()
        .min(3);
    let values: Vec<usize> = (keys..t.header.len()).collect();
    let rows = &t.rows[..t.rows.len().min(MAX_ROWS)];
    let mut s = String::new();
    if t.rows.is_empty() {
        let _ = writeln!(s, "<p class=\"what\">{}: no rows.</p>", esc(file));
        return s;
    }
    let chunks: Vec<&[usize]> = if values.is_empty() {
        vec![&[][..]]
    } else {
        values.chunks(per_table.max(1)).collect()
    };
    for (n, chunk) in chunks.iter().enumerate() {
        let cols: Vec<usize> = (0..keys).chain(chunk.iter().copied()).collect();
        let names: Vec<&str> = cols.iter().map(|&c| t.header[c].as_str()).collect();
        let id_attr = match (id, n) {
            (Some(id), 0) => format!(" id=\"{}\"", esc(id)),
            (Some(id), n) => format!(" id=\"{}-{}\"", esc(id), n + 1),
            _ => String::new(),
        };
        let _ = write!(
            s,
            "<div class=\"scroll\"><table class=\"csv\"{id_attr} data-csv=\"{}\" data-columns=\"{}\"><thead><tr>",
            esc(file),
            esc(&names.join(","))
        );
        for name in &names {
            let _ = write!(s, "<th>{}</th>", esc(&name.replace('_', " ")));
        }
        s.push_str("</tr></thead><tbody>");
        for r in rows {
            s.push_str("<tr>");
            for &c in &cols {
                let raw = r.get(c).map_or("", String::as_str);
                let (shown, number) = show_cell(raw);
                if number {
                    let _ = write!(
                        s,
                        "<td class=\"n\" title=\"{}\">{}</td>",
                        esc(raw),
                        esc(&shown)
                    );
                } else {
                    let _ = write!(s, "<td>{}</td>", esc(&shown));
                }
            }
            s.push_str("</tr>");
        }
        s.push_str("</tbody></table></div>\n");
    }
    if t.rows.len() > rows.len() {
        let _ = writeln!(
            s,
            "<p class=\"what\">The first {} of {} rows; all of them in {}.</p>",
            rows.len(),
            t.rows.len(),
            esc(file)
        );
    }
    s
}
