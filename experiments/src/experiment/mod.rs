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
//!
//! Shared here: the arguments, the output folder and files ([`Ctx`]), data sets ([`Data`]),
//! structures built ahead of a cold start ([`Prebuilt`]), and [`measure`]: one structure over
//! some views (timed without counters, then once with counters) and the identical-hits check.

pub mod compare;
pub mod loading;
pub mod measure;
pub mod memory;
pub mod overall;
pub mod scale;
pub mod traversal;
pub mod treelet_height;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, bail, Context, Result};
use clap::Args;
use harness::provenance::Provenance;
use harness::render::{Camera, Quality, Settings};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::Serialize;
use structures::accel::Query;
use structures::{AnyVolume, VoxelType};

use crate::registry::{self, Input};

/// The experiments, in the order `all` runs them.
pub const EXPERIMENTS: &[&str] = &[
    "traversal",
    "loading",
    "memory",
    "treelet-height",
    "overall",
];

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
    /// traversal, loading, memory, treelet-height, overall, all (those five), or scale (the
    /// 2048³ run, not part of all).
    pub name: String,
    /// Samples per axis of the generated data sets (default 256; scale: 2048; the MRI volume
    /// has its own size).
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
    /// Data sets, comma-separated: rm, attractor, marschner-lobb, gyroid, sphere, mri (the
    /// ch2better MRI template of Debian's mricron-data, skipped when absent). Default: each
    /// experiment's own (rm; overall: rm,attractor).
    #[arg(long, value_delimiter = ',')]
    pub data: Vec<String>,
    #[arg(long, value_delimiter = ',', help = crate::structures_help())]
    pub structures: Vec<String>,
    /// Seed of the generated data sets.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Iso-value (default: each data set's own: rm 16, attractor 25, mri 60, ...).
    #[arg(long)]
    pub iso: Option<f32>,
    /// Views, comma-separated: overview, zoom (default: both; loading: overview).
    #[arg(long, value_delimiter = ',')]
    pub views: Vec<String>,
    /// scale: the memory budget of every build and of every structure in core (bytes; K, M, G
    /// suffixes; default 4G).
    #[arg(long, value_parser = crate::parse_bytes)]
    pub memory: Option<u64>,
    /// scale: build treelets in the paper's layout (cell leaves, whole records per page; 46 GB
    /// for 2048³) instead of the compact one (18 GB).
    #[arg(long)]
    pub paper_layout: bool,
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
        let size = args
            .size
            .unwrap_or(if name == "scale" { scale::SIZE } else { 256 });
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

/// A folder removed (with what is in it) when dropped.
pub struct WorkDir(pub PathBuf);

impl Drop for WorkDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn check_data_name(name: &str) -> Result<()> {
    if name == harness::datasets::mri::NAME || harness::datasets::info(name).is_ok() {
        return Ok(());
    }
    let names: Vec<&str> = harness::datasets::datasets()
        .iter()
        .map(|d| d.name)
        .collect();
    bail!(
        "--data: unknown data set `{name}` (expected one of {}, {})",
        names.join(", "),
        harness::datasets::mri::NAME
    )
}

/// Generated data sets of at least this many voxels (512³) are streamed to a NRRD file under
/// `OUT_DIR/data/` (kept, and reused by later runs with the same name, size and seed) and
/// memory-mapped, so that each structure gets the volume without a copy.
pub const FILE_VOXELS: u64 = 512 * 512 * 512;

/// A data set and the iso-value it is looked at with.
pub struct Data {
    pub name: String,
    /// The volume: in memory, or mapped from `file`.
    pub volume: AnyVolume,
    pub file: Option<PathBuf>,
    pub iso: f32,
    /// Where it came from (generated with which size and seed, or a file).
    pub origin: String,
    pub seconds: f64,
}

impl Data {
    pub fn dims(&self) -> [usize; 3] {
        self.volume.dims()
    }
    pub fn spacing(&self) -> [f32; 3] {
        self.volume.spacing()
    }
    pub fn voxels(&self) -> u64 {
        self.dims().iter().map(|&d| d as u64).product()
    }
    /// The volume for one structure: a new mapping of the file, or a copy of the samples.
    pub fn any_volume(&self) -> Result<AnyVolume> {
        match &self.file {
            Some(p) => {
                structures::volume::open(p).with_context(|| format!("mapping {}", p.display()))
            }
            None => Ok(self.volume.clone()),
        }
    }
    /// Bytes of the raw volume.
    pub fn raw_bytes(&self) -> u64 {
        self.voxels() * self.volume.voxel_type().size() as u64
    }
}

