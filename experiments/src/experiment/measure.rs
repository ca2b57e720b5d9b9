//! One structure over some views: loaded from a cold start until each view is complete, then
//! timed without counters (the median of `repeats` frames, LQ and optionally HQ), then one
//! frame with counters for nodes, leaves, cells and MMU requests per ray and the cost images;
//! and the identical-hits check against `reference` on test rays.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use structures::accel::Tracing;

use anyhow::{bail, Result};
use harness::render::{
    render_complete, render_frame, render_progressive, Completion, Frame, Quality, Settings,
};
use serde::Serialize;
use structures::accel::{Accelerator, MemoryReport, NoStats, Outcome, Query, Totals};
use structures::{with_volume, Ray, Reference, Visibility, Voxel};

use super::Data;
use crate::registry::{self, Source, Visit};

/// Seconds to wait for a structure's loading to finish before giving up.
const LOAD_TIMEOUT: Duration = Duration::from_secs(24 * 3600);

/// The rays of the identical-hits check and what `reference` finds along them.
pub struct Expected {
    pub rays: Vec<Ray>,
    pub outcomes: Vec<Outcome>,
    /// Where the view's primary rays start in `rays` (the test rays of every kind come first).
    pub view_from: usize,
}

/// Test rays of every kind (32 each) and a sample of the overview's primary rays, traced by
/// `reference`.
pub fn expected(data: &Data, query: &Query, view: &Settings) -> Result<Expected> {
    let dims = data.dims();
    let mut rng = harness::conformance::Rng::new(2007);
    let mut rays = harness::conformance::test_rays(dims, 32, &mut rng);
    let view_from = rays.len();
    let all = harness::render::view_rays(&view.camera, view.spacing, 64, 48);
    rays.extend(all.into_iter().step_by(7));
    let outcomes = with_volume!(data.any_volume()?, v => {
        let mut r = Reference::new(std::sync::Arc::new(v));
        r.prepare(query)?;
        rays.iter().map(|ray| r.intersect(ray, &mut NoStats)).collect::<Vec<_>>()
    });
    Ok(Expected {
        rays,
        outcomes,
        view_from,
    })
}

/// Whether `acc` (at full residency) finds exactly what `reference` found, for primary and
/// shadow rays: what was checked, or the first difference. A structure whose descriptor says
/// its hits are approximate (`exact: false`) is compared within the tolerance rule
/// [`harness::conformance::tolerance::SMOOTH`] on the view's primary rays instead, and its
/// shadow rays must agree with its own primary rays.
pub fn check<A: Accelerator>(acc: &A, e: &Expected) -> Result<String, String> {
    use harness::conformance::{
        occluded_complete, same_outcome, trace_complete, visibility_of, TRACE_TRIES,
    };
    if !acc.wait_complete(LOAD_TIMEOUT) {
        return Err("loading did not complete".into());
    }
    let exact = structures::catalog::find(acc.name()).map_or(true, |d| d.exact);
    if !exact {
        use harness::conformance::tolerance::{Agreement, SMOOTH};
        let rays = &e.rays[e.view_from..];
        let got: Vec<Outcome> = rays
            .iter()
            .map(|r| trace_complete(acc, r, TRACE_TRIES))
            .collect();
        for (n, (ray, g)) in rays.iter().zip(&got).enumerate() {
            let vis = occluded_complete(acc, ray, TRACE_TRIES);
            if (vis == Visibility::Occluded) != g.hit().is_some() {
                return Err(format!("view ray {n}: occluded {vis:?}, intersect {g:?}"));
            }
        }
        let a = Agreement::of(rays, &got, &e.outcomes[e.view_from..]);
        return a
            .check(&SMOOTH)
            .map(|s| format!("within tolerance ({s})"))
            .map_err(|s| format!("beyond tolerance: {s}"));
    }
    for (n, (ray, want)) in e.rays.iter().zip(&e.outcomes).enumerate() {
        let got = trace_complete(acc, ray, TRACE_TRIES);
        same_outcome(&got, want).map_err(|m| format!("ray {n}: {m}"))?;
        let vis = occluded_complete(acc, ray, TRACE_TRIES);
        if vis != visibility_of(want) {
            return Err(format!("ray {n}: occluded {vis:?}, reference {want:?}"));
        }
    }
    Ok(format!("yes ({} rays)", e.rays.len()))
}

