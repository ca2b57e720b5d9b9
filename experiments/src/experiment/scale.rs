//! `scale`: the paper's claim at the paper's scale: one machine handles a volume of the size
//! of LLNL's Richtmyer–Meshkov time step (2048×2048×1920, 7.5 GB) that DeMarle et al. needed
//! 32 nodes for. By default `rm` and `attractor` at 2048³ 8-bit (8 GiB each), under one
//! memory budget (`--memory`, default 4 GiB) for every build and every structure in core.
//!
//! Per data set:
//! 1. **Disk check.** The free space of `OUT_DIR` must hold the volume (unless it is already
//!    in `OUT_DIR/data/`) and the largest structure file (exact sizes from each format's plan),
//!    plus a margin; otherwise the run stops before writing anything, naming what it needs.
//! 2. **Volume.** Generated slab by slab to `OUT_DIR/data/NAME-SIZE-sSEED-u8.nrrd` (bounded
//!    memory; kept for later runs, like every experiment's data ≥ 512³) and memory-mapped.
//! 3. **Per structure** (`treelet` at height 9, `wald`, `grid`), one at a time so that only one
//!    structure file is on disk: the build's planned memory is checked against the budget (a
//!    build that would exceed it is not started, and the row says why); the file is written,
//!    timed, with the peak anonymous memory sampled every 5 ms and the kernel's VmHWM (which
//!    also counts the volume's mapped pages, page cache the kernel can take back); then for each
//!    view (zoom, overview) the structure is opened from a cold page cache with the budget as
//!    its in-core limit, the view is rendered round by round until complete (time to the first
//!    image, to each level of detail, until the bytes in core last grew, to complete; bytes
//!    loaded; reads), then timed in LQ and HQ (median of the repeats); then a plain sequential
//!    read of as many bytes from the start of the same file, from a cold cache, is timed, and
//!    the working set's arrival is given as a ratio to it. The file is removed before the next
//!    structure.
//!
//! `treelet` uses the compact layout by default: the paper's layout is 46 GB at 2048³ (5.35×
//! the raw volume, against the paper's 4.4× for LLNL), more than the machine this was written on
//! had free; `--paper-layout` asks for it (the disk check refuses it where it does not fit).
//!
//! Files: `builds.csv` (a row per data set and structure), `scale.csv` (per data set, view and
//! structure), `levels.csv` (per view and level of detail), `data.csv` (per data set: generated
//! or found, seconds, peak anonymous memory), `scale.md` (the table beside the paper's Table 2),
//! `scale.json` (all of it, with provenance, the paper's rows and the memory cgroup if any).

use std::path::Path;
use std::time::{Duration, Instant};
use structures::accel::Tracing;

use anyhow::{anyhow, bail, Context, Result};
use harness::render::{Quality, Settings};
use serde::Serialize;
use structures::accel::{Accelerator, Query};
use structures::treelet::{Geometry, Layout};
use structures::{GridParams, TreeletParams, Voxel, VoxelType};

use super::measure::time_frames;
use super::overall::{PAPER_MACHINE, PAPER_TABLE_2};
use super::{load_data, mb, rss, view_settings, Ctx, Data, Prebuilt};
use crate::registry::{self, Options, Source, Visit};

/// Samples per axis by default.
pub const SIZE: usize = 2048;
/// The default memory budget.
pub const MEMORY: u64 = 4 << 30;
/// Free space kept beyond what the files need.
const DISK_MARGIN: u64 = 1 << 30;

/// One structure's build.
#[derive(Clone, Debug, Serialize)]
pub struct BuildRow {
    pub data: String,
    pub structure: String,
    pub budget_bytes: u64,
    /// What the build planned to hold, from the format's plan.
    pub planned_bytes: u64,
    pub build_seconds: f64,
    /// Peak anonymous resident bytes (sampled every 5 ms).
    pub peak_anon_bytes: u64,
    /// Peak resident bytes (VmHWM, including the volume's mapped pages).
    pub peak_rss_bytes: u64,
    pub rss_before_bytes: u64,
    pub within_budget: bool,
    pub disk_bytes: u64,
    pub raw_bytes: u64,
    /// Why the structure did not run, empty when it did.
    pub error: String,
}