/// Load data set `name` (generated at `size`³, or the MRI volume); `None` with a message when
/// it is the MRI volume and that is not installed. Large generated data sets go through a
/// file in `cache` (see [`FILE_VOXELS`]).
pub fn load_data(name: &str, size: usize, seed: u64, cache: &Path) -> Result<Option<Data>> {
    check_data_name(name)?;
    let start = Instant::now();
    if name == harness::datasets::mri::NAME {
        let Some(path) = harness::datasets::mri::path() else {
            eprintln!("{}", harness::datasets::mri::missing_message());
            return Ok(None);
        };
        let volume = structures::volume::open(&path)
            .with_context(|| format!("reading the MRI volume {}", path.display()))?;
        return Ok(Some(Data {
            name: name.to_string(),
            volume,
            file: None,
            iso: harness::datasets::mri::ISO,
            origin: path.display().to_string(),
            seconds: start.elapsed().as_secs_f64(),
        }));
    }
    let info = harness::datasets::info(name)?;
    let voxels = (size as u64).pow(3);
    let (volume, file) = if voxels >= FILE_VOXELS {
        let path = cache.join(format!("{name}-{size}-s{seed}-{}.nrrd", info.default_type));
        if !path.is_file() {
            std::fs::create_dir_all(cache)
                .with_context(|| format!("creating {}", cache.display()))?;
            eprintln!(
                "generating {name} {size}³ (seed {seed}) to {} ...",
                path.display()
            );
            harness::datasets::generate_to_file(
                name,
                [size; 3],
                seed,
                info.default_type,
                &path,
                true,
            )?;
        }
        let v = structures::volume::open(&path)
            .with_context(|| format!("mapping {}", path.display()))?;
        (v, Some(path))
    } else {
        eprintln!("generating {name} {size}³ (seed {seed}) ...");
        let v = harness::datasets::generate(name, [size; 3], seed, info.default_type)?;
        (v, None)
    };
    Ok(Some(Data {
        name: name.to_string(),
        volume,
        file,
        iso: info.default_iso,
        origin: format!("generated {name} {size}³ {} seed {seed}", info.default_type),
        seconds: start.elapsed().as_secs_f64(),
    }))
}

/// Load every data set of `names` for `ctx` (its size, seed and iso-value), skipping the MRI
/// volume when absent.
pub fn load_all(ctx: &Ctx, names: &[String]) -> Result<Vec<Data>> {
    let mut out = Vec::new();
    for n in names {
        let cache = ctx.args.out_dir.join("data");
        if let Some(mut d) = load_data(n, ctx.size, ctx.args.seed, &cache)? {
            if let Some(iso) = ctx.args.iso {
                d.iso = iso;
            }
            out.push(d);
        }
    }
    Ok(out)
}

/// The render settings of a named view.
pub fn view_settings(
    view: &str,
    data: &Data,
    image: (usize, usize),
    quality: Quality,
) -> Result<Settings> {
    let camera = Camera::named(view, data.dims(), data.spacing())
        .ok_or_else(|| anyhow!("unknown view `{view}` (expected overview or zoom)"))?;
    Ok(Settings {
        width: image.0,
        height: image.1,
        camera,
        quality,
        spacing: data.spacing(),
        counters: false,
    })
}

/// A structure ready to be opened: out-of-core structures have their file written (and
/// flushed to disk) in the work folder; the others are built when opened.
pub struct Prebuilt {
    pub structure: String,
    pub file: Option<(PathBuf, VoxelType)>,
    /// Seconds to write the file.
    pub build_seconds: Option<f64>,
    /// Peak resident memory of the process while the file was written (VmHWM), and what the
    /// process held before.
    pub build_peak_rss: Option<u64>,
    /// Peak anonymous resident memory while the file was written (sampled, see
    /// [`rss::AnonPeak`]): what the build held, without the volume's mapped pages.
    pub build_peak_anon: Option<u64>,
    pub rss_before: Option<u64>,
    pub disk_bytes: Option<u64>,
}

