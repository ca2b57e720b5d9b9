//! `render --distributed` and `hits --distributed`: the commands over MPI processes (see
//! `crate::distributed` for the two modes and how failures are agreed on).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use harness::render::{
    assemble, pixel_words, progressive_over, render_parts_until_complete,
    render_share_until_complete, Frame, Group, Quality, Settings, Share,
};
use rayon::prelude::*;
use serde::Serialize;
use structures::accel::{Accelerator, Query, Tracing};
use structures::part::{self, PartOf};
use structures::{Ray, Voxel};

use super::hits::{read_rays, HitRow};
use super::render::{camera_of, image_of, rendered};
use super::shared::{open_input, png_out, query_of, stored_isos, trace_options, Stamp};
use crate::distributed::{rank_path, Dist, Mode, Traffic};
use crate::io::{ensure_parent, stage_pngs, write_csv, write_json};
use crate::registry::{self, Input, Source, Visit};
use crate::{HitsArgs, QualityArg, RenderArgs, TraceArgs};

/// What a structure needs to be traced in a distributed run, opened on this process: its
/// input, the stamp of its file, the query in stored units.
struct Opened {
    input: Input,
    stamp: Stamp,
    query: Query,
    /// The part this process holds (data-parallel).
    part: Option<PartOf>,
}

/// Open this process's input (its part for `data`, `{rank}` in the path replaced) and say what
/// every process must agree on.
fn open(traced: &TraceArgs, isos: &[f32], dist: &Dist) -> Result<(String, Opened)> {
    let (rank, size) = (dist.rank(), dist.size());
    let path = rank_path(&traced.input.volume, rank);
    let mut args = traced.input.clone();
    args.volume = path.clone();
    let stamp = Stamp::take(&path)?;
    let input = open_input(&args)?;
    let query = query_of(&stored_isos(&input, isos))?;
    let structure = traced
        .structure
        .clone()
        .or_else(|| input.structure().map(str::to_string))
        .unwrap_or_else(|| "reference".to_string());
    let part = input.meta().part;
    let fingerprint = match (dist.mode, part) {
        (Mode::Data, None) => bail!(
            "{}: is not a part of a volume; --distributed data needs one part per process, \
             written by `isoaccel build NAME --part {rank}/{size}` (`{{rank}}` in --volume is \
             each process's number)",
            path.display()
        ),
        (Mode::Data, Some(p)) => {
            if (p.index as usize, p.count as usize) != (rank, size) {
                bail!(
                    "{}: is part {}/{}, but this process is rank {rank} of {size}: run \
                     `mpirun -n {}` with each rank's own part",
                    path.display(),
                    p.index,
                    p.count,
                    p.count
                );
            }
            format!(
                "`{structure}` parts of a volume of {:?} samples in {} parts",
                p.dims, p.count
            )
        }
        (Mode::Image, Some(p)) => bail!(
            "{}: is part {}/{} of a volume; --distributed image renders the whole structure on \
             every process (use --distributed data for parts)",
            path.display(),
            p.index,
            p.count
        ),
        (Mode::Image, None) => format!(
            "`{structure}` of {} ({} bytes)",
            path.file_name().unwrap_or_default().to_string_lossy(),
            std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0)
        ),
    };
    Ok((
        fingerprint,
        Opened {
            input,
            stamp,
            query,
            part,
        },
    ))
}

/// The figures of a distributed render (`--report`).
#[derive(Serialize)]
struct Report {
    mode: Mode,
    ranks: usize,
    hosts: Vec<String>,
    structure: String,
    width: usize,
    height: usize,
    quality: &'static str,
    iso: Vec<f32>,
    frames: u32,
    rounds: Vec<u32>,
    hits: u64,
    /// From the command's start (MPI's start-up included) to the complete image on rank 0.
    first_image_seconds: f64,
    /// The reductions of the first image (all its frames and rounds), on rank 0.
    first_image_traffic: Traffic,
    /// Warm frames after the first image (`--repeat`): median seconds, frames per second, and
    /// the reductions of one frame on rank 0.
    repeat: u32,
    frame_seconds: Option<f64>,
    fps: Option<f64>,
    frame_traffic: Option<Traffic>,
    /// Per process, rank 0 first.
    loaded_bytes: Vec<u64>,
    rays: Vec<u64>,
}

