//! `loading`: `treelet`, `wald` and `grid` from a cold page cache (each file is flushed and
//! dropped with `posix_fadvise(DONTNEED)` before it is opened): the overview is rendered
//! round by round until it is complete (red pixels filling in for `wald`, coarse-to-fine
//! levels of detail for `treelet`, rays waiting for bricks for `grid`).
//!
//! Measured: time to the first image, to each level of detail (`treelet`; sampled every
//! millisecond from the structure's residency), to the complete view; reads and bytes read;
//! the I/O trace; every kept frame's error (RMSE in 8-bit units, fraction of wrong pixels)
//! against the final frame. The trace is replayed through the [`harness::disk_model`] models,
//! and the predictions are extrapolated to the paper's LLNL volume (2048×2048×1920) in two
//! ways that bracket it: by voxel count (every byte scales with the volume: an upper bound for
//! a surface) and by voxel count^(2/3) (bytes scale with the surface's area: a lower bound for
//! a crumpled surface such as `rm`'s).
//!
//! Files: `loading.csv` (a row per structure), `levels.csv` (per structure and level of
//! detail), `frames.csv` (per structure and kept frame), `disk_models.csv` (per structure and
//! model), `timeline.csv` (bytes loaded over time), `disk_curves.csv` (bytes read against the
//! predicted time on each disk model), `lod_images.csv` (paper Figure 1: the loaded view at
//! each level of detail on its own, `frames/DATA-STRUCTURE-lod-K.png`, K = 0 the finest),
//! `trace-DATA-STRUCTURE.csv`, `loading.json`, and `frames/DATA-STRUCTURE-RRRR.png`: the image
//! of some kept frames (round `RRRR`; each level of detail's first frame for `treelet`, the red
//! pixels filling in for `wald` and `grid`; [`frames::frames_with_images`]), named in `frames.csv`'s
//! `image` column.

use anyhow::{bail, Result};
use harness::disk_model::{self, DiskModel};
use harness::render::Quality;
use serde::Serialize;
use structures::accel::Query;

use super::{load_all, mb, view_settings, Ctx, Prebuilt};

mod frames;

pub use frames::{load_cold, load_view};

/// The paper's LLNL volume (Richtmyer–Meshkov, time step 270): 2048 × 2048 × 1920 samples.
pub const LLNL_VOXELS: f64 = 2048.0 * 2048.0 * 1920.0;

/// Frames kept for the error curve: the first few rounds, then one per this many seconds.
const KEEP_EVERY: f64 = 0.05;
const KEEP_FIRST: u32 = 8;
const KEEP_MAX: usize = 300;
/// Kept frames written as images for a structure without levels of detail (the first, the
/// last and evenly between); a structure with levels writes the first frame of each level.
pub const FRAME_IMAGES: usize = 8;

