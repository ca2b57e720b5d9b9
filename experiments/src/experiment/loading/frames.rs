//! One structure from a cold page cache: the view rendered round by round until complete,
//! the residency sampled every millisecond, the I/O trace, the kept frames (and the images of
//! some of them) and the loaded view at each level of detail.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Result};
use harness::render::{image_difference, render_until_complete, Settings};
use structures::accel::{Accelerator, Query, Tracing};
use structures::ooc::IoEvent;
use structures::Voxel;

use super::{FrameRow, LodImageRow, TimelineRow, FRAME_IMAGES, KEEP_EVERY, KEEP_FIRST, KEEP_MAX};
use crate::experiment::{cold, Data, Prebuilt};
use crate::registry::{self, Source, Visit};

/// What loading one structure gave.
pub struct Loaded {
    pub first_image_seconds: f64,
    pub complete_seconds: f64,
    pub rounds: u32,
    pub lod_levels: u8,
    pub loaded_bytes: u64,
    /// Peak resident bytes of the structure's page mappings (sampled every 20 ms while the
    /// view loads, and at the end): what `--memory` bounds, measured.
    pub mapping_rss_peak_bytes: Option<u64>,
    pub events: Vec<IoEvent>,
    pub frames: Vec<FrameRow>,
    pub timeline: Vec<TimelineRow>,
    /// (levels usable, seconds, bytes loaded) when the count of usable levels went up.
    pub levels: Vec<(u8, f64, u64)>,
    pub trace_csv: Option<std::path::PathBuf>,
    pub lod_images: Vec<LodImageRow>,
}

struct LoadJob<'a> {
    settings: Settings,
    query: Query,
    trace_csv: Option<&'a std::path::Path>,
    /// Write the images of some kept frames into `DIR/frames/` with this name prefix.
    images: Option<(&'a std::path::Path, &'a str)>,
}

/// Which of the kept frames (their levels of detail loaded) get an image: the first of each
/// level when there are levels (`levels > 1`), else the first, the last and evenly between,
/// [`FRAME_IMAGES`] at most.
pub fn frames_with_images(lods: &[u8], levels: u8) -> Vec<usize> {
    if lods.is_empty() {
        return Vec::new();
    }
    if levels > 1 {
        let mut out: Vec<usize> = Vec::new();
        for (i, &l) in lods.iter().enumerate() {
            if out.last().is_none_or(|&j| l > lods[j]) {
                out.push(i);
            }
        }
        return out;
    }
    let n = lods.len();
    let k = FRAME_IMAGES.min(n);
    let mut out: Vec<usize> = (0..k)
        .map(|j| if k == 1 { 0 } else { j * (n - 1) / (k - 1) })
        .collect();
    out.dedup();
    out
}

impl Visit for LoadJob<'_> {
    type Out = Result<Loaded>;
    fn visit<A: Accelerator, T: Voxel>(self, mut acc: A, _src: Source) -> Result<Loaded> {
        let start = Instant::now();
        acc.prepare(&self.query)?;
        load_view(&acc, start, &self.settings, self.trace_csv, self.images)
    }
}

