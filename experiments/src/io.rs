//! Files that the commands and the experiments both write or read: output folders, CSV and
//! JSON files (atomically), PNG images (all or nothing), heat maps of a frame, and a plain
//! sequential read to time loading against.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use harness::render::{save_png, Frame};
use serde::Serialize;
use structures::volume::{write_atomically, VolumeError};

/// Create the parent folder of an output file, and remove the temporary files of earlier
/// writers of it that were killed (saying so).
pub(crate) fn ensure_parent(path: &Path) -> Result<()> {
    for stale in structures::volume::remove_stale_temps(path) {
        eprintln!(
            "removed {}, left by an earlier run that was killed",
            stale.display()
        );
    }
    if let Some(p) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        // A file on the way (`a.nrrd/x.png`) gets a message saying so, not "File exists".
        if let Some(file) = p.ancestors().find(|a| a.is_file()) {
            bail!(
                "{}: cannot create its folder, {} is a file",
                path.display(),
                file.display()
            );
        }
        std::fs::create_dir_all(p).with_context(|| format!("creating folder {}", p.display()))?;
    }
    Ok(())
}

/// Write `rows` to `path` as CSV with a header from the rows' fields, atomically.
pub(crate) fn write_csv<R: Serialize>(path: &Path, rows: &[R]) -> Result<(), VolumeError> {
    write_atomically(path, |f| {
        let mut w = csv::Writer::from_writer(f);
        for r in rows {
            w.serialize(r).map_err(std::io::Error::other)?;
        }
        w.flush()
    })
}

/// Write `value` to `path` as pretty JSON ending in a newline, atomically.
pub(crate) fn write_json<V: Serialize>(path: &Path, value: &V) -> Result<(), VolumeError> {
    write_atomically(path, |w| {
        serde_json::to_writer_pretty(&mut *w, value).map_err(std::io::Error::other)?;
        std::io::Write::write_all(w, b"\n")
    })
}

/// The heat maps of a frame rendered with counters, named PREFIX-nodes.png and PREFIX-cells.png.
pub(crate) fn heatmaps(f: &Frame, prefix: &Path) -> Vec<(image::RgbImage, PathBuf)> {
    let name = |what: &str| -> PathBuf {
        let mut s = prefix.as_os_str().to_os_string();
        s.push(format!("-{what}.png"));
        PathBuf::from(s)
    };
    type Counter = fn(&structures::RayCounters) -> u32;
    let counters: [(&str, Counter); 2] = [("nodes", |c| c.nodes), ("cells", |c| c.cells)];
    counters
        .into_iter()
        .map(|(what, counter)| {
            let img = f.heat_map(counter).expect("counters were kept");
            (img, name(what))
        })
        .collect()
}

/// The mean counters per pixel of a frame rendered with counters (a pixel's primary and shadow
/// rays together; each pixel's counters count as one "ray" of the totals), as the line
/// `render --heatmaps` prints beside its images.
pub(crate) fn counter_means(f: &Frame) -> Option<String> {
    let per_pixel = f.counters.as_ref()?;
    let mut t = structures::Totals::default();
    for c in per_pixel {
        t.merge(&structures::Totals::from(c));
    }
    Some(format!(
        "per pixel: {:.1} nodes, {:.2} leaves, {:.2} cells to the solver, {:.3} crossings, {:.1} MMU requests ({:.3} missing)",
        t.per_ray(t.nodes),
        t.per_ray(t.leaves),
        t.per_ray(t.cells),
        t.per_ray(t.cell_hits),
        t.per_ray(t.mmu_requests),
        t.per_ray(t.mmu_misses),
    ))
}

/// Write PNG images all or nothing: each goes to a temporary name first, and only when every
/// one is written are they renamed to their own names. On an error no file the user had is
/// changed and no temporary file is left behind. The staged files are written by [`save_png`],
/// the one atomic writer; what is added here is only the staging, which makes the set of images
/// one change.
pub(crate) fn save_pngs(images: &[(image::RgbImage, PathBuf)]) -> Result<()> {
    stage_pngs(images)?.commit()
}

/// PNGs written under temporary names next to their own ([`stage_pngs`]): renamed into place
/// by [`StagedPngs::commit`], removed if dropped without it (e.g. when the input turned out to
/// have changed: no untrusted image is left behind).
pub(crate) struct StagedPngs {
    /// `(temporary, final)` names, not yet renamed.
    staged: Vec<(PathBuf, PathBuf)>,
}

impl StagedPngs {
    /// Rename every image into place; on a failure the images not renamed yet are removed.
    pub(crate) fn commit(mut self) -> Result<()> {
        let staged = std::mem::take(&mut self.staged);
        for (i, (tmp, path)) in staged.iter().enumerate() {
            if let Err(e) = std::fs::rename(tmp, path) {
                for (t, _) in &staged[i..] {
                    let _ = std::fs::remove_file(t);
                }
                return Err(e).with_context(|| format!("writing {}", path.display()));
            }
        }
        Ok(())
    }
}

impl Drop for StagedPngs {
    fn drop(&mut self) {
        for (tmp, _) in &self.staged {
            let _ = std::fs::remove_file(tmp);
        }
    }
}

/// Write every image under a temporary name (all or nothing: a failure removes those
/// written); [`StagedPngs::commit`] puts them in place.
pub(crate) fn stage_pngs(images: &[(image::RgbImage, PathBuf)]) -> Result<StagedPngs> {
    let mut staged = StagedPngs { staged: Vec::new() };
    for (img, path) in images {
        if path.is_dir() {
            bail!("writing {}: it is a folder", path.display());
        }
        let tmp = structures::volume::temp_name(path);
        ensure_parent(path).and_then(|()| {
            save_png(img, &tmp).with_context(|| format!("writing {}", path.display()))
        })?;
        staged.staged.push((tmp, path.clone()));
    }
    Ok(staged)
}

/// Read `bytes` bytes of `path` from `offset` on, in 1 MiB reads; seconds taken.
pub(crate) fn sequential_read(path: &Path, offset: u64, bytes: u64) -> Result<f64> {
    use std::io::{Read, Seek};
    let mut f = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    f.seek(std::io::SeekFrom::Start(offset))?;
    let mut buf = vec![0u8; 1 << 20];
    let start = Instant::now();
    let mut left = bytes;
    while left > 0 {
        let n = (left as usize).min(buf.len());
        f.read_exact(&mut buf[..n])
            .with_context(|| format!("reading {}", path.display()))?;
        left -= n as u64;
    }
    Ok(start.elapsed().as_secs_f64())
}
