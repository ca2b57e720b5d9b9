//! `isoaccel experiment NAME`: the measurements of the testbed, each writing
//! `OUT_DIR/NAME/*.csv` and `OUT_DIR/NAME/NAME.json` (provenance, parameters, the rows again).
//!
//! * [`traversal`]: rays/s (LQ primary rays, HQ with shadow rays) and counters per ray of every
//!   structure and view, per-pixel cost images.
//! * [`loading`]: `treelet`, `wald` and `grid` from a cold page cache: time to the first image,
//!   to each level of detail, to the complete view; reads and bytes; the I/O trace and its
//!   replay through [`harness::disk_model`]; the error of every frame against the final one.
//! * [`memory`]: bytes in core, on disk and the working set over a sweep of iso-values; build
//!   time and peak memory of the build.
//! * [`treelet_height`]: the paper's Table 1 (treelet heights 3, 6, 9, 12).
//! * [`overall`]: the paper's Table 2 (`rm` and `attractor`, zoom and overview).
//! * [`iso_sweep`]: 8 iso-values in a row: per structure the time from an iso change to the
//!   first complete image and over the sweep, from a cold cache and warm.
//! * [`interactive`] (not part of `all`): the shipped `isoaccel view` sessions per structure
//!   from a cold cache: fps, loading and image error frame by frame.
//! * [`distributed`] (not part of `all`; a build with `--features mpi`): `render
//!   --distributed data` and `image` under `mpirun` for 1, 2 and more processes against one
//!   process: fps, time to the first image, bytes loaded per process, reduction traffic.
//!
//! Shared here: the arguments, the output folder and files ([`Ctx`]), data sets ([`Data`]),
//! structures built ahead of a cold start ([`Prebuilt`]), and [`measure`]: one structure over
//! some views (timed without counters, then once with counters) and the identical-hits check.

pub mod compare;
mod data;
pub mod distributed;
pub mod interactive;
pub mod iso_sweep;
pub mod loading;
pub mod measure;
pub mod memory;
pub mod overall;
mod prebuilt;
pub mod rss;
pub mod scale;
pub mod traversal;
pub mod treelet_height;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, bail, Context, Result};
use clap::Args;
use harness::provenance::Provenance;
use indicatif::ProgressBar;
use serde::Serialize;
use structures::accel::Query;
use structures::VoxelType;

use crate::registry;

use data::check_data_name;
pub use data::{load_all, load_data, view_settings, Data};
pub use prebuilt::{cold, Prebuilt, WorkDir};

/// An experiment's entry point (what it returns beyond success is for its other callers).
type Runner = fn(&Ctx) -> Result<()>;

/// Every experiment by name with its entry point: first the ones `all` runs, in its order
/// ([`IN_ALL`] of them), then those it leaves out.
const RUNNERS: [(&str, Runner); 9] = [
    ("traversal", |c| traversal::run(c).map(drop)),
    ("loading", |c| loading::run(c).map(drop)),
    ("memory", |c| memory::run(c).map(drop)),
    ("treelet-height", |c| treelet_height::run(c).map(drop)),
    ("overall", |c| overall::run(c).map(drop)),
    ("iso-sweep", iso_sweep::run),
    ("scale", |c| scale::run(c).map(drop)),
    ("interactive", |c| interactive::run(c).map(drop)),
    ("distributed", |c| distributed::run(c).map(drop)),
];

/// How many of [`RUNNERS`] `all` runs.
const IN_ALL: usize = 6;

/// The experiments, in the order `all` runs them.
pub fn experiments() -> Vec<&'static str> {
    RUNNERS[..IN_ALL].iter().map(|&(name, _)| name).collect()
}

/// The out-of-core structures of the catalog: built to a file in the work folder, then opened
/// from a cold cache.
pub fn out_of_core() -> Vec<&'static str> {
    structures::catalog::DESCRIPTORS
        .iter()
        .filter(|d| d.out_of_core)
        .map(|d| d.name)
        .collect()
}

