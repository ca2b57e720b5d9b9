//! `grid`: the hierarchical min/max macrocell grid with three-level bricking and a DataServer
//! (Parker et al., "Interactive Ray Tracing for Isosurface Rendering", Vis 1998, and "Interactive
//! Ray Tracing for Volume Visualization", TVCG 1999; DeMarle et al., "Distributed Interactive
//! Ray Tracing for Large Volume Visualization", PVG 2003).
//!
//! # What the papers say
//!
//! * A shallow hierarchy of min/max macrocells (8.5 MB for one LLNL time step), traversed by a
//!   recursive 3D-DDA that enters a macrocell only when the iso-value lies in its interval and
//!   stops at the first hit nearer than the next cell boundary.
//! * Voxels in three-level bricks: cache-line bricks inside page bricks inside the grid of page
//!   bricks, addressed through precomputed per-axis index tables (`X[i] + Y[j] + Z[k]`) so that
//!   no multiplication is needed per access (Parker: 128-byte lines, 16 KiB pages).
//! * DeMarle's DataServer: every brick access goes through it; a brick that is not present is
//!   fetched (from the network there) while the ray waits; the server is shared by all threads.
//!
//! # What this implementation chose
//!
//! * **Hierarchy**: `depth` levels (default 3) including the voxel cells; along an axis with `n`
//!   cells every level refines by `r = ⌈n^(1/depth)⌉`, so level `k` macrocells span `r^(depth-1-k)`
//!   cells. For 2048³ that is 13³ cells per finest macrocell, ≈ 0.001 bytes per u8 voxel, as the
//!   paper's 8.5 MB. The hierarchy stays in core.
//! * **Traversal**: the shared exact [`crate::dda::Dda`] at every level, restricted to the
//!   parent macrocell; cells go to the one solver; the walk of a level stops once the next block
//!   starts strictly after the best crossing (tie rule).
//! * **Bricks**: by default level-1 bricks of 4³ samples (64 bytes for u8: one cache line of
//!   this machine) and level-2 bricks of 4³ level-1 bricks = 16³ samples (4 KiB for u8: one OS
//!   page); both edges are parameters (`isoaccel build grid --grid-bricks L1xL2`, powers of two),
//!   measured against each other in the closing notes. Partial bricks at the volume's edges are
//!   padded with zeros that no cell ever reads. Samples are addressed by `X[i] + Y[j] + Z[k]`
//!   (sample index in the brick region); the brick is that index shifted right (a power of two).
//! * **DataServer**: [`crate::ooc::BlockingCache`] with one "page" per level-2 brick: a bit test
//!   per corner access when present; otherwise exactly one thread reads the brick while others
//!   asking for it wait and threads asking for other bricks go on. A memory budget evicts least
//!   recently used bricks. Rays never come back missing: they wait (an I/O error after opening
//!   makes the ray missing and is kept in [`Grid::error`]).
//! * **Checksums** (file version 2): the header holds a CRC-32 of the macrocell hierarchy
//!   (checked at open) and of a table of one CRC-32 per brick at the end of the file, which
//!   the DataServer checks as it reads a brick; a corrupted brick is never used (the ray is
//!   missing, [`Grid::error`] and the next [`Accelerator::prepare`] report it).
//! * Normals gather their 4³ samples through the DataServer ([`crate::cell::NormalBlock`]).

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::accel::{
    Accelerator, BestHit, MemoryReport, OutOfCore, Outcome, PrepareReport, Query, RayCounters,
    Residency, Stats, StructureError, Visibility,
};
use crate::cell::{normal_at, test_cell, CellCorners, NormalBlock};
use crate::dda::{with_duals, Dda};
use crate::ooc::{BlockingCache, CacheConfig, IoStats, IoTrace, LoadError, PageCrcs, PagedFile};
use crate::ray::Ray;
use crate::volume::{write_atomically, Volume, Voxel, VoxelType};

/// First bytes of a `grid` file.
pub const MAGIC: &[u8; 8] = b"ISOGRID\0";
/// Format version.
pub const VERSION: u32 = 2;
/// Bytes of the header region.
const HEADER_BYTES: usize = 4096;
/// Default samples per axis of a level-1 brick.
pub const L1: usize = 4;
/// Default level-1 bricks per axis of a level-2 brick.
pub const L2: usize = 4;
/// Samples in a default level-2 brick.
pub const BRICK_SAMPLES: usize = (L1 * L2) * (L1 * L2) * (L1 * L2);

/// Parameters of a `grid` build.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GridParams {
    /// Levels of the hierarchy including the voxel cells (2 to 8).
    pub depth: u32,
    /// Samples per axis of a level-1 brick (a power of two, 1 to 16).
    pub l1: u32,
    /// Level-1 bricks per axis of a level-2 brick (a power of two, 1 to 16).
    pub l2: u32,
}

impl Default for GridParams {
    fn default() -> Self {
        GridParams {
            depth: 3,
            l1: L1 as u32,
            l2: L2 as u32,
        }
    }
}

