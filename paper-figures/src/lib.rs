//! `paper-figures`: reads a results folder (what `isoaccel experiment ...` and `isoaccel
//! compare` write) and draws the testbed's plots (PNG and SVG, with plotters), Markdown tables
//! beside the paper's, and contact sheets of the experiments' images.
//!
//! One implementation, two entry points: the `paper-figures` binary and `isoaccel figures`
//! both call [`main_with`]. The crate reads files only (it depends on none of the testbed's
//! crates); text is drawn with DejaVu Sans embedded in the binary ([`draw::register_fonts`]),
//! so no system font is needed.
//!
//! The figures ([`FIGURES`]; `DATA` is a data set's name, `VIEW` overview or zoom):
//!
//! | figure | files | from |
//! |---|---|---|
//! | `traversal-rays` | `traversal-rays.{png,svg}` | `traversal/traversal.csv` |
//! | `traversal-cost` | `traversal-cost.{png,svg}` | `traversal/traversal.csv` |
//! | `heatmaps` | `heatmaps-DATA-VIEW.png` | `traversal/DATA-STRUCTURE-VIEW{,-nodes,-cells}.png` |
//! | `loading-bytes` | `loading-bytes-DATA.{png,svg}` | `loading/{timeline,disk_curves,levels,loading}.csv` |
//! | `loading-error` | `loading-error-DATA.{png,svg}` | `loading/frames.csv` |
//! | `lod-sequence` | `lod-sequence-DATA.png` | `loading/frames.csv`, `loading/frames/*.png` |
//! | `wald-missing` | `wald-missing-DATA.png` | `loading/frames.csv`, `loading/frames/*.png` |
//! | `memory-working-set` | `memory-working-set-DATA.{png,svg}` | `memory/working_set.csv` |
//! | `memory-footprint` | `memory-footprint-DATA.{png,svg}` | `memory/memory.csv` |
//! | `treelet-height` | `treelet-height-DATA.{png,svg}`, `treelet-height.md` | `treelet-height/treelet_height.csv`, `treelet-height.json` |
//! | `overall` | `overall.{png,svg}`, `overall.md` | `overall/overall.csv`, `overall.json` |
//! | `figure4-hq` | `figure4-hq.png` | `overall/DATA-STRUCTURE-VIEW{,-hq}.png` |
//! | `scale` | `scale.{png,svg}`, `scale.md` | `scale/{scale,builds}.csv`, `scale.json`, `scale.md` |
//! | `interactive` | `interactive-SESSION.{png,svg}` | `interactive/frames.csv` |
//!
//! Every figure also reads its experiment's `NAME.json` for the titles (machine, date, size).
//! A figure whose inputs are missing or unusable is skipped with a message naming the file
//! (and the experiment that writes it); the others are still drawn.
//!
//! Then [`page`] writes `RESULTS/index.html`, the results page: every experiment's plots,
//! tables, images and provenance in one file that a browser opens without a server.

pub mod draw;
pub mod figures;
pub mod input;
pub mod page;
pub mod tables;

use std::path::PathBuf;

use anyhow::{bail, Context, Result};

pub use draw::Written;
pub use input::InputError;

/// The arguments of `paper-figures` and `isoaccel figures`.
#[derive(clap::Args, Debug, Clone)]
pub struct FigureArgs {
    /// The results folder (the experiments' --out-dir).
    #[arg(long, default_value = "results")]
    pub results: PathBuf,
    /// Where the figures go (created if needed).
    #[arg(long, default_value = "paper-figures/out")]
    pub out: PathBuf,
}

type Draw = fn(&figures::Ctx) -> Result<Vec<Written>>;

/// Every figure: its name and the function drawing it.
pub const FIGURES: &[(&str, Draw)] = &[
    ("traversal-rays", figures::traversal_rays),
    ("traversal-cost", figures::traversal_cost),
    ("heatmaps", figures::heatmaps),
    ("loading-bytes", figures::loading_bytes),
    ("loading-error", figures::loading_error),
    ("lod-sequence", figures::lod_sequence),
    ("wald-missing", figures::wald_missing),
    ("memory-working-set", figures::memory_working_set),
    ("memory-footprint", figures::memory_footprint),
    ("treelet-height", figures::treelet_height),
    ("overall", figures::overall),
    ("figure4-hq", figures::hq_images),
    ("scale", figures::scale),
    ("interactive", figures::interactive),
];