/// One view of one structure.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub data: String,
    pub view: String,
    pub iso: f32,
    pub structure: String,
    pub width: usize,
    pub height: usize,
    pub budget_bytes: u64,
    /// From the cold open: opening the file (header, tables) and `prepare`.
    pub open_seconds: f64,
    pub first_image_seconds: f64,
    pub loading_seconds: f64,
    pub rounds: u32,
    pub working_set_bytes: u64,
    /// From the cold open until the bytes in core last grew (the loader's time, without the
    /// rendering that `loading_seconds` also holds; sampled every millisecond).
    pub working_set_seconds: f64,
    pub reads: u64,
    pub bytes_read: u64,
    /// A plain sequential read of `working_set_bytes` of the same file from a cold cache.
    pub sequential_read_seconds: f64,
    /// `working_set_seconds` over `sequential_read_seconds`.
    pub loading_over_sequential: f64,
    pub fps_lq: f64,
    pub fps_hq: f64,
    pub rays_per_second_lq: f64,
    pub rays_per_second_hq: f64,
    /// Peak anonymous resident bytes from the open to the last timed frame.
    pub peak_anon_bytes: u64,
    /// Why the view did not finish, empty when it did.
    pub error: String,
}

/// When a level of detail became usable.
#[derive(Clone, Debug, Serialize)]
pub struct LevelRow {
    pub data: String,
    pub view: String,
    pub structure: String,
    pub levels_loaded: u8,
    pub seconds: f64,
    pub bytes_loaded: u64,
}

/// What generating (or finding) a data set took.
#[derive(Clone, Debug, Serialize)]
pub struct DataRow {
    pub data: String,
    pub file: String,
    pub generated: bool,
    pub seconds: f64,
    pub peak_anon_bytes: u64,
    pub bytes: u64,
}

/// Everything the run measured.
#[derive(Default)]
pub struct Outcome {
    pub data: Vec<DataRow>,
    pub builds: Vec<BuildRow>,
    pub rows: Vec<Row>,
    pub levels: Vec<LevelRow>,
}

/// The structures of the scale run.
pub const STRUCTURES: &[&str] = &["treelet", "wald", "grid"];

fn treelet_params(ctx: &Ctx) -> TreeletParams {
    TreeletParams {
        height: 9,
        layout: if ctx.args.paper_layout {
            Layout::Paper
        } else {
            Layout::Compact
        },
    }
}

/// Bytes of the file of `structure` for a `dims` volume, and what its build holds in memory.
pub fn plan(ctx: &Ctx, structure: &str, dims: [u64; 3], voxel: VoxelType) -> Result<(u64, u64)> {
    Ok(match structure {
        "treelet" => {
            let p = treelet_params(ctx);
            let g = Geometry::new(dims, voxel, p.height, p.layout)?;
            (g.file_len, structures::treelet::plan_memory(&g))
        }
        "wald" => {
            let p = structures::wald::file::plan(
                dims,
                voxel,
                structures::wald::WaldParams::default().leaf_cells,
            )?;
            (p.file_len, p.memory)
        }
        "grid" => {
            let p = structures::grid::plan(dims, voxel, GridParams::default())?;
            (p.file_len, p.memory)
        }
        other => bail!("scale measures {}, not `{other}`", STRUCTURES.join(", ")),
    })
}

/// The free space the run needs for data set `name`: its volume unless `cached`, and the
/// largest structure file, plus a margin. Errors name what is short.
pub fn check_disk(
    ctx: &Ctx,
    name: &str,
    structures: &[String],
    cached: bool,
    free: u64,
) -> Result<()> {
    let dims = [ctx.size as u64; 3];
    let volume = if cached {
        0
    } else {
        dims.iter().product::<u64>() + structures::volume::nrrd::ATTACHED_HEADER_BYTES as u64
    };
    let mut largest = ("", 0u64);
    for s in structures {
        let (bytes, _) = plan(ctx, s, dims, VoxelType::U8)?;
        if bytes > largest.1 {
            largest = (s.as_str(), bytes);
        }
    }
    let need = volume + largest.1 + DISK_MARGIN;
    if free < need {
        bail!(
            "not enough disk space in {} for {name} {}³: it needs {:.1} GB (the volume {:.1} GB{}, \
             the largest structure file, {}, {:.1} GB, and a {:.1} GB margin), {:.1} GB are free; \
             free some space, give --out-dir on a larger disk, or a smaller --size",
            ctx.args.out_dir.display(),
            ctx.size,
            need as f64 / 1e9,
            volume as f64 / 1e9,
            if cached { ", already there" } else { "" },
            largest.0,
            largest.1 as f64 / 1e9,
            DISK_MARGIN as f64 / 1e9,
            free as f64 / 1e9
        );
    }
    Ok(())
}