/// A named view (LQ settings; HQ is the same with shadow rays).
#[derive(Clone, Debug)]
pub struct View {
    pub name: String,
    pub settings: Settings,
}

/// What to measure.
#[derive(Clone, Copy)]
pub struct Plan<'a> {
    pub query: Query,
    pub views: &'a [View],
    /// Also time HQ frames (one shadow ray per pixel).
    pub hq: bool,
    /// Also render one frame with counters.
    pub counters: bool,
    /// Timed frames (median), LQ and HQ.
    pub repeats: usize,
    pub hq_repeats: usize,
    /// Write `PREFIXSTRUCTURE-VIEW.png` and the cost images
    /// `PREFIXSTRUCTURE-VIEW-{nodes,cells}.png` into this folder (folder, prefix).
    pub images: Option<(&'a Path, &'a str)>,
    /// With `images`: also write `PREFIXSTRUCTURE-VIEW-hq.png`, this many HQ frames averaged
    /// (progressive soft shadows); 0 for none.
    pub hq_image_frames: u32,
    /// Also time LQ frames traced one ray at a time (the default path traces packets).
    pub single: bool,
    pub expected: Option<&'a Expected>,
}

/// Frame times of one quality.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Timing {
    /// Median seconds per frame.
    pub seconds: f64,
    /// Rays per frame (primary plus shadow).
    pub rays: u64,
    pub rays_per_second: f64,
    pub fps: f64,
}

/// One view of one structure.
#[derive(Clone, Debug)]
pub struct ViewRun {
    pub view: String,
    /// Seconds from the start of this view until it was complete, and the rounds it took.
    pub complete_seconds: f64,
    pub rounds: u32,
    /// LQ frames as the renderer traces them by default: packets of 4×4 rays.
    pub lq: Timing,
    /// LQ frames traced one ray at a time, when the plan asked for them.
    pub lq_single: Option<Timing>,
    pub hq: Option<Timing>,
    pub counters: Option<Totals>,
    pub hits: u64,
}

/// One structure.
#[derive(Clone, Debug)]
pub struct Run {
    pub structure: String,
    /// Seconds to build or open the structure (`with_structure`).
    pub open_seconds: f64,
    pub prepare_seconds: f64,
    /// From `prepare` on (cold): the first image of the first view, and the view complete.
    pub first_image_seconds: f64,
    pub complete_seconds: f64,
    /// Bytes loaded once every view was complete.
    pub loaded_bytes: u64,
    pub memory: MemoryReport,
    pub views: Vec<ViewRun>,
    /// What was checked (identical hits, or agreement within the tolerance for approximate
    /// structures), or the first difference; `None` when not checked.
    pub identical: Option<Result<String, String>>,
    pub reads: u64,
    pub bytes_read: u64,
}

impl Run {
    pub fn identical_text(&self) -> String {
        match &self.identical {
            None => "not checked".into(),
            Some(Ok(s)) if self.structure == "reference" => s.replacen("yes", "oracle", 1),
            Some(Ok(s)) => s.clone(),
            Some(Err(e)) => format!("NO: {e}"),
        }
    }
    pub fn identical_passed(&self) -> bool {
        matches!(self.identical, Some(Ok(_)))
    }
}

/// Median of a non-empty list.
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The median of `repeats` frames without counters, and the last frame.
pub fn time_frames<A: Accelerator>(acc: &A, s: &Settings, repeats: usize) -> (Timing, Frame) {
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..repeats.max(1) {
        let f = render_frame(acc, s, 0);
        times.push(f.seconds);
        last = Some(f);
    }
    let f = last.expect("at least one frame");
    let seconds = median(times);
    let t = Timing {
        seconds,
        rays: f.rays,
        rays_per_second: super::ratio(f.rays as f64, seconds),
        fps: super::ratio(1.0, seconds),
    };
    (t, f)
}

