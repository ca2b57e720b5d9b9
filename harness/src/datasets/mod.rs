//! Synthetic data sets, deterministic from `(name, dims, seed)`, of any size.
//!
//! Every data set is a scalar field evaluated as `f32` in a documented *natural range*
//! `[lo, hi]` and mapped to the requested voxel type:
//!
//! | type  | stored value                                   |
//! |-------|------------------------------------------------|
//! | `u8`  | `round((v − lo) / (hi − lo) · 255)`, clamped   |
//! | `u16` | `round((v − lo) / (hi − lo) · 65535)`, clamped |
//! | `f32` | `v` (the natural value, not clamped)           |
//!
//! [`default_iso`] and [`DatasetInfo::iso`] map the natural iso-value the same way (without
//! rounding), so the same surface is found in every type.
//!
//! | name             | natural range  | natural iso | default type | default iso |
//! |------------------|----------------|-------------|--------------|-------------|
//! | `sphere`         | `[0, 2]`       | `0.8`       | f32          | `0.8`       |
//! | `marschner-lobb` | `[0, 1]`       | `0.5`       | f32          | `0.5`       |
//! | `gyroid`         | `[−1.5, 1.5]`  | `0`         | f32          | `0`         |
//! | `rm`             | `[0, 255]`     | `16`        | u8           | `16`        |
//! | `rm-plateau`     | `[0, 255]`     | `16`        | u8           | `16`        |
//! | `attractor`      | `[0, 255]`     | `25`        | u8           | `25`        |
//!
//! * [`sphere`]: `v = |p − c| / h`, the distance from the volume centre `c = (dims − 1)/2` in
//!   units of `h` = half the smallest extent; iso `0.8` is a sphere of radius `0.8·h` voxels.
//! * [`marschner_lobb`]: Marschner & Lobb's test signal on `[−1, 1]³` with `f_M = 6`, `α = 0.25`.
//! * [`gyroid`]: `sin X cos Y + sin Y cos Z + sin Z cos X`, four periods across the largest axis.
//! * [`rm`]: a stand-in for the LLNL Richtmyer–Meshkov data: heavy fluid (220) above, light
//!   fluid (8) below a turbulent mixing layer (a two-scale perturbation grown into bubbles and
//!   spikes by an asymmetric displacement of domain-warped 3D fBm gradient noise ([`noise`]),
//!   a diffuse transition with grid-scale concentration fluctuations), and a noise floor of a
//!   few steps everywhere, so no region is exactly constant.
//! * [`rm_plateau`] (`rm-plateau`): the earlier `rm`, kept sample for sample: heavy (230) over
//!   light (5), exactly constant away from a smoothstep interface 3 voxels wide.
//! * [`attractor`]: Lorenz, Rössler and Thomas attractors integrated with RK4 and splatted as a
//!   Gaussian density, each in its own region of the volume.
//!
//! See each module for the exact formula. Samples sit at integer voxel positions `(i, j, k)`
//! (x fastest), unit spacing.
//!
//! # Generation
//!
//! [`generate`] fills a volume in memory; [`generate_to_file`] streams a NRRD file through
//! [`NrrdWriter`] slab by slab: a slab of at most [`SLAB_BYTES`] bytes of output (and at most an
//! eighth of the volume) is computed in parallel with rayon (in spans of at most [`SPAN`]
//! samples), then handed to a writer thread while the next slab is computed. At most three slabs
//! exist at once, so the memory besides the output file is under 200 MiB plus the data set's own
//! state (the attractor's point set, a few MiB; see [`attractor`]) for any size. Every sample
//! depends only on its position, the dims and the seed, so both paths give identical bytes for
//! any thread count.

pub mod attractor;
pub mod gyroid;
mod interface;
pub mod marschner_lobb;
pub mod mri;
pub mod noise;
pub mod rm;
pub mod rm_plateau;
pub mod sphere;

use std::path::Path;
use std::sync::mpsc;
use std::time::Instant;

use rayon::prelude::*;
use structures::progress::Progress;
use structures::volume::nrrd::{NrrdWriter, ATTACHED_HEADER_BYTES};
use structures::volume::{check_dims, temp_name, AnyVolume, Volume, VolumeError, Voxel, VoxelType};

/// What a data set is and how to look at it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DatasetInfo {
    /// The name used by [`generate`] and on the command line.
    pub name: &'static str,
    /// One line: what the field is.
    pub description: &'static str,
    /// The voxel type the data set is meant to be stored in.
    pub default_type: VoxelType,
    /// The interesting iso-value, in the units of `default_type`.
    pub default_iso: f32,
    /// The natural value range `[lo, hi]` that maps to `0..=255` (u8) and `0..=65535` (u16).
    pub range: [f32; 2],
    /// The interesting iso-value in natural units (what an `f32` volume holds).
    pub natural_iso: f32,
}

