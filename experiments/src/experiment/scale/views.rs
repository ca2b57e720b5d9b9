//! One structure of the scale run: its build under the memory budget (or why it was not
//! built), then each view from a cold page cache against a plain sequential read of the file.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use harness::render::{Quality, Settings};
use structures::accel::{Accelerator, Query, Tracing};
use structures::Voxel;

use super::{plan, treelet_params, BuildRow, LevelRow, Outcome, Row};
use crate::experiment::loading::load_view;
use crate::experiment::measure::{time_frames, Timing};
use crate::experiment::{mb, ratio, rss, view_settings, Ctx, Data, Prebuilt};
use crate::registry::{self, Options, Source, Visit};

pub(super) fn run_structure(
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
        progress: crate::progress::reported(),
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
            mapping_rss_peak_bytes: 0,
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
                row.mapping_rss_peak_bytes = m.mapping_rss_peak_bytes;
                row.working_set_seconds = m.working_set_seconds;
                row.reads = m.reads;
                row.bytes_read = m.bytes_read;
                row.sequential_read_seconds = seq;
                row.loading_over_sequential = ratio(m.working_set_seconds, seq);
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
    mapping_rss_peak_bytes: u64,
    working_set_seconds: f64,
    reads: u64,
    bytes_read: u64,
    lq: Timing,
    hq: Timing,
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
        let loaded = load_view(&acc, start, &self.settings, None, None)?;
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
            mapping_rss_peak_bytes: loaded.mapping_rss_peak_bytes.unwrap_or(0),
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
