//! The results page (`OUT_DIR/index.html`) of real, tiny runs (24³, 32×24 images): it is
//! written by `compare` and `experiment`, refreshed by `figures`, links only to files that
//! exist; and, rendered by a real browser (Debian's `chromium`, headless), it is not blank and
//! its tables hold the run's numbers, read back from the browser's DOM and compared with the
//! run's CSV files.
//!
//! Without chromium the browser test says it is skipped, unless `ISOACCEL_REQUIRE_BROWSER=1`,
//! when that is a failure (CI installs chromium and sets it).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;

use paper_figures::page::{decode_url, parse_shown};

fn isoaccel() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_isoaccel"))
}

fn run(args: &[&str], out_dir: &Path) -> String {
    let o = Command::new(isoaccel())
        .args(args)
        .arg("--out-dir")
        .arg(out_dir)
        .output()
        .expect("isoaccel runs");
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "isoaccel {args:?} failed:\n{stderr}");
    format!("{}{stderr}", String::from_utf8_lossy(&o.stdout))
}

/// `isoaccel compare` at 24³ with 32×24 images into `dir`.
fn small_compare(dir: &Path) {
    let out = run(
        &["compare", "--size", "24", "--image", "32x24"],
        &dir.join("compare"),
    );
    assert!(out.contains("index.html"), "{out}");
}

/// Undo the HTML escapes a page (ours, or a browser's serialisation of it) uses.
fn unescape(s: &str) -> String {
    s.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&#39;", "'")
        .replace("&nbsp;", "\u{a0}")
        .replace("&amp;", "&")
}

/// The value of attribute `name` in the text of an opening tag.
fn attr(tag: &str, name: &str) -> Option<String> {
    let key = format!(" {name}=\"");
    let i = tag.find(&key)? + key.len();
    let j = tag[i..].find('"')? + i;
    Some(unescape(&tag[i..j]))
}

/// Every `href` and `src` of the page.
fn links(html: &str) -> Vec<String> {
    let mut out = Vec::new();
    for key in [" href=\"", " src=\""] {
        let mut rest = html;
        while let Some(i) = rest.find(key) {
            rest = &rest[i + key.len()..];
            let j = rest.find('"').expect("a closed attribute");
            out.push(unescape(&rest[..j]));
            rest = &rest[j..];
        }
    }
    out
}

/// Every link of `page` is relative (or an anchor on the page) and names a file that
/// exists; returns how many files were linked.
fn check_links(page: &Path) -> usize {
    let html = std::fs::read_to_string(page).unwrap();
    let dir = page.parent().unwrap();
    let mut files = 0;
    for l in links(&html) {
        if let Some(id) = l.strip_prefix('#') {
            assert!(
                html.contains(&format!("id=\"{id}\"")),
                "{}: anchor {l} has no target",
                page.display()
            );
            continue;
        }
        assert!(
            !l.contains("://") && !l.starts_with('/') && !l.starts_with("data:"),
            "{}: link {l} is not relative",
            page.display()
        );
        let target = dir.join(decode_url(&l));
        assert!(
            target.is_file(),
            "{}: link {l} → {} does not exist",
            page.display(),
            target.display()
        );
        files += 1;
    }
    files
}

#[test]
fn compare_writes_the_page_and_it_links_only_to_files_that_exist() {
    let tmp = tempfile::tempdir().unwrap();
    small_compare(tmp.path());
    let dir = tmp.path().join("compare");
    let page = dir.join("index.html");
    let html = std::fs::read_to_string(&page).expect("compare wrote index.html");
    let linked = check_links(&page);
    // The run's images and the files of each experiment, and the contact sheets.
    assert!(linked > 30, "only {linked} files linked");
    for id in std::iter::once("summary").chain(common::EXPERIMENTS) {
        assert!(html.contains(&format!("<section id=\"{id}\">")), "{id}");
    }
    // Plots inline, the paper's tables beside ours, the provenance.
    assert!(html.matches("<svg").count() >= 6, "too few inline plots");
    assert!(html.contains("Paper: LLNL") && html.contains("Ours: rm 24³"));
    assert!(html.contains("LLNL zoom"), "paper Table 2");
    for k in ["git revision", "date (UTC)", "CPU", "threads", "command"] {
        assert!(html.contains(&format!("<th>{k}</th>")), "provenance: {k}");
    }
    assert!(html.contains("<code>compare --size 24") || html.contains("compare --size 24"));
    // No temporary file is left beside it.
    for e in std::fs::read_dir(&dir).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!name.contains(".tmp"), "{name} left behind");
    }

    // `isoaccel figures` refreshes it, linking to where it drew the figures.
    std::fs::remove_file(&page).unwrap();
    let figs = tmp.path().join("figs elsewhere");
    let o = common::figures(&dir, &figs);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("the results page"));
    let html = std::fs::read_to_string(&page).expect("figures rewrote index.html");
    assert!(
        html.contains("../figs%20elsewhere/"),
        "links to the new figures"
    );
    check_links(&page);
}