impl DatasetInfo {
    /// The natural value `v` in the units of `voxel` (unrounded and unclamped).
    pub fn to_voxel_units(&self, v: f32, voxel: VoxelType) -> f32 {
        let [lo, hi] = self.range;
        match voxel {
            VoxelType::U8 => (v - lo) / (hi - lo) * 255.0,
            VoxelType::U16 => (v - lo) / (hi - lo) * 65535.0,
            VoxelType::F32 => v,
        }
    }

    /// The default iso-value in the units of `voxel`.
    pub fn iso(&self, voxel: VoxelType) -> f32 {
        self.to_voxel_units(self.natural_iso, voxel)
    }
}

static DATASETS: [DatasetInfo; 6] = [
    DatasetInfo {
        name: "sphere",
        description: "distance from the volume centre in units of half the smallest extent; \
                      iso 0.8 is a sphere of radius 0.8 × half the smallest extent",
        default_type: VoxelType::F32,
        default_iso: 0.8,
        range: [0.0, 2.0],
        natural_iso: 0.8,
    },
    DatasetInfo {
        name: "marschner-lobb",
        description: "Marschner-Lobb test signal (f_M = 6, alpha = 0.25) on [-1,1]^3",
        default_type: VoxelType::F32,
        default_iso: 0.5,
        range: [0.0, 1.0],
        natural_iso: 0.5,
    },
    DatasetInfo {
        name: "gyroid",
        description: "gyroid sin x cos y + sin y cos z + sin z cos x, 4 periods across the \
                      largest axis",
        default_type: VoxelType::F32,
        default_iso: 0.0,
        range: [-1.5, 1.5],
        natural_iso: 0.0,
    },
    DatasetInfo {
        name: "rm",
        description: "Richtmyer-Meshkov stand-in: heavy fluid over light, a turbulent mixing \
                      layer of bubbles and spikes with fine structure, a noise floor (8-bit)",
        default_type: VoxelType::U8,
        default_iso: 16.0,
        range: [0.0, 255.0],
        natural_iso: 16.0,
    },
    DatasetInfo {
        name: "rm-plateau",
        description: "the earlier rm: heavy fluid over light, exactly constant away from a \
                      thin interface displaced by multi-octave 3D noise (8-bit)",
        default_type: VoxelType::U8,
        default_iso: 16.0,
        range: [0.0, 255.0],
        natural_iso: 16.0,
    },
    DatasetInfo {
        name: "attractor",
        description: "Lorenz, Roessler and Thomas strange attractors splatted as Gaussian \
                      density, each in its own region (8-bit)",
        default_type: VoxelType::U8,
        default_iso: 25.0,
        range: [0.0, 255.0],
        natural_iso: 25.0,
    },
];

/// All data sets.
pub fn datasets() -> &'static [DatasetInfo] {
    &DATASETS
}

fn known_names() -> String {
    DATASETS
        .iter()
        .map(|d| d.name)
        .collect::<Vec<_>>()
        .join(", ")
}

/// The data set called `name`; an unknown name is an error that lists the known ones.
pub fn info(name: &str) -> Result<&'static DatasetInfo, DatasetError> {
    DATASETS
        .iter()
        .find(|d| d.name == name)
        .ok_or_else(|| DatasetError::UnknownName {
            name: name.to_string(),
            known: known_names(),
        })
}

/// The default iso-value of data set `name` in the units of `voxel`.
///
/// # Panics
/// If `name` is not a data set; use [`info`]`(name)?.iso(voxel)` to get an error instead.
pub fn default_iso(name: &str, voxel: VoxelType) -> f32 {
    match info(name) {
        Ok(d) => d.iso(voxel),
        Err(e) => panic!("{e}"),
    }
}

/// Why a data set could not be made.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error(transparent)]
    Volume(#[from] VolumeError),
    #[error("unknown data set `{name}` (known: {known})")]
    UnknownName { name: String, known: String },
    #[error("data set `{name}`: invalid dimensions {dims:?}: {why}")]
    BadDims {
        name: String,
        dims: [usize; 3],
        why: String,
    },
}

/// What [`generate_to_file`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GenerateReport {
    /// Bytes in the file (header and samples).
    pub bytes: u64,
    /// Wall-clock seconds, from start to the renamed file.
    pub seconds: f64,
    /// `bytes / seconds / 1e6`.
    pub mb_per_s: f64,
}