impl Prebuilt {
    /// Write the file of `structure` for `data` into `work` if it is out of core.
    pub fn new(structure: &str, data: &Data, work: &Path) -> Result<Prebuilt> {
        Self::with_params(
            structure,
            data,
            work,
            &structures::catalog::Settings::default(),
            "",
        )
    }

    /// [`Prebuilt::new`] with build parameters; `suffix` tells files apart.
    pub fn with_params(
        structure: &str,
        data: &Data,
        work: &Path,
        settings: &structures::catalog::Settings,
        suffix: &str,
    ) -> Result<Prebuilt> {
        if !registry::check_name(structure)?.out_of_core {
            return Ok(Prebuilt {
                structure: structure.to_string(),
                file: None,
                build_seconds: None,
                build_peak_rss: None,
                build_peak_anon: None,
                rss_before: None,
                disk_bytes: None,
            });
        }
        let path = work.join(format!("{}{suffix}.{structure}", data.name));
        let rss_before = rss::current();
        rss::reset_peak();
        let anon = rss::AnonPeak::start(std::time::Duration::from_millis(5));
        let r = structures::catalog::write_file(structure, &data.any_volume()?, &path, settings);
        let build_peak_anon = anon.stop();
        let r = r.with_context(|| format!("building {}", path.display()))?;
        let peak = rss::peak();
        sync_file(&path)?;
        Ok(Prebuilt {
            structure: structure.to_string(),
            file: Some((path, data.volume.voxel_type())),
            build_seconds: Some(r.seconds),
            build_peak_rss: peak,
            build_peak_anon,
            rss_before,
            disk_bytes: Some(r.bytes),
        })
    }

    /// The input to open it from (a cold cache is the caller's `OocOptions::cold`).
    pub fn input(&self, data: &Data) -> Result<Input> {
        Ok(match &self.file {
            Some((path, voxel)) => Input::File {
                path: path.clone(),
                structure: registry::check_name(&self.structure)?,
                voxel: *voxel,
            },
            None => Input::Volume(data.any_volume()?),
        })
    }

    /// Remove the file (when done with it).
    pub fn remove(&self) {
        if let Some((p, _)) = &self.file {
            let _ = std::fs::remove_file(p);
        }
    }
}

/// Flush a file just written to the disk, so that dropping it from the page cache
/// (`posix_fadvise(DONTNEED)` drops clean pages only) really makes the next read cold.
pub fn sync_file(path: &Path) -> Result<()> {
    std::fs::File::open(path)
        .and_then(|f| f.sync_all())
        .with_context(|| format!("flushing {}", path.display()))
}

/// Options that open a prebuilt structure from a cold page cache.
pub fn cold() -> registry::Options {
    registry::Options {
        cold: true,
        ..registry::Options::default()
    }
}

/// Resident memory of this process (Linux `/proc/self/status`); `None` elsewhere.
pub mod rss {
    fn status_kb(field: &str) -> Option<u64> {
        let s = std::fs::read_to_string("/proc/self/status").ok()?;
        let line = s.lines().find(|l| l.starts_with(field))?;
        line.split_whitespace().nth(1)?.parse::<u64>().ok()
    }
    /// Bytes resident now (VmRSS).
    pub fn current() -> Option<u64> {
        status_kb("VmRSS:").map(|k| k * 1024)
    }
    /// The peak resident bytes since the last [`reset_peak`] (VmHWM).
    pub fn peak() -> Option<u64> {
        status_kb("VmHWM:").map(|k| k * 1024)
    }
    /// Reset the peak to the current resident size (writing 5 to `/proc/self/clear_refs`,
    /// Linux ≥ 4.0); returns whether it worked.
    pub fn reset_peak() -> bool {
        std::fs::write("/proc/self/clear_refs", "5").is_ok()
    }
    /// Anonymous bytes resident now (RssAnon: the heap and stacks, not mapped files, whose
    /// pages are page cache the kernel may take back).
    pub fn anon() -> Option<u64> {
        status_kb("RssAnon:").map(|k| k * 1024)
    }

