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

use std::io::{Seek, SeekFrom, Write};
use std::path::Path;
use std::time::Instant;

use rayon::prelude::*;

use super::layout::{BlockPlace, Geometry, Layout, Level, Quant, PAGE, RECORD_HEAD};
use crate::accel::StructureError;
use crate::kdtree::{build_ranges_to, heap_index, Schedule};
use crate::volume::{write_atomically, Volume, Voxel};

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
#[derive(Clone, Copy, Debug)]
pub struct BuildOptions {
    /// Most bytes the build may hold in memory (the volume's mapping not counted).
    pub budget_bytes: u64,
    /// Show a progress bar per stage on stderr.
    pub progress: bool,
}

impl Default for BuildOptions {
    fn default() -> Self {
        BuildOptions {
            budget_bytes: 2 << 30,
            progress: false,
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
    let lods = lod_levels(volume, &g, (vmin.to_f32(), vmax.to_f32()), options.progress);
    report.lod_seconds = t0.elapsed().as_secs_f64();

    let t0 = Instant::now();
    let merged = merged_ranges(volume, &g, &lods, options.progress);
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
        write_file(&ctx, volume.spacing(), w, options.progress)
    })
    .map_err(StructureError::from)?;
    report.write_seconds = t0.elapsed().as_secs_f64();
    report.disk_bytes = g.file_len;
    report.total_seconds = start.elapsed().as_secs_f64();
    Ok(report)
}

fn progress_bar(total: u64, show: bool, what: &str) -> indicatif::ProgressBar {
    if !show {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::with_draw_target(
        Some(total),
        indicatif::ProgressDrawTarget::stderr(),
    );
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg:>22} [{bar:40}] {pos}/{len} ({eta})")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    bar.set_message(what.to_string());
    bar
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
    progress: bool,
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
    let bar = progress_bar(nz as u64, progress, "levels of detail");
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
    bar.finish_and_clear();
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
    progress: bool,
) -> Vec<[T; 2]> {
    let s = &g.schedule;
    let root = g.levels.last().expect("at least one level").root as usize;
    let bar = progress_bar(lods.len() as u64 + 1, progress, "node ranges");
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
    bar.finish_and_clear();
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

struct Ctx<'a, T: Voxel> {
    g: &'a Geometry,
    /// For each leaf of a finest treelet (by index within the treelet), its part relative to
    /// the root's part refined to the leaf depth.
    leaf_offsets: Vec<[u32; 3]>,
    volume: &'a Volume<T>,
    lods: &'a [Lod<T>],
    merged: &'a [[T; 2]],
    quant: Quant,
}

/// A writer that keeps the CRC-32 of every whole page written through it.
struct PageCrc<'w, W: Write> {
    inner: &'w mut W,
    hasher: crc32fast::Hasher,
    in_page: usize,
    crcs: Vec<u32>,
}

impl<W: Write> PageCrc<'_, W> {
    fn put(&mut self, mut bytes: &[u8]) -> std::io::Result<()> {
        self.inner.write_all(bytes)?;
        while !bytes.is_empty() {
            let n = (PAGE - self.in_page).min(bytes.len());
            self.hasher.update(&bytes[..n]);
            self.in_page += n;
            bytes = &bytes[n..];
            if self.in_page == PAGE {
                let h = std::mem::take(&mut self.hasher);
                self.crcs.push(h.finalize());
                self.in_page = 0;
            }
        }
        Ok(())
    }
}

