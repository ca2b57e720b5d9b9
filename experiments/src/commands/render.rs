//! `isoaccel render`: an iso-surface to a PNG image, until the view is complete (out-of-core
//! structures), with heat maps, the rounds, the levels of detail, warm repeats and the I/O
//! trace on request.

use std::time::Instant;
use structures::accel::Tracing;

use anyhow::{anyhow, bail, Result};
use glam::Vec3;
use harness::render::{
    render_frame, render_progressive_from, render_until_complete, Camera, Completion, Quality,
    Settings,
};
use structures::accel::{Accelerator, Query};
use structures::Voxel;

use super::shared::{
    check_structure, open_input, png_out, query_of, stored_isos, trace_options, warn_iso_range,
    Stamp,
};
use crate::io::{counter_means, ensure_parent, heatmaps, stage_pngs};
use crate::registry::{self, Source, Visit};
use crate::{QualityArg, RenderArgs};
use structures::volume::VolumeMeta;

/// A world-space point in the renderer's frame (voxel space times the spacing): through the
/// inverse of the volume's placement (a structure file's header keeps its volume's).
pub(super) fn render_point(p: [f32; 3], spacing: [f32; 3], m: &VolumeMeta) -> Result<Vec3> {
    let v = m.world_to_voxel(p.map(f64::from)).ok_or_else(|| {
        anyhow!("the volume's orientation is singular: --eye/--target cannot be placed")
    })?;
    Ok(Vec3::new(
        (v[0] * spacing[0] as f64) as f32,
        (v[1] * spacing[1] as f64) as f32,
        (v[2] * spacing[2] as f64) as f32,
    ))
}

pub(super) fn camera_of(
    a: &RenderArgs,
    dims: [usize; 3],
    spacing: [f32; 3],
    placement: &VolumeMeta,
) -> Result<Camera> {
    let mut cam = Camera::named(a.camera.name(), dims, spacing)
        .ok_or_else(|| anyhow!("--camera: the renderer has no view `{}`", a.camera.name()))?;
    if let Some(e) = a.eye {
        cam.eye = render_point(e, spacing, placement)?;
    }
    if let Some(t) = a.target {
        cam.target = render_point(t, spacing, placement)?;
    }
    if let Some(f) = a.fov {
        if !(f > 0.0 && f < 180.0) {
            bail!("--fov must be between 0 and 180 degrees, got {f}");
        }
        cam.fov_y = f;
    }
    if cam.eye == cam.target {
        bail!("--eye and --target are the same point");
    }
    Ok(cam)
}

struct RenderJob<'a> {
    args: &'a RenderArgs,
    query: Query,
    /// The input as it was when the command started: the images are put in place only if it
    /// is still the same when everything was rendered.
    stamp: &'a Stamp,
    /// Where a volume input sits in world space (`--eye`/`--target` are in world space).
    placement: VolumeMeta,
}

