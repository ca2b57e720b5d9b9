//! The finest and coarse treelets written (paper §3.1, Figure 2): records filled a chunk at a
//! time in parallel (node ranges, the voxel block with its outer layer), written and
//! checksummed page by page on a second thread, then the header and the page CRC table.

use std::io::{Seek, SeekFrom, Write};

use rayon::prelude::*;

use super::super::layout::{BlockPlace, Geometry, Level, Quant, PAGE, RECORD_HEAD};
use super::{Lod, CHUNK_BYTES};
use crate::kdtree::heap_index;
use crate::progress::Progress;
use crate::volume::{Volume, Voxel};

pub(super) struct Ctx<'a, T: Voxel> {
    pub(super) g: &'a Geometry,
    /// For each leaf of a finest treelet (by index within the treelet), its part relative to
    /// the root's part refined to the leaf depth.
    pub(super) leaf_offsets: Vec<[u32; 3]>,
    pub(super) volume: &'a Volume<T>,
    pub(super) lods: &'a [Lod<T>],
    pub(super) merged: &'a [[T; 2]],
    pub(super) quant: Quant,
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

pub(super) fn write_file<T: Voxel>(
    ctx: &Ctx<'_, T>,
    spacing: [f32; 3],
    meta: &crate::volume::VolumeMeta,
    w: &mut std::io::BufWriter<std::fs::File>,
    progress: &Progress,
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
    let bar = progress.step("treelet: treelets", total);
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
    drop(bar);
    debug_assert_eq!(out.in_page, 0);
    let crcs = std::mem::take(&mut out.crcs);
    drop(out);
    let mut table = Vec::with_capacity(g.data_offset as usize - PAGE);
    for c in &crcs {
        table.extend_from_slice(&c.to_le_bytes());
    }
    table.resize(g.data_offset as usize - PAGE, 0);
    let header = g.header_page(spacing, meta, &ctx.quant, crc32fast::hash(&table));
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
pub(super) fn leaf_offsets(g: &Geometry) -> Vec<[u32; 3]> {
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