fn write_file<T: Voxel>(
    ctx: &Ctx<'_, T>,
    spacing: [f32; 3],
    w: &mut std::io::BufWriter<std::fs::File>,
    progress: bool,
) -> std::io::Result<()> {
    let g = ctx.g;
    // Header and CRC table last; reserve their pages.
    w.write_all(&vec![0u8; g.data_offset as usize])?;
    let out = PageCrc {
        inner: &mut *w,
        hasher: crc32fast::Hasher::new(),
        in_page: 0,
        crcs: Vec::with_capacity(g.data_pages() as usize),
    };
    let total: u64 = g.levels.iter().map(|l| l.count).sum();
    let bar = progress_bar(total, progress, "treelets");
    // Chunks of records are computed here (in parallel) while a second thread checksums and
    // writes the previous one.
    let mut out = std::thread::scope(|sc| -> std::io::Result<PageCrc<'_, _>> {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Vec<u8>>(1);
        let writer = sc.spawn(move || -> std::io::Result<PageCrc<'_, _>> {
            let mut out = out;
            for buf in rx {
                out.put(&buf)?;
            }
            Ok(out)
        });
        let send = |buf: Vec<u8>| tx.send(buf).is_ok();
        'levels: for (t, l) in g.levels.iter().enumerate() {
            // Records of a chunk go to their places in a buffer that covers whole pages of
            // the level (or, packed, whole records).
            let (per_unit, unit_bytes) = if l.per_page > 0 {
                (l.per_page, PAGE as u64)
            } else {
                (1, l.record)
            };
            let units_per_chunk = (CHUNK_BYTES / unit_bytes).max(1);
            let units = l.count.div_ceil(per_unit);
            let rec = RECORD_HEAD as u64
                + (l.stored_nodes as u64 + l.block_samples()) * g.voxel.size() as u64;
            let mut written = 0u64;
            let mut u0 = 0;
            while u0 < units {
                let u1 = (u0 + units_per_chunk).min(units);
                let mut buf = vec![0u8; ((u1 - u0) * unit_bytes) as usize];
                let first_id = u0 * per_unit;
                let last_id = (u1 * per_unit).min(l.count);
                buf.par_chunks_mut(unit_bytes as usize)
                    .enumerate()
                    .for_each_init(Scratch::default, |scratch, (k, unit)| {
                        let base = first_id + k as u64 * per_unit;
                        for id in base..(base + per_unit).min(last_id) {
                            let o = ((id - base) * l.record) as usize;
                            fill_record(ctx, t, id, &mut unit[o..o + rec as usize], scratch);
                        }
                    });
                written += buf.len() as u64;
                if !send(buf) {
                    break 'levels;
                }
                bar.inc(last_id - first_id);
                u0 = u1;
            }
            // Pad the level to whole pages.
            if !send(vec![0u8; (l.bytes - written) as usize]) {
                break;
            }
        }
        drop(tx);
        writer.join().expect("the writer thread does not panic")
    })?;
    bar.finish_and_clear();
    debug_assert_eq!(out.in_page, 0);
    let crcs = std::mem::take(&mut out.crcs);
    drop(out);
    let mut table = Vec::with_capacity(g.data_offset as usize - PAGE);
    for c in &crcs {
        table.extend_from_slice(&c.to_le_bytes());
    }
    table.resize(g.data_offset as usize - PAGE, 0);
    let header = g.header_page(spacing, &ctx.quant, crc32fast::hash(&table));
    w.seek(SeekFrom::Start(0))?;
    w.write_all(&header)?;
    w.write_all(&table)?;
    w.seek(SeekFrom::Start(g.file_len))?;
    Ok(())
}