pub(super) fn render(a: &RenderArgs, mode: Mode) -> Result<()> {
    for (given, flag) in [
        (a.heatmaps.is_some(), "--heatmaps"),
        (a.sequence.is_some(), "--sequence"),
        (a.lod_images.is_some(), "--lod-images"),
        (a.lod.is_some(), "--lod"),
        (a.footprint.is_some(), "--footprint"),
        (a.trace.is_some(), "--trace"),
    ] {
        if given {
            bail!("{flag} is not available with --distributed (render without it)");
        }
    }
    png_out(&a.out)?;
    query_of(&a.iso)?;
    let start = Instant::now();
    let mut dist = Dist::init(mode)?;
    let local = open(&a.traced, &a.iso, &dist);
    let opened = dist.agree(local)?;
    let input = opened.input.clone();
    let job = DistRender { a, opened, start };
    on_every_process(&a.traced, input, &mut dist, job)
}

/// What a distributed command does with its structure, on every process.
trait DistJob {
    fn run<A: Accelerator, T: Voxel>(self, acc: A, src: Source, d: &mut Dist) -> Result<()>;
}

/// A [`DistJob`] with the processes it runs on, as `registry::with_structure` visits it.
struct OnEvery<'a, J> {
    job: J,
    dist: &'a mut Dist,
}

impl<J: DistJob> Visit for OnEvery<'_, J> {
    type Out = Result<()>;
    fn visit<A: Accelerator, T: Voxel>(self, acc: A, src: Source) -> Result<()> {
        self.job.run::<A, T>(acc, src, self.dist)
    }
}

/// Run `job` with the structure of `traced` (opened from `input`) on every process.
fn on_every_process<J: DistJob>(
    traced: &TraceArgs,
    input: Input,
    dist: &mut Dist,
    job: J,
) -> Result<()> {
    let with = |o: registry::Options| {
        let on = OnEvery {
            job,
            dist: &mut *dist,
        };
        registry::with_structure(traced.structure.as_deref(), input, &o, on)
    };
    match trace_options(traced).and_then(with) {
        Ok(done) => done,
        // The job did not run (its first step is the agreement on the structure's opening):
        // stop every process.
        Err(e) => dist.agree::<()>(Err(e)),
    }
}

struct DistRender<'a> {
    a: &'a RenderArgs,
    opened: Opened,
    start: Instant,
}