fn check_bricking(l1: u32, l2: u32) -> Result<(), StructureError> {
    let ok = |v: u32| v.is_power_of_two() && v <= 16;
    if ok(l1) && ok(l2) && l1 * l2 >= 2 {
        Ok(())
    } else {
        Err(StructureError::Invalid(format!(
            "grid bricks: level-1 edge {l1} and level-2 edge {l2} must be powers of two up to 16, \
             with a level-2 brick of at least 2 samples per axis"
        )))
    }
}

/// How a `grid` file is opened.
#[derive(Clone, Debug, Default)]
pub struct GridOptions {
    /// Most bytes of bricks in core at once (`None`: no limit).
    pub budget_bytes: Option<u64>,
}

/// The macrocell hierarchy's shape.
#[derive(Clone, Debug, PartialEq, Eq)]
struct Shape {
    cells: [u64; 3],
    depth: u32,
    r: [u64; 3],
    /// Cells per block of each level (level `depth - 1` is the cells themselves).
    extent: Vec<[u64; 3]>,
    /// Blocks per axis of each macrocell level (`0..depth - 1`).
    blocks: Vec<[u64; 3]>,
}

impl Shape {
    fn new(cells: [u64; 3], depth: u32) -> Result<Shape, StructureError> {
        if !(2..=8).contains(&depth) {
            return Err(StructureError::Invalid(format!(
                "grid depth must be between 2 and 8, not {depth}"
            )));
        }
        let r: [u64; 3] = std::array::from_fn(|a| {
            let mut r = (cells[a] as f64).powf(1.0 / depth as f64).ceil().max(1.0) as u64;
            // Guard against floating point: the smallest r with r^depth ≥ n.
            while r > 1 && (r - 1).checked_pow(depth).is_some_and(|p| p >= cells[a]) {
                r -= 1;
            }
            while r.checked_pow(depth).is_some_and(|p| p < cells[a]) {
                r += 1;
            }
            r
        });
        let extent: Vec<[u64; 3]> = (0..depth)
            .map(|k| std::array::from_fn(|a| r[a].pow(depth - 1 - k)))
            .collect();
        let blocks = (0..depth - 1)
            .map(|k| std::array::from_fn(|a| cells[a].div_ceil(extent[k as usize][a])))
            .collect();
        Ok(Shape {
            cells,
            depth,
            r,
            extent,
            blocks,
        })
    }

    fn level_len(&self, k: usize) -> usize {
        self.blocks[k].iter().product::<u64>() as usize
    }
}

/// The three index tables of the bricked layout.
#[derive(Clone, Debug)]
struct Tables {
    x: Vec<u64>,
    y: Vec<u64>,
    z: Vec<u64>,
    bricks: [u64; 3],
    /// Samples per axis of a level-2 brick.
    edge: usize,
    /// log2 of the samples in a level-2 brick.
    shift: u32,
}

impl Tables {
    fn new(dims: [usize; 3], l1: usize, l2: usize) -> Tables {
        let edge = l1 * l2;
        let bricks: [u64; 3] = std::array::from_fn(|a| dims[a].div_ceil(edge) as u64);
        let brick = (edge * edge * edge) as u64;
        let c1 = (l1 * l1 * l1) as u64;
        // Strides of (level-2 brick, level-1 brick, sample) per axis.
        let strides = [
            (brick, c1, 1u64),
            (bricks[0] * brick, l2 as u64 * c1, l1 as u64),
            (
                bricks[0] * bricks[1] * brick,
                (l2 * l2) as u64 * c1,
                (l1 * l1) as u64,
            ),
        ];
        let table = |a: usize| -> Vec<u64> {
            let (s2, s1, s0) = strides[a];
            (0..dims[a])
                .map(|i| {
                    let (b2, w) = (i / edge, i % edge);
                    let (b1, w0) = (w / l1, w % l1);
                    b2 as u64 * s2 + b1 as u64 * s1 + w0 as u64 * s0
                })
                .collect()
        };
        Tables {
            x: table(0),
            y: table(1),
            z: table(2),
            bricks,
            edge,
            shift: brick.trailing_zeros(),
        }
    }

    /// Samples in a level-2 brick.
    fn brick_samples(&self) -> usize {
        1 << self.shift
    }

    #[inline(always)]
    fn index(&self, i: usize, j: usize, k: usize) -> u64 {
        self.x[i] + self.y[j] + self.z[k]
    }

    fn brick_count(&self) -> u64 {
        self.bricks.iter().product()
    }
}