/// Largest output slab computed at once (bytes); see the module docs for the memory bound.
pub const SLAB_BYTES: usize = 64 << 20;
/// Samples evaluated by one parallel task (spans never cross a row end).
pub const SPAN: usize = 4096;

/// A data set's field: fills spans of x-rows with natural values.
pub(crate) trait Field: Sync {
    /// Fill `out` with the natural values of samples `(i0 .. i0 + out.len(), j, k)`; the span
    /// lies inside one row. The values must depend only on the position.
    fn span(&self, i0: usize, j: usize, k: usize, out: &mut [f32]);
}

fn make_field(
    info: &DatasetInfo,
    dims: [usize; 3],
    seed: u64,
) -> Result<Box<dyn Field>, DatasetError> {
    check_dims(dims.map(|d| d as u64), VoxelType::U8).map_err(|e| match e {
        VolumeError::BadDims { why, .. } => DatasetError::BadDims {
            name: info.name.to_string(),
            dims,
            why,
        },
        other => DatasetError::Volume(other),
    })?;
    Ok(match info.name {
        "sphere" => Box::new(sphere::Sphere::new(dims)),
        "marschner-lobb" => Box::new(marschner_lobb::MarschnerLobb::new(dims)),
        "gyroid" => Box::new(gyroid::Gyroid::new(dims)),
        "rm" => Box::new(rm::Rm::new(dims, seed)),
        "rm-plateau" => Box::new(rm_plateau::RmPlateau::new(dims, seed)),
        "attractor" => Box::new(attractor::Attractor::new(dims, seed)),
        other => unreachable!("data set `{other}` is listed but has no field"),
    })
}

/// Map a natural value to voxel type `T` (see the module docs).
#[inline]
fn to_voxel<T: Voxel>(v: f32, lo: f32, inv_range: f32) -> T {
    match T::TYPE {
        VoxelType::U8 => T::from_f32_saturating((v - lo) * inv_range * 255.0),
        VoxelType::U16 => T::from_f32_saturating((v - lo) * inv_range * 65535.0),
        VoxelType::F32 => T::from_f32_saturating(v),
    }
}

/// Fill `out` with samples `first .. first + out.len()` (linear index, x fastest), in parallel.
fn fill<T: Voxel>(
    field: &dyn Field,
    info: &DatasetInfo,
    dims: [usize; 3],
    first: usize,
    out: &mut [T],
) {
    let [lo, hi] = info.range;
    let inv = 1.0 / (hi - lo);
    let nx = dims[0];
    let nxy = dims[0] * dims[1];
    // Chunks start at multiples of SPAN from `first`; `first` is itself a multiple of SPAN
    // (slabs are), though any split gives the same samples.
    out.par_chunks_mut(SPAN).enumerate().for_each(|(c, chunk)| {
        let mut scratch = [0.0f32; SPAN];
        let mut idx = first + c * SPAN;
        let mut done = 0;
        while done < chunk.len() {
            let i = idx % nx;
            let j = (idx / nx) % dims[1];
            let k = idx / nxy;
            let len = (nx - i).min(chunk.len() - done);
            let s = &mut scratch[..len];
            field.span(i, j, k, s);
            for (o, &v) in chunk[done..done + len].iter_mut().zip(s.iter()) {
                *o = to_voxel::<T>(v, lo, inv);
            }
            done += len;
            idx += len;
        }
    });
}

fn generate_typed<T: Voxel>(
    field: &dyn Field,
    info: &DatasetInfo,
    dims: [usize; 3],
) -> Result<Volume<T>, DatasetError> {
    let n = check_dims(dims.map(|d| d as u64), T::TYPE)?;
    let mut data = vec![T::default(); n];
    fill(field, info, dims, 0, &mut data);
    Ok(Volume::from_vec(dims, [1.0; 3], data)?)
}

/// Make data set `name` of `dims` samples in memory (unit spacing). Meant for tests and small
/// sizes: the whole volume is allocated; use [`generate_to_file`] for large ones.
pub fn generate(
    name: &str,
    dims: [usize; 3],
    seed: u64,
    voxel: VoxelType,
) -> Result<AnyVolume, DatasetError> {
    let info = info(name)?;
    let field = make_field(info, dims, seed)?;
    let f = field.as_ref();
    Ok(match voxel {
        VoxelType::U8 => AnyVolume::U8(generate_typed(f, info, dims)?),
        VoxelType::U16 => AnyVolume::U16(generate_typed(f, info, dims)?),
        VoxelType::F32 => AnyVolume::F32(generate_typed(f, info, dims)?),
    })
}