#[derive(Args, Debug, Clone)]
pub struct ExperimentArgs {
    /// The experiment: traversal, loading, memory, treelet-height, overall, iso-sweep, all
    /// (those six), scale (the 2048³ run, not part of all), interactive (the shipped view
    /// sessions, not part of all) or distributed (over MPI processes, not part of all).
    #[arg(value_parser = experiment_parser())]
    pub name: String,
    /// Samples per axis of the generated data sets (default 256; scale: 2048; interactive and
    /// distributed: 128; the MRI volume has its own size).
    #[arg(long)]
    pub size: Option<usize>,
    /// A short run: fewer repeats, fewer iso-values, a smaller default image.
    #[arg(long)]
    pub quick: bool,
    /// Folder for the results (each experiment writes OUT_DIR/NAME/).
    #[arg(long, default_value = "results")]
    pub out_dir: PathBuf,
    /// Image size as WIDTHxHEIGHT (default 640x480, 160x120 with --quick).
    #[arg(long, value_parser = crate::parse_size)]
    pub image: Option<(usize, usize)>,
    /// Data sets, comma-separated: rm, rm-plateau, attractor, marschner-lobb, gyroid, sphere,
    /// mri (the ch2better MRI template of Debian's mricron-data, skipped when absent). Default:
    /// each experiment's own (rm; overall: rm,attractor).
    #[arg(long, value_delimiter = ',', value_parser = data_parser())]
    pub data: Vec<String>,
    #[arg(long, value_delimiter = ',', help = crate::structures_help(), value_parser = crate::structure_parser(false))]
    pub structures: Vec<String>,
    /// Seed of the generated data sets.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Iso-value (default: each data set's own: rm 16, attractor 25, mri 60, ...).
    #[arg(long, allow_negative_numbers = true)]
    pub iso: Option<f32>,
    /// Views, comma-separated (default: both; loading: overview).
    #[arg(long, value_delimiter = ',', value_parser = views_parser())]
    pub views: Vec<String>,
    /// scale: the memory budget of every build and of every structure in core (bytes; K, M, G
    /// suffixes; default 4G).
    #[arg(long, value_parser = crate::parse_bytes)]
    pub memory: Option<u64>,
    /// scale: build treelets in the paper's layout (cell leaves, whole records per page; 46 GB
    /// for 2048³) instead of the compact one (18 GB).
    #[arg(long)]
    pub paper_layout: bool,
    #[command(flatten)]
    pub threads: crate::ThreadsArg,
}

/// The experiments' names for `--help` and suggestions.
fn experiment_parser() -> clap::builder::PossibleValuesParser {
    use clap::builder::PossibleValue;
    clap::builder::PossibleValuesParser::new(
        experiments().into_iter().map(PossibleValue::new).chain([
            PossibleValue::new("all").help("the six above, in that order"),
            PossibleValue::new("scale").help("2048³ rm and attractor under one memory budget"),
            PossibleValue::new("interactive")
                .help("the shipped view sessions per structure, cold (not part of all)"),
            PossibleValue::new("distributed")
                .help("render over MPI processes against one process (--features mpi)"),
        ]),
    )
}

/// `--data`: the generated data sets and the MRI volume.
fn data_parser() -> clap::builder::PossibleValuesParser {
    use clap::builder::PossibleValue;
    clap::builder::PossibleValuesParser::new(
        harness::datasets::datasets()
            .iter()
            .map(|d| PossibleValue::new(d.name).help(d.description))
            .chain([PossibleValue::new(harness::datasets::mri::NAME).help(
                "the ch2better MRI template of Debian's mricron-data (skipped when absent)",
            )]),
    )
}

/// `--views`: the named views.
fn views_parser() -> clap::builder::PossibleValuesParser {
    use clap::ValueEnum;
    clap::builder::PossibleValuesParser::new(
        crate::View::value_variants()
            .iter()
            .filter_map(|v| v.to_possible_value()),
    )
}

