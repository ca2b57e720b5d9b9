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

use std::time::Duration;

use anyhow::{anyhow, bail, Result};
use serde::Serialize;
use structures::treelet::{Geometry, Layout};
use structures::{GridParams, TreeletParams, VoxelType};

use super::{load_data, rss, Ctx};

mod report;
mod views;

use report::write;
use views::run_structure;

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
    /// Peak resident bytes of the structure's page mappings while the view loaded (measured,
    /// from `/proc/self/smaps`), against `budget_bytes`.
    pub mapping_rss_peak_bytes: u64,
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