fn build_levels<T: Voxel>(volume: &Volume<T>, shape: &Shape) -> Vec<Vec<[T; 2]>> {
    use rayon::prelude::*;
    let macro_levels = shape.depth as usize - 1;
    let mut levels: Vec<Vec<[T; 2]>> = (0..macro_levels)
        .map(|k| vec![[T::MAX, T::MIN]; shape.level_len(k)])
        .collect();
    // The finest macrocell level from the samples.
    let f = macro_levels - 1;
    let (b, e) = (shape.blocks[f], shape.extent[f]);
    let data = volume.data();
    let [nx, ny, _] = volume.dims();
    levels[f]
        .par_chunks_mut(b[0] as usize)
        .enumerate()
        .for_each(|(row, out)| {
            let (y, z) = (row as u64 % b[1], row as u64 / b[1]);
            for (x, slot) in out.iter_mut().enumerate() {
                let lo = [x as u64 * e[0], y * e[1], z * e[2]];
                let hi: [u64; 3] = std::array::from_fn(|a| (lo[a] + e[a]).min(shape.cells[a]));
                let (mut mn, mut mx) = (T::MAX, T::MIN);
                for k in lo[2]..=hi[2] {
                    for j in lo[1]..=hi[1] {
                        let r = (k as usize * ny + j as usize) * nx;
                        for &v in &data[r + lo[0] as usize..=r + hi[0] as usize] {
                            mn = mn.min_v(v);
                            mx = mx.max_v(v);
                        }
                    }
                }
                *slot = [mn, mx];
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

/// The header of a `grid` file.
#[derive(Clone, Debug, PartialEq)]
pub struct Header {
    pub voxel: VoxelType,
    pub dims: [u64; 3],
    pub spacing: [f32; 3],
    pub depth: u32,
    pub l1: u32,
    pub l2: u32,
    pub macro_offset: u64,
    pub macro_bytes: u64,
    pub bricks_offset: u64,
    pub bricks: u64,
    pub file_len: u64,
    /// CRC-32 of the macrocell hierarchy (checked when it is read, at open).
    pub macro_crc: u32,
    /// Where the brick checksum table (a u32 CRC-32 per brick) starts: after the bricks.
    pub crc_offset: u64,
    /// CRC-32 of the brick checksum table.
    pub crc_table_crc: u32,
}

const CRC_AT: usize = 8 + 4 + 4 + 24 + 12 + 12 + 40 + 4 + 8 + 4;

fn header_bytes(h: &Header) -> Vec<u8> {
    let mut b = Vec::with_capacity(HEADER_BYTES);
    b.extend_from_slice(MAGIC);
    b.extend_from_slice(&VERSION.to_le_bytes());
    let code: u32 = match h.voxel {
        VoxelType::U8 => 0,
        VoxelType::U16 => 1,
        VoxelType::F32 => 2,
    };
    b.extend_from_slice(&code.to_le_bytes());
    for d in h.dims {
        b.extend_from_slice(&d.to_le_bytes());
    }
    for s in h.spacing {
        b.extend_from_slice(&s.to_le_bytes());
    }
    for v in [h.depth, h.l1, h.l2] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    for v in [
        h.macro_offset,
        h.macro_bytes,
        h.bricks_offset,
        h.bricks,
        h.file_len,
    ] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    b.extend_from_slice(&h.macro_crc.to_le_bytes());
    b.extend_from_slice(&h.crc_offset.to_le_bytes());
    b.extend_from_slice(&h.crc_table_crc.to_le_bytes());
    debug_assert_eq!(b.len(), CRC_AT);
    let crc = crc32fast::hash(&b);
    b.extend_from_slice(&crc.to_le_bytes());
    b.resize(HEADER_BYTES, 0);
    b
}

/// What [`build`] wrote.
#[derive(Clone, Debug)]
pub struct BuildReport {
    pub header: Header,
    pub macro_bytes: u64,
    pub seconds: f64,
}

/// Where the parts of a grid file go.
struct FileLayout {
    shape: Shape,
    tables: Tables,
    brick_bytes: u64,
    macro_bytes: u64,
    bricks_offset: u64,
    nbricks: u64,
    crc_offset: u64,
    file_len: u64,
}

fn file_layout(
    dims: [u64; 3],
    voxel: VoxelType,
    params: GridParams,
) -> Result<FileLayout, StructureError> {
    crate::volume::check_dims(dims, voxel)?;
    let shape = Shape::new(dims.map(|n| n - 1), params.depth)?;
    check_bricking(params.l1, params.l2)?;
    let tables = Tables::new(
        dims.map(|d| d as usize),
        params.l1 as usize,
        params.l2 as usize,
    );
    let size = voxel.size() as u64;
    let brick_bytes = tables.brick_samples() as u64 * size;
    let macro_bytes: u64 = (0..shape.depth as usize - 1)
        .map(|k| shape.level_len(k) as u64 * 2 * size)
        .sum();
    let bricks_offset = (HEADER_BYTES as u64 + macro_bytes).div_ceil(brick_bytes) * brick_bytes;
    let nbricks = tables.brick_count();
    let crc_offset = bricks_offset + nbricks * brick_bytes;
    Ok(FileLayout {
        shape,
        tables,
        brick_bytes,
        macro_bytes,
        bricks_offset,
        nbricks,
        crc_offset,
        file_len: crc_offset + 4 * nbricks,
    })
}

/// What building a grid file takes, before building it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Plan {
    /// Bytes of the file.
    pub file_len: u64,
    /// Bytes the build holds in memory: the macrocell levels twice (as built and encoded), the
    /// brick checksums and the index tables (the volume's mapping not counted).
    pub memory: u64,
}

/// The [`Plan`] of a `dims` volume of `voxel` samples built with `params`.
pub fn plan(dims: [u64; 3], voxel: VoxelType, params: GridParams) -> Result<Plan, StructureError> {
    let l = file_layout(dims, voxel, params)?;
    let tables: u64 = dims.iter().map(|&d| d * 8).sum();
    Ok(Plan {
        file_len: l.file_len,
        memory: 2 * l.macro_bytes + 4 * l.nbricks + tables + l.brick_bytes,
    })
}

/// Write the `grid` file of `volume` to `path` (temporary name, then renamed).
pub fn build<T: Voxel>(
    volume: &Volume<T>,
    params: GridParams,
    path: &Path,
) -> Result<BuildReport, StructureError> {
    let start = std::time::Instant::now();
    let dims = volume.dims();
    let FileLayout {
        shape,
        tables,
        brick_bytes,
        macro_bytes,
        bricks_offset,
        nbricks,
        crc_offset,
        file_len,
    } = file_layout(dims.map(|d| d as u64), T::TYPE, params)?;
    let levels = build_levels(volume, &shape);
    let size = T::TYPE.size() as u64;
    let macro_offset = HEADER_BYTES as u64;
    let mut macro_buf = Vec::with_capacity(macro_bytes as usize);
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
        voxel: T::TYPE,
        dims: dims.map(|d| d as u64),
        spacing: volume.spacing(),
        depth: params.depth,
        l1: params.l1,
        l2: params.l2,
        macro_offset,
        macro_bytes,
        bricks_offset,
        bricks: nbricks,
        file_len,
        macro_crc: crc32fast::hash(&macro_buf),
        crc_offset,
        crc_table_crc: 0,
    };
    // The header holds the brick table's checksum: it is written last, over a placeholder.
    write_atomically(path, |w| {
        use std::io::{Seek, SeekFrom};
        w.write_all(&[0u8; HEADER_BYTES])?;
        w.write_all(&macro_buf)?;
        w.write_all(&vec![
            0u8;
            (bricks_offset - macro_offset - macro_bytes) as usize
        ])?;
        // Bricks one at a time, in brick order, each filled through the index tables.
        let mut brick = vec![0u8; brick_bytes as usize];
        let mut crcs = Vec::with_capacity(4 * nbricks as usize);
        let b = tables.bricks;
        for bz in 0..b[2] as usize {
            for by in 0..b[1] as usize {
                for bx in 0..b[0] as usize {
                    brick.fill(0);
                    let e = tables.edge;
                    let base = tables.index(bx * e, by * e, bz * e);
                    for k in bz * e..((bz + 1) * e).min(dims[2]) {
                        for j in by * e..((by + 1) * e).min(dims[1]) {
                            for i in bx * e..((bx + 1) * e).min(dims[0]) {
                                let at = (tables.index(i, j, k) - base) as usize * size as usize;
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
        macro_bytes,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// Whether `path` starts with the `grid` magic.
pub fn is_grid_file(path: &Path) -> bool {
    crate::ooc::has_magic(path, MAGIC)
}

fn bad(path: &Path, why: impl Into<String>) -> StructureError {
    StructureError::Format {
        path: path.to_path_buf(),
        why: why.into(),
    }
}

/// Read and check a `grid` file's header (and nothing else).
pub fn read_header(path: &Path) -> Result<Header, StructureError> {
    let (head, actual) =
        crate::ooc::read_header_page(path, "grid", MAGIC, VERSION, HEADER_BYTES, CRC_AT)?;
    let u32_at = |o: usize| u32::from_le_bytes(head[o..o + 4].try_into().unwrap());
    let u64_at = |o: usize| u64::from_le_bytes(head[o..o + 8].try_into().unwrap());
    let voxel = match u32_at(12) {
        0 => VoxelType::U8,
        1 => VoxelType::U16,
        2 => VoxelType::F32,
        v => return Err(bad(path, format!("unknown voxel type code {v}"))),
    };
    let spacing: [f32; 3] = std::array::from_fn(|a| {
        f32::from_le_bytes(head[40 + 4 * a..44 + 4 * a].try_into().unwrap())
    });
    let h = Header {
        voxel,
        dims: [u64_at(16), u64_at(24), u64_at(32)],
        spacing,
        depth: u32_at(52),
        l1: u32_at(56),
        l2: u32_at(60),
        macro_offset: u64_at(64),
        macro_bytes: u64_at(72),
        bricks_offset: u64_at(80),
        bricks: u64_at(88),
        file_len: u64_at(96),
        macro_crc: u32_at(104),
        crc_offset: u64_at(108),
        crc_table_crc: u32_at(116),
    };
    check_bricking(h.l1, h.l2).map_err(|e| bad(path, e.to_string()))?;
    crate::volume::check_dims(h.dims, voxel).map_err(|e| bad(path, e.to_string()))?;
    crate::ooc::check_spacing(path, h.spacing)?;
    if h.file_len != actual {
        return Err(bad(
            path,
            format!(
                "file is {actual} bytes, its header says {} (truncated?)",
                h.file_len
            ),
        ));
    }
    let shape = Shape::new(h.dims.map(|d| d - 1), h.depth).map_err(|e| bad(path, e.to_string()))?;
    let size = voxel.size() as u64;
    // Sizes from the dims alone (bounded by `check_dims`, so no overflow in u128), checked
    // against the header and the file's length before anything is allocated from them.
    let edge = (h.l1 * h.l2) as u64;
    let bricks: u128 = h.dims.iter().map(|&d| d.div_ceil(edge) as u128).product();
    let brick_bytes = (edge * edge * edge * size) as u128;
    let macro_bytes: u128 = (0..shape.depth as usize - 1)
        .map(|k| shape.blocks[k].iter().map(|&b| b as u128).product::<u128>() * 2 * size as u128)
        .sum();
    let w = |v: u64| v as u128;
    let checks = [
        ("macrocell offset", h.macro_offset == HEADER_BYTES as u64),
        ("macrocell bytes", w(h.macro_bytes) == macro_bytes),
        (
            "bricks offset",
            w(h.bricks_offset) % brick_bytes == 0
                && w(h.bricks_offset) >= w(h.macro_offset) + w(h.macro_bytes)
                && w(h.bricks_offset) < w(h.macro_offset) + w(h.macro_bytes) + brick_bytes,
        ),
        ("brick count", w(h.bricks) == bricks),
        (
            "checksum table offset",
            w(h.crc_offset) == w(h.bricks_offset) + bricks * brick_bytes,
        ),
        ("file length", w(h.file_len) == w(h.crc_offset) + 4 * bricks),
    ];
    if let Some((field, _)) = checks.iter().find(|(_, ok)| !ok) {
        return Err(bad(
            path,
            format!("header fields are inconsistent with the volume's shape ({field})"),
        ));
    }
    Ok(h)
}

/// The macrocell grid over a bricked file, with the DataServer.
pub struct Grid<T: Voxel> {
    path: PathBuf,
    header: Header,
    shape: Shape,
    levels: Vec<Vec<[T; 2]>>,
    tables: Tables,
    cache: BlockingCache,
    /// The cache "page" of brick 0.
    first_brick: usize,
    dims: [usize; 3],
    query: Query,
}

impl<T: Voxel> Grid<T> {
    /// Write the `grid` file of `volume` and open it.
    pub fn build_and_open(
        volume: &Volume<T>,
        params: GridParams,
        path: &Path,
        options: GridOptions,
    ) -> Result<Grid<T>, StructureError> {
        build(volume, params, path)?;
        Grid::open(path, options)
    }

    /// Open a `grid` file; its voxel type must be `T`. The macrocell hierarchy is read into
    /// core; bricks are fetched on demand.
    pub fn open(path: &Path, options: GridOptions) -> Result<Grid<T>, StructureError> {
        let header = read_header(path)?;
        if header.voxel != T::TYPE {
            return Err(bad(
                path,
                format!("holds {} voxels, opened as {}", header.voxel, T::TYPE),
            ));
        }
        let dims = header.dims.map(|d| d as usize);
        let shape = Shape::new(header.dims.map(|d| d - 1), header.depth)?;
        let size = T::TYPE.size();
        let mut raw = vec![0u8; header.macro_bytes as usize];
        let mut f = std::fs::File::open(path).map_err(|e| StructureError::Io {
            path: path.to_path_buf(),
            source: e,
        })?;
        std::io::Seek::seek(&mut f, std::io::SeekFrom::Start(header.macro_offset))
            .and_then(|_| f.read_exact(&mut raw))
            .map_err(|e| StructureError::Io {
                path: path.to_path_buf(),
                source: e,
            })?;
        if crc32fast::hash(&raw) != header.macro_crc {
            return Err(bad(
                path,
                "macrocell hierarchy fails its checksum: the file is corrupted",
            ));
        }
        let mut crc_table = vec![0u8; 4 * header.bricks as usize];
        std::io::Seek::seek(&mut f, std::io::SeekFrom::Start(header.crc_offset))
            .and_then(|_| f.read_exact(&mut crc_table))
            .map_err(|e| StructureError::Io {
                path: path.to_path_buf(),
                source: e,
            })?;
        if crc32fast::hash(&crc_table) != header.crc_table_crc {
            return Err(bad(path, "brick checksum table is corrupted"));
        }
        let mut at = 0;
        let mut levels = Vec::new();
        for k in 0..shape.depth as usize - 1 {
            let mut level = Vec::with_capacity(shape.level_len(k));
            for _ in 0..shape.level_len(k) {
                let mn = T::from_bytes(&raw[at..at + size], true);
                let mx = T::from_bytes(&raw[at + size..at + 2 * size], true);
                if T::TYPE == VoxelType::F32
                    && !(mn.to_f32().is_finite() && mx.to_f32().is_finite())
                    && !(mn == T::MAX && mx == T::MIN)
                {
                    return Err(bad(
                        path,
                        "a macrocell range is not finite: the file is corrupted",
                    ));
                }
                level.push([mn, mx]);
                at += 2 * size;
            }
            levels.push(level);
        }
        let tables = Tables::new(dims, header.l1 as usize, header.l2 as usize);
        let brick_bytes = tables.brick_samples() * size;
        let first_brick = header.bricks_offset as usize / brick_bytes;
        let pf = PagedFile::open_with_page_size(path, brick_bytes)?;
        let cache = BlockingCache::new(
            pf,
            CacheConfig {
                budget_bytes: options.budget_bytes,
                trace: Some(Arc::new(IoTrace::new())),
                crcs: Some(PageCrcs::from_le_bytes(first_brick, &crc_table)),
                ..CacheConfig::default()
            },
        )?;
        Ok(Grid {
            path: path.to_path_buf(),
            first_brick,
            header,
            shape,
            levels,
            tables,
            cache,
            dims,
            query: Query::single(0.0),
        })
    }

    /// The file's header.
    /// The volume's sample spacing.
    pub fn spacing(&self) -> [f32; 3] {
        self.header.spacing
    }

    pub fn header(&self) -> &Header {
        &self.header
    }

    /// Bytes of the macrocell hierarchy in core.
    pub fn macrocell_bytes(&self) -> u64 {
        self.levels
            .iter()
            .map(|l| std::mem::size_of_val(l.as_slice()) as u64)
            .sum()
    }

    /// Brick fetches so far.
    pub fn io_stats(&self) -> IoStats {
        self.cache.stats()
    }

    /// The first load error, if any.
    pub fn error(&self) -> Option<LoadError> {
        self.cache.error()
    }

    /// Sample `(i, j, k)` through the DataServer, with the brick it lies in cached in `last`.
    #[inline(always)]
    fn sample<'a>(
        &'a self,
        i: usize,
        j: usize,
        k: usize,
        last: &mut Option<(usize, &'a [u8])>,
        c: &mut RayCounters,
    ) -> Option<f32> {
        let idx = self.tables.index(i, j, k) as usize;
        let brick = idx >> self.tables.shift;
        let bytes = match *last {
            Some((b, bytes)) if b == brick => bytes,
            _ => {
                c.mmu_requests += 1;
                let page = self.first_brick + brick;
                if !self.cache.access(page) {
                    c.mmu_misses += 1;
                }
                let bytes = self.cache.get_or_load(page).ok()?;
                *last = Some((brick, bytes));
                bytes
            }
        };
        let s = T::TYPE.size();
        let at = (idx & (self.tables.brick_samples() - 1)) * s;
        Some(T::from_bytes(&bytes[at..at + s], true).to_f32())
    }

    fn corners(&self, cell: [u32; 3], c: &mut RayCounters) -> Option<CellCorners> {
        let (i, j, k) = (cell[0] as usize, cell[1] as usize, cell[2] as usize);
        let mut last = None;
        let mut out = [0.0f32; 8];
        for (n, v) in out.iter_mut().enumerate() {
            *v = self.sample(
                i + (n & 1),
                j + ((n >> 1) & 1),
                k + ((n >> 2) & 1),
                &mut last,
                c,
            )?;
        }
        Some(out)
    }

    /// Walk level `k` over the cells `[lo, hi)`.
    #[allow(clippy::too_many_arguments)]
    fn level(
        &self,
        k: usize,
        lo: [u64; 3],
        hi: [u64; 3],
        ray: &Ray,
        best: &mut BestHit,
        c: &mut RayCounters,
        failed: &mut bool,
    ) {
        let e = self.shape.extent[k];
        let Some(mut dda) = Dda::new(ray, lo, hi, e, ray.t_min, ray.t_max) else {
            return;
        };
        let last_level = k + 1 == self.shape.depth as usize;
        loop {
            with_duals(dda.block(), dda.dual_mask(), |b| {
                if *failed {
                    return;
                }
                c.nodes += 1;
                let (clo, chi) = dda.cells_of(b);
                if last_level {
                    c.leaves += 1;
                    let cell = clo.map(|v| v as u32);
                    let Some(corners) = self.corners(cell, c) else {
                        *failed = true;
                        return;
                    };
                    test_cell(ray, cell, &corners, &self.query, best, c);
                } else {
                    let g = self.shape.blocks[k];
                    let m: [u64; 3] = std::array::from_fn(|a| clo[a] / e[a]);
                    let [mn, mx] = self.levels[k][(m[0] + g[0] * (m[1] + g[1] * m[2])) as usize];
                    if self.query.any_in(mn.to_f32(), mx.to_f32()) {
                        self.level(k + 1, clo, chi, ray, best, c, failed);
                    }
                }
            });
            if *failed || !dda.step(ray, best.t()) {
                break;
            }
        }
    }

    fn walk(&self, ray: &Ray, c: &mut RayCounters) -> Result<BestHit, ()> {
        let mut best = BestHit::new();
        let mut failed = false;
        self.level(0, [0; 3], self.shape.cells, ray, &mut best, c, &mut failed);
        if failed {
            Err(())
        } else {
            Ok(best)
        }
    }
}

impl<T: Voxel> Accelerator for Grid<T> {
    fn name(&self) -> &'static str {
        "grid"
    }

    fn dims(&self) -> [usize; 3] {
        self.dims
    }

    fn spacing(&self) -> [f32; 3] {
        Grid::spacing(self)
    }

    fn memory(&self) -> MemoryReport {
        let tables = (self.tables.x.len() + self.tables.y.len() + self.tables.z.len()) * 8;
        MemoryReport {
            structure_bytes: self.macrocell_bytes() + tables as u64,
            voxel_bytes: self.cache.pages().count_present() as u64
                * (self.tables.brick_samples() * T::TYPE.size()) as u64,
            disk_bytes: Some(self.header.file_len),
        }
    }

    fn prepare(&mut self, query: &Query) -> Result<PrepareReport, StructureError> {
        self.query = *query;
        if let Some(e) = self.cache.error() {
            return Err(e.into());
        }
        Ok(PrepareReport::default())
    }

    fn query(&self) -> &Query {
        &self.query
    }

    fn intersect<S: Stats>(&self, ray: &Ray, stats: &mut S) -> Outcome {
        let mut c = RayCounters::default();
        let out = match self.walk(ray, &mut c) {
            Err(()) => Outcome::Missing,
            Ok(best) => best.outcome(ray, |cell, p| {
                let mut last = None;
                let block = NormalBlock::gather(cell, self.dims, |i, j, k| {
                    self.sample(i, j, k, &mut last, &mut c)
                })?;
                Some(normal_at(&block, cell, p))
            }),
        };
        stats.record(&c);
        out
    }

    fn occluded<S: Stats>(&self, ray: &Ray, stats: &mut S) -> Visibility {
        match self.intersect(ray, stats) {
            Outcome::Hit(_) => Visibility::Occluded,
            Outcome::Miss => Visibility::Clear,
            Outcome::Missing => Visibility::Missing,
        }
    }

    fn out_of_core(&self) -> Option<&dyn OutOfCore> {
        Some(self)
    }
}

impl<T: Voxel> OutOfCore for Grid<T> {
    fn residency(&self) -> Residency {
        Residency {
            complete: true,
            loaded_bytes: self.cache.pages().count_present() as u64
                * (self.tables.brick_samples() * T::TYPE.size()) as u64,
            needed_bytes: None,
            lod_loaded: 1,
            lod_levels: 1,
        }
    }

    fn frame_start(&self) {
        self.cache.advance_epoch();
    }

    /// The DataServer blocks until a brick is loaded: nothing is ever outstanding.
    fn wait_complete(&self, _timeout: std::time::Duration) -> bool {
        true
    }

    fn io_trace(&self) -> &IoTrace {
        self.cache.trace()
    }

    fn load_error(&self) -> Option<String> {
        self.cache.error().map(|e| e.to_string())
    }
}

impl<T: Voxel> std::fmt::Debug for Grid<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Grid")
            .field("path", &self.path)
            .field("header", &self.header)
            .finish()
    }
}

/// The catalog's entry for [`Grid`].
pub struct GridKind;

impl crate::catalog::Structure for GridKind {
    const DESCRIPTOR: crate::catalog::Descriptor = crate::catalog::Descriptor {
        name: "grid",
        summary:
            "Parker et al. 1998, DeMarle et al. 2003: min/max macrocells, bricks, a DataServer",
        file: Some(crate::catalog::FileKind {
            magic: MAGIC,
            extension: "grid",
        }),
        out_of_core: true,
        params: &[
            crate::catalog::ParamDoc {
                key: "depth",
                default: "3",
                help: "levels of the macrocell hierarchy including the cells (2 to 8)",
            },
            crate::catalog::ParamDoc {
                key: "bricks",
                default: "4x4",
                help: "L1xL2: samples per level-1 brick, level-1 bricks per level-2 brick",
            },
        ],
        variants: &[
            crate::catalog::Variant {
                label: "depth2",
                params: "depth=2",
                budget_bytes: None,
                from_file: false,
            },
            // Bricks of 2³ lines, so small volumes span many bricks, and a budget of a few
            // bricks (one of f32): almost every brick access waits for a read.
            crate::catalog::Variant {
                label: "tiny_budget",
                params: "bricks=2x2",
                budget_bytes: Some(256),
                from_file: false,
            },
        ],
        max_samples: None,
    };
    type Accel<T: Voxel> = Grid<T>;
    fn write_file<T: Voxel>(
        volume: &Volume<T>,
        out: &Path,
        s: &crate::catalog::Settings,
    ) -> Result<crate::catalog::Written, StructureError> {
        let d = GridParams::default();
        let (l1, l2) = match s.params.raw("bricks") {
            None => (d.l1, d.l2),
            Some(v) => v
                .split_once('x')
                .and_then(|(a, b)| Some((a.trim().parse().ok()?, b.trim().parse().ok()?)))
                .ok_or_else(|| {
                    StructureError::Invalid(format!(
                        "parameter `bricks`: `{v}` is not of the form L1xL2"
                    ))
                })?,
        };
        let params = GridParams {
            depth: s.params.get("depth", d.depth)?,
            l1,
            l2,
        };
        let r = build(volume, params, out)?;
        let h = &r.header;
        Ok(crate::catalog::Written {
            seconds: r.seconds,
            bytes: h.file_len,
            detail: format!(
                "depth {}, {} bricks of {}³ samples ({}³ lines), macrocells {:.3} MB ({:.5} bytes/voxel)",
                h.depth,
                h.bricks,
                h.l1 * h.l2,
                h.l1,
                r.macro_bytes as f64 / 1e6,
                r.macro_bytes as f64 / h.dims.iter().product::<u64>() as f64
            ),
        })
    }
    fn file_voxel(path: &Path) -> Result<VoxelType, StructureError> {
        Ok(read_header(path)?.voxel)
    }
    fn open_file<T: Voxel>(
        path: &Path,
        s: &crate::catalog::Settings,
    ) -> Result<Grid<T>, StructureError> {
        Grid::open(
            path,
            GridOptions {
                budget_bytes: s.budget_bytes,
            },
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refinement_per_level_covers_the_cells() {
        for (n, depth, r) in [
            (2047u64, 3u32, 13u64),
            (511, 3, 8),
            (1, 3, 1),
            (12, 2, 4),
            (9, 2, 3),
        ] {
            let s = Shape::new([n, n, n], depth).unwrap();
            assert_eq!(s.r[0], r, "n {n} depth {depth}");
            assert!(s.r[0].pow(depth) >= n);
            assert_eq!(s.extent[depth as usize - 1], [1, 1, 1]);
        }
        assert!(Shape::new([5, 5, 5], 1).is_err());
    }

    #[test]
    fn index_tables_past_four_billion_samples() {
        // 2049³ samples (more than 2^33): the last sample's index is past u32 and inside the
        // bricks, and the brick of a far sample is computed from its coordinates.
        let dims = [2049usize; 3];
        let t = Tables::new(dims, 4, 4);
        let total = t.brick_count() * t.brick_samples() as u64;
        let last = t.index(2048, 2048, 2048);
        assert!(last > u32::MAX as u64 && last < total, "{last} of {total}");
        let e = t.edge;
        let b = last / t.brick_samples() as u64;
        let want = (2048 / e) as u64 * (1 + t.bricks[0] + t.bricks[0] * t.bricks[1]);
        assert_eq!(b, want);
        // The plan of a 2048³ file: every brick, the macrocells, the checksums.
        let p = plan([2048; 3], VoxelType::U8, GridParams::default()).unwrap();
        assert_eq!(t.brick_samples(), 4096);
        let bricks = 128u64.pow(3);
        assert!(p.file_len >= bricks * 4096 + 4 * bricks, "{}", p.file_len);
        assert!(p.file_len < bricks * 4096 + (64 << 20), "{}", p.file_len);
        assert!(p.memory < 64 << 20, "{}", p.memory);
    }

    #[test]
    fn plans_are_the_built_files() {
        for dims in [[9usize, 7, 5], [33, 17, 20], [2, 2, 2]] {
            let v =
                Volume::from_fn(dims, |i, j, k| ((i * 37 + j * 11 + k * 5) % 251) as u8).unwrap();
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("v.grid");
            for params in [
                GridParams::default(),
                GridParams {
                    depth: 2,
                    l1: 2,
                    l2: 2,
                },
            ] {
                let r = build(&v, params, &path).unwrap();
                let p = plan(dims.map(|d| d as u64), VoxelType::U8, params).unwrap();
                assert_eq!(p.file_len, r.header.file_len, "{dims:?} {params:?}");
                assert_eq!(p.file_len, std::fs::metadata(&path).unwrap().len());
            }
        }
    }

    #[test]
    fn index_tables_address_every_sample_once() {
        let dims = [21usize, 17, 5];
        let t = Tables::new(dims, 4, 4);
        let mut seen = std::collections::HashSet::new();
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    let idx = t.index(i, j, k);
                    assert!(idx < t.brick_count() * t.brick_samples() as u64);
                    assert!(seen.insert(idx), "({i},{j},{k}) collides");
                    // The brick of a sample is the brick of its coordinates.
                    let b = idx / t.brick_samples() as u64;
                    let e = t.edge;
                    let want = (i / e) as u64
                        + t.bricks[0] * ((j / e) as u64 + t.bricks[1] * (k / e) as u64);
                    assert_eq!(b, want);
                }
            }
        }
    }
}
