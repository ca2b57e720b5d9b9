//! The commands of `isoaccel`.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;
use structures::accel::Tracing;

use anyhow::{anyhow, bail, Context, Result};
use glam::Vec3;
use harness::provenance::Provenance;
use harness::render::{
    render_frame, render_progressive, render_until_complete, save_png, Camera, Frame, Quality,
    Settings,
};
use serde::Serialize;
use structures::accel::{Accelerator, Outcome, Query};
use structures::volume::{self, raw};
use structures::{with_volume, AnyVolume, Ray, Volume, Voxel};

use crate::registry::{self, Input, Options, Source, Visit};
use crate::{BuildArgs, GenerateArgs, HitsArgs, InfoArgs, LoadArgs, RenderArgs, VolumeArgs};

/// Open a volume file; `.raw` needs dims and voxel type.
fn open_volume(
    path: &Path,
    dims: Option<[usize; 3]>,
    voxel: Option<structures::VoxelType>,
    big_endian: bool,
) -> Result<AnyVolume> {
    if !path.exists() {
        bail!("{}: no such file", path.display());
    }
    let is_raw = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("raw"));
    let v = if is_raw {
        let (Some(dims), Some(voxel)) = (dims, voxel) else {
            bail!(
                "{}: a .raw file needs --dims X,Y,Z and --voxel u8|u16|f32",
                path.display()
            );
        };
        raw::read_raw(path, dims, voxel, big_endian)?
    } else {
        // The file's header says its dims and type: flags that would be ignored are an error,
        // so that nobody believes they were used.
        if dims.is_some() || voxel.is_some() || big_endian {
            bail!(
                "{}: --dims, --voxel and --big-endian are for .raw files only; this file's header gives its layout (drop those flags)",
                path.display()
            );
        }
        volume::open(path)?
    };
    Ok(v)
}

fn open_input(a: &VolumeArgs) -> Result<Input> {
    if !a.volume.exists() {
        bail!("{}: no such file", a.volume.display());
    }
    Input::open(&a.volume, || {
        open_volume(&a.volume, a.dims, a.voxel, a.big_endian)
    })
}

/// The structure settings of `--memory` and `--param KEY=VALUE`.
fn ooc_options(a: &VolumeArgs) -> Result<Options> {
    let mut settings = structures::catalog::Settings {
        budget_bytes: a.memory,
        ..Default::default()
    };
    for p in &a.param {
        settings.params.push_pair(p).context("--param")?;
    }
    Ok(Options {
        settings,
        cold: a.cold,
    })
}

fn query_of(isos: &[f32]) -> Result<Query> {
    Query::new(isos).map_err(|e| anyhow!("--iso: {e}"))
}

/// Create the parent folder of an output file, and remove the temporary files of earlier
/// writers of it that were killed (saying so).
fn ensure_parent(path: &Path) -> Result<()> {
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

/// What an input file looked like when a command began (length and modification time), so
/// that a file changed underneath the command — rewritten, truncated, or appended to by another
/// program while its map or loader was reading it — is reported instead of trusted. (A
/// detached `.nhdr` header's data file is not stamped; the checksums of the structure files
/// catch changed pages as they are loaded.)
struct Stamp {
    path: PathBuf,
    len: u64,
    modified: Option<std::time::SystemTime>,
}

impl Stamp {
    fn take(path: &Path) -> Result<Stamp> {
        if !path.exists() {
            bail!("{}: no such file", path.display());
        }
        let m = std::fs::metadata(path).with_context(|| format!("{}", path.display()))?;
        Ok(Stamp {
            path: path.to_path_buf(),
            len: m.len(),
            modified: m.modified().ok(),
        })
    }

    /// An error when the file is no longer what it was.
    fn check(&self) -> Result<()> {
        let now = std::fs::metadata(&self.path).ok();
        let same = now
            .as_ref()
            .is_some_and(|m| m.len() == self.len && m.modified().ok() == self.modified);
        if !same {
            let what = match now {
                None => "it is gone".to_string(),
                Some(m) if m.len() != self.len => {
                    format!("its size went from {} to {} bytes", self.len, m.len())
                }
                Some(_) => "it was rewritten".to_string(),
            };
            bail!(
                "{}: the file changed while this command was reading it ({what}); what was \
                 computed from it cannot be trusted: run the command again on a file nothing \
                 else writes",
                self.path.display()
            );
        }
        Ok(())
    }
}

pub fn generate(a: GenerateArgs) -> Result<()> {
    let info = harness::datasets::info(&a.name)?;
    let dims = a.dims.unwrap_or([a.size; 3]);
    let voxel = a.voxel.unwrap_or(info.default_type);
    let nrrd = a
        .out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("nrrd") || e.eq_ignore_ascii_case("nhdr"));
    if !nrrd {
        bail!(
            "{}: --out must end in .nrrd (one file) or .nhdr (header plus .raw); \
             generate writes NRRD only",
            a.out.display()
        );
    }
    ensure_parent(&a.out)?;
    let report = harness::datasets::generate_to_file(&a.name, dims, a.seed, voxel, &a.out, true)?;
    println!(
        "{}: {} {}×{}×{} {} (seed {}), {:.1} MB in {:.2} s ({:.0} MB/s); default iso {}",
        a.out.display(),
        a.name,
        dims[0],
        dims[1],
        dims[2],
        voxel,
        a.seed,
        report.bytes as f64 / 1e6,
        report.seconds,
        report.mb_per_s,
        harness::datasets::default_iso(&a.name, voxel)
    );
    Ok(())
}