#[test]
fn an_experiment_writes_the_page_of_its_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("results");
    run(
        &[
            "experiment",
            "traversal",
            "--quick",
            "--size",
            "24",
            "--image",
            "32x24",
        ],
        &out,
    );
    let page = out.join("index.html");
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(html.contains("<section id=\"traversal\">"));
    assert!(!html.contains("<section id=\"loading\">"));
    assert!(check_links(&page) > 5);
    assert!(out.join("figures/traversal-rays.svg").is_file());
}

/// The browser: `chromium` (Debian's package) or another name it goes by.
fn browser() -> Option<PathBuf> {
    for name in ["chromium", "chromium-browser", "google-chrome"] {
        let found = Command::new(name)
            .arg("--version")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if found {
            return Some(PathBuf::from(name));
        }
    }
    None
}

/// Run the headless browser on `page` with `args`, at most 3 minutes; its stdout.
fn headless(browser: &Path, profile: &Path, args: &[String], page: &Path) -> String {
    let url = format!("file://{}", page.canonicalize().unwrap().display());
    let mut child = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--no-first-run",
            "--hide-scrollbars",
            "--disable-extensions",
            "--run-all-compositor-stages-before-draw",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(args)
        .arg(&url)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the browser starts");
    let stdout = child.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut { stdout }, &mut s).unwrap();
        s
    });
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > Duration::from_secs(180) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{} {args:?} took more than 3 minutes", browser.display());
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = std::io::Read::read_to_string(&mut e, &mut err);
    }
    assert!(
        status.success(),
        "{} {args:?}: {status}\n{err}",
        browser.display()
    );
    reader.join().unwrap()
}

/// A table of the DOM: its attributes and rows of cells `(title, text)`.
struct DomTable {
    csv: String,
    columns: Vec<String>,
    id: Option<String>,
    rows: Vec<Vec<(Option<String>, String)>>,
}

/// The tables of class `csv` in a serialised DOM.
fn csv_tables(dom: &str) -> Vec<DomTable> {
    let mut out = Vec::new();
    let mut rest = dom;
    while let Some(i) = rest.find("<table") {
        rest = &rest[i..];
        let open_end = rest.find('>').unwrap();
        let open = &rest[..open_end];
        let end = rest.find("</table>").expect("a closed table");
        let body = &rest[open_end..end];
        rest = &rest[end..];
        if !attr(open, "class").is_some_and(|c| c.split(' ').any(|c| c == "csv")) {
            continue;
        }
        let mut rows = Vec::new();
        let tbody = body.split("<tbody>").nth(1).unwrap_or("");
        for tr in tbody.split("<tr>").skip(1) {
            let mut cells = Vec::new();
            for td in tr.split("<td").skip(1) {
                let gt = td.find('>').unwrap();
                let tag = format!(" {}", &td[..gt]);
                let text_end = td.find("</td>").unwrap();
                cells.push((attr(&tag, "title"), unescape(&td[gt + 1..text_end])));
            }
            rows.push(cells);
        }
        out.push(DomTable {
            csv: attr(open, "data-csv").expect("data-csv"),
            columns: attr(open, "data-columns")
                .expect("data-columns")
                .split(',')
                .map(str::to_string)
                .collect(),
            id: attr(open, "id"),
            rows,
        });
    }
    out
}

/// A CSV file: its header and rows.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::Reader::from_path(path).unwrap();
    let header = r.headers().unwrap().iter().map(str::to_string).collect();
    let rows = r
        .records()
        .map(|x| x.unwrap().iter().map(str::to_string).collect())
        .collect();
    (header, rows)
}

/// Every cell of every CSV table in the DOM is the run's: its exact text (`title`) is the
/// CSV file's cell, and the number shown reads back to it within the page's 4 significant
/// digits. Returns the tables and cells checked, by file.
fn check_tables(dom: &str, results: &Path) -> HashMap<String, usize> {
    let mut checked: HashMap<String, usize> = HashMap::new();
    for t in csv_tables(dom) {
        let (header, rows) = read_csv(&results.join(&t.csv));
        assert_eq!(
            t.rows.len(),
            rows.len().min(200),
            "{}: rows on the page",
            t.csv
        );
        for (i, (dom_row, csv_row)) in t.rows.iter().zip(&rows).enumerate() {
            assert_eq!(dom_row.len(), t.columns.len(), "{} row {i}", t.csv);
            for ((title, text), col) in dom_row.iter().zip(&t.columns) {
                let c = header
                    .iter()
                    .position(|h| h == col)
                    .unwrap_or_else(|| panic!("{}: no column {col}", t.csv));
                let raw = csv_row[c].trim();
                match title {
                    Some(title) => {
                        assert_eq!(title, raw, "{} row {i} column {col}", t.csv);
                        let shown = parse_shown(text).unwrap_or_else(|| {
                            panic!("{} row {i} {col}: `{text}` is not a number", t.csv)
                        });
                        let x: f64 = if raw.is_empty() {
                            f64::NAN
                        } else {
                            raw.parse().unwrap()
                        };
                        if x.is_nan() {
                            assert!(shown.is_nan(), "{} row {i} {col}: {text}", t.csv);
                        } else {
                            let tol = 5e-4 * x.abs() + if x.abs() >= 1e4 { 0.5 } else { 0.0 };
                            assert!(
                                (shown - x).abs() <= tol,
                                "{} row {i} {col}: shown {text}, the file has {raw}",
                                t.csv
                            );
                        }
                    }
                    None => assert_eq!(text, raw, "{} row {i} column {col}", t.csv),
                }
                *checked.entry(t.csv.clone()).or_default() += 1;
            }
        }
        if t.id.as_deref() == Some("summary-table") {
            *checked.entry("summary-table".into()).or_default() += 1;
        }
    }
    checked
}

