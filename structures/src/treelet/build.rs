//! The pre-process (paper §3.1): levels of detail by a Gaussian filter, one min/max kd-tree per
//! level of detail merged into one, and the decomposition into treelets written page by page.
//!
//! # Memory
//!
//! The volume is read through its mapping slice by slice, so it costs page cache, not memory.
//! What is held: the coarse levels of detail (f32 while filtering, then voxels), the merged
//! ranges of the kd-tree above the finest treelets (`2^root` nodes of the finest level), and
//! two buffers of finest treelets. All of these scale with the volume divided by
//! `2^(height-1)`; [`plan_memory`] adds them up and the build refuses to start above the budget
//! with an error that says what would fit. The finest treelets, which hold the original data,
//! are computed from the mapping and written a chunk at a time.

mod write;

use std::path::Path;
use std::time::Instant;

use rayon::prelude::*;

use super::layout::{Geometry, Layout, Level, Quant};
use crate::accel::StructureError;
use crate::kdtree::{build_ranges_to, Schedule};
use crate::progress::Progress;
use crate::volume::{write_atomically, Volume, Voxel};
use write::{leaf_offsets, write_file, Ctx};

/// What a treelet file is built with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TreeletParams {
    /// kd-tree levels per treelet (3 to 12; the paper found 9 best).
    pub height: u32,
    pub layout: Layout,
}

impl Default for TreeletParams {
    fn default() -> Self {
        TreeletParams {
            height: 9,
            layout: Layout::Paper,
        }
    }
}

/// How a build runs.
#[derive(Clone, Debug)]
pub struct BuildOptions {
    /// Most bytes the build may hold in memory (the volume's mapping not counted).
    pub budget_bytes: u64,
    /// Where each stage's progress is reported.
    pub progress: Progress,
}

impl Default for BuildOptions {
    fn default() -> Self {
        BuildOptions {
            budget_bytes: 2 << 30,
            progress: Progress::none(),
        }
    }
}

/// What a build did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BuildReport {
    /// Seconds spent on the levels of detail, the merged ranges, and writing treelets.
    pub lod_seconds: f64,
    pub ranges_seconds: f64,
    pub write_seconds: f64,
    pub total_seconds: f64,
    /// Bytes of the file and of the raw volume.
    pub disk_bytes: u64,
    pub raw_bytes: u64,
    /// Bytes the build planned to hold (see [`plan_memory`]).
    pub planned_memory: u64,
    /// Treelets per level, top first.
    pub treelets: Vec<u64>,
}

/// Bytes a build holds for `g`: the coarse levels of detail (f32 and voxels), the merged
/// ranges above the finest treelets (twice: the finest-data ranges and one level of detail's
/// while they are joined), and two chunks of finest treelets.
pub fn plan_memory(g: &Geometry) -> u64 {
    let vs = g.voxel.size() as u64;
    let coarse = &g.levels[..g.levels.len() - 1];
    let lod: u64 = coarse.iter().map(|l| lod_samples(g, l) * (4 + vs)).sum();
    let root = g.levels.last().map_or(0, |l| l.root);
    let ranges = ((1u64 << root) - 1) * 2 * vs * 2;
    lod + ranges + 2 * CHUNK_BYTES
}

/// Bytes of finest treelets computed at once.
const CHUNK_BYTES: u64 = 16 << 20;

/// Samples of the level of detail of coarse level `l`.
fn lod_samples(g: &Geometry, l: &Level) -> u64 {
    let d = g.schedule.depths_at(l.bottom() as usize);
    d.iter().map(|&d| (1u64 << d) + 1).product()
}

/// Build the treelet file of `volume` at `path` (written to a temporary name, then renamed).
pub fn build<T: Voxel>(
    volume: &Volume<T>,
    params: TreeletParams,
    path: &Path,
    options: BuildOptions,
) -> Result<BuildReport, StructureError> {
    let start = Instant::now();
    let dims = volume.dims().map(|d| d as u64);
    let g = Geometry::new(dims, T::TYPE, params.height, params.layout)?;
    let planned = plan_memory(&g);
    if planned > options.budget_bytes {
        return Err(StructureError::Invalid(format!(
            "building treelets of height {} for a {}×{}×{} volume needs about {} MiB (levels of \
             detail and node ranges), more than the {} MiB budget: raise --memory or the height",
            params.height,
            dims[0],
            dims[1],
            dims[2],
            planned >> 20,
            options.budget_bytes >> 20
        )));
    }
    let (vmin, vmax) = volume.value_range();
    let quant = Quant::new(T::TYPE, vmin.to_f32(), vmax.to_f32());
    let mut report = BuildReport {
        raw_bytes: volume.byte_len(),
        planned_memory: planned,
        treelets: g.levels.iter().map(|l| l.count).collect(),
        ..Default::default()
    };

    let t0 = Instant::now();
    let lods = lod_levels(
        volume,
        &g,
        (vmin.to_f32(), vmax.to_f32()),
        &options.progress,
    );
    report.lod_seconds = t0.elapsed().as_secs_f64();

    let t0 = Instant::now();
    let merged = merged_ranges(volume, &g, &lods, &options.progress);
    report.ranges_seconds = t0.elapsed().as_secs_f64();

    let t0 = Instant::now();
    let ctx = Ctx {
        leaf_offsets: leaf_offsets(&g),
        g: &g,
        volume,
        lods: &lods,
        merged: &merged,
        quant,
    };
    write_atomically(path, |w| {
        write_file(&ctx, volume.spacing(), volume.meta(), w, &options.progress)
    })
    .map_err(StructureError::from)?;
    report.write_seconds = t0.elapsed().as_secs_f64();
    report.disk_bytes = g.file_len;
    report.total_seconds = start.elapsed().as_secs_f64();
    Ok(report)
}