fn histogram<T: Voxel>(v: &Volume<T>, lo: f32, hi: f32, bins: usize) -> Vec<u64> {
    let mut h = vec![0u64; bins];
    let span = (hi - lo).max(f32::MIN_POSITIVE);
    for &x in v.data() {
        let b = (((x.to_f32() - lo) / span) * bins as f32) as usize;
        h[b.min(bins - 1)] += 1;
    }
    h
}

pub fn info(a: InfoArgs) -> Result<()> {
    let v = open_volume(&a.file, a.dims, a.voxel, a.big_endian)?;
    let d = v.dims();
    let s = v.spacing();
    let (lo, hi) = v.value_range_f32();
    let n = d[0] * d[1] * d[2];
    println!("file:     {}", a.file.display());
    println!(
        "dims:     {} × {} × {} ({} samples, {} cells)",
        d[0],
        d[1],
        d[2],
        n,
        (d[0] - 1) * (d[1] - 1) * (d[2] - 1)
    );
    println!(
        "voxel:    {} ({} bytes each, {:.1} MB)",
        v.voxel_type(),
        v.voxel_type().size(),
        (n * v.voxel_type().size()) as f64 / 1e6
    );
    println!("spacing:  {} {} {}", s[0], s[1], s[2]);
    println!(
        "storage:  {}",
        if v.is_mapped() {
            "memory-mapped file"
        } else {
            "in memory"
        }
    );
    println!("range:    {lo} .. {hi}");
    let bins = 16;
    let h = with_volume!(&v, vol => histogram(vol, lo, hi, bins));
    let max = *h.iter().max().unwrap_or(&1).max(&1);
    println!("histogram ({bins} bins of {:.4}):", (hi - lo) / bins as f32);
    for (b, &c) in h.iter().enumerate() {
        let from = lo + (hi - lo) * b as f32 / bins as f32;
        let bar = "#".repeat(((c as f64 / max as f64) * 50.0).round() as usize);
        println!("  {from:>12.4}  {c:>12}  {bar}");
    }
    Ok(())
}

