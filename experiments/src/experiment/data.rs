//! Data sets for the experiments: generated (large ones through a NRRD file in the output
//! folder, memory-mapped) or the MRI volume, and the render settings of a named view.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, bail, Context, Result};
use harness::render::{Camera, Quality, Settings};
use structures::AnyVolume;

use super::Ctx;

pub(super) fn check_data_name(name: &str) -> Result<()> {
    if name == harness::datasets::mri::NAME || harness::datasets::info(name).is_ok() {
        return Ok(());
    }
    let names: Vec<&str> = harness::datasets::datasets()
        .iter()
        .map(|d| d.name)
        .collect();
    bail!(
        "--data: unknown data set `{name}` (expected one of {}, {})",
        names.join(", "),
        harness::datasets::mri::NAME
    )
}

/// Generated data sets of at least this many voxels (512³) are streamed to a NRRD file under
/// `OUT_DIR/data/` (kept, and reused by later runs with the same name, size and seed) and
/// memory-mapped, so that each structure gets the volume without a copy.
pub const FILE_VOXELS: u64 = 512 * 512 * 512;

/// A data set and the iso-value it is looked at with.
pub struct Data {
    pub name: String,
    /// The volume: in memory, or mapped from `file`.
    pub volume: AnyVolume,
    pub file: Option<PathBuf>,
    pub iso: f32,
    /// Where it came from (generated with which size and seed, or a file).
    pub origin: String,
    pub seconds: f64,
}

impl Data {
    pub fn dims(&self) -> [usize; 3] {
        self.volume.dims()
    }
    pub fn spacing(&self) -> [f32; 3] {
        self.volume.spacing()
    }
    pub fn voxels(&self) -> u64 {
        self.dims().iter().map(|&d| d as u64).product()
    }
    /// The volume for one structure: a new mapping of the file, or a copy of the samples.
    pub fn any_volume(&self) -> Result<AnyVolume> {
        match &self.file {
            Some(p) => {
                structures::volume::open(p).with_context(|| format!("mapping {}", p.display()))
            }
            None => Ok(self.volume.clone()),
        }
    }
    /// Bytes of the raw volume.
    pub fn raw_bytes(&self) -> u64 {
        self.voxels() * self.volume.voxel_type().size() as u64
    }
}

/// Load data set `name` (generated at `size`³, or the MRI volume); `None` with a message when
/// it is the MRI volume and that is not installed. Large generated data sets go through a
/// file in `cache` (see [`FILE_VOXELS`]).
pub fn load_data(name: &str, size: usize, seed: u64, cache: &Path) -> Result<Option<Data>> {
    check_data_name(name)?;
    let start = Instant::now();
    if name == harness::datasets::mri::NAME {
        let Some(path) = harness::datasets::mri::path() else {
            eprintln!("{}", harness::datasets::mri::missing_message());
            return Ok(None);
        };
        let volume = structures::volume::open(&path)
            .with_context(|| format!("reading the MRI volume {}", path.display()))?;
        return Ok(Some(Data {
            name: name.to_string(),
            volume,
            file: None,
            iso: harness::datasets::mri::ISO,
            origin: path.display().to_string(),
            seconds: start.elapsed().as_secs_f64(),
        }));
    }
    let info = harness::datasets::info(name)?;
    let voxels = (size as u64).pow(3);
    let (volume, file) = if voxels >= FILE_VOXELS {
        let path = cache.join(format!("{name}-{size}-s{seed}-{}.nrrd", info.default_type));
        if !path.is_file() {
            std::fs::create_dir_all(cache)
                .with_context(|| format!("creating {}", cache.display()))?;
            eprintln!(
                "generating {name} {size}³ (seed {seed}) to {} ...",
                path.display()
            );
            harness::datasets::generate_to_file(
                name,
                [size; 3],
                seed,
                info.default_type,
                &path,
                &crate::progress::reported(),
            )?;
        }
        let v = structures::volume::open(&path)
            .with_context(|| format!("mapping {}", path.display()))?;
        (v, Some(path))
    } else {
        eprintln!("generating {name} {size}³ (seed {seed}) ...");
        let v = harness::datasets::generate(name, [size; 3], seed, info.default_type)?;
        (v, None)
    };
    Ok(Some(Data {
        name: name.to_string(),
        volume,
        file,
        iso: info.default_iso,
        origin: format!("generated {name} {size}³ {} seed {seed}", info.default_type),
        seconds: start.elapsed().as_secs_f64(),
    }))
}

/// Load every data set of `names` for `ctx` (its size, seed and iso-value), skipping the MRI
/// volume when absent.
pub fn load_all(ctx: &Ctx, names: &[String]) -> Result<Vec<Data>> {
    let mut out = Vec::new();
    for n in names {
        let cache = ctx.args.out_dir.join("data");
        if let Some(mut d) = load_data(n, ctx.size, ctx.args.seed, &cache)? {
            if let Some(iso) = ctx.args.iso {
                let range = d.volume.value_range_f32();
                crate::iso_range::warn_once(crate::iso_range::warning(
                    &format!("data set {}", d.name),
                    &[iso],
                    range,
                    &format!("{} (the data set's own)", d.iso),
                ));
                d.iso = iso;
            }
            out.push(d);
        }
    }
    Ok(out)
}

/// The render settings of a named view.
pub fn view_settings(
    view: &str,
    data: &Data,
    image: (usize, usize),
    quality: Quality,
) -> Result<Settings> {
    let camera = Camera::named(view, data.dims(), data.spacing())
        .ok_or_else(|| anyhow!("unknown view `{view}` (expected overview or zoom)"))?;
    Ok(Settings {
        width: image.0,
        height: image.1,
        camera,
        quality,
        spacing: data.spacing(),
        counters: false,
        packets: true,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_data_sets_are_errors_and_the_mri_name_is_known() {
        assert!(check_data_name("rm").is_ok());
        assert!(check_data_name(harness::datasets::mri::NAME).is_ok());
        let e = check_data_name("moon").unwrap_err().to_string();
        assert!(e.contains("moon") && e.contains("attractor"), "{e}");
    }
}