/// Fill the record of treelet `id` of level `t` (see the layout docs).
fn fill_record<T: Voxel>(
    ctx: &Ctx<'_, T>,
    t: usize,
    id: u64,
    rec: &mut [u8],
    scratch: &mut Scratch,
) {
    let g = ctx.g;
    let l = &g.levels[t];
    let vs = g.voxel.size();
    let finest = t == g.levels.len() - 1;
    let place = g.block_of(t, id);
    rec[..8].copy_from_slice(&id.to_le_bytes());
    for a in 0..3 {
        rec[8 + 8 * a..16 + 8 * a].copy_from_slice(&(place.samples[a] as u64).to_le_bytes());
    }
    let (nodes, block) = rec[RECORD_HEAD..].split_at_mut(l.stored_nodes as usize * vs);
    let [bx, by, _] = l.block.map(|b| b as usize);
    let [sx, sy, sz] = place.samples.map(|s| s as usize);
    // The voxel block.
    if finest {
        let v = ctx.volume;
        let [nx, ny, _] = v.dims();
        let data = v.data();
        let f = place.first.map(|x| x as usize);
        for z in 0..sz {
            for y in 0..sy {
                let src = (f[2] + z) * nx * ny + (f[1] + y) * nx + f[0];
                let dst = (z * by + y) * bx * vs;
                let row = &data[src..src + sx];
                if cfg!(target_endian = "little") {
                    block[dst..dst + sx * vs].copy_from_slice(bytemuck::cast_slice(row));
                } else {
                    for (x, &val) in row.iter().enumerate() {
                        val.write_le(&mut block[dst + x * vs..dst + (x + 1) * vs]);
                    }
                }
            }
        }
    } else {
        let lod = &ctx.lods[t];
        for z in 0..sz {
            for y in 0..sy {
                for x in 0..sx {
                    let p = [
                        place.first[0] + x as u64,
                        place.first[1] + y as u64,
                        place.first[2] + z as u64,
                    ];
                    let dst = ((z * by + y) * bx + x) * vs;
                    lod.get(p).write_le(&mut block[dst..dst + vs]);
                }
            }
        }
    }
    // The node ranges.
    let q = &ctx.quant;
    if !finest {
        for lambda in 0..l.height {
            for j in 0..(1u64 << lambda) {
                let level = l.root + lambda;
                let r = ctx.merged[heap_index(level, (id << lambda) + j)];
                let pos = heap_index(lambda, j) * vs;
                q.write(r[0].to_f32(), r[1].to_f32(), &mut nodes[pos..pos + vs]);
            }
        }
        return;
    }
    let stored_levels = l.height - 1;
    if stored_levels == 0 {
        return;
    }
    // Finest: the range of every cell of the region from the block (min and max over 2×2×2
    // samples, one axis at a time), then the nodes' boxes level by level down the schedule,
    // and their ranges from the bottom up.
    let cells = cell_ranges::<T>(block, vs, [bx, by], &place, scratch);
    let ranges = node_ranges(ctx, l, id, &place, &cells, scratch);
    for (pos, r) in ranges.iter().enumerate() {
        q.write(r[0], r[1], &mut nodes[pos * vs..(pos + 1) * vs]);
    }
    scratch.ranges = ranges;
    scratch.cells = cells;
}

/// Buffers reused from one finest treelet to the next.
#[derive(Default)]
pub(crate) struct Scratch {
    v: Vec<f32>,
    a: Vec<f32>,
    b: Vec<f32>,
    cells: Vec<[f32; 2]>,
    ranges: Vec<[f32; 2]>,
}

/// One pass of the separable 2-sample min or max along `axis` (`MAX`: max): `out[i] =
/// f(src[i], src[i + stride])` over `dims` samples with one fewer along `axis`. Returns the
/// new dims.
#[inline(always)]
fn pair_pass<const MAX: bool>(
    src: &[f32],
    dims: [usize; 3],
    axis: usize,
    out: &mut Vec<f32>,
) -> [usize; 3] {
    let mut od = dims;
    od[axis] -= 1;
    let stride = [1, dims[0], dims[0] * dims[1]][axis];
    out.resize(od.iter().product(), 0.0);
    let mut o = 0;
    for z in 0..od[2] {
        for y in 0..od[1] {
            let i = (z * dims[1] + y) * dims[0];
            let (a, b) = (&src[i..i + od[0]], &src[i + stride..i + stride + od[0]]);
            for ((dst, &x), &y) in out[o..o + od[0]].iter_mut().zip(a).zip(b) {
                *dst = if MAX { fmax(x, y) } else { fmin(x, y) };
            }
            o += od[0];
        }
    }
    od
}

/// The `[min, max]` of every cell of a finest treelet's region, x fastest (taken out of
/// `sc.cells`; hand it back there).
fn cell_ranges<T: Voxel>(
    block: &[u8],
    vs: usize,
    [bx, by]: [usize; 2],
    place: &BlockPlace,
    sc: &mut Scratch,
) -> Vec<[f32; 2]> {
    let n: [usize; 3] = std::array::from_fn(|a| (place.region_hi[a] - place.region_lo[a]) as usize);
    let off: [usize; 3] = std::array::from_fn(|a| (place.region_lo[a] - place.first[a]) as usize);
    let [sx, sy, sz] = n.map(|c| c + 1);
    sc.v.resize(sx * sy * sz, 0.0);
    let mut i = 0;
    for z in 0..sz {
        for y in 0..sy {
            let row = (((z + off[2]) * by + y + off[1]) * bx + off[0]) * vs;
            for (x, v) in sc.v[i..i + sx].iter_mut().enumerate() {
                let o = row + x * vs;
                *v = T::from_bytes(&block[o..o + vs], true).to_f32();
            }
            i += sx;
        }
    }
    let mut cells = std::mem::take(&mut sc.cells);
    cells.clear();
    cells.resize(n.iter().product(), [0.0; 2]);
    let d = pair_pass::<false>(&sc.v, [sx, sy, sz], 0, &mut sc.a);
    let d = pair_pass::<false>(&sc.a, d, 1, &mut sc.b);
    pair_pass::<false>(&sc.b, d, 2, &mut sc.a);
    for (c, &m) in cells.iter_mut().zip(&sc.a) {
        c[0] = m;
    }
    let d = pair_pass::<true>(&sc.v, [sx, sy, sz], 0, &mut sc.a);
    let d = pair_pass::<true>(&sc.a, d, 1, &mut sc.b);
    pair_pass::<true>(&sc.b, d, 2, &mut sc.a);
    for (c, &m) in cells.iter_mut().zip(&sc.a) {
        c[1] = m;
    }
    cells
}

