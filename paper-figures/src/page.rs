//! The results page: one HTML file, `RESULTS/index.html`, that a reader opens (no server, no
//! script) and prints. It holds, per experiment found in the results folder, its plots (the
//! SVG files the figures wrote, inlined), the contact sheets (PNG, linked by a relative path),
//! its main CSV tables, the paper's Tables 1 and 2 beside ours (the figures' Markdown tables),
//! the images of the run, and where every number came from (the `provenance` of its JSON
//! file: command, git revision, date, CPU, cores, threads). A `compare` folder also has its
//! summary table (`summary.csv`, `summary.json`) at the top.
//!
//! Every string from a file is escaped; every link is relative to the page and points to a
//! file that exists when the page is written. The page is written atomically.

use std::fmt::Write as _;
use std::path::{Component, Path, PathBuf};

use anyhow::{Context, Result};
use serde_json::Value;

use crate::input::Table;
use crate::Report;

/// An experiment's part of the page: its folder name, its title, the figures drawn from it
/// and the CSV files shown as tables (the other files are linked).
struct Section {
    name: &'static str,
    title: &'static str,
    figures: &'static [&'static str],
    tables: &'static [&'static str],
}

const SECTIONS: &[Section] = &[
    Section {
        name: "traversal",
        title: "Traversal: rays per second and cost per ray",
        figures: &["traversal-rays", "traversal-cost", "heatmaps"],
        tables: &["traversal.csv"],
    },
    Section {
        name: "loading",
        title: "Loading from a cold page cache",
        figures: &[
            "loading-bytes",
            "loading-error",
            "lod-sequence",
            "wald-missing",
        ],
        tables: &["loading.csv", "levels.csv", "disk_models.csv"],
    },
    Section {
        name: "memory",
        title: "Memory: in core, on disk, working set",
        figures: &["memory-working-set", "memory-footprint"],
        tables: &["memory.csv", "working_set.csv"],
    },
    Section {
        name: "treelet-height",
        title: "Treelet height (paper Table 1)",
        figures: &["treelet-height"],
        tables: &["treelet_height.csv"],
    },
    Section {
        name: "overall",
        title: "Overall (paper Table 2)",
        figures: &["overall", "figure4-hq"],
        tables: &["overall.csv"],
    },
    Section {
        name: "iso-sweep",
        title: "Iso-value sweep",
        figures: &[],
        tables: &["sweep.csv", "iso_sweep.csv"],
    },
    Section {
        name: "scale",
        title: "Scale",
        figures: &["scale"],
        tables: &["scale.csv", "builds.csv"],
    },
];

/// Rows of a CSV file shown on the page (the file has them all).
const MAX_ROWS: usize = 200;
/// Images of one experiment shown on the page.
const MAX_IMAGES: usize = 80;
/// Value columns per table; wider CSV files are split into several tables, each repeating
/// the key columns (the leading text columns), so that the page prints on paper.
const COLUMNS_PER_TABLE: usize = 10;

/// The file name of the page.
pub const PAGE: &str = "index.html";

/// Write `results/index.html` from the results folder and the figures of `report`. Returns
/// the page's path.
pub fn write(results: &Path, report: &Report) -> Result<PathBuf> {
    let path = results.join(PAGE);
    let html = render(results, report)?;
    crate::draw::write_atomic(&path, html.as_bytes())?;
    Ok(path)
}