/// Render `s` until no pixel is missing and every level of detail is in (out-of-core
/// structures); returns the final frame, the rounds, and the seconds of the first round.
pub fn complete<A: Accelerator>(acc: &A, s: &Settings) -> Result<(Frame, u32, f64)> {
    let until = Completion {
        max_rounds: 1_000_000,
        wait: Duration::from_millis(20),
    };
    let c = render_complete(acc, s, 1, until)?;
    Ok((c.frame, c.rounds[0], c.first_round_seconds))
}

impl Visit for Plan<'_> {
    type Out = Result<Run>;
    fn visit<A: Accelerator, T: Voxel>(self, mut acc: A, src: Source) -> Result<Run> {
        let start = Instant::now();
        let prep = acc.prepare(&self.query)?;
        let mut views = Vec::new();
        let mut images: Vec<(image::RgbImage, PathBuf)> = Vec::new();
        let (mut first_image, mut complete_all) = (0.0, 0.0);
        for (n, v) in self.views.iter().enumerate() {
            let t = Instant::now();
            let (_, rounds, first) = complete(&acc, &v.settings)?;
            let complete_seconds = t.elapsed().as_secs_f64();
            if n == 0 {
                first_image = first + prep.seconds;
                complete_all = start.elapsed().as_secs_f64();
            }
            let (lq, frame) = time_frames(&acc, &v.settings, self.repeats);
            let lq_single = self.single.then(|| {
                let s = Settings {
                    packets: false,
                    ..v.settings
                };
                time_frames(&acc, &s, self.repeats).0
            });
            let hq = self.hq.then(|| {
                let s = Settings {
                    quality: Quality::Hq,
                    ..v.settings
                };
                time_frames(&acc, &s, self.hq_repeats).0
            });
            let counted = self.counters.then(|| {
                render_frame(
                    &acc,
                    &Settings {
                        counters: true,
                        ..v.settings
                    },
                    0,
                )
            });
            if let Some((dir, prefix)) = self.images {
                let stem = format!("{prefix}{}-{}", acc.name(), v.name);
                images.push((frame.to_image(), dir.join(format!("{stem}.png"))));
                if let Some(c) = &counted {
                    images.extend(crate::io::heatmaps(c, &dir.join(&stem)));
                }
                if self.hq_image_frames > 0 {
                    let s = Settings {
                        quality: Quality::Hq,
                        ..v.settings
                    };
                    let until = Completion {
                        max_rounds: 1_000_000,
                        wait: Duration::from_millis(20),
                    };
                    let p = render_progressive(&acc, &s, self.hq_image_frames, until, |_, _| {});
                    if !p.complete() {
                        bail!(
                            "{}: HQ frame {} not complete after {} rounds ({} pixels missing)",
                            acc.name(),
                            p.rounds.len() - 1,
                            p.rounds.last().copied().unwrap_or(0),
                            p.frame.missing
                        );
                    }
                    images.push((p.frame.to_image(), dir.join(format!("{stem}-hq.png"))));
                }
            }
            views.push(ViewRun {
                view: v.name.clone(),
                complete_seconds,
                rounds,
                lq,
                lq_single,
                hq,
                counters: counted.map(|c| c.totals),
                hits: frame.hits,
            });
        }
        crate::io::save_pngs(&images)?;
        let identical = self.expected.map(|e| check(&acc, e));
        let io = acc.io_trace();
        Ok(Run {
            structure: acc.name().to_string(),
            open_seconds: src.build_seconds,
            prepare_seconds: prep.seconds,
            first_image_seconds: first_image,
            complete_seconds: complete_all,
            loaded_bytes: acc.residency().loaded_bytes,
            memory: acc.memory(),
            views,
            identical,
            reads: io.map_or(0, |t| t.reads() as u64),
            bytes_read: io.map_or(0, |t| t.bytes()),
        })
    }
}

/// Measure structure `pre` on `data` by `plan`, from a cold page cache.
pub fn run_structure(pre: &super::Prebuilt, data: &Data, plan: Plan<'_>) -> Result<Run> {
    registry::with_structure(Some(&pre.structure), pre.input(data)?, &super::cold(), plan)?
}

/// Counters per ray of a view, zero when not kept.
pub fn per_ray(t: &Option<Totals>, f: impl Fn(&Totals) -> u64) -> f64 {
    t.as_ref().map_or(f64::NAN, |t| t.per_ray(f(t)))
}
