//! Writing a `grid` file: the macrocell levels, the bricks, their checksums.

use super::*;

pub(super) fn build_levels<T: Voxel>(volume: &Volume<T>, shape: &Shape) -> Vec<Vec<[T; 2]>> {
    use rayon::prelude::*;
    let macro_levels = shape.depth as usize - 1;
    let mut levels: Vec<Vec<[T; 2]>> = (0..macro_levels)
        .map(|k| vec![[T::MAX, T::MIN]; shape.level_len(k)])
        .collect();
    // The finest macrocell level from the samples.
    let f = macro_levels - 1;
    let (b, e) = (shape.blocks[f], shape.extent[f]);
    levels[f]
        .par_chunks_mut(b[0] as usize)
        .enumerate()
        .for_each(|(row, out)| {
            let (y, z) = (row as u64 % b[1], row as u64 / b[1]);
            for (x, slot) in out.iter_mut().enumerate() {
                let lo = [x as u64 * e[0], y * e[1], z * e[2]];
                let hi: [u64; 3] = std::array::from_fn(|a| (lo[a] + e[a]).min(shape.cells[a]));
                *slot = volume.box_range(lo, hi);
            }
        });
    // Coarser levels from their children.
    for k in (0..f).rev() {
        let (pb, cb, r) = (shape.blocks[k], shape.blocks[k + 1], shape.r);
        let (upper, lower) = levels.split_at_mut(k + 1);
        let (parent, child) = (&mut upper[k], &lower[0]);
        for (p, slot) in parent.iter_mut().enumerate() {
            let p = p as u64;
            let (px, py, pz) = (p % pb[0], (p / pb[0]) % pb[1], p / (pb[0] * pb[1]));
            let (mut mn, mut mx) = (T::MAX, T::MIN);
            for cz in pz * r[2]..((pz + 1) * r[2]).min(cb[2]) {
                for cy in py * r[1]..((py + 1) * r[1]).min(cb[1]) {
                    for cx in px * r[0]..((px + 1) * r[0]).min(cb[0]) {
                        let [a, b] = child[(cx + cb[0] * (cy + cb[1] * cz)) as usize];
                        mn = mn.min_v(a);
                        mx = mx.max_v(b);
                    }
                }
            }
            *slot = [mn, mx];
        }
    }
    levels
}

/// What [`build`] wrote.
#[derive(Clone, Debug)]
pub struct BuildReport {
    pub header: Header,
    pub macro_bytes: u64,
    pub seconds: f64,
}

/// Write the `grid` file of `volume` to `path` (temporary name, then renamed), reporting each
/// stage's progress to `progress` ([`Progress::none`](crate::progress::Progress::none) for none).
pub fn build<T: Voxel>(
    volume: &Volume<T>,
    params: GridParams,
    path: &Path,
    progress: &crate::progress::Progress,
) -> Result<BuildReport, StructureError> {
    let start = std::time::Instant::now();
    let dims = volume.dims();
    let l = file_layout(dims.map(|d| d as u64), T::TYPE, params)?;
    let levels = progress.whole("grid: macrocells", || build_levels(volume, &l.shape));
    let size = T::TYPE.size() as u64;
    let macro_offset = HEADER_BYTES as u64;
    let mut macro_buf = Vec::with_capacity(l.macro_bytes as usize);
    let mut elem = vec![0u8; size as usize];
    for level in &levels {
        for [mn, mx] in level {
            for v in [mn, mx] {
                v.write_le(&mut elem);
                macro_buf.extend_from_slice(&elem);
            }
        }
    }
    let mut header = Header {
        volume: crate::format::VolumeFields::of(volume),
        depth: params.depth,
        l1: params.l1,
        l2: params.l2,
        macro_offset,
        macro_bytes: l.macro_bytes,
        bricks_offset: l.bricks_offset,
        bricks: l.nbricks,
        file_len: l.file_len,
        macro_crc: crc32fast::hash(&macro_buf),
        crc_offset: l.crc_offset,
        crc_table_crc: 0,
    };
    // The header holds the brick table's checksum: it is written last, over a placeholder.
    write_atomically(path, |w| {
        use std::io::{Seek, SeekFrom};
        w.write_all(&[0u8; HEADER_BYTES])?;
        w.write_all(&macro_buf)?;
        w.write_all(&vec![
            0u8;
            (l.bricks_offset - macro_offset - l.macro_bytes)
                as usize
        ])?;
        // Bricks one at a time, in brick order, each filled through the index tables.
        let mut brick = vec![0u8; l.brick_bytes as usize];
        let mut crcs = Vec::with_capacity(4 * l.nbricks as usize);
        let b = l.tables.bricks;
        let step = progress.step("grid: bricks", b[2]);
        for bz in 0..b[2] as usize {
            step.inc(1);
            for by in 0..b[1] as usize {
                for bx in 0..b[0] as usize {
                    brick.fill(0);
                    let e = l.tables.edge;
                    let base = l.tables.index(bx * e, by * e, bz * e);
                    for k in bz * e..((bz + 1) * e).min(dims[2]) {
                        for j in by * e..((by + 1) * e).min(dims[1]) {
                            for i in bx * e..((bx + 1) * e).min(dims[0]) {
                                let at = (l.tables.index(i, j, k) - base) as usize * size as usize;
                                volume
                                    .get(i, j, k)
                                    .write_le(&mut brick[at..at + size as usize]);
                            }
                        }
                    }
                    w.write_all(&brick)?;
                    crcs.extend_from_slice(&crc32fast::hash(&brick).to_le_bytes());
                }
            }
        }
        header.crc_table_crc = crc32fast::hash(&crcs);
        w.write_all(&crcs)?;
        w.seek(SeekFrom::Start(0))?;
        w.write_all(&header_bytes(&header))?;
        w.seek(SeekFrom::End(0))?;
        Ok(())
    })?;
    Ok(BuildReport {
        header,
        macro_bytes: l.macro_bytes,
        seconds: start.elapsed().as_secs_f64(),
    })
}