/// The page as text (see [`write`]).
pub fn render(results: &Path, report: &Report) -> Result<String> {
    let base = results
        .canonicalize()
        .with_context(|| format!("reading {}", results.display()))?;
    let mut body = String::new();
    let mut nav: Vec<(String, String)> = Vec::new();

    let summary = read_json(&results.join("summary.json"));
    let title = match &summary {
        Some(s) => compare_title(s),
        None => format!("isoaccel results: {}", results.display()),
    };
    let _ = writeln!(body, "<header><h1>{}</h1>", esc(&title));
    // The provenance at the top: the summary's, else the newest experiment's.
    let top = summary.clone().or_else(|| {
        SECTIONS
            .iter()
            .filter_map(|s| read_json(&results.join(s.name).join(format!("{}.json", s.name))))
            .max_by(|a, b| {
                let d = |v: &Value| v["provenance"]["date"].as_str().unwrap_or("").to_string();
                d(a).cmp(&d(b))
            })
    });
    if let Some(v) = &top {
        body.push_str(&provenance_table(&v["provenance"]));
    }
    body.push_str("</header>\n");

    let csv = results.join("summary.csv");
    if csv.is_file() {
        nav.push((
            "summary".into(),
            "Summary: the structures side by side".into(),
        ));
        let _ = writeln!(
            body,
            "<section id=\"summary\"><h2>Summary: the structures side by side</h2>"
        );
        if let Some(s) = &summary {
            let _ = writeln!(body, "<p class=\"what\">{}</p>", esc(&summary_line(s)));
        }
        match Table::read(&csv) {
            Ok(t) => body.push_str(&csv_tables(&t, "summary.csv", 16, Some("summary-table"))),
            Err(e) => {
                let _ = writeln!(body, "<p class=\"error\">{}</p>", esc(&e.to_string()));
            }
        }
        body.push_str(&file_links(&base, &[csv, results.join("summary.json")]));
        body.push_str("</section>\n");
    }

    for s in SECTIONS {
        let dir = results.join(s.name);
        if !dir.is_dir() {
            continue;
        }
        nav.push((s.name.to_string(), s.title.to_string()));
        let _ = writeln!(
            body,
            "<section id=\"{}\"><h2>{}</h2>",
            esc(s.name),
            esc(s.title)
        );
        if let Some(v) = read_json(&dir.join(format!("{}.json", s.name))) {
            let _ = writeln!(
                body,
                "<p class=\"prov\">{}</p>",
                esc(&provenance_line(&v["provenance"], &v))
            );
        }
        // Plots and tables of the figures drawn from this experiment.
        for (figure, written) in &report.figures {
            if !s.figures.contains(figure) {
                continue;
            }
            body.push_str(&figure_html(&base, written)?);
        }
        for (figure, reason) in report
            .skipped
            .iter()
            .chain(&report.failed)
            .map(|k| (k.figure, &k.reason))
        {
            if s.figures.contains(&figure) {
                let _ = writeln!(
                    body,
                    "<p class=\"skipped\">Figure <code>{}</code> not drawn: {}</p>",
                    esc(figure),
                    esc(reason)
                );
            }
        }
        for file in s.tables {
            let p = dir.join(file);
            if !p.is_file() {
                continue;
            }
            let _ = writeln!(body, "<h3>{}</h3>", esc(&format!("{}/{file}", s.name)));
            match Table::read(&p) {
                Ok(t) => body.push_str(&csv_tables(
                    &t,
                    &format!("{}/{file}", s.name),
                    COLUMNS_PER_TABLE,
                    None,
                )),
                Err(e) => {
                    let _ = writeln!(body, "<p class=\"error\">{}</p>", esc(&e.to_string()));
                }
            }
        }
        body.push_str(&images_html(&base, &dir)?);
        body.push_str(&file_links(&base, &listing(&dir, &["csv", "json", "md"])));
        body.push_str("</section>\n");
    }
    if nav.is_empty() {
        body.push_str(
            "<p class=\"error\">No experiment's results in this folder yet: run \
             <code>isoaccel compare</code> or <code>isoaccel experiment NAME</code>.</p>\n",
        );
    }

    let mut page = String::new();
    page.push_str("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n");
    page.push_str("<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n");
    let _ = writeln!(page, "<title>{}</title>", esc(&title));
    let _ = writeln!(page, "<style>\n{STYLE}</style>\n</head>\n<body>");
    page.push_str("<nav><ul>");
    for (id, t) in &nav {
        let _ = write!(page, "<li><a href=\"#{}\">{}</a></li>", esc(id), esc(t));
    }
    page.push_str("</ul></nav>\n<main>\n");
    page.push_str(&body);
    page.push_str(
        "</main>\n<footer>Written by <code>isoaccel</code> (refreshed by <code>isoaccel \
         figures</code>); the numbers are those of the CSV files linked in each section \
         (hover a number for its exact value).</footer>\n</body>\n</html>\n",
    );
    Ok(page)
}