impl DistJob for DistRender<'_> {
    fn run<A: Accelerator, T: Voxel>(self, mut acc: A, src: Source, d: &mut Dist) -> Result<()> {
        let a = self.a;
        let quality = match a.quality {
            QualityArg::Lq => Quality::Lq,
            QualityArg::Hq => Quality::Hq,
        };
        let dims = match self.opened.part {
            Some(p) => p.dims.map(|d| d as usize),
            None => src.dims,
        };
        // Every process: the settings, prepared, and (levels of detail) complete.
        let ready = (|| -> Result<(String, Settings)> {
            let (width, height) = image_of(a);
            let s = Settings {
                width,
                height,
                // The view of the whole volume (a part's structure has the part's dims).
                camera: camera_of(a, dims, src.spacing, self.opened.input.meta())?,
                quality,
                spacing: src.spacing,
                counters: false,
                packets: !a.single_rays,
            };
            acc.prepare(&self.opened.query)?;
            complete(&acc)?;
            Ok((acc.name().to_string(), s))
        })();
        let s = d.agree(ready)?;
        let share = Share {
            rank: d.rank(),
            ranks: d.size(),
        };
        let wait = Duration::from_millis(20);
        let part = self.opened.part;
        // One frame (number k) of the whole image, on every process (rank 0's is the image).
        let frame = |d: &mut Dist, k: u32| -> (Frame, u32) {
            match part {
                Some(p) => render_parts_until_complete(&acc, &p, &s, k, a.max_rounds, wait, d),
                None => {
                    render_share_until_complete(&acc, &s, k, share, a.max_rounds, wait, |_, _| {})
                }
            }
        };
        let frames = if quality == Quality::Hq {
            a.frames.max(1)
        } else {
            1
        };
        let first = frame(d, 0);
        let p = progressive_over(first, frames, |k| frame(d, k), |_, _| {});
        let (rounds, mut f) = (p.rounds, p.frame);
        if part.is_none() {
            let mut words = pixel_words(&f, share);
            d.gather_pixels(&mut words);
            if d.rank() == 0 {
                assemble(&mut f, &words);
            }
        }
        // Missing pixels stay missing on every process alike (data) or on some (image).
        let status = (|| -> Result<(String, ())> {
            if let Some(why) = acc.load_error() {
                bail!("{}: loading failed: {why}", acc.name());
            }
            if f.missing > 0 && part.is_some() || part.is_none() && missing_in_share(&f, share) > 0
            {
                bail!(
                    "{}: pixels still missing after {} rounds; is --memory too small for the \
                     view?",
                    acc.name(),
                    rounds.last().copied().unwrap_or(0)
                );
            }
            Ok((String::new(), ()))
        })();
        d.agree(status)?;
        let first_image_seconds = self.start.elapsed().as_secs_f64();
        let first_image_traffic = d.take_traffic();
        // Warm frames: frame 0 again, every process together.
        let mut times = Vec::new();
        for _ in 0..a.repeat {
            let t = Instant::now();
            let (g, _) = frame(d, 0);
            if part.is_none() {
                let mut words = pixel_words(&g, share);
                d.gather_pixels(&mut words);
            }
            times.push(t.elapsed().as_secs_f64());
        }
        let repeat_traffic = d.take_traffic();
        times.sort_by(f64::total_cmp);
        let median = times.get(times.len() / 2).copied();
        let loaded_bytes = d.all_u64(acc.residency().loaded_bytes);
        let rays = d.all_u64(f.rays);
        let hosts: Vec<String> = {
            let mut h = [0u8; 64];
            let name = d.host();
            let n = name.len().min(64);
            h[..n].copy_from_slice(&name.as_bytes()[..n]);
            let all = d.all_bytes(&h);
            all.chunks(64)
                .map(|c| {
                    String::from_utf8_lossy(c)
                        .trim_end_matches('\0')
                        .to_string()
                })
                .collect()
        };
        // Every process's file is still what it was; then rank 0 writes.
        let unchanged = self.opened.stamp.check().map(|()| (String::new(), ()));
        d.agree(unchanged)?;
        // Rank 0 writes; every process stops with its error, if any.
        let write = || -> Result<()> {
            ensure_parent(&a.out)?;
            let staged = stage_pngs(&[(f.to_image(), a.out.clone())])?;
            staged.commit()?;
            println!(
                "{}, {} processes ({} parallel), first image in {first_image_seconds:.3} s, {} \
                 hits, {} missing",
                rendered(a, acc.name(), &s, frames),
                d.size(),
                d.mode.name(),
                f.hits,
                f.missing
            );
            println!(
                "  reductions for the first image: {} calls, {:.1} MB from this process, \
                 {:.3} s; loaded per process: {}",
                first_image_traffic.calls,
                first_image_traffic.bytes as f64 / 1e6,
                first_image_traffic.seconds,
                loaded_bytes
                    .iter()
                    .map(|b| format!("{:.1} MB", *b as f64 / 1e6))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            let per = |v: f64| v / a.repeat.max(1) as f64;
            let frame_traffic = (a.repeat > 0).then(|| Traffic {
                calls: repeat_traffic.calls / a.repeat as u64,
                bytes: repeat_traffic.bytes / a.repeat as u64,
                seconds: per(repeat_traffic.seconds),
            });
            if let (Some(m), Some(t)) = (median, frame_traffic) {
                println!(
                    "  warm: median frame {m:.4} s over {} repeats ({:.2} fps); per frame {} \
                     reductions, {:.1} MB from this process, {:.4} s in them",
                    a.repeat,
                    1.0 / m,
                    t.calls,
                    t.bytes as f64 / 1e6,
                    t.seconds
                );
            }
            if let Some(path) = &a.distributed.report {
                let report = Report {
                    mode: d.mode,
                    ranks: d.size(),
                    hosts,
                    structure: acc.name().to_string(),
                    width: s.width,
                    height: s.height,
                    quality: a.quality.name(),
                    iso: a.iso.clone(),
                    frames,
                    rounds,
                    hits: f.hits,
                    first_image_seconds,
                    first_image_traffic,
                    repeat: a.repeat,
                    frame_seconds: median,
                    fps: median.map(|m| 1.0 / m),
                    frame_traffic,
                    loaded_bytes,
                    rays,
                };
                ensure_parent(path)?;
                write_json(path, &report)?;
            }
            Ok(())
        };
        let written = if d.rank() == 0 { write() } else { Ok(()) };
        d.agree(written.map(|()| (String::new(), ())))
    }
}