/// The parameters recorded in every JSON file.
#[derive(Clone, Debug, Serialize)]
pub struct Parameters {
    pub size: usize,
    pub memory: Option<u64>,
    pub quick: bool,
    pub image: (usize, usize),
    pub data: Vec<String>,
    pub structures: Vec<String>,
    pub seed: u64,
    pub iso: Option<f32>,
    pub views: Vec<String>,
    pub repeats: usize,
    pub hq_repeats: usize,
}

/// One experiment's run: its folder, provenance and parameters.
pub struct Ctx {
    pub name: &'static str,
    /// Samples per axis of generated data sets (`--size`, or the experiment's default).
    pub size: usize,
    pub dir: PathBuf,
    pub provenance: Provenance,
    pub args: ExperimentArgs,
    pub image: (usize, usize),
    pub started: Instant,
}

impl Ctx {
    /// Check the arguments and create `OUT_DIR/NAME`.
    pub fn new(name: &'static str, args: &ExperimentArgs) -> Result<Ctx> {
        let size = args.size.unwrap_or(match name {
            "scale" => scale::SIZE,
            "interactive" => interactive::SIZE,
            "distributed" => distributed::SIZE,
            _ => 256,
        });
        structures::volume::check_dims([size as u64; 3], VoxelType::U8)
            .map_err(|e| anyhow!("--size: {e}"))?;
        for s in &args.structures {
            registry::check_name(s).context("--structures")?;
        }
        for d in &args.data {
            check_data_name(d)?;
        }
        for v in &args.views {
            if !["overview", "zoom"].contains(&v.as_str()) {
                bail!("--views: unknown view `{v}` (expected overview or zoom)");
            }
        }
        if let Some(iso) = args.iso {
            Query::new(&[iso]).map_err(|e| anyhow!("--iso: {e}"))?;
        }
        let image = args
            .image
            .unwrap_or(if args.quick { (160, 120) } else { (640, 480) });
        // The folder is made when the first file is written.
        let dir = args.out_dir.join(name);
        Ok(Ctx {
            name,
            size,
            dir,
            provenance: Provenance::collect(),
            args: args.clone(),
            image,
            started: Instant::now(),
        })
    }

    /// Timed frames per measurement (their median is reported).
    pub fn repeats(&self) -> usize {
        if self.args.quick {
            3
        } else {
            5
        }
    }

    /// Timed HQ frames (twice the rays of an LQ frame, or more).
    pub fn hq_repeats(&self) -> usize {
        if self.args.quick {
            1
        } else {
            5
        }
    }

    /// The structures to run: `--structures`, or `default`.
    /// Structures meant only for small volumes (a brute-force toy) are left out of the default
    /// above their size, saying so; `--structures` names them explicitly.
    pub fn structures(&self, default: &[&str]) -> Vec<String> {
        if self.args.structures.is_empty() {
            default
                .iter()
                .filter(|s| {
                    let suits = structures::catalog::find(s)
                        .map_or(true, |d| d.suits([self.size; 3]));
                    if !suits {
                        eprintln!(
                            "{}: {s} left out at {}³ (meant for smaller volumes; --structures names it)",
                            self.name, self.size
                        );
                    }
                    suits
                })
                .map(|s| s.to_string())
                .collect()
        } else {
            self.args.structures.clone()
        }
    }

    /// The views to render: `--views`, or `default`.
    pub fn views(&self, default: &[&str]) -> Vec<String> {
        if self.args.views.is_empty() {
            default.iter().map(|s| s.to_string()).collect()
        } else {
            self.args.views.clone()
        }
    }

    /// The data sets to run: `--data`, or `default`.
    pub fn data_names(&self, default: &[&str]) -> Vec<String> {
        if self.args.data.is_empty() {
            default.iter().map(|s| s.to_string()).collect()
        } else {
            self.args.data.clone()
        }
    }

