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
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde_json::Value;

use crate::input::Table;
use crate::Report;

mod cells;
mod html;
#[cfg(test)]
mod tests;

use self::cells::csv_tables;
pub use self::cells::{parse_shown, show_cell};
pub use self::html::{decode_url, esc};
use self::html::{inline_svg, markdown, relative_url};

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
    Section {
        name: "interactive",
        title: "Interactive sessions (isoaccel view, headless)",
        figures: &["interactive"],
        tables: &["interactive.csv"],
    },
    Section {
        name: "distributed",
        title: "Over MPI processes (data- and image-parallel against one process)",
        figures: &[],
        tables: &["distributed.csv"],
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