/// Missing pixels of `f` in the tiles of `share`.
fn missing_in_share(f: &Frame, share: Share) -> u64 {
    pixel_words(f, share)
        .iter()
        .filter(|w| w[0] == harness::render::PIXEL_MISSING as u32 + 1)
        .count() as u64
}

/// Wait until a structure with levels of detail has loaded them all: a distributed run traces
/// the full resolution only (`structures::part`).
fn complete<A: Accelerator>(acc: &A) -> Result<()> {
    if !acc.wait_complete(Duration::from_secs(24 * 3600)) {
        if let Some(why) = acc.load_error() {
            bail!("{}: loading failed: {why}", acc.name());
        }
        bail!(
            "{}: loading stopped before it was complete ({} of {} levels); is --memory too small?",
            acc.name(),
            acc.residency().lod_loaded,
            acc.residency().lod_levels
        );
    }
    Ok(())
}

pub(super) fn hits(a: &HitsArgs, mode: Mode) -> Result<()> {
    query_of(&a.isos.iso)?;
    let mut dist = Dist::init(mode)?;
    // The rays are read by every process (a file one process cannot read stops them all).
    let local = read_rays(&a.rays)
        .and_then(|rays| open(&a.traced, &a.isos.iso, &dist).map(|(f, o)| (f, (rays, o))));
    let (rays, opened) = dist.agree(local)?;
    let out = a.out.clone();
    let input = opened.input.clone();
    let job = DistHits { rays, opened, out };
    on_every_process(&a.traced, input, &mut dist, job)
}

struct DistHits {
    rays: Vec<Ray>,
    opened: Opened,
    out: PathBuf,
}

impl DistJob for DistHits {
    fn run<A: Accelerator, T: Voxel>(self, mut acc: A, _: Source, d: &mut Dist) -> Result<()> {
        let ready = (|| -> Result<(String, ())> {
            acc.prepare(&self.opened.query)?;
            complete(&acc)?;
            Ok((acc.name().to_string(), ()))
        })();
        d.agree(ready)?;
        let (rank, size) = (d.rank(), d.size());
        let part = self.opened.part;
        let tries = harness::conformance::TRACE_TRIES;
        let mut records: Vec<part::HitRecord> = self
            .rays
            .par_iter()
            .enumerate()
            .map(|(i, r)| match part {
                Some(p) => match p.ray(r) {
                    Some(pr) => part::record(
                        &p.outcome(harness::conformance::trace_complete(&acc, &pr, tries)),
                    ),
                    None => part::record(&structures::accel::Outcome::Miss),
                },
                None if i % size == rank => {
                    part::record(&harness::conformance::trace_complete(&acc, r, tries))
                }
                None => part::NONE,
            })
            .collect();
        d.all_hits(&mut records);
        let status = match acc.load_error() {
            Some(why) => Err(anyhow::anyhow!("{}: loading failed: {why}", acc.name())),
            None => self.opened.stamp.check().map(|()| (String::new(), ())),
        };
        d.agree(status)?;
        let written = if rank == 0 {
            (|| -> Result<()> {
                let writing = || format!("writing {}", self.out.display());
                let rows = records
                    .iter()
                    .enumerate()
                    .map(|(i, w)| {
                        let o = part::outcome_of(w).context("a ray no process answered")?;
                        HitRow::of(i, &o)
                    })
                    .collect::<Result<Vec<_>>>()
                    .with_context(writing)?;
                ensure_parent(&self.out)?;
                write_csv(&self.out, &rows).with_context(writing)?;
                println!(
                    "{}: {} rays, {} hits ({}, {size} processes, {} parallel)",
                    self.out.display(),
                    self.rays.len(),
                    rows.iter().filter(|r| r.hit == 1).count(),
                    acc.name(),
                    d.mode.name()
                );
                Ok(())
            })()
        } else {
            Ok(())
        };
        d.agree(written.map(|()| (String::new(), ())))
    }
}