/// The cached volume file of data set `name` (see [`super::load_data`]).
fn cache_file(ctx: &Ctx, name: &str) -> Result<std::path::PathBuf> {
    let info = harness::datasets::info(name)?;
    Ok(ctx.args.out_dir.join("data").join(format!(
        "{name}-{}-s{}-{}.nrrd",
        ctx.size, ctx.args.seed, info.default_type
    )))
}

pub fn run(ctx: &Ctx) -> Result<Outcome> {
    let memory = ctx.args.memory.unwrap_or(MEMORY);
    let names = ctx.data_names(&["rm", "attractor"]);
    for n in &names {
        if n == harness::datasets::mri::NAME {
            bail!("--data: scale generates its data sets; the MRI volume has its own size");
        }
    }
    let structures = ctx.structures(STRUCTURES);
    for s in &structures {
        if !STRUCTURES.contains(&s.as_str()) {
            bail!(
                "--structures: scale measures {}, not `{s}`",
                STRUCTURES.join(", ")
            );
        }
    }
    let views = ctx.views(&["zoom", "overview"]);
    let mut out = Outcome::default();
    for name in &names {
        let cached = cache_file(ctx, name)?.is_file();
        check_disk(
            ctx,
            name,
            &structures,
            cached,
            super::free_bytes(&ctx.args.out_dir)?,
        )?;
        let anon = rss::AnonPeak::start(Duration::from_millis(5));
        let data = load_data(
            name,
            ctx.size,
            ctx.args.seed,
            &ctx.args.out_dir.join("data"),
        );
        let peak = anon.stop();
        let mut data = data?.ok_or_else(|| anyhow!("{name}: no such data set"))?;
        if let Some(iso) = ctx.args.iso {
            data.iso = iso;
        }
        eprintln!(
            "scale: {name} {}³ {} in {:.1} s",
            ctx.size,
            if cached { "mapped" } else { "generated" },
            data.seconds
        );
        out.data.push(DataRow {
            data: name.clone(),
            file: data
                .file
                .as_ref()
                .map_or_else(|| "in memory".into(), |p| p.display().to_string()),
            generated: !cached,
            seconds: data.seconds,
            peak_anon_bytes: peak.unwrap_or(0),
            bytes: data.raw_bytes(),
        });
        let work = ctx.work_dir()?;
        for s in &structures {
            run_structure(ctx, &data, s, &views, memory, &work.0, &mut out)?;
        }
    }
    write(ctx, &names, &structures, memory, &out)?;
    Ok(out)
}