    pub fn parameters(&self, data: &[String], structures: &[String]) -> Parameters {
        Parameters {
            size: self.size,
            memory: self.args.memory,
            quick: self.args.quick,
            image: self.image,
            data: data.to_vec(),
            structures: structures.to_vec(),
            seed: self.args.seed,
            iso: self.args.iso,
            views: self.args.views.clone(),
            repeats: self.repeats(),
            hq_repeats: self.hq_repeats(),
        }
    }

    fn make_dir(&self) -> Result<()> {
        std::fs::create_dir_all(&self.dir)
            .with_context(|| format!("creating {}", self.dir.display()))
    }

    /// Write `rows` as `DIR/file` (CSV with a header from the rows' fields), atomically.
    pub fn csv<R: Serialize>(&self, file: &str, rows: &[R]) -> Result<PathBuf> {
        self.make_dir()?;
        let path = self.dir.join(file);
        crate::io::write_csv(&path, rows).with_context(|| format!("writing {}", path.display()))?;
        Ok(path)
    }

    /// Write `DIR/NAME.json`: the experiment's name, provenance, parameters, seconds taken and
    /// the fields of `body`.
    pub fn json<B: Serialize>(&self, parameters: &Parameters, body: &B) -> Result<PathBuf> {
        let mut v = serde_json::json!({
            "experiment": self.name,
            "provenance": self.provenance,
            "parameters": parameters,
            "seconds": self.started.elapsed().as_secs_f64(),
        });
        if let (Some(obj), serde_json::Value::Object(extra)) =
            (v.as_object_mut(), serde_json::to_value(body)?)
        {
            obj.extend(extra);
        }
        self.make_dir()?;
        let path = self.dir.join(format!("{}.json", self.name));
        crate::io::write_json(&path, &v).with_context(|| format!("writing {}", path.display()))?;
        Ok(path)
    }

    /// A work folder for structure files, `DIR/work`, removed when dropped.
    pub fn work_dir(&self) -> Result<WorkDir> {
        let p = self.dir.join("work");
        std::fs::create_dir_all(&p).with_context(|| format!("creating {}", p.display()))?;
        Ok(WorkDir(p))
    }

    /// Start structure `name` on `data`: name it on `bar` and on stderr, and write its file
    /// into `work` if it is out of core.
    pub fn prebuild(
        &self,
        bar: &ProgressBar,
        data: &Data,
        name: &str,
        work: &WorkDir,
    ) -> Result<Prebuilt> {
        bar.set_message(name.to_string());
        eprintln!("{}: {} {name} ...", self.name, data.name);
        Prebuilt::new(name, data, &work.0)
    }

    /// One line at the end of an experiment.
    pub fn done(&self, files: &[PathBuf]) {
        let names: Vec<String> = files
            .iter()
            .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
            .collect();
        eprintln!(
            "{}: {:.1} s → {} ({})",
            self.name,
            self.started.elapsed().as_secs_f64(),
            self.dir.display(),
            names.join(", ")
        );
    }
}

/// Bytes free for an unprivileged writer on the file system holding `dir` (or its nearest
/// existing ancestor).
pub fn free_bytes(dir: &Path) -> Result<u64> {
    let mut p = dir;
    while !p.exists() {
        p = match p.parent() {
            Some(q) if !q.as_os_str().is_empty() => q,
            _ => Path::new("."),
        };
        if p == Path::new(".") {
            break;
        }
    }
    let s = rustix::fs::statvfs(p)
        .map_err(|e| anyhow!("reading the free space of {}: {e}", p.display()))?;
    Ok(s.f_bavail.saturating_mul(s.f_frsize))
}

/// A progress bar on stderr when it is a terminal (the one style of `crate::progress`).
pub fn progress(len: usize, what: &str) -> ProgressBar {
    crate::progress::bar(len as u64, what)
}