impl Visit for RenderJob<'_> {
    type Out = Result<()>;
    fn visit<A: Accelerator, T: Voxel>(self, mut acc: A, src: Source) -> Result<()> {
        let a = self.args;
        let quality = match a.quality {
            QualityArg::Lq => Quality::Lq,
            QualityArg::Hq => Quality::Hq,
        };
        let (width, height) = image_of(a);
        let s = Settings {
            width,
            height,
            camera: camera_of(a, src.dims, src.spacing, &self.placement)?,
            quality,
            spacing: src.spacing,
            counters: a.heatmaps.is_some(),
            packets: !a.single_rays,
        };
        if a.lod_images.is_some() && acc.levels_of_detail().is_none() {
            bail!("--lod-images: {} has no levels of detail", acc.name());
        }
        let prep = acc.prepare(&self.query)?;
        if prep.seconds > 0.0 {
            eprintln!(
                "{}: prepared for iso {:?} in {:.1} ms",
                acc.name(),
                &a.iso,
                prep.seconds * 1e3
            );
        }
        // Frame 0 until no pixel is missing (one round for in-core structures).
        let start = Instant::now();
        let mut sequence = Vec::new();
        // Per round of a structure with levels of detail: (round, seconds, levels the frame
        // had, levels in all, bytes loaded).
        let mut lod_rounds: Vec<(u32, f64, u8, u8, u64)> = Vec::new();
        let until = Completion {
            max_rounds: a.max_rounds,
            wait: std::time::Duration::from_millis(20),
        };
        let (mut f, rounds) =
            render_until_complete(&acc, &s, until.max_rounds, until.wait, |r, f| {
                if f.lod_levels > 1 {
                    let bytes = acc.residency().loaded_bytes;
                    let t = start.elapsed().as_secs_f64();
                    lod_rounds.push((r, t, f.lod_loaded, f.lod_levels, bytes));
                }
                if let Some(dir) = &a.sequence {
                    sequence.push((f.to_image(), dir.join(format!("round-{r:04}.png"))));
                }
            });
        // Only structures that loaded levels while rendering have a sequence to report.
        if lod_rounds.iter().all(|&(_, _, had, all, _)| had >= all) {
            lod_rounds.clear();
        }
        for &(r, t, had, all, bytes) in &lod_rounds {
            println!(
                "  round {r}: image at {t:.3} s with {had} of {all} levels of detail, {:.1} MB \
                 loaded",
                bytes as f64 / 1e6
            );
        }
        if let Some(why) = acc.load_error() {
            bail!("{}: loading failed: {why}", acc.name());
        }
        if let Some(&(_, _, had, all, _)) = lod_rounds.last() {
            if had < all {
                bail!(
                    "{}: loading stopped at {had} of {all} levels of detail; is --memory too small?",
                    acc.name()
                );
            }
        }
        let complete = start.elapsed().as_secs_f64();
        if f.missing > 0 {
            bail!(
                "{}: {} pixels still missing after {rounds} rounds ({complete:.1} s); \
                 is --memory too small for the view?",
                acc.name(),
                f.missing
            );
        }
        let frames = if quality == Quality::Hq {
            a.frames.max(1)
        } else {
            1
        };
        // Every further HQ frame (its own light samples) is rendered until complete too before
        // it is averaged in: an out-of-core image is then the in-core one.
        let mut frame_rounds = vec![rounds];
        if frames > 1 {
            let bar = crate::progress::bar(frames as u64, "render: HQ frames");
            bar.inc(1);
            let p =
                render_progressive_from(&acc, &s, (f, rounds), frames, until, |_, _| bar.inc(1));
            bar.finish_and_clear();
            if let Some(why) = acc.load_error() {
                bail!("{}: loading failed: {why}", acc.name());
            }
            if !p.complete() {
                bail!(
                    "{}: HQ frame {} of {frames}: {} pixels still missing after {} rounds; \
                     is --memory too small for the view?",
                    acc.name(),
                    p.rounds.len(),
                    p.frame.missing,
                    p.rounds.last().copied().unwrap_or(0)
                );
            }
            (f, frame_rounds) = (p.frame, p.rounds);
        }
        let mut images = vec![(f.to_image(), a.out.clone())];
        if let Some(dir) = &a.lod_images {
            let levels = acc.residency().lod_levels as u32;
            for cap in 1..=levels {
                acc.limit_levels(Some(cap));
                let lf = render_frame(&acc, &s, 0);
                let k = levels - cap;
                println!(
                    "  level of detail {k}: {:.3} s, {} hits → lod-{k}.png",
                    lf.seconds, lf.hits
                );
                images.push((lf.to_image(), dir.join(format!("lod-{k}.png"))));
            }
            acc.limit_levels(None);
        }
        if let Some(prefix) = &a.heatmaps {
            images.extend(heatmaps(&f, prefix));
            if let Some(means) = counter_means(&f) {
                println!("  {means}");
            }
        }
        images.extend(sequence);
        // Written under temporary names now, renamed at the end once the input is known to be
        // unchanged (dropped, and so removed, on any error before).
        let staged = stage_pngs(&images)?;
        println!(
            "{}, {:.3} s, {:.0} rays/s, {} hits, {} missing",
            rendered(a, acc.name(), &s, frames),
            f.seconds,
            f.rays as f64 / f.seconds.max(1e-9),
            f.hits,
            f.missing
        );
        if rounds > 1 {
            println!(
                "  view complete after {rounds} rounds, {complete:.3} s; {:.1} MB loaded",
                acc.residency().loaded_bytes as f64 / 1e6
            );
        }
        let total: u32 = frame_rounds.iter().sum();
        if frames > 1 && total > frames {
            let each: Vec<String> = frame_rounds.iter().map(|r| r.to_string()).collect();
            println!(
                "  {frames} frames complete after {total} rounds in all (per frame: {})",
                each.join(", ")
            );
        }
        if a.repeat > 0 {
            let mut times: Vec<f64> = (0..a.repeat)
                .map(|_| render_frame(&acc, &s, 0).seconds)
                .collect();
            times.sort_by(f64::total_cmp);
            let median = times[times.len() / 2];
            let how = if s.packets {
                use harness::render::{PACKET_H, PACKET_W};
                format!("packets of {PACKET_W}×{PACKET_H} rays")
            } else {
                "single rays".to_string()
            };
            println!(
                "  warm: median frame {median:.4} s over {} repeats, {:.0} primary rays/s ({how})",
                a.repeat,
                (s.width * s.height) as f64 / median,
            );
        }
        if let Some(path) = &a.trace {
            let Some(trace) = acc.io_trace() else {
                bail!("--trace: {} reads nothing while rendering", acc.name());
            };
            ensure_parent(path)?;
            trace.write_csv(path)?;
            println!(
                "  I/O trace: {} reads, {:.1} MB → {}",
                trace.reads(),
                trace.bytes() as f64 / 1e6,
                path.display()
            );
        }
        self.stamp.check()?;
        staged.commit()
    }
}