fn run_structure(
    ctx: &Ctx,
    data: &Data,
    structure: &str,
    views: &[String],
    memory: u64,
    work: &Path,
    out: &mut Outcome,
) -> Result<()> {
    let dims = data.dims().map(|d| d as u64);
    let (_, planned) = plan(ctx, structure, dims, data.volume.voxel_type())?;
    let mut row = BuildRow {
        data: data.name.clone(),
        structure: structure.to_string(),
        budget_bytes: memory,
        planned_bytes: planned,
        build_seconds: f64::NAN,
        peak_anon_bytes: 0,
        peak_rss_bytes: 0,
        rss_before_bytes: 0,
        within_budget: false,
        disk_bytes: 0,
        raw_bytes: data.raw_bytes(),
        error: String::new(),
    };
    if planned > memory {
        row.error = format!(
            "the build holds {} MiB, more than the {} MiB budget",
            planned >> 20,
            memory >> 20
        );
        eprintln!("scale: {} {structure}: not built: {}", data.name, row.error);
        out.builds.push(row);
        return Ok(());
    }
    eprintln!("scale: {} {structure}: building ...", data.name);
    let mut params = structures::catalog::Settings {
        build_budget_bytes: Some(memory),
        progress: true,
        ..Default::default()
    };
    if structure == "treelet" {
        let p = treelet_params(ctx);
        params.params.set("height", p.height);
        params.params.set("layout", p.layout);
    }
    let pre = match Prebuilt::with_params(structure, data, work, &params, "") {
        Ok(p) => p,
        Err(e) => {
            row.error = format!("{e:#}");
            eprintln!(
                "scale: {} {structure}: build failed: {}",
                data.name, row.error
            );
            out.builds.push(row);
            return Ok(());
        }
    };
    row.build_seconds = pre.build_seconds.unwrap_or(f64::NAN);
    row.peak_anon_bytes = pre.build_peak_anon.unwrap_or(0);
    row.peak_rss_bytes = pre.build_peak_rss.unwrap_or(0);
    row.rss_before_bytes = pre.rss_before.unwrap_or(0);
    row.within_budget = pre.build_peak_anon.is_some_and(|p| p <= memory);
    row.disk_bytes = pre.disk_bytes.unwrap_or(0);
    eprintln!(
        "scale: {} {structure}: built in {:.1} s, {:.2} GB on disk, peak {:.0} MB anonymous \
         ({:.0} MB with mapped pages)",
        data.name,
        row.build_seconds,
        row.disk_bytes as f64 / 1e9,
        mb(row.peak_anon_bytes),
        mb(row.peak_rss_bytes)
    );
    out.builds.push(row);
    let result = run_views(ctx, data, &pre, views, memory, out);
    pre.remove();
    result
}

fn run_views(
    ctx: &Ctx,
    data: &Data,
    pre: &Prebuilt,
    views: &[String],
    memory: u64,
    out: &mut Outcome,
) -> Result<()> {
    let ooc = Options {
        settings: structures::catalog::Settings {
            budget_bytes: Some(memory),
            ..Default::default()
        },
        cold: true,
    };
    let file = pre
        .file
        .as_ref()
        .map(|(p, _)| p.clone())
        .ok_or_else(|| anyhow!("{} has no file", pre.structure))?;
    for view in views {
        let settings = view_settings(view, data, ctx.image, Quality::Lq)?;
        eprintln!(
            "scale: {} {view} {}: loading cold ...",
            data.name, pre.structure
        );
        let anon = rss::AnonPeak::start(Duration::from_millis(5));
        let job = ViewJob {
            query: Query::single(data.iso),
            settings,
            repeats: ctx.repeats(),
            hq_repeats: ctx.hq_repeats(),
        };
        let measured = registry::with_structure(Some(&pre.structure), pre.input(data)?, &ooc, job)
            .and_then(|r| r);
        let peak = anon.stop().unwrap_or(0);
        let mut row = Row {
            data: data.name.clone(),
            view: view.clone(),
            iso: data.iso,
            structure: pre.structure.clone(),
            width: ctx.image.0,
            height: ctx.image.1,
            budget_bytes: memory,
            open_seconds: f64::NAN,
            first_image_seconds: f64::NAN,
            loading_seconds: f64::NAN,
            rounds: 0,
            working_set_bytes: 0,
            working_set_seconds: f64::NAN,
            reads: 0,
            bytes_read: 0,
            sequential_read_seconds: f64::NAN,
            loading_over_sequential: f64::NAN,
            fps_lq: f64::NAN,
            fps_hq: f64::NAN,
            rays_per_second_lq: f64::NAN,
            rays_per_second_hq: f64::NAN,
            peak_anon_bytes: peak,
            error: String::new(),
        };
        match measured {
            Ok(m) => {
                registry::drop_from_cache(&file)?;
                let seq = crate::io::sequential_read(&file, 0, m.working_set_bytes)?;
                row.open_seconds = m.open_seconds;
                row.first_image_seconds = m.first_image_seconds;
                row.loading_seconds = m.loading_seconds;
                row.rounds = m.rounds;
                row.working_set_bytes = m.working_set_bytes;
                row.working_set_seconds = m.working_set_seconds;
                row.reads = m.reads;
                row.bytes_read = m.bytes_read;
                row.sequential_read_seconds = seq;
                row.loading_over_sequential = super::ratio(m.working_set_seconds, seq);
                row.fps_lq = m.lq.fps;
                row.fps_hq = m.hq.fps;
                row.rays_per_second_lq = m.lq.rays_per_second;
                row.rays_per_second_hq = m.hq.rays_per_second;
                for &(lod, seconds, bytes) in &m.levels {
                    out.levels.push(LevelRow {
                        data: data.name.clone(),
                        view: view.clone(),
                        structure: pre.structure.clone(),
                        levels_loaded: lod,
                        seconds,
                        bytes_loaded: bytes,
                    });
                }
                eprintln!(
                    "scale: {} {view} {}: first image {:.3} s, complete {:.1} s ({:.2} GB, \
                     sequential read {:.1} s), {:.2} fps LQ, {:.2} fps HQ",
                    data.name,
                    pre.structure,
                    row.first_image_seconds,
                    row.loading_seconds,
                    row.working_set_bytes as f64 / 1e9,
                    seq,
                    row.fps_lq,
                    row.fps_hq
                );
            }
            Err(e) => {
                row.error = format!("{e:#}");
                eprintln!(
                    "scale: {} {view} {}: failed: {}",
                    data.name, pre.structure, row.error
                );
            }
        }
        out.rows.push(row);
    }
    Ok(())
}