    /// The largest [`anon`] seen by a thread that reads it every few milliseconds (the kernel
    /// keeps no peak of it), from [`AnonPeak::start`] to [`AnonPeak::stop`].
    pub struct AnonPeak {
        stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
        thread: std::thread::JoinHandle<Option<u64>>,
    }

    impl AnonPeak {
        /// Start sampling every `period`.
        pub fn start(period: std::time::Duration) -> AnonPeak {
            use std::sync::atomic::{AtomicBool, Ordering};
            let stop = std::sync::Arc::new(AtomicBool::new(false));
            let flag = stop.clone();
            let thread = std::thread::spawn(move || {
                let mut peak = anon();
                loop {
                    peak = peak.max(anon());
                    if flag.load(Ordering::Acquire) {
                        return peak;
                    }
                    std::thread::sleep(period);
                }
            });
            AnonPeak { stop, thread }
        }
        /// Stop; the peak, `None` where RssAnon cannot be read.
        pub fn stop(self) -> Option<u64> {
            self.stop.store(true, std::sync::atomic::Ordering::Release);
            self.thread.join().unwrap_or(None)
        }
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

/// A progress bar on stderr when it is a terminal.
pub fn progress(len: usize, what: &str) -> ProgressBar {
    use std::io::IsTerminal;
    let bar = ProgressBar::new(len as u64);
    if std::io::stderr().is_terminal() {
        bar.set_draw_target(ProgressDrawTarget::stderr());
        if let Ok(style) = ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg}") {
            bar.set_style(style.progress_chars("=> "));
        }
    } else {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    bar.set_prefix(what.to_string());
    bar
}

/// Run experiment `args.name` (or all of them).
pub fn run(args: &ExperimentArgs) -> Result<()> {
    let names: Vec<&str> = match args.name.as_str() {
        "all" => EXPERIMENTS.to_vec(),
        n if EXPERIMENTS.contains(&n) || n == "scale" => vec![n],
        n => bail!(
            "unknown experiment `{n}`; the experiments are: {}, all (which runs those), scale",
            EXPERIMENTS.join(", ")
        ),
    };
    for n in names {
        run_one(n, args)?;
    }
    Ok(())
}

/// Run one experiment by name.
pub fn run_one(name: &str, args: &ExperimentArgs) -> Result<()> {
    match name {
        "traversal" => traversal::run(&Ctx::new("traversal", args)?).map(|_| ()),
        "loading" => loading::run(&Ctx::new("loading", args)?).map(|_| ()),
        "memory" => memory::run(&Ctx::new("memory", args)?).map(|_| ()),
        "treelet-height" => treelet_height::run(&Ctx::new("treelet-height", args)?).map(|_| ()),
        "overall" => overall::run(&Ctx::new("overall", args)?).map(|_| ()),
        "scale" => scale::run(&Ctx::new("scale", args)?).map(|_| ()),
        n => bail!("unknown experiment `{n}`"),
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

    #[test]
    fn frame_images_are_each_levels_first_or_spread_over_the_rounds() {
        use loading::{frames_with_images, FRAME_IMAGES};
        assert!(frames_with_images(&[], 1).is_empty());
        // Levels of detail: the first frame of each level.
        assert_eq!(frames_with_images(&[1, 1, 2, 2, 3, 4], 4), vec![0, 2, 4, 5]);
        // None: the first, the last and evenly between, at most FRAME_IMAGES.
        assert_eq!(frames_with_images(&[1; 3], 1), vec![0, 1, 2]);
        let many = frames_with_images(&[1; 100], 1);
        assert_eq!(many.len(), FRAME_IMAGES);
        assert_eq!((many[0], many[FRAME_IMAGES - 1]), (0, 99));
        assert!(many.windows(2).all(|w| w[0] < w[1]), "{many:?}");
    }

    #[test]
    fn unknown_data_sets_are_errors_and_the_mri_name_is_known() {
        assert!(check_data_name("rm").is_ok());
        assert!(check_data_name(harness::datasets::mri::NAME).is_ok());
        let e = check_data_name("moon").unwrap_err().to_string();
        assert!(e.contains("moon") && e.contains("attractor"), "{e}");
    }
}