const STYLE: &str = r#"body { font: 14px/1.4 "DejaVu Sans", system-ui, sans-serif; color: #111; background: #fff; margin: 0; }
main, header, footer { max-width: 1320px; margin: 0 auto; padding: 0 16px; }
nav { position: sticky; top: 0; background: #f4f4f4; border-bottom: 1px solid #ccc; z-index: 1; }
nav ul { margin: 0 auto; max-width: 1320px; padding: 4px 16px; list-style: none; display: flex; flex-wrap: wrap; gap: 4px 18px; }
nav a { color: #0550ae; text-decoration: none; }
h1 { font-size: 22px; margin: 16px 0 8px; }
h2 { font-size: 18px; border-bottom: 2px solid #333; margin-top: 28px; }
h3 { font-size: 15px; margin: 18px 0 6px; }
h4 { font-size: 14px; margin: 10px 0 4px; }
code { font-family: "DejaVu Sans Mono", monospace; font-size: 90%; }
table { border-collapse: collapse; margin: 6px 0 14px; font-size: 12px; }
th, td { border: 1px solid #bbb; padding: 2px 6px; vertical-align: top; }
th { background: #eee; font-weight: 600; }
td.n { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
table.prov th { text-align: left; }
.scroll { overflow-x: auto; }
figure { margin: 10px 0 16px; }
figure svg, figure img.plot { max-width: 100%; height: auto; display: block; border: 1px solid #ddd; }
figcaption { font-size: 12px; color: #444; }
.images { display: flex; flex-wrap: wrap; gap: 8px; }
.images figure { margin: 0; width: 216px; }
.images img { width: 216px; height: auto; image-rendering: pixelated; border: 1px solid #ccc; display: block; }
.images figcaption { word-break: break-all; }
.md { display: flex; flex-wrap: wrap; gap: 0 28px; align-items: flex-start; }
.md > .part { flex: 0 1 auto; }
.prov, .what, .skipped { font-size: 12px; color: #333; }
.error, .skipped { color: #8a1c1c; }
.files { font-size: 12px; }
.files a { margin-right: 10px; }
footer { font-size: 12px; color: #555; margin: 30px auto 20px; }
@media print {
  @page { size: A4; margin: 12mm; }
  body { font-size: 10pt; }
  nav, .files { display: none; }
  main, header, footer { max-width: none; padding: 0; }
  h2 { break-before: page; break-after: avoid; }
  h3, h4 { break-after: avoid; }
  #summary h2 { break-before: auto; }
  table { font-size: 7pt; break-inside: auto; }
  tr, figure, .images figure { break-inside: avoid; }
  .scroll { overflow: visible; }
  a { color: inherit; text-decoration: none; }
  .images figure, .images img { width: 120px; }
}
"#;

/// The JSON file at `path`, if it is one.
fn read_json(path: &Path) -> Option<Value> {
    let text = std::fs::read_to_string(path).ok()?;
    serde_json::from_str(&text).ok()
}

fn compare_title(s: &Value) -> String {
    format!(
        "isoaccel compare: {} {}³, iso {}",
        s["data_set"].as_str().unwrap_or("?"),
        s["dims"][0].as_u64().unwrap_or(0),
        json_num(&s["iso"])
    )
}

fn summary_line(s: &Value) -> String {
    format!(
        "LQ rays/s of the {} view at {}×{} (median of timed frames, counters off); quick runs of \
         every experiment; {:.1} s in all.",
        s["camera"].as_str().unwrap_or("overview"),
        s["image"][0].as_u64().unwrap_or(0),
        s["image"][1].as_u64().unwrap_or(0),
        s["seconds"].as_f64().unwrap_or(f64::NAN)
    )
}

fn json_num(v: &Value) -> String {
    match v {
        Value::Number(n) => n.to_string(),
        Value::String(s) => s.clone(),
        _ => "?".into(),
    }
}

/// A command line as one would type it (arguments with spaces or quotes quoted).
fn command_text(p: &Value) -> String {
    p["command_line"]
        .as_array()
        .map(|a| {
            a.iter()
                .map(|x| {
                    let s = x.as_str().unwrap_or("");
                    if !s.is_empty()
                        && s.chars()
                            .all(|c| c.is_ascii_alphanumeric() || "-_./=,:+@%".contains(c))
                    {
                        s.to_string()
                    } else {
                        format!("'{}'", s.replace('\'', "'\\''"))
                    }
                })
                .collect::<Vec<_>>()
                .join(" ")
        })
        .unwrap_or_else(|| "?".into())
}

fn provenance_table(p: &Value) -> String {
    let text = |k: &str| p[k].as_str().unwrap_or("?").to_string();
    let num = |k: &str| p[k].as_u64().map_or("?".to_string(), |n| n.to_string());
    let rows = [
        ("command", command_text(p)),
        ("git revision", text("git_revision")),
        ("date (UTC)", text("date")),
        ("CPU", text("cpu")),
        ("cores", num("cores")),
        ("threads", num("threads")),
        (
            "memory",
            p["memory_bytes"].as_u64().map_or("?".into(), |b| {
                format!("{:.1} GiB", b as f64 / 1073741824.0)
            }),
        ),
        ("OS", text("os")),
        ("isoaccel", text("isoaccel_version")),
    ];
    let mut s = String::from("<table class=\"prov\" id=\"provenance\">");
    for (k, v) in rows {
        let v = if k == "command" {
            format!("<code>{}</code>", esc(&v))
        } else {
            esc(&v)
        };
        let _ = write!(s, "<tr><th>{}</th><td>{v}</td></tr>", esc(k));
    }
    s.push_str("</table>\n");
    s
}

fn provenance_line(p: &Value, v: &Value) -> String {
    let a = &v["parameters"];
    format!(
        "{} · git {} · {}, {} cores, {} threads · size {}³{} · {:.1} s · {}",
        p["date"].as_str().unwrap_or("?"),
        p["git_revision"]
            .as_str()
            .unwrap_or("?")
            .chars()
            .take(12)
            .collect::<String>(),
        p["cpu"].as_str().unwrap_or("?"),
        p["cores"].as_u64().unwrap_or(0),
        p["threads"]
            .as_u64()
            .map_or("?".to_string(), |n| n.to_string()),
        a["size"].as_u64().unwrap_or(0),
        if a["quick"].as_bool() == Some(true) {
            " · --quick"
        } else {
            ""
        },
        v["seconds"].as_f64().unwrap_or(f64::NAN),
        command_text(p)
    )
}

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
fn relative_url(base: &Path, target: &Path) -> Option<String> {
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
fn encode_segment(s: &str) -> String {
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

/// A figure's files: SVG plots inlined, PNG sheets without an SVG twin linked, Markdown
/// tables converted.
fn figure_html(base: &Path, written: &[crate::Written]) -> Result<String> {
    let mut s = String::new();
    for w in written {
        let path = &w.path;
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        match ext {
            "svg" => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("reading {}", path.display()))?;
                let _ = writeln!(
                    s,
                    "<figure class=\"plot\">{}<figcaption>{}</figcaption></figure>",
                    inline_svg(&text),
                    esc(&name)
                );
            }
            "png" if !path.with_extension("svg").is_file() => {
                if let Some(url) = relative_url(base, path) {
                    let (w, h) = w.size.unwrap_or((0, 0));
                    let _ = writeln!(
                        s,
                        "<figure class=\"sheet\"><a href=\"{u}\"><img class=\"plot\" src=\"{u}\" \
                         width=\"{w}\" height=\"{h}\" alt=\"{n}\"></a><figcaption>{n}</figcaption></figure>",
                        u = esc(&url),
                        n = esc(&name)
                    );
                }
            }
            "md" => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("reading {}", path.display()))?;
                s.push_str(&markdown(&text));
            }
            _ => {}
        }
    }
    Ok(s)
}

/// An SVG file's `<svg>` element for inlining: the XML prolog dropped, a `viewBox` added when
/// missing (so that CSS can scale it), anything that could run script removed.
fn inline_svg(text: &str) -> String {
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
fn markdown(text: &str) -> String {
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
fn inline(s: &str) -> String {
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

fn looks_numeric(s: &str) -> bool {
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

fn show_float(x: f64) -> String {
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
fn group(s: &str) -> String {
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
fn csv_tables(t: &Table, file: &str, per_table: usize, id: Option<&str>) -> String {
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

/// The files of `dir` (not its sub-folders) with one of `exts`, sorted by name.
fn listing(dir: &Path, exts: &[&str]) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.is_file()
                && p.extension()
                    .and_then(|e| e.to_str())
                    .is_some_and(|e| exts.contains(&e))
                && !p.to_string_lossy().contains(".tmp-")
        })
        .collect();
    v.sort();
    v
}

/// Links to result files.
fn file_links(base: &Path, files: &[PathBuf]) -> String {
    let mut s = String::from("<p class=\"files\">Files: ");
    let mut any = false;
    for f in files {
        if !f.is_file() {
            continue;
        }
        if let Some(url) = relative_url(base, f) {
            let name = f
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            let _ = write!(s, "<a href=\"{}\">{}</a> ", esc(&url), esc(&name));
            any = true;
        }
    }
    s.push_str("</p>\n");
    if any {
        s
    } else {
        String::new()
    }
}

/// The images of an experiment's run: its PNG files and those of its `frames/` folder.
fn images_html(base: &Path, dir: &Path) -> Result<String> {
    let mut images = listing(dir, &["png"]);
    images.extend(listing(&dir.join("frames"), &["png"]));
    if images.is_empty() {
        return Ok(String::new());
    }
    let mut s = format!(
        "<h3>Images of the run ({})</h3>\n<div class=\"images\">",
        images.len()
    );
    for p in images.iter().take(MAX_IMAGES) {
        let Some(url) = relative_url(base, p) else {
            continue;
        };
        let name = p
            .strip_prefix(dir)
            .unwrap_or(p)
            .to_string_lossy()
            .into_owned();
        let _ = write!(
            s,
            "<figure><a href=\"{u}\"><img src=\"{u}\" alt=\"{n}\"></a><figcaption>{n}</figcaption></figure>",
            u = esc(&url),
            n = esc(&name)
        );
    }
    s.push_str("</div>\n");
    if images.len() > MAX_IMAGES {
        let _ = writeln!(
            s,
            "<p class=\"what\">The first {MAX_IMAGES} of {} images; the others are in the folder.</p>",
            images.len()
        );
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_is_escaped() {
        assert_eq!(
            esc("<a href=\"x\">'&'</a>"),
            "&lt;a href=&quot;x&quot;&gt;&#39;&amp;&#39;&lt;/a&gt;"
        );
        assert_eq!(inline("a `<b>` c"), "a <code>&lt;b&gt;</code> c");
    }

    #[test]
    fn numbers_are_shown_and_read_back() {
        for raw in [
            "0",
            "12",
            "-3",
            "2097152",
            "1234567.891",
            "0.012345",
            "3.14159",
            "271.828",
            "0.0000123",
            "-45.678",
        ] {
            let (shown, number) = show_cell(raw);
            assert!(number, "{raw}");
            let x: f64 = raw.parse().unwrap();
            let back = parse_shown(&shown).unwrap();
            assert!(
                (back - x).abs() <= 5e-4 * x.abs() + 0.5 * (x.abs() >= 1e4) as u8 as f64,
                "{raw} → {shown} → {back}"
            );
        }
        assert_eq!(show_cell("2097152").0, "2\u{202f}097\u{202f}152");
        assert_eq!(show_cell("").0, "–");
        assert_eq!(show_cell("NaN").0, "–");
        assert!(parse_shown("–").unwrap().is_nan());
        assert_eq!(show_cell("treelet"), ("treelet".to_string(), false));
    }

    #[test]
    fn urls_are_relative_and_encoded() {
        let d = tempfile::tempdir().unwrap();
        let base = d.path().join("res");
        std::fs::create_dir_all(base.join("a b")).unwrap();
        std::fs::create_dir_all(d.path().join("figs")).unwrap();
        std::fs::write(base.join("a b/x#1.png"), b"x").unwrap();
        std::fs::write(d.path().join("figs/y.png"), b"y").unwrap();
        let base = base.canonicalize().unwrap();
        let u = relative_url(&base, &base.join("a b/x#1.png")).unwrap();
        assert_eq!(u, "a%20b/x%231.png");
        assert_eq!(decode_url(&u), "a b/x#1.png");
        let u = relative_url(&base, &d.path().join("figs/y.png")).unwrap();
        assert_eq!(u, "../figs/y.png");
        assert!(relative_url(&base, &base.join("missing.png")).is_none());
    }

    #[test]
    fn markdown_tables_become_html_side_by_side() {
        let md = "# Title `x`\n\nOurs: a <b> & c.\n\n## Ours: rm\n\n| h | v |\n|---|---|\n| 9 | 1.5 |\n\n## Paper: LLNL\n\n| h |\n|---|\n| 9 |\n";
        let h = markdown(md);
        assert!(h.contains("<h3>Title <code>x</code></h3>"), "{h}");
        assert!(h.contains("<p>Ours: a &lt;b&gt; &amp; c.</p>"), "{h}");
        assert!(
            h.contains("<div class=\"md\"><div class=\"part\"><h4>Ours: rm</h4>"),
            "{h}"
        );
        assert!(h.contains("<th>h</th><th>v</th>"), "{h}");
        assert!(h.contains("<td class=\"n\">1.5</td>"), "{h}");
        assert!(
            h.contains("</div><div class=\"part\"><h4>Paper: LLNL</h4>"),
            "{h}"
        );
        assert!(!h.contains("---"), "{h}");
        // Every element opened is closed.
        assert_eq!(
            h.matches("<div").count(),
            h.matches("</div>").count(),
            "{h}"
        );
    }

    #[test]
    fn svg_gets_a_view_box_and_no_script() {
        let s = inline_svg(
            "<?xml version=\"1.0\"?>\n<svg width=\"10\" height=\"20\" xmlns=\"x\"><script>alert(1)</script></svg>\n",
        );
        assert!(
            s.starts_with("<svg width=\"10\" height=\"20\" xmlns=\"x\" viewBox=\"0 0 10 20\">"),
            "{s}"
        );
        assert!(!s.contains("<script"), "{s}");
    }

    #[test]
    fn wide_csv_files_are_split_with_their_key_columns() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("t.csv");
        let header: Vec<String> = std::iter::once("structure".to_string())
            .chain((0..12).map(|i| format!("c{i}")))
            .collect();
        let row: Vec<String> = std::iter::once("k<d>".to_string())
            .chain((0..12).map(|i| format!("{}.5", i)))
            .collect();
        std::fs::write(&p, format!("{}\n{}\n", header.join(","), row.join(","))).unwrap();
        let t = Table::read(&p).unwrap();
        let h = csv_tables(&t, "x/t.csv", 10, Some("tab"));
        assert_eq!(h.matches("<table").count(), 2, "{h}");
        assert!(
            h.contains("id=\"tab\"") && h.contains("id=\"tab-2\""),
            "{h}"
        );
        assert!(h.contains("data-columns=\"structure,c10,c11\""), "{h}");
        assert_eq!(h.matches("<td>k&lt;d&gt;</td>").count(), 2, "{h}");
        assert!(
            h.contains("<td class=\"n\" title=\"11.5\">11.50</td>"),
            "{h}"
        );
    }
}