#[test]
fn a_browser_renders_the_page_with_the_runs_numbers() {
    let Some(browser) = browser() else {
        if std::env::var("ISOACCEL_REQUIRE_BROWSER").as_deref() == Ok("1") {
            panic!(
                "ISOACCEL_REQUIRE_BROWSER=1 but no chromium was found (Debian package \
                 `chromium`: apt-get install chromium)"
            );
        }
        eprintln!(
            "SKIPPED: the browser test of the results page needs chromium (Debian package \
             `chromium`), which is not installed; set ISOACCEL_REQUIRE_BROWSER=1 to make this \
             a failure"
        );
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    small_compare(tmp.path());
    let results = tmp.path().join("compare");
    let page = results.join("index.html");

    // The DOM the browser built from the page: every table's numbers are the run's.
    let dom = headless(
        &browser,
        &tmp.path().join("profile-dom"),
        &["--dump-dom".to_string()],
        &page,
    );
    assert!(
        dom.contains("<section id=\"summary\">"),
        "no page in the DOM"
    );
    let checked = check_tables(&dom, &results);
    assert!(checked.contains_key("summary-table"), "{checked:?}");
    for f in [
        "summary.csv",
        "traversal/traversal.csv",
        "loading/loading.csv",
        "memory/memory.csv",
        "treelet-height/treelet_height.csv",
        "overall/overall.csv",
        "iso-sweep/sweep.csv",
    ] {
        assert!(
            checked.get(f).is_some_and(|&n| n > 0),
            "{f} not on the page: {checked:?}"
        );
    }
    // Every structure of the run is in the summary table, with its rays/s.
    let (header, rows) = read_csv(&results.join("summary.csv"));
    let rate = header.iter().position(|h| h == "rays_per_second").unwrap();
    let summary = csv_tables(&dom)
        .into_iter()
        .find(|t| t.id.as_deref() == Some("summary-table"))
        .unwrap();
    assert_eq!(summary.rows.len(), rows.len());
    for (dom_row, csv_row) in summary.rows.iter().zip(&rows) {
        assert_eq!(dom_row[0].1, csv_row[0], "structure");
        let col = summary
            .columns
            .iter()
            .position(|c| c == "rays_per_second")
            .unwrap();
        assert_eq!(dom_row[col].0.as_deref(), Some(csv_row[rate].as_str()));
    }

    // The screenshot: the page drawn, not a blank or one-colour canvas.
    let shot = tmp.path().join("page.png");
    let (w, h) = (1280u32, 2400u32);
    headless(
        &browser,
        &tmp.path().join("profile-shot"),
        &[
            format!("--screenshot={}", shot.display()),
            format!("--window-size={w},{h}"),
        ],
        &page,
    );
    let img = image::open(&shot)
        .unwrap_or_else(|e| panic!("{}: {e}", shot.display()))
        .to_rgb8();
    assert_eq!(img.dimensions(), (w, h));
    let mut counts: HashMap<[u8; 3], usize> = HashMap::new();
    for p in img.pixels() {
        *counts.entry(p.0).or_default() += 1;
    }
    let most = counts.values().copied().max().unwrap();
    let total = (w * h) as usize;
    assert!(
        counts.len() >= 200,
        "only {} colours in the screenshot",
        counts.len()
    );
    assert!(
        most * 100 <= total * 92,
        "{:.1} % of the screenshot is one colour",
        100.0 * most as f64 / total as f64
    );
    // Something is drawn in every quarter of the page's height (text, tables, plots).
    for q in 0..4 {
        let band = (q * h / 4)..((q + 1) * h / 4);
        let first = *img.get_pixel(0, band.start);
        let differ = band
            .clone()
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .filter(|&(x, y)| *img.get_pixel(x, y) != first)
            .count();
        assert!(differ > 2000, "quarter {q} of the screenshot is empty");
    }
    if let Ok(keep) = std::env::var("ISOACCEL_KEEP_SCREENSHOT") {
        std::fs::copy(&shot, keep).unwrap();
    }
}