/// The ranges of a finest treelet's stored nodes (heap order), from its cells' ranges: each
/// leaf's part is the root's part refined by the leaf's index bits ([`Ctx::leaf_offsets`], the
/// same for every treelet of the level), its range that of its cells; the stored nodes join
/// their children from the bottom up. Taken out of `sc.ranges`.
fn node_ranges<T: Voxel>(
    ctx: &Ctx<'_, T>,
    l: &Level,
    id: u64,
    place: &BlockPlace,
    cells: &[[f32; 2]],
    sc: &mut Scratch,
) -> Vec<[f32; 2]> {
    let s = &ctx.g.schedule;
    let stored = (l.height - 1) as usize;
    let count = (1usize << stored) - 1;
    let empty = [f32::INFINITY, f32::NEG_INFINITY];
    let mut ranges = std::mem::take(&mut sc.ranges);
    ranges.clear();
    ranges.resize(count, empty);
    if count == 0 {
        return ranges;
    }
    let d = s.depth().map(|d| d as u32);
    let dr = s.depths_at(l.root as usize);
    let root = s.parts(l.root as usize, id);
    let rlo = place.region_lo;
    let n: [usize; 3] = std::array::from_fn(|a| (place.region_hi[a] - rlo[a]) as usize);
    let leaf_range = |j: usize| -> [f32; 2] {
        let off = ctx.leaf_offsets[j];
        let mut lo = [0u64; 3];
        let mut hi = [0u64; 3];
        for a in 0..3 {
            let p = (root[a] << (d[a] - dr[a])) + off[a] as u64;
            lo[a] = s.boundary(a, p, d[a]);
            hi[a] = s.boundary(a, p + 1, d[a]);
        }
        let mut r = empty;
        for z in lo[2]..hi[2] {
            for y in lo[1]..hi[1] {
                let row = (((z - rlo[2]) as usize * n[1]) + (y - rlo[1]) as usize) * n[0];
                for x in lo[0]..hi[0] {
                    let c = cells[row + (x - rlo[0]) as usize];
                    r = [fmin(r[0], c[0]), fmax(r[1], c[1])];
                }
            }
        }
        r
    };
    let deepest = (1usize << (stored - 1)) - 1;
    for (k, slot) in ranges[deepest..].iter_mut().enumerate() {
        let (x, y) = (leaf_range(2 * k), leaf_range(2 * k + 1));
        *slot = [fmin(x[0], y[0]), fmax(x[1], y[1])];
    }
    for pos in (0..deepest).rev() {
        let (x, y) = (ranges[2 * pos + 1], ranges[2 * pos + 2]);
        ranges[pos] = [fmin(x[0], y[0]), fmax(x[1], y[1])];
    }
    ranges
}

/// [`Ctx::leaf_offsets`] for the finest level of `g`.
fn leaf_offsets(g: &Geometry) -> Vec<[u32; 3]> {
    let l = g.levels.last().expect("at least one level");
    let leaves = l.height - 1;
    (0..1u64 << leaves)
        .map(|j| {
            let mut off = [0u32; 3];
            for lambda in 0..leaves {
                let a = g.schedule.axis((l.root + lambda) as usize);
                off[a] = 2 * off[a] + ((j >> (leaves - 1 - lambda)) & 1) as u32;
            }
            off
        })
        .collect()
}

/// `min` for values that are never NaN (volumes are validated), which compiles to one
/// instruction and vectorises; `f32::min`'s NaN handling did neither (20 % of the build's
/// profile).
#[inline(always)]
fn fmin(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}

/// `max` for values that are never NaN (see [`fmin`]).
#[inline(always)]
fn fmax(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}