/// Render `settings` with `acc` (just prepared, at `start`) round by round until the view is
/// complete, sampling the residency every millisecond; the trace goes to `trace_csv`; some
/// kept frames, and the loaded view at each level of detail, are written as images into
/// `images` (folder, name prefix).
pub fn load_view<A: Accelerator>(
    acc: &A,
    start: Instant,
    settings: &Settings,
    trace_csv: Option<&std::path::Path>,
    images: Option<(&std::path::Path, &str)>,
) -> Result<Loaded> {
    let name = acc.name().to_string();
    let done = AtomicBool::new(false);
    let mut kept: Vec<(u32, f64, u8, u8, u64, image::RgbImage)> = Vec::new();
    let mut first_image = None;
    let (final_frame, rounds, timeline, rss_peak) = std::thread::scope(|scope| {
        // Sample the residency every millisecond while the view is rendered.
        let sampler = scope.spawn(|| {
            let mut samples = Vec::new();
            let mut last = None;
            let mut rss_peak: Option<u64> = None;
            let mut tick = 0u64;
            loop {
                if tick.is_multiple_of(20) {
                    if let Some(b) = acc.mapping_resident_bytes() {
                        rss_peak = Some(rss_peak.map_or(b, |p| p.max(b)));
                    }
                }
                tick += 1;
                let r = acc.residency();
                let now = (r.loaded_bytes, r.lod_loaded);
                if last != Some(now) {
                    samples.push((start.elapsed().as_secs_f64(), r.loaded_bytes, r.lod_loaded));
                    last = Some(now);
                }
                if done.load(Ordering::Acquire) {
                    if let Some(b) = acc.mapping_resident_bytes() {
                        rss_peak = Some(rss_peak.map_or(b, |p| p.max(b)));
                    }
                    break (samples, rss_peak);
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        });
        let (f, rounds) = render_until_complete(
            acc,
            settings,
            1_000_000,
            Duration::from_millis(20),
            |round, f| {
                let t = start.elapsed().as_secs_f64();
                first_image.get_or_insert(t);
                let last_t = kept.last().map_or(f64::NEG_INFINITY, |k| k.1);
                // The complete frame (the last) is always kept.
                let done = f.missing == 0 && f.lod_loaded >= f.lod_levels;
                if done
                    || ((round < KEEP_FIRST || t - last_t >= KEEP_EVERY) && kept.len() < KEEP_MAX)
                {
                    kept.push((
                        round,
                        t,
                        f.lod_loaded,
                        f.lod_levels,
                        f.missing,
                        f.to_image(),
                    ));
                }
            },
        );
        done.store(true, Ordering::Release);
        let (samples, rss_peak) = sampler.join().expect("the sampler thread does not panic");
        (f, rounds, samples, rss_peak)
    });
    let complete_seconds = start.elapsed().as_secs_f64();
    if let Some(why) = acc.load_error() {
        bail!("{name}: loading failed: {why}");
    }
    if final_frame.missing > 0 || final_frame.lod_loaded < final_frame.lod_levels {
        bail!("{name}: the view was not complete after {rounds} rounds");
    }
    let final_image = final_frame.to_image();
    let lods: Vec<u8> = kept.iter().map(|k| k.2).collect();
    let imaged = frames_with_images(&lods, final_frame.lod_levels);
    let mut pngs = Vec::new();
    let mut image_names = vec![String::new(); kept.len()];
    if let Some((dir, prefix)) = images {
        for &i in &imaged {
            let rel = format!("frames/{prefix}{name}-{:04}.png", kept[i].0);
            pngs.push((kept[i].5.clone(), dir.join(&rel)));
            image_names[i] = rel;
        }
    }
    // Each level of detail on its own, once loaded (not timed).
    let mut lod_images = Vec::new();
    if let Some((dir, prefix)) = images {
        let levels = final_frame.lod_levels;
        if levels > 1 && acc.limit_levels(None) {
            for cap in 1..=levels as u32 {
                acc.limit_levels(Some(cap));
                let f = harness::render::render_frame(acc, settings, 0);
                let rel = format!("frames/{prefix}{name}-lod-{}.png", levels as u32 - cap);
                pngs.push((f.to_image(), dir.join(&rel)));
                lod_images.push(LodImageRow {
                    data: String::new(),
                    structure: name.clone(),
                    levels_used: cap,
                    lod_levels: levels,
                    hits: f.hits,
                    frame_seconds: f.seconds,
                    image: rel,
                });
            }
            acc.limit_levels(None);
        }
    }
    crate::io::save_pngs(&pngs)?;
    let frames = kept
        .iter()
        .zip(image_names)
        .map(|((round, t, lod, levels, missing, img), image)| {
            let (rmse, wrong) = image_difference(img, &final_image);
            FrameRow {
                data: String::new(),
                structure: name.clone(),
                round: *round,
                seconds: *t,
                lod_loaded: *lod,
                lod_levels: *levels,
                missing_pixels: *missing,
                rmse,
                wrong_fraction: wrong,
                hdd_2007_seconds: f64::NAN,
                hdd_today_seconds: f64::NAN,
                sata_ssd_seconds: f64::NAN,
                nvme_seconds: f64::NAN,
                image,
            }
        })
        .collect();
    let mut levels = Vec::new();
    for &(t, bytes, lod) in &timeline {
        if levels.last().is_none_or(|&(l, _, _)| lod > l) {
            levels.push((lod, t, bytes));
        }
    }
    let trace = acc.io_trace();
    let events = trace.map(|t| t.events()).unwrap_or_default();
    let mut written = None;
    if let (Some(t), Some(p)) = (trace, trace_csv) {
        t.write_csv(p)?;
        written = Some(p.to_path_buf());
    }
    Ok(Loaded {
        first_image_seconds: first_image.unwrap_or(0.0),
        complete_seconds,
        rounds,
        lod_levels: final_frame.lod_levels,
        loaded_bytes: acc.residency().loaded_bytes,
        mapping_rss_peak_bytes: rss_peak,
        events,
        frames,
        timeline: timeline
            .into_iter()
            .map(|(seconds, bytes_loaded, lod_loaded)| TimelineRow {
                data: String::new(),
                structure: name.clone(),
                seconds,
                bytes_loaded,
                lod_loaded,
            })
            .collect(),
        levels,
        trace_csv: written,
        lod_images,
    })
}

/// Load `pre` cold and render `settings` until complete.
pub fn load_cold(
    pre: &Prebuilt,
    data: &Data,
    settings: Settings,
    query: Query,
    trace_csv: Option<&std::path::Path>,
    images: Option<(&std::path::Path, &str)>,
) -> Result<Loaded> {
    registry::with_structure(
        Some(&pre.structure),
        pre.input(data)?,
        &cold(),
        LoadJob {
            settings,
            query,
            trace_csv,
            images,
        },
    )?
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_images_are_each_levels_first_or_spread_over_the_rounds() {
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
}