/// A figure not drawn, and why.
#[derive(Debug, Clone)]
pub struct Skipped {
    pub figure: &'static str,
    pub reason: String,
}

/// What a run drew.
#[derive(Debug, Default)]
pub struct Report {
    pub written: Vec<Written>,
    /// The files of each figure drawn, by figure.
    pub figures: Vec<(&'static str, Vec<Written>)>,
    pub skipped: Vec<Skipped>,
    /// Figures that failed for another reason than their inputs (writing, drawing).
    pub failed: Vec<Skipped>,
}

/// Draw every figure of `args.results` into `args.out`. Missing or unusable inputs skip their
/// figure (see [`Report::skipped`]); other errors are collected in [`Report::failed`]. An
/// error only when the output folder cannot be made.
pub fn generate(args: &FigureArgs) -> Result<Report> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let ctx = figures::Ctx {
        results: args.results.clone(),
        out: args.out.clone(),
    };
    let mut report = Report::default();
    for (name, draw) in FIGURES {
        match draw(&ctx) {
            Ok(w) => {
                report.figures.push((name, w.clone()));
                report.written.extend(w);
            }
            Err(e) => {
                let entry = Skipped {
                    figure: name,
                    reason: format!("{e:#}"),
                };
                if e.downcast_ref::<InputError>().is_some() {
                    report.skipped.push(entry);
                } else {
                    report.failed.push(entry);
                }
            }
        }
    }
    Ok(report)
}

/// The figures of `results` drawn into `results/figures/`, then the results page
/// `results/index.html` ([`page`]); what `isoaccel compare` and `isoaccel experiment` do at
/// their end. Figures whose experiment is not in the folder are skipped without a message;
/// the page's path and the figures drawn are returned.
pub fn results_page(results: &std::path::Path) -> Result<(PathBuf, Report)> {
    let args = FigureArgs {
        results: results.to_path_buf(),
        out: results.join("figures"),
    };
    let report = generate(&args)?;
    for s in &report.failed {
        eprintln!("figure {} failed: {}", s.figure, s.reason);
    }
    let page = page::write(results, &report)?;
    Ok((page, report))
}

/// The figures of `list`, comma-separated.
fn figure_names(list: &[Skipped]) -> String {
    list.iter().map(|s| s.figure).collect::<Vec<_>>().join(", ")
}

/// [`generate`], then print what was written and skipped: the command behind both entry
/// points. An error when a figure failed for another reason than its inputs, or when nothing
/// could be drawn.
pub fn main_with(args: &FigureArgs) -> Result<()> {
    if !args.results.is_dir() {
        bail!(
            "{}: no results folder; run `isoaccel compare` or `isoaccel experiment all` first \
             (or give --results DIR)",
            args.results.display()
        );
    }
    let report = generate(args)?;
    for w in &report.written {
        println!("wrote {}", w.path.display());
    }
    // The results page, refreshed with these figures (written even when some were skipped).
    if !report.written.is_empty() {
        let page = page::write(&args.results, &report)?;
        println!("wrote {} (the results page)", page.display());
    }
    for s in &report.skipped {
        eprintln!("skipped {}: {}", s.figure, s.reason);
    }
    for s in &report.failed {
        eprintln!("FAILED {}: {}", s.figure, s.reason);
    }
    println!(
        "{} files written to {}; {} of {} figures drawn{}",
        report.written.len(),
        args.out.display(),
        FIGURES.len() - report.skipped.len() - report.failed.len(),
        FIGURES.len(),
        if report.skipped.is_empty() {
            String::new()
        } else {
            format!(", skipped: {}", figure_names(&report.skipped))
        }
    );
    if !report.failed.is_empty() {
        bail!(
            "{} figure(s) failed: {}",
            report.failed.len(),
            figure_names(&report.failed)
        );
    }
    if report.written.is_empty() {
        let compare = args.results.join("compare");
        let hint = if compare.join("traversal").is_dir() {
            format!(
                "; `isoaccel compare` writes its experiments under {}: try --results {}",
                compare.display(),
                compare.display()
            )
        } else {
            String::new()
        };
        bail!(
            "nothing could be drawn from {} (see the messages above){hint}",
            args.results.display()
        );
    }
    Ok(())
}