/// What one cold view gave.
struct Measured {
    open_seconds: f64,
    first_image_seconds: f64,
    loading_seconds: f64,
    rounds: u32,
    levels: Vec<(u8, f64, u64)>,
    working_set_bytes: u64,
    working_set_seconds: f64,
    reads: u64,
    bytes_read: u64,
    lq: super::measure::Timing,
    hq: super::measure::Timing,
}

struct ViewJob {
    query: Query,
    settings: Settings,
    repeats: usize,
    hq_repeats: usize,
}

impl Visit for ViewJob {
    type Out = Result<Measured>;
    fn visit<A: Accelerator, T: Voxel>(self, mut acc: A, src: Source) -> Result<Measured> {
        let start = Instant::now();
        let prep = acc.prepare(&self.query)?;
        let loaded = super::loading::load_view(&acc, start, &self.settings, None, None)?;
        let (lq, _) = time_frames(&acc, &self.settings, self.repeats);
        let hq_settings = Settings {
            quality: Quality::Hq,
            ..self.settings
        };
        let (hq, _) = time_frames(&acc, &hq_settings, self.hq_repeats);
        let io = acc.io_trace();
        Ok(Measured {
            open_seconds: src.build_seconds + prep.seconds,
            first_image_seconds: loaded.first_image_seconds,
            loading_seconds: loaded.complete_seconds,
            rounds: loaded.rounds,
            levels: loaded.levels,
            working_set_bytes: loaded.loaded_bytes,
            // The residency sampler's first record of the final byte count: when the last
            // bytes arrived.
            working_set_seconds: loaded
                .timeline
                .iter()
                .find(|r| r.bytes_loaded == loaded.loaded_bytes)
                .map_or(loaded.complete_seconds, |r| r.seconds),
            reads: io.map_or(0, |t| t.reads() as u64),
            bytes_read: io.map_or(0, |t| t.bytes()),
            lq,
            hq,
        })
    }
}

/// The memory cgroup this process runs in, if any: its limit and peak usage (page cache
/// included), so that a run under a hard limit (`memory.limit_in_bytes`, cgroup v1, or
/// `memory.max`, v2) says so in its results.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Cgroup {
    pub path: String,
    pub limit_bytes: Option<u64>,
    pub max_usage_bytes: Option<u64>,
    /// Times the limit was hit (v1 `memory.failcnt`).
    pub failcnt: Option<u64>,
}