/// Make data set `name` and write it to `path` as NRRD (`.nrrd`: one file with a 4 KiB header;
/// `.nhdr`: header plus `.raw`), streaming slab by slab in bounded memory (see the module docs).
/// The samples are exactly those of [`generate`]. The bytes written are reported to
/// `progress` (the command line draws a bar of them on a terminal).
pub fn generate_to_file(
    name: &str,
    dims: [usize; 3],
    seed: u64,
    voxel: VoxelType,
    path: &Path,
    progress: &Progress,
) -> Result<GenerateReport, DatasetError> {
    let start = Instant::now();
    let info = info(name)?;
    let field = make_field(info, dims, seed)?;
    let f = field.as_ref();
    let samples = match voxel {
        VoxelType::U8 => stream::<u8>(f, info, dims, path, progress)?,
        VoxelType::U16 => stream::<u16>(f, info, dims, path, progress)?,
        VoxelType::F32 => stream::<f32>(f, info, dims, path, progress)?,
    };
    let header = if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("nhdr"))
    {
        0
    } else {
        ATTACHED_HEADER_BYTES as u64
    };
    let bytes = header + samples * voxel.size() as u64;
    let seconds = start.elapsed().as_secs_f64();
    Ok(GenerateReport {
        bytes,
        seconds,
        mb_per_s: bytes as f64 / seconds.max(1e-9) / 1e6,
    })
}

/// Slabs of a volume split in at least this many (where it has that many spans).
pub const SLABS_AT_LEAST: usize = 8;

/// The samples of one slab of a volume of `n` samples of `size` bytes: at most [`SLAB_BYTES`]
/// of output and at most a [`SLABS_AT_LEAST`]-th of the volume (so the writer thread works
/// beside the generator and the progress moves on small volumes too), in whole spans.
pub(crate) fn slab_samples(n: usize, size: usize) -> usize {
    let most = (SLAB_BYTES / size).min(n.div_ceil(SLABS_AT_LEAST));
    (most / SPAN).max(1) * SPAN
}

/// Stream the volume through a writer thread; returns the number of samples written.
fn stream<T: Voxel>(
    field: &dyn Field,
    info: &DatasetInfo,
    dims: [usize; 3],
    path: &Path,
    progress: &Progress,
) -> Result<u64, DatasetError> {
    let n = check_dims(dims.map(|d| d as u64), T::TYPE)?;
    let slab = slab_samples(n, T::TYPE.size());
    let writer = NrrdWriter::<T>::create(path, dims, [1.0; 3])?;
    let what = format!("generating {} (bytes)", info.name);
    let bar = progress.step(&what, (n * T::TYPE.size()) as u64);
    // Full slabs go to the writer thread; emptied buffers come back for reuse, so at most three
    // slab buffers exist (one being filled, one queued, one being written).
    let (full_tx, full_rx) = mpsc::sync_channel::<Vec<T>>(1);
    let (empty_tx, empty_rx) = mpsc::channel::<Vec<T>>();
    let result = std::thread::scope(|scope| {
        let writer_thread = scope.spawn(move || -> Result<NrrdWriter<T>, VolumeError> {
            let mut writer = writer;
            for buf in full_rx {
                writer.write(&buf)?;
                // The generator may have stopped; then the buffer is simply dropped.
                let _ = empty_tx.send(buf);
            }
            Ok(writer)
        });
        let mut first = 0;
        while first < n {
            let len = slab.min(n - first);
            let mut buf = empty_rx.try_recv().unwrap_or_default();
            buf.resize(len, T::default());
            fill(field, info, dims, first, &mut buf);
            if full_tx.send(buf).is_err() {
                break; // the writer failed; its error is reported below
            }
            bar.inc((len * T::TYPE.size()) as u64);
            first += len;
        }
        drop(full_tx);
        writer_thread.join().expect("writer thread panicked")
    });
    let writer = match result {
        Ok(w) => w,
        Err(e) => {
            // The unfinished writer left its temporary file behind.
            let data_path = if path
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("nhdr"))
            {
                path.with_extension("raw")
            } else {
                path.to_path_buf()
            };
            let _ = std::fs::remove_file(temp_name(&data_path));
            return Err(e.into());
        }
    };
    let written = writer.written();
    writer.finish()?;
    drop(bar);
    Ok(written)
}

#[cfg(test)]
mod tests;