fn camera_of(a: &RenderArgs, dims: [usize; 3], spacing: [f32; 3]) -> Result<Camera> {
    let mut cam = Camera::named(&a.camera, dims, spacing).ok_or_else(|| {
        anyhow!(
            "--camera: unknown view `{}` (expected overview or zoom)",
            a.camera
        )
    })?;
    if let Some(e) = a.eye {
        cam.eye = Vec3::from(e);
    }
    if let Some(t) = a.target {
        cam.target = Vec3::from(t);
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
}

impl Visit for RenderJob<'_> {
    type Out = Result<()>;
    fn visit<A: Accelerator, T: Voxel>(self, mut acc: A, src: Source) -> Result<()> {
        let a = self.args;
        let quality = match a.quality.as_str() {
            "lq" => Quality::Lq,
            "hq" => Quality::Hq,
            q => bail!("--quality: unknown quality `{q}` (expected lq or hq)"),
        };
        let s = Settings {
            width: a.size.0,
            height: a.size.1,
            camera: camera_of(a, src.dims, src.spacing)?,
            quality,
            spacing: src.spacing,
            counters: a.heatmaps.is_some(),
        };
        if a.lod_images.is_some() && acc.levels_of_detail().is_none() {
            bail!("--lod-images: {} has no levels of detail", acc.name());
        }
        let prep = acc.prepare(&self.query)?;
        if prep.seconds > 0.0 {
            eprintln!(
                "{}: prepared for iso {:?} in {:.1} ms",
                acc.name(),
                self.query.isos(),
                prep.seconds * 1e3
            );
        }
        // Frame 0 until no pixel is missing (one round for in-core structures).
        let start = Instant::now();
        let mut sequence = Vec::new();
        // Per round of a structure with levels of detail: (round, seconds, levels the frame
        // had, levels in all, bytes loaded).
        let mut lod_rounds: Vec<(u32, f64, u8, u8, u64)> = Vec::new();
        let (mut f, rounds) = render_until_complete(
            &acc,
            &s,
            a.max_rounds,
            std::time::Duration::from_millis(20),
            |r, f| {
                if f.lod_levels > 1 {
                    let bytes = acc.residency().loaded_bytes;
                    let t = start.elapsed().as_secs_f64();
                    lod_rounds.push((r, t, f.lod_loaded, f.lod_levels, bytes));
                }
                if let Some(dir) = &a.sequence {
                    sequence.push((f.to_image(), dir.join(format!("round-{r:04}.png"))));
                }
            },
        );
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
        if frames > 1 {
            f = render_progressive(&acc, &s, frames, |_, _| {});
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
        }
        images.extend(sequence);
        save_pngs(&images)?;
        println!(
            "{}: {} {}×{} {} iso {:?}: {} frame(s), {:.3} s, {:.0} rays/s, {} hits, {} missing",
            a.out.display(),
            acc.name(),
            s.width,
            s.height,
            a.quality,
            self.query.isos(),
            frames,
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
        if a.repeat > 0 {
            let mut times: Vec<f64> = (0..a.repeat)
                .map(|_| render_frame(&acc, &s, 0).seconds)
                .collect();
            times.sort_by(f64::total_cmp);
            let median = times[times.len() / 2];
            println!(
                "  warm: median frame {median:.4} s over {} repeats, {:.0} primary rays/s",
                a.repeat,
                (s.width * s.height) as f64 / median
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
        Ok(())
    }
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

/// Write PNG images all or nothing: each goes to a temporary name first, and only when every
/// one is written are they renamed to their own names. On an error no file the user had is
/// changed and no temporary file is left behind.
pub(crate) fn save_pngs(images: &[(image::RgbImage, PathBuf)]) -> Result<()> {
    let mut staged: Vec<PathBuf> = Vec::new();
    let remove = |staged: &[PathBuf]| {
        for p in staged {
            let _ = std::fs::remove_file(p);
        }
    };
    for (img, path) in images {
        if path.is_dir() {
            remove(&staged);
            bail!("writing {}: it is a folder", path.display());
        }
        let tmp = structures::volume::temp_name(path);
        let r = ensure_parent(path).and_then(|()| {
            save_png(img, &tmp).with_context(|| format!("writing {}", path.display()))
        });
        if let Err(e) = r {
            remove(&staged);
            return Err(e);
        }
        staged.push(tmp);
    }
    for (i, (tmp, (_, path))) in staged.iter().zip(images).enumerate() {
        if let Err(e) = std::fs::rename(tmp, path) {
            remove(&staged[i..]);
            return Err(e).with_context(|| format!("writing {}", path.display()));
        }
    }
    Ok(())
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
                None => Camera::named(&a.camera, [2; 3], [1.0; 3])
                    .map(|c| c.fov_y)
                    .unwrap_or(40.0),
            };
            let pixel = fov.to_radians() / a.size.1 as f32;
            Ok(Lod::Footprint { angle: f * pixel })
        }
        (None, None) => Ok(Lod::Full),
    }
}

pub fn render(a: RenderArgs) -> Result<()> {
    if let Some(name) = &a.structure {
        registry::check_name(name)?;
    }
    let query = query_of(&a.iso)?;
    if !a
        .out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"))
    {
        bail!(
            "--out {}: render writes a PNG image; give the file a .png name",
            a.out.display()
        );
    }
    let stamp = Stamp::take(&a.input.volume)?;
    let input = open_input(&a.input)?;
    let job = RenderJob { args: &a, query };
    let mut ooc = ooc_options(&a.input)?;
    ooc.settings.lod = lod_of(&a)?;
    registry::with_structure(a.structure.as_deref(), input, &ooc, job)??;
    stamp.check()
}

#[derive(Debug, Serialize)]
struct HitRow {
    ray: usize,
    hit: u8,
    t: Option<f32>,
    x: Option<f32>,
    y: Option<f32>,
    z: Option<f32>,
    ci: Option<u32>,
    cj: Option<u32>,
    ck: Option<u32>,
    lod: Option<u8>,
}

fn read_rays(path: &Path) -> Result<Vec<Ray>> {
    let mut r = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .flexible(true) // a row with the wrong number of fields gets the message below
        .from_path(path)
        .with_context(|| format!("opening {}", path.display()))?;
    let headers = r.headers()?.clone();
    let want = ["ox", "oy", "oz", "dx", "dy", "dz"];
    if headers.iter().collect::<Vec<_>>() != want {
        bail!(
            "{}: header must be `{}`, found `{}`",
            path.display(),
            want.join(","),
            headers.iter().collect::<Vec<_>>().join(",")
        );
    }
    let mut rays = Vec::new();
    for (n, record) in r.records().enumerate() {
        let at = || format!("{}: ray {n} (line {})", path.display(), n + 2);
        let record = record.with_context(at)?;
        if record.len() != want.len() {
            bail!(
                "{}: has {} fields, expected {}",
                at(),
                record.len(),
                want.len()
            );
        }
        let mut vals = [0f32; 6];
        for ((v, field), column) in vals.iter_mut().zip(record.iter()).zip(want) {
            *v = field
                .parse()
                .map_err(|_| anyhow!("{}: {column} is `{field}`, not a number", at()))?;
            if !v.is_finite() {
                bail!("{}: {column} is `{field}`, not a finite number", at());
            }
        }
        let [ox, oy, oz, dx, dy, dz] = vals;
        // `Ray::new` flushes subnormal components to zero (the contract), so a direction of
        // subnormals only is zero too.
        let ray = Ray::infinite(Vec3::new(ox, oy, oz), Vec3::new(dx, dy, dz));
        if ray.dir == Vec3::ZERO {
            bail!(
                "{}: the direction (dx,dy,dz) is zero (components below {:e} count as zero)",
                at(),
                f32::MIN_POSITIVE
            );
        }
        rays.push(ray);
    }
    Ok(rays)
}

struct HitsJob {
    rays: Vec<Ray>,
    query: Query,
    out: PathBuf,
}

impl Visit for HitsJob {
    type Out = Result<()>;
    fn visit<A: Accelerator, T: Voxel>(self, mut acc: A, _src: Source) -> Result<()> {
        use rayon::prelude::*;
        acc.prepare(&self.query)?;
        // At full residency: structures that load everything a query needs (treelet) finish
        // loading first; a ray whose data is missing is traced again once it is loaded.
        if !acc.wait_complete(std::time::Duration::from_secs(24 * 3600)) {
            if let Some(why) = acc.load_error() {
                bail!("{}: loading failed: {why}", acc.name());
            }
            bail!(
                "{}: loading stopped before it was complete ({} of {} levels); is --memory too \
                 small?",
                acc.name(),
                acc.residency().lod_loaded,
                acc.residency().lod_levels
            );
        }
        let outcomes: Vec<Outcome> = self
            .rays
            .par_iter()
            .map(|r| {
                harness::conformance::trace_complete(&acc, r, harness::conformance::TRACE_TRIES)
            })
            .collect();
        if let Some(why) = acc.load_error() {
            bail!("{}: loading failed: {why}", acc.name());
        }
        let tmp = structures::volume::temp_name(&self.out);
        let write = || -> Result<usize> {
            let mut w = csv::Writer::from_path(&tmp)?;
            let mut hits = 0;
            for (ray, o) in outcomes.iter().enumerate() {
                let row = match o {
                    Outcome::Hit(h) => {
                        hits += 1;
                        HitRow {
                            ray,
                            hit: 1,
                            t: Some(h.t),
                            x: Some(h.position.x),
                            y: Some(h.position.y),
                            z: Some(h.position.z),
                            ci: Some(h.cell[0]),
                            cj: Some(h.cell[1]),
                            ck: Some(h.cell[2]),
                            lod: Some(h.lod),
                        }
                    }
                    Outcome::Miss => HitRow {
                        ray,
                        hit: 0,
                        t: None,
                        x: None,
                        y: None,
                        z: None,
                        ci: None,
                        cj: None,
                        ck: None,
                        lod: None,
                    },
                    Outcome::Missing => bail!("ray {ray}: data still missing at full residency"),
                };
                w.serialize(row)?;
            }
            w.flush()?;
            Ok(hits)
        };
        let hits = match write() {
            Ok(h) => h,
            Err(e) => {
                let _ = std::fs::remove_file(&tmp);
                return Err(e.context(format!("writing {}", self.out.display())));
            }
        };
        if let Err(e) = std::fs::rename(&tmp, &self.out) {
            let _ = std::fs::remove_file(&tmp);
            return Err(e).with_context(|| format!("writing {}", self.out.display()));
        }
        println!(
            "{}: {} rays, {} hits ({})",
            self.out.display(),
            self.rays.len(),
            hits,
            acc.name()
        );
        Ok(())
    }
}

pub fn hits(a: HitsArgs) -> Result<()> {
    if let Some(name) = &a.structure {
        registry::check_name(name)?;
    }
    let query = query_of(&a.iso)?;
    let rays = read_rays(&a.rays)?;
    let stamp = Stamp::take(&a.input.volume)?;
    let input = open_input(&a.input)?;
    ensure_parent(&a.out)?;
    registry::with_structure(
        a.structure.as_deref(),
        input,
        &ooc_options(&a.input)?,
        HitsJob {
            rays,
            query,
            out: a.out.clone(),
        },
    )??;
    stamp.check()
}

pub fn build(a: BuildArgs) -> Result<()> {
    let d = registry::check_name(&a.name)?;
    if d.file.is_none() {
        bail!(
            "structure `{}` has no file of its own (it is built in memory when a command uses \
             it); structures with files: {}; nothing was written to {}",
            a.name,
            structures::catalog::with_files().join(", "),
            a.out.display()
        );
    }
    let stamp = Stamp::take(&a.input.volume)?;
    let volume = match open_input(&a.input)? {
        Input::Volume(v) => v,
        Input::File { path, .. } => {
            bail!(
                "{}: is already a structure file, not a volume",
                path.display()
            )
        }
    };
    if a.out.is_dir() {
        bail!("{}: --out is a folder", a.out.display());
    }
    ensure_parent(&a.out)?;
    let mut settings = ooc_options(&a.input)?.settings;
    // The structure-specific flags are parameters by another name.
    if let Some(depth) = a.grid_depth {
        settings.params.set("depth", depth);
    }
    if let Some((l1, l2)) = a.grid_bricks {
        settings.params.set("bricks", format!("{l1}x{l2}"));
    }
    if let Some(h) = a.height {
        settings.params.set("height", h);
    }
    if a.compact {
        settings.params.set("layout", "compact");
    }
    // For a build, --memory is the build's budget (treelet's external-memory pre-process).
    settings.build_budget_bytes = settings.budget_bytes.take();
    settings.progress = true;
    let report = structures::catalog::write_file(&a.name, &volume, &a.out, &settings)?;
    // A volume changed during the build makes a file of neither version: remove it.
    if let Err(e) = stamp.check() {
        let _ = std::fs::remove_file(&a.out);
        return Err(e.context(format!("{} was not kept", a.out.display())));
    }
    println!(
        "{}: {} file, {:.1} MB, built in {:.2} s ({})",
        a.out.display(),
        a.name,
        report.bytes as f64 / 1e6,
        report.seconds,
        report.detail
    );
    Ok(())
}

#[derive(Serialize)]
struct LoadSummary {
    provenance: Provenance,
    file: PathBuf,
    isos: Vec<f32>,
    cold: bool,
    levels: usize,
    /// Treelets needed per level, top first.
    treelets: Vec<u64>,
    /// Seconds from `prepare` until each level was complete.
    level_seconds: Vec<Option<f64>>,
    working_set_pages: u64,
    working_set_bytes: u64,
    reads: u64,
    bytes_read: u64,
    load_seconds: f64,
    sequential_read_seconds: f64,
    ratio_to_sequential: f64,
    file_bytes: u64,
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

pub fn load(a: LoadArgs) -> Result<()> {
    use structures::treelet::{self, Treelet, TreeletOptions};
    let query = query_of(&a.iso)?;
    if !a.volume.exists() {
        bail!("{}: no such file", a.volume.display());
    }
    if !treelet::is_treelet_file(&a.volume) {
        bail!(
            "{}: not a treelet file; write one with `isoaccel build treelet --volume VOLUME \
             --out FILE`",
            a.volume.display()
        );
    }
    let header = treelet::layout::read_header(&a.volume)?;
    let provenance = Provenance::collect();
    let options = TreeletOptions::default();
    let cold = !a.warm;
    macro_rules! run {
        ($t:ty) => {{
            if cold {
                registry::drop_from_cache(&a.volume)?;
            }
            let mut t = Treelet::<$t>::open(&a.volume, options)?;
            let start = Instant::now();
            t.prepare(&query)?;
            let done = t.wait_complete(std::time::Duration::from_secs(24 * 3600));
            let seconds = start.elapsed().as_secs_f64();
            let report = t.load_report();
            if !done {
                bail!(
                    "{}: loading stopped: {}",
                    a.volume.display(),
                    report.error.unwrap_or_else(|| "unknown reason".into())
                );
            }
            if let Some(path) = &a.trace {
                ensure_parent(path)?;
                t.io_trace()
                    .expect("treelet traces its reads")
                    .write_csv(path)?;
            }
            (report, t.io_stats(), seconds)
        }};
    }
    let (report, io, load_seconds) = match header.geometry.voxel {
        structures::VoxelType::U8 => run!(u8),
        structures::VoxelType::U16 => run!(u16),
        structures::VoxelType::F32 => run!(f32),
    };
    if cold {
        registry::drop_from_cache(&a.volume)?;
    }
    let sequential = sequential_read(&a.volume, header.geometry.data_offset, report.bytes)?;
    let summary = LoadSummary {
        provenance,
        file: a.volume.clone(),
        isos: query.isos().to_vec(),
        cold,
        levels: header.geometry.levels.len(),
        treelets: report.treelets.clone(),
        level_seconds: report.level_seconds.clone(),
        working_set_pages: report.pages,
        working_set_bytes: report.bytes,
        reads: io.reads,
        bytes_read: io.bytes_read,
        load_seconds,
        sequential_read_seconds: sequential,
        ratio_to_sequential: load_seconds / sequential.max(1e-9),
        file_bytes: header.geometry.file_len,
    };
    let levels: Vec<String> = summary
        .level_seconds
        .iter()
        .map(|s| s.map_or("-".into(), |s| format!("{s:.3}")))
        .collect();
    let treelets: Vec<String> = summary.treelets.iter().map(|n| n.to_string()).collect();
    println!(
        "{}: iso {:?}, {} page cache: working set {} treelets ({}), {} pages, {:.1} MB \
         ({:.1} % of the file)",
        a.volume.display(),
        summary.isos,
        if cold { "cold" } else { "warm" },
        summary.treelets.iter().sum::<u64>(),
        treelets.join(" / "),
        summary.working_set_pages,
        summary.working_set_bytes as f64 / 1e6,
        100.0 * summary.working_set_bytes as f64 / summary.file_bytes as f64
    );
    println!(
        "  loaded in {:.3} s ({} reads, {:.1} MB); levels complete at {} s",
        load_seconds,
        summary.reads,
        summary.bytes_read as f64 / 1e6,
        levels.join(" / ")
    );
    println!(
        "  a sequential read of {:.1} MB of the same file: {:.3} s; loading / sequential = {:.2}",
        summary.working_set_bytes as f64 / 1e6,
        sequential,
        summary.ratio_to_sequential
    );
    if let Some(out) = &a.out {
        ensure_parent(out)?;
        structures::volume::write_atomically(out, |w| {
            serde_json::to_writer_pretty(&mut *w, &summary).map_err(std::io::Error::other)?;
            w.write_all(b"\n")
        })?;
        println!("  → {}", out.display());
    }
    Ok(())
}

/// `isoaccel structures`: the catalog.
pub fn structures() -> Result<()> {
    for d in structures::catalog::DESCRIPTORS {
        let file = match d.file {
            Some(f) => format!("file .{}", f.extension),
            None => "built in memory".to_string(),
        };
        let ooc = if d.out_of_core { ", out of core" } else { "" };
        println!("{:<12} {} ({file}{ooc})", d.name, d.summary);
        for p in d.params {
            println!(
                "{:<12}   --param {}=… (default {}): {}",
                "", p.key, p.default, p.help
            );
        }
    }
    Ok(())
}