/// Read [`Cgroup`] from `/proc/self/cgroup` (Linux), `None` elsewhere.
pub fn cgroup() -> Option<Cgroup> {
    let text = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    let read = |p: String| -> Option<u64> { std::fs::read_to_string(p).ok()?.trim().parse().ok() };
    for line in text.lines() {
        let mut parts = line.splitn(3, ':');
        let (_, controllers, path) = (parts.next()?, parts.next()?, parts.next()?);
        if controllers.split(',').any(|c| c == "memory") {
            let dir = format!("/sys/fs/cgroup/memory{path}");
            return Some(Cgroup {
                path: path.to_string(),
                limit_bytes: read(format!("{dir}/memory.limit_in_bytes")),
                max_usage_bytes: read(format!("{dir}/memory.max_usage_in_bytes")),
                failcnt: read(format!("{dir}/memory.failcnt")),
            });
        }
        if controllers.is_empty() {
            let dir = format!("/sys/fs/cgroup{path}");
            if Path::new(&format!("{dir}/memory.max")).exists() {
                return Some(Cgroup {
                    path: path.to_string(),
                    limit_bytes: read(format!("{dir}/memory.max")),
                    max_usage_bytes: read(format!("{dir}/memory.peak")),
                    failcnt: None,
                });
            }
        }
    }
    None
}

/// The markdown table: our rows beside the paper's Table 2.
pub fn markdown(ctx: &Ctx, out: &Outcome) -> String {
    let mut s = format!(
        "# scale: {}³ beside the paper's Table 2\n\n\
         Ours: {} ({} cores), {}, image {}×{}, memory budget {} MiB, `isoaccel experiment scale \
         --size {}`. Paper: {PAPER_MACHINE}, LLNL 2048×2048×1920 and the Attractor, treelets of \
         height 9. Loading is from a cold page cache until the view is complete (rendering \
         included); the working set is the bytes in core then, \"in core\" the time they took to \
         arrive, beside a plain sequential read of as many bytes of the same file, cold; fps is \
         the median of the timed frames (HQ: one shadow ray per pixel).\n\n",
        ctx.size,
        ctx.provenance.cpu,
        ctx.provenance.cores,
        ctx.provenance.date,
        ctx.image.0,
        ctx.image.1,
        ctx.args.memory.unwrap_or(MEMORY) >> 20,
        ctx.size,
    );
    s.push_str(
        "| scene | structure | first image s | loading (paper) | working set GB (paper) | \
         in core s / sequential read s | fps LQ (paper) | fps HQ (paper) | LQ ours/paper |\n\
         |---|---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for p in &PAPER_TABLE_2 {
        for r in out
            .rows
            .iter()
            .filter(|r| r.data == p.data && r.view == p.view)
        {
            if !r.error.is_empty() {
                s.push_str(&format!(
                    "| {} | {} | failed: {} | | | | | | |\n",
                    p.scene,
                    r.structure,
                    r.error.replace('|', "/")
                ));
                continue;
            }
            s.push_str(&format!(
                "| {} | {} | {:.3} | {:.1} s ({} min) | {:.2} ({}) | {:.2} / {:.2} | {:.2} ({}) | {:.2} ({}) | {:.1}× |\n",
                p.scene,
                r.structure,
                r.first_image_seconds,
                r.loading_seconds,
                p.loading_minutes,
                r.working_set_bytes as f64 / 1e9,
                p.working_set_gb,
                r.working_set_seconds,
                r.sequential_read_seconds,
                r.fps_lq,
                p.fps_lq,
                r.fps_hq,
                p.fps_hq,
                r.fps_lq / p.fps_lq
            ));
        }
    }
    s.push_str(
        "\n| data | structure | build s | peak anonymous MB | VmHWM MB | within budget | disk GB \
         | × raw | note |\n|---|---|---:|---:|---:|---|---:|---:|---|\n",
    );
    for b in &out.builds {
        s.push_str(&format!(
            "| {} | {} | {:.1} | {:.0} | {:.0} | {} | {:.2} | {:.2} | {} |\n",
            b.data,
            b.structure,
            b.build_seconds,
            mb(b.peak_anon_bytes),
            mb(b.peak_rss_bytes),
            if b.within_budget { "yes" } else { "no" },
            b.disk_bytes as f64 / 1e9,
            b.disk_bytes as f64 / b.raw_bytes as f64,
            b.error.replace('|', "/")
        ));
    }
    s
}