/// The octree LOD of `--lod` / `--footprint`: a fixed level, or stopping where a node is
/// smaller than FACTOR pixels (the angle of one pixel is the vertical field of view over the
/// image height).
fn lod_of(a: &RenderArgs) -> Result<structures::Lod> {
    use structures::Lod;
    match (a.lod, a.footprint) {
        (Some(_), Some(_)) => bail!("--lod and --footprint exclude each other"),
        (Some(l), None) => Ok(if l == 0 { Lod::Full } else { Lod::Level(l) }),
        (None, Some(f)) => {
            if !(f > 0.0 && f.is_finite()) {
                bail!("--footprint must be a positive number of pixels, got {f}");
            }
            let fov = match a.fov {
                Some(f) => f,
                None => Camera::named(a.camera.name(), [2; 3], [1.0; 3])
                    .map(|c| c.fov_y)
                    .unwrap_or(40.0),
            };
            let pixel = fov.to_radians() / image_of(a).1 as f32;
            Ok(Lod::Footprint { angle: f * pixel })
        }
        (None, None) => Ok(Lod::Full),
    }
}

/// How a render's summary line starts: the image, the structure, the image size, the shading,
/// the iso-values and the frames accumulated.
pub(super) fn rendered(a: &RenderArgs, structure: &str, s: &Settings, frames: u32) -> String {
    format!(
        "{}: {structure} {}×{} {} iso {:?}: {frames} frame(s)",
        a.out.display(),
        s.width,
        s.height,
        a.quality.name(),
        &a.iso
    )
}

/// The image size: `--image`, or the deprecated `--size`, or 640×480.
pub(super) fn image_of(a: &RenderArgs) -> (usize, usize) {
    a.image.or(a.size_deprecated).unwrap_or((640, 480))
}

pub fn render(a: RenderArgs) -> Result<()> {
    if let Some(mode) = a.distributed.distributed {
        return super::distributed::render(&a, mode);
    }
    crate::distributed::local_path(&a.traced.input.volume, None)?;
    if a.size_deprecated.is_some() {
        eprintln!(
            "isoaccel: note: `render --size WxH` is deprecated, use `--image WxH` (as compare and \
             experiment do; there --size is samples per axis)"
        );
    }
    check_structure(&a.traced)?;
    query_of(&a.iso)?;
    png_out(&a.out)?;
    let stamp = Stamp::take(&a.traced.input.volume)?;
    let input = open_input(&a.traced.input)?;
    warn_iso_range(&input, &a.traced.input.volume, &a.iso);
    let query = query_of(&stored_isos(&input, &a.iso))?;
    let placement = input.meta().clone();
    if (a.eye.is_some() || a.target.is_some()) && !placement.is_axis_aligned() {
        let mirrored = placement.determinant() < 0.0;
        eprintln!(
            "isoaccel: note: {} is not axis-aligned (its orientation is rotated{}); --eye and \
             --target are mapped into the volume's own frame, so the image is the view from \
             that point{}",
            a.traced.input.volume.display(),
            if mirrored { " and mirrored" } else { "" },
            if mirrored { ", mirrored" } else { "" }
        );
    }
    let job = RenderJob {
        args: &a,
        query,
        stamp: &stamp,
        placement,
    };
    let mut ooc = trace_options(&a.traced)?;
    ooc.settings.lod = lod_of(&a)?;
    registry::with_structure(a.traced.structure.as_deref(), input, &ooc, job)??;
    stamp.check()
}