/// Run experiment `args.name` (or all of them).
pub fn run(args: &ExperimentArgs) -> Result<()> {
    let names: Vec<&str> = match args.name.as_str() {
        "all" => experiments(),
        n if RUNNERS.iter().any(|&(name, _)| name == n) => vec![n],
        n => {
            let others: Vec<&str> = RUNNERS[IN_ALL..].iter().map(|&(name, _)| name).collect();
            bail!(
                "unknown experiment `{n}`; the experiments are: {}, all (which runs those), {}",
                experiments().join(", "),
                others.join(", ")
            )
        }
    };
    for n in names {
        run_one(n, args)?;
    }
    results_page(&args.out_dir)
}

/// Draw the figures of `out_dir` into `out_dir/figures/` and write the results page
/// `out_dir/index.html` (every experiment in the folder, this run's and earlier ones').
pub fn results_page(out_dir: &Path) -> Result<()> {
    let (page, report) = paper_figures::results_page(out_dir)
        .with_context(|| format!("writing the results page of {}", out_dir.display()))?;
    eprintln!(
        "results page: {} ({} figures drawn into {})",
        page.display(),
        report.figures.len(),
        out_dir.join("figures").display()
    );
    Ok(())
}

/// Run one experiment by name.
pub fn run_one(name: &str, args: &ExperimentArgs) -> Result<()> {
    match RUNNERS.iter().find(|&&(n, _)| n == name) {
        Some(&(name, run)) => run(&Ctx::new(name, args)?),
        None => bail!("unknown experiment `{name}`"),
    }
}

/// `x / y`, or NaN when `y` is zero or not finite.
pub fn ratio(x: f64, y: f64) -> f64 {
    if y > 0.0 && y.is_finite() {
        x / y
    } else {
        f64::NAN
    }
}

/// Megabytes (10⁶ bytes) for printing.
pub fn mb(bytes: u64) -> f64 {
    bytes as f64 / 1e6
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ratios_of_nothing_are_nan() {
        assert_eq!(ratio(3.0, 2.0), 1.5);
        assert!(ratio(1.0, 0.0).is_nan());
        assert!(ratio(1.0, f64::NAN).is_nan());
        assert!(ratio(1.0, f64::INFINITY).is_nan());
    }

    #[test]
    fn median_of_odd_and_even_lists() {
        assert_eq!(measure::median(vec![3.0, 1.0, 2.0]), 2.0);
        // The upper of the two middle values.
        assert_eq!(measure::median(vec![4.0, 1.0, 3.0, 2.0]), 3.0);
        assert_eq!(measure::median(vec![7.0]), 7.0);
    }

    #[test]
    fn llnl_extrapolation_factors() {
        let (v, s) = loading::llnl_scale(2048 * 2048 * 1920);
        assert!((v - 1.0).abs() < 1e-12 && (s - 1.0).abs() < 1e-12);
        // An eighth of the voxels: 8× the bytes by volume, 4× by surface.
        let (v, s) = loading::llnl_scale(1024 * 1024 * 960);
        assert!((v - 8.0).abs() < 1e-9 && (s - 4.0).abs() < 1e-9, "{v} {s}");
    }

    #[test]
    fn iso_sweep_starts_at_the_data_sets_iso_and_stays_in_range() {
        let data = load_data("rm", 16, 1, Path::new("unused"))
            .unwrap()
            .unwrap();
        let (lo, hi) = data.volume.value_range_f32();
        let isos = memory::iso_sweep(&data, 8);
        assert_eq!(isos[0], data.iso);
        assert!(isos.len() >= 7 && isos.len() <= 8, "{isos:?}");
        assert!(isos.iter().all(|&v| v >= lo && v <= hi), "{isos:?}");
        let mut sorted = isos.clone();
        sorted.sort_by(f32::total_cmp);
        sorted.dedup();
        assert_eq!(sorted.len(), isos.len(), "duplicates in {isos:?}");
    }
}