/// One coarse level of detail: samples at the boundaries of the kd-tree nodes of its cells.
pub struct Lod<T> {
    /// Samples per axis (`2^depth + 1`).
    pub samples: [usize; 3],
    /// Voxel position of each sample, per axis.
    pub positions: [Vec<u64>; 3],
    /// The values, x fastest.
    pub values: Vec<T>,
}

impl<T: Voxel> Lod<T> {
    #[inline]
    pub fn get(&self, p: [u64; 3]) -> T {
        let [sx, sy, _] = self.samples;
        self.values[p[0] as usize + sx * (p[1] as usize + sy * p[2] as usize)]
    }
}

/// Filter taps of one output sample along one axis.
struct Taps {
    first: usize,
    weights: Vec<f32>,
}

/// A Gaussian of σ = spacing / 2, cut at ±spacing, normalised over the samples inside the
/// volume; the identity where the level keeps every sample of the axis.
fn taps(n: usize, positions: &[u64], spacing: f64) -> Vec<Taps> {
    positions
        .iter()
        .map(|&x| {
            let x = x as i64;
            if spacing <= 1.0 {
                return Taps {
                    first: x as usize,
                    weights: vec![1.0],
                };
            }
            let r = spacing.ceil() as i64;
            let sigma = spacing / 2.0;
            let lo = (x - r).max(0);
            let hi = (x + r).min(n as i64 - 1);
            let mut w: Vec<f64> = (lo..=hi)
                .map(|k| (-((k - x) as f64).powi(2) / (2.0 * sigma * sigma)).exp())
                .collect();
            let sum: f64 = w.iter().sum();
            w.iter_mut().for_each(|v| *v /= sum);
            Taps {
                first: lo as usize,
                weights: w.into_iter().map(|v| v as f32).collect(),
            }
        })
        .collect()
}

/// The coarse levels of detail (every treelet level but the finest), in one pass over the
/// volume's z slices.
pub fn lod_levels<T: Voxel>(
    volume: &Volume<T>,
    g: &Geometry,
    (vmin, vmax): (f32, f32),
    progress: &Progress,
) -> Vec<Lod<T>> {
    let dims = volume.dims();
    let [nx, ny, nz] = dims;
    let s = &g.schedule;
    let coarse = &g.levels[..g.levels.len() - 1];
    struct Work {
        samples: [usize; 3],
        positions: [Vec<u64>; 3],
        taps: [Vec<Taps>; 3],
        acc: Vec<f32>,
    }
    let mut work: Vec<Work> = coarse
        .iter()
        .map(|l| {
            let d = s.depths_at(l.bottom() as usize);
            let positions: [Vec<u64>; 3] = std::array::from_fn(|a| {
                (0..=(1u64 << d[a]))
                    .map(|p| s.boundary(a, p, d[a]))
                    .collect()
            });
            let samples = std::array::from_fn(|a| positions[a].len());
            let taps = std::array::from_fn(|a| {
                let spacing = s.cells()[a] as f64 / (1u64 << d[a]) as f64;
                taps(dims[a], &positions[a], spacing)
            });
            Work {
                acc: vec![0.0; samples.iter().product()],
                samples,
                positions,
                taps,
            }
        })
        .collect();
    if work.is_empty() {
        return Vec::new();
    }
    let data = volume.data();
    let bar = progress.step("treelet: levels of detail", nz as u64);
    let mut xbuf = Vec::new();
    let mut plane = Vec::new();
    for z in 0..nz {
        let slice = &data[z * nx * ny..(z + 1) * nx * ny];
        for w in &mut work {
            let [bx, by, _] = w.samples;
            // Outputs along z whose taps include this slice (taps are sorted by position).
            let zs: Vec<(usize, f32)> = w.taps[2]
                .iter()
                .enumerate()
                .filter(|(_, t)| t.first <= z && z < t.first + t.weights.len())
                .map(|(q, t)| (q, t.weights[z - t.first]))
                .collect();
            if zs.is_empty() {
                continue;
            }
            // x, then y.
            xbuf.resize(ny * bx, 0.0f32);
            let tx = &w.taps[0];
            xbuf.par_chunks_mut(bx).enumerate().for_each(|(j, out)| {
                let row = &slice[j * nx..(j + 1) * nx];
                for (o, t) in out.iter_mut().zip(tx) {
                    let mut v = 0.0f32;
                    for (k, &wt) in t.weights.iter().enumerate() {
                        v += wt * row[t.first + k].to_f32();
                    }
                    *o = v;
                }
            });
            plane.resize(by * bx, 0.0f32);
            let ty = &w.taps[1];
            plane.par_chunks_mut(bx).enumerate().for_each(|(q, out)| {
                out.iter_mut().for_each(|o| *o = 0.0);
                let t = &ty[q];
                for (k, &wt) in t.weights.iter().enumerate() {
                    let src = &xbuf[(t.first + k) * bx..(t.first + k + 1) * bx];
                    for (o, &v) in out.iter_mut().zip(src) {
                        *o += wt * v;
                    }
                }
            });
            for &(q, wt) in &zs {
                let dst = &mut w.acc[q * bx * by..(q + 1) * bx * by];
                for (o, &v) in dst.iter_mut().zip(plane.iter()) {
                    *o += wt * v;
                }
            }
        }
        bar.inc(1);
    }
    drop(bar);
    work.into_iter()
        .map(|w| Lod {
            samples: w.samples,
            positions: w.positions,
            values: w
                .acc
                .iter()
                .map(|&v| T::from_f32_saturating(v.clamp(vmin, vmax)))
                .collect(),
        })
        .collect()
}