#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub data: String,
    pub structure: String,
    pub build_seconds: f64,
    pub disk_bytes: u64,
    pub first_image_seconds: f64,
    pub complete_seconds: f64,
    pub rounds: u32,
    pub lod_levels: u8,
    pub reads: u64,
    pub bytes_read: u64,
    pub loaded_bytes: u64,
    /// The memory budget the structure ran under (`None`: none).
    pub budget_bytes: Option<u64>,
    /// Peak resident bytes of the structure's page mappings while it loaded (measured, from
    /// `/proc/self/smaps`; empty for in-core structures).
    pub mapping_rss_peak_bytes: Option<u64>,
    pub predicted_hdd_2007_seconds: f64,
    pub predicted_hdd_today_seconds: f64,
    pub predicted_sata_ssd_seconds: f64,
    pub predicted_nvme_seconds: f64,
    /// The hdd-2007 prediction extrapolated to LLNL by voxel count and by surface area.
    pub llnl_hdd_2007_minutes_volume_scaling: f64,
    pub llnl_hdd_2007_minutes_surface_scaling: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct LevelRow {
    pub data: String,
    pub structure: String,
    /// Levels of detail usable (1: the coarsest only).
    pub levels_loaded: u8,
    pub seconds: f64,
    pub bytes_loaded: u64,
    /// When the trace's reads up to then would have finished on the 2007 hard disk.
    pub predicted_hdd_2007_seconds: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct FrameRow {
    pub data: String,
    pub structure: String,
    pub round: u32,
    /// Seconds from `prepare` to the end of the frame.
    pub seconds: f64,
    pub lod_loaded: u8,
    pub lod_levels: u8,
    pub missing_pixels: u64,
    /// Against the final frame: RMSE (8-bit units) and the fraction of pixels that differ.
    pub rmse: f64,
    pub wrong_fraction: f64,
    /// When the reads issued by the frame's time would have finished on each disk model
    /// (the frame's time replayed: without the render time).
    pub hdd_2007_seconds: f64,
    pub hdd_today_seconds: f64,
    pub sata_ssd_seconds: f64,
    pub nvme_seconds: f64,
    /// The frame's image, relative to the experiment's folder (`frames/DATA-STRUCTURE-RRRR.png`),
    /// or empty when it was not written (see [`FRAME_IMAGES`]).
    pub image: String,
}

#[derive(Clone, Debug, Serialize)]
pub struct DiskRow {
    pub structure: String,
    pub model: String,
    pub seek_ms: f64,
    pub mb_per_second: f64,
    pub reads: u64,
    pub seeks: u64,
    pub bytes: u64,
    /// Bytes of short forward gaps read through instead of seeking.
    pub skipped_bytes: u64,
    pub seconds: f64,
    pub seek_seconds: f64,
    pub transfer_seconds: f64,
    pub llnl_minutes_volume_scaling: f64,
    pub llnl_minutes_surface_scaling: f64,
}

/// Paper Figure 1: once loaded, the view rendered at each level of detail on its own (the
/// `cap` coarsest levels), for structures with levels.
#[derive(Clone, Debug, Serialize)]
pub struct LodImageRow {
    pub data: String,
    pub structure: String,
    /// Levels traced (1: the coarsest only) of `lod_levels`.
    pub levels_used: u32,
    pub lod_levels: u8,
    pub hits: u64,
    pub frame_seconds: f64,
    /// Relative to the experiment's folder: `frames/DATA-STRUCTURE-lod-K.png`, K = 0 the finest.
    pub image: String,
}

/// Bytes read against the predicted time on a disk model: a point every few reads (at most
/// [`CURVE_POINTS`] per structure and model, and the last read).
#[derive(Clone, Debug, Serialize)]
pub struct CurveRow {
    pub data: String,
    pub structure: String,
    pub model: String,
    pub reads: u64,
    pub seconds: f64,
    pub bytes_read: u64,
}

pub const CURVE_POINTS: usize = 400;

#[derive(Clone, Debug, Serialize)]
pub struct TimelineRow {
    pub data: String,
    pub structure: String,
    pub seconds: f64,
    pub bytes_loaded: u64,
    pub lod_loaded: u8,
}

/// The factors from this data set's voxel count to LLNL's: (volume, surface).
pub fn llnl_scale(voxels: u64) -> (f64, f64) {
    let v = LLNL_VOXELS / voxels as f64;
    (v, v.powf(2.0 / 3.0))
}

/// What `compare` takes: per structure, the complete time and bytes read.
pub struct Outcome {
    pub rows: Vec<Row>,
}

pub fn run(ctx: &Ctx) -> Result<Outcome> {
    let names = ctx.data_names(&["rm"]);
    // The out-of-core ones of --structures (so that `all --structures ...` works).
    let structures: Vec<String> = ctx
        .structures(&super::out_of_core())
        .into_iter()
        .filter(|s| super::out_of_core().contains(&s.as_str()))
        .collect();
    if structures.is_empty() {
        bail!(
            "--structures: none of {} is out of core; loading measures {}",
            ctx.args.structures.join(", "),
            super::out_of_core().join(", ")
        );
    }
    let datasets = load_all(ctx, &names)?;
    let work = ctx.work_dir()?;
    let (mut rows, mut level_rows, mut frame_rows, mut disk_rows, mut timeline_rows) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut curve_rows = Vec::new();
    let mut lod_image_rows = Vec::new();
    let mut files = Vec::new();
    let view = ctx.views(&["overview"]);
    if view.len() != 1 {
        bail!("--views: loading renders one view");
    }
    let view = view[0].as_str();
    for data in &datasets {
        let settings = view_settings(view, data, ctx.image, Quality::Lq)?;
        let query = Query::single(data.iso);
        let (vol_scale, surf_scale) = llnl_scale(data.voxels());
        let bar = super::progress(structures.len(), &format!("loading {}", data.name));
        for name in bar.clone().wrap_iter(structures.iter()) {
            bar.set_message(name.clone());
            eprintln!("loading: {} {name}: building its file ...", data.name);
            let pre = Prebuilt::new(name, data, &work.0)?;
            let trace_path = ctx.dir.join(format!("trace-{}-{name}.csv", data.name));
            eprintln!("loading: {} {name}: cold start ...", data.name);
            let prefix = format!("{}-", data.name);
            let images = Some((ctx.dir.as_path(), prefix.as_str()));
            let l = load_cold(&pre, data, settings, query, Some(&trace_path), images)?;
            pre.remove();
            files.extend(l.trace_csv.clone());
            let replays: Vec<(DiskModel, disk_model::Replay)> = disk_model::MODELS
                .iter()
                .map(|m| (*m, m.replay(&l.events)))
                .collect();
            for (m, r) in &replays {
                disk_rows.push(DiskRow {
                    structure: name.clone(),
                    model: m.name.to_string(),
                    seek_ms: m.seek_seconds * 1e3,
                    mb_per_second: m.bytes_per_second / 1e6,
                    reads: r.reads,
                    seeks: r.seeks,
                    bytes: r.bytes,
                    skipped_bytes: r.skipped_bytes,
                    seconds: r.seconds,
                    seek_seconds: r.seek_seconds,
                    transfer_seconds: r.transfer_seconds,
                    llnl_minutes_volume_scaling: r.seconds * vol_scale / 60.0,
                    llnl_minutes_surface_scaling: r.seconds * surf_scale / 60.0,
                });
            }
            let finishes: Vec<Vec<f64>> = disk_model::MODELS
                .iter()
                .map(|m| m.finish_times(&l.events))
                .collect();
            let finish = &finishes[0];
            let mut bytes_before = Vec::with_capacity(l.events.len());
            let mut sum = 0u64;
            for e in &l.events {
                sum += e.len;
                bytes_before.push(sum);
            }
            let step = l.events.len().div_ceil(CURVE_POINTS).max(1);
            for (m, f) in disk_model::MODELS.iter().zip(&finishes) {
                let n = f.len();
                let picks = (0..n).step_by(step).chain((n > 0).then(|| n - 1));
                let mut last = None;
                for i in picks {
                    if last == Some(i) {
                        continue;
                    }
                    last = Some(i);
                    curve_rows.push(CurveRow {
                        data: data.name.clone(),
                        structure: name.clone(),
                        model: m.name.to_string(),
                        reads: i as u64 + 1,
                        seconds: f[i],
                        bytes_read: bytes_before[i],
                    });
                }
            }
            let mut frames = l.frames;
            for fr in &mut frames {
                fr.data = data.name.clone();
                let n = l.events.iter().take_while(|e| e.t <= fr.seconds).count();
                let at = |k: usize| if n == 0 { 0.0 } else { finishes[k][n - 1] };
                fr.hdd_2007_seconds = at(0);
                fr.hdd_today_seconds = at(1);
                fr.sata_ssd_seconds = at(2);
                fr.nvme_seconds = at(3);
            }
            // Levels of detail only where there are several.
            let levels = if l.lod_levels > 1 { &l.levels[..] } else { &[] };
            for &(lod, t, bytes) in levels {
                // Reads issued by then, and when they would have finished on the 2007 disk.
                let n = l.events.iter().take_while(|e| e.t <= t).count();
                level_rows.push(LevelRow {
                    data: data.name.clone(),
                    structure: name.clone(),
                    levels_loaded: lod,
                    seconds: t,
                    bytes_loaded: bytes,
                    predicted_hdd_2007_seconds: if n == 0 { 0.0 } else { finish[n - 1] },
                });
            }
            let s = |i: usize| replays[i].1.seconds;
            rows.push(Row {
                data: data.name.clone(),
                structure: name.clone(),
                build_seconds: pre.build_seconds.unwrap_or(f64::NAN),
                disk_bytes: pre.disk_bytes.unwrap_or(0),
                first_image_seconds: l.first_image_seconds,
                complete_seconds: l.complete_seconds,
                rounds: l.rounds,
                lod_levels: l.lod_levels,
                reads: l.events.len() as u64,
                bytes_read: l.events.iter().map(|e| e.len).sum(),
                loaded_bytes: l.loaded_bytes,
                budget_bytes: None,
                mapping_rss_peak_bytes: l.mapping_rss_peak_bytes,
                predicted_hdd_2007_seconds: s(0),
                predicted_hdd_today_seconds: s(1),
                predicted_sata_ssd_seconds: s(2),
                predicted_nvme_seconds: s(3),
                llnl_hdd_2007_minutes_volume_scaling: s(0) * vol_scale / 60.0,
                llnl_hdd_2007_minutes_surface_scaling: s(0) * surf_scale / 60.0,
            });
            frame_rows.extend(frames);
            lod_image_rows.extend(l.lod_images.into_iter().map(|r| LodImageRow {
                data: data.name.clone(),
                ..r
            }));
            timeline_rows.extend(l.timeline.into_iter().map(|t| TimelineRow {
                data: data.name.clone(),
                ..t
            }));
        }
        bar.finish_and_clear();
    }
    files.push(ctx.csv("loading.csv", &rows)?);
    files.push(ctx.csv("levels.csv", &level_rows)?);
    files.push(ctx.csv("frames.csv", &frame_rows)?);
    files.push(ctx.csv("disk_models.csv", &disk_rows)?);
    files.push(ctx.csv("timeline.csv", &timeline_rows)?);
    files.push(ctx.csv("disk_curves.csv", &curve_rows)?);
    files.push(ctx.csv("lod_images.csv", &lod_image_rows)?);
    let models: Vec<serde_json::Value> = disk_model::MODELS
        .iter()
        .map(|m| {
            serde_json::json!({"name": m.name, "seek_seconds": m.seek_seconds,
                "bytes_per_second": m.bytes_per_second, "assumption": "nominal figures, see harness/src/disk_model.rs"})
        })
        .collect();
    files.push(ctx.json(
        &ctx.parameters(&names, &structures),
        &serde_json::json!({
            "view": view,
            "disk_models": models,
            "llnl_voxels": LLNL_VOXELS,
            "paper_claims_minutes": {"treelet": 5, "wald": "≈18-20"},
            "rows": rows,
            "levels": level_rows,
            "disk_replays": disk_rows,
        }),
    )?);
    println!(
        "{:<10} {:<8} {:>9} {:>9} {:>7} {:>8} {:>9} {:>10} {:>10} {:>14}",
        "data",
        "struct",
        "first s",
        "compl s",
        "rounds",
        "reads",
        "read MB",
        "hdd07 s",
        "nvme s",
        "LLNL hdd07 min"
    );
    for r in &rows {
        println!(
            "{:<10} {:<8} {:>9.3} {:>9.3} {:>7} {:>8} {:>9.1} {:>10.2} {:>10.4} {:>6.1}–{:<7.1}",
            r.data,
            r.structure,
            r.first_image_seconds,
            r.complete_seconds,
            r.rounds,
            r.reads,
            mb(r.bytes_read),
            r.predicted_hdd_2007_seconds,
            r.predicted_nvme_seconds,
            r.llnl_hdd_2007_minutes_surface_scaling,
            r.llnl_hdd_2007_minutes_volume_scaling
        );
    }
    ctx.done(&files);
    Ok(Outcome { rows })
}