fn write(
    ctx: &Ctx,
    names: &[String],
    structures: &[String],
    memory: u64,
    out: &Outcome,
) -> Result<()> {
    let mut md = markdown(ctx, out);
    if let Some(c) = cgroup().filter(|c| c.limit_bytes.is_some_and(|l| l < 1 << 50)) {
        md.push_str(&format!(
            "\nThe run was in the memory cgroup `{}`: limit {} MiB (page cache included), \
             peak usage {} MiB, limit hit {} times.\n",
            c.path,
            c.limit_bytes.unwrap_or(0) >> 20,
            c.max_usage_bytes.unwrap_or(0) >> 20,
            c.failcnt.map_or("?".into(), |n| n.to_string())
        ));
    }
    let md_path = ctx.dir.join("scale.md");
    let files = vec![
        ctx.csv("builds.csv", &out.builds)?,
        ctx.csv("scale.csv", &out.rows)?,
        ctx.csv("levels.csv", &out.levels)?,
        ctx.csv("data.csv", &out.data)?,
        {
            structures::volume::write_atomically(&md_path, |w| {
                use std::io::Write;
                w.write_all(md.as_bytes())
            })
            .with_context(|| format!("writing {}", md_path.display()))?;
            md_path
        },
        ctx.json(
            &ctx.parameters(names, structures),
            &serde_json::json!({
                "memory_budget_bytes": memory,
                "cgroup": cgroup(),
                "treelet": {"height": treelet_params(ctx).height, "layout": treelet_params(ctx).layout.to_string()},
                "paper_table_2": {"machine": PAPER_MACHINE, "rows": PAPER_TABLE_2},
                "data": out.data,
                "builds": out.builds,
                "rows": out.rows,
                "levels": out.levels,
            }),
        )?,
    ];
    println!("{md}");
    ctx.done(&files);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: super::super::ExperimentArgs,
    }

    fn ctx(extra: &[&str]) -> Ctx {
        let mut argv = vec!["x", "scale", "--out-dir", "/nonexistent/isoaccel-scale"];
        argv.extend(extra);
        Ctx::new("scale", &Cli::parse_from(argv).args).unwrap()
    }

    #[test]
    fn the_default_size_is_2048_and_the_disk_check_names_what_it_needs() {
        let c = ctx(&[]);
        assert_eq!(c.size, SIZE);
        let all: Vec<String> = STRUCTURES.iter().map(|s| s.to_string()).collect();
        // 2048³: an 8.6 GB volume and an 18 GB compact treelet file.
        let e = check_disk(&c, "rm", &all, false, 20_000_000_000)
            .unwrap_err()
            .to_string();
        for w in [
            "not enough disk space",
            "rm 2048³",
            "treelet",
            "8.6 GB",
            "20.0 GB are free",
        ] {
            assert!(e.contains(w), "`{w}` not in: {e}");
        }
        assert!(check_disk(&c, "rm", &all, false, 30_000_000_000).is_ok());
        // A volume already there needs no room.
        assert!(check_disk(&c, "rm", &all, true, 20_000_000_000).is_ok());
        // The paper's layout is 46 GB at 2048³.
        let p = ctx(&["--paper-layout"]);
        let e = check_disk(&p, "rm", &all, true, 40_000_000_000)
            .unwrap_err()
            .to_string();
        assert!(e.contains("treelet, 46.0 GB"), "{e}");
        // Without treelet, wald's file is the largest.
        let e = check_disk(
            &c,
            "rm",
            &["wald".into(), "grid".into()],
            true,
            1_000_000_000,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("wald"), "{e}");
    }

    #[test]
    fn plans_at_2048_fit_the_default_budget() {
        let c = ctx(&[]);
        for s in STRUCTURES {
            let (file, memory) = plan(&c, s, [2048; 3], VoxelType::U8).unwrap();
            assert!(memory <= MEMORY, "{s}: {memory}");
            assert!(file > 2048u64.pow(3), "{s}: {file}");
        }
    }
}