/// The merged kd-tree above the finest treelets: for every node of levels `0..root` of the
/// finest treelet level, the union of its range in the original data and in every level of
/// detail whose cells are at or below the node (paper §3.1: "just the min/max intervals of the
/// nodes have to be adjusted by joining the corresponding min/max intervals"). Heap order.
pub fn merged_ranges<T: Voxel>(
    volume: &Volume<T>,
    g: &Geometry,
    lods: &[Lod<T>],
    progress: &Progress,
) -> Vec<[T; 2]> {
    let s = &g.schedule;
    let root = g.levels.last().expect("at least one level").root as usize;
    let bar = progress.step("treelet: node ranges", lods.len() as u64 + 1);
    let mut merged = build_ranges_to(volume, s, root);
    bar.inc(1);
    for (lod, l) in lods.iter().zip(&g.levels) {
        let bottom = l.bottom() as usize;
        let ranges = lod_ranges(s, lod, bottom);
        let join = |a: [T; 2], b: [T; 2]| [a[0].min_v(b[0]), a[1].max_v(b[1])];
        merged[..ranges.len()]
            .par_iter_mut()
            .zip(ranges.par_iter())
            .for_each(|(m, &r)| *m = join(*m, r));
        bar.inc(1);
    }
    drop(bar);
    merged
}

/// Ranges of the nodes of levels `0..=bottom` over one level of detail whose cells are the
/// nodes of level `bottom`: each cell's eight corner samples, joined upwards. A cell of zero
/// width (an empty kd-tree part) is empty.
fn lod_ranges<T: Voxel>(s: &Schedule, lod: &Lod<T>, bottom: usize) -> Vec<[T; 2]> {
    let mut r = vec![[T::MAX, T::MIN]; (1usize << (bottom + 1)) - 1];
    let first = (1usize << bottom) - 1;
    r[first..].par_iter_mut().enumerate().for_each(|(i, slot)| {
        let p = s.parts(bottom, i as u64);
        if (0..3).any(|a| lod.positions[a][p[a] as usize] == lod.positions[a][p[a] as usize + 1]) {
            return;
        }
        let (mut mn, mut mx) = (T::MAX, T::MIN);
        for c in 0..8u64 {
            let q = [p[0] + (c & 1), p[1] + ((c >> 1) & 1), p[2] + ((c >> 2) & 1)];
            let v = lod.get(q);
            mn = mn.min_v(v);
            mx = mx.max_v(v);
        }
        *slot = [mn, mx];
    });
    for l in (0..bottom).rev() {
        let (upper, lower) = r.split_at_mut((1usize << (l + 1)) - 1);
        let lower = &lower[..1usize << (l + 1)];
        upper[(1usize << l) - 1..]
            .par_iter_mut()
            .enumerate()
            .for_each(|(i, slot)| {
                let (a, b) = (lower[2 * i], lower[2 * i + 1]);
                *slot = [a[0].min_v(b[0]), a[1].max_v(b[1])];
            });
    }
    r
}
