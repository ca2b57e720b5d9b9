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
//!   starts strictly after the best crossing (tie rule). Shadow rays (`occluded`) stop at their
//!   first crossing and compute no normal.
//! * **Bricks**: by default level-1 bricks of 4³ samples (64 bytes for u8: one cache line of
//!   this machine) and level-2 bricks of 4³ level-1 bricks = 16³ samples (4 KiB for u8: one OS
//!   page); both edges are parameters (`isoaccel build grid --grid-bricks L1xL2`, powers of two),
//!   measured against each other in the closing notes. Partial bricks at the volume's edges are
//!   padded with zeros that no cell ever reads. Samples are addressed by `X[i] + Y[j] + Z[k]`
//!   (sample index in the brick region); the brick is that index shifted right (a power of two).
//! * **DataServer**: [`crate::ooc::BlockingCache`] with one "page" per level-2 brick: a bit test
//!   per corner access when present; otherwise exactly one thread reads the brick while others
//!   asking for it wait and threads asking for other bricks go on. A memory budget evicts least
//!   recently used pages, never one a thread is reading: a ray pins the page of the brick whose
//!   samples it reads ([`crate::ooc::PageRef`]), keeps it across the cells of one finest
//!   macrocell (a cell whose eight corners lie in that brick is read without asking the server
//!   again), and lets go before it asks for the next.
//!   Bricks smaller than 4 KiB are read and evicted in pages of 4 KiB (several bricks, each
//!   checked by its own CRC), so that the budget is the memory resident: evicting a 64-byte
//!   brick alone frees nothing. Rays never come back missing: they wait (an I/O error after
//!   opening makes the ray missing and is kept in [`Grid::error`]).
//! * **Checksums** (file version 2): the header holds a CRC-32 of the macrocell hierarchy
//!   (checked at open) and of a table of one CRC-32 per brick at the end of the file, which
//!   the DataServer checks as it reads a brick; a corrupted brick is never used (the ray is
//!   missing, [`Grid::error`] and the next [`Accelerator::prepare`] report it).
//! * Normals gather the 32 samples of their 4³ block they read through the DataServer
//!   ([`crate::cell::NormalBlock`]).
//! * **Single rays, also in packets.** Packets of rays take the trait's default (one ray after
//!   another). A packet walk that keeps each ray's own DDA and shares what rays in the same
//!   block at the same time read (a macrocell's range, a cell's corners; commit a04c265) gave
//!   no gain: `render --repeat 3 --threads 1`, rm 512³ u8 prebuilt, iso 16, 640×480, best of 3
//!   interleaved runs: 0.69× (overview) and 0.98× (zoom) of single rays, and 0.97× / 0.98× when
//!   sharing only the macrocell levels. The work of a grid ray is its own DDA arithmetic (the
//!   `Dda::new` of every macrocell it enters and the steps through it; 11 % and most of `level`'s
//!   59 % of a zoom profile), which a packet of coherent rays does not share: only the range
//!   load, an in-core table, and the corners, which the ray's last brick already serves.

mod build;
mod file;
mod shape;
#[cfg(test)]
mod tests;
mod walk;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::accel::{
    Accelerator, BestHit, MemoryReport, OutOfCore, Outcome, PrepareReport, Query, RayCounters,
    Residency, Stats, StructureError, Visibility,
};
use crate::cell::{test_cell, CellCorners, NormalBlock};
use crate::dda::{with_duals, Dda};
use crate::ooc::{
    BlockingCache, CacheConfig, IoStats, IoTrace, LoadError, PageCrcs, PageRef, PagedFile,
};
use crate::progress::Progress;
use crate::ray::Ray;
use crate::volume::{write_atomically, Volume, Voxel, VoxelType};

pub use self::build::{build, BuildReport};
use self::file::{file_layout, header_bytes};
pub use self::file::{is_grid_file, plan, read_header, Header, Plan};
use self::shape::{Shape, Tables};
use crate::format::bad;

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

/// The macrocell grid over a bricked file, with the DataServer.
pub struct Grid<T: Voxel> {
    path: PathBuf,
    header: Header,
    shape: Shape,
    levels: Vec<Vec<[T; 2]>>,
    tables: Tables,
    cache: BlockingCache,
    /// Brick 0's index among the file's brick-sized pieces (its byte offset / `brick_bytes`).
    first_brick: usize,
    /// Bytes per brick.
    brick_bytes: usize,
    /// Bricks per cache page, as a power of two.
    bricks_per_page_shift: u32,
    dims: [usize; 3],
    query: Query,
}

/// The bytes of a cache page for bricks of `brick_bytes`: 4 KiB (the operating system's page
/// on x86, what one eviction can free) when bricks are a whole fraction of it (bricks are a
/// power of two bytes: samples per brick and voxel sizes are), else a brick.
fn page_of_bricks(brick_bytes: usize) -> usize {
    const OS_PAGE: usize = 4096;
    if brick_bytes < OS_PAGE && brick_bytes.is_power_of_two() {
        OS_PAGE
    } else {
        brick_bytes
    }
}

/// The macrocell hierarchy and the brick checksum table of the grid file at `path` (its
/// checked `header`), each checked against its checksum.
fn read_tables(path: &Path, header: &Header) -> Result<(Vec<u8>, Vec<u8>), StructureError> {
    let macrocells = crate::catalog::read_bytes(path, header.macro_offset, header.macro_bytes)?;
    if crc32fast::hash(&macrocells) != header.macro_crc {
        return Err(bad(
            path,
            "macrocell hierarchy fails its checksum: the file is corrupted",
        ));
    }
    let crc_table = crate::catalog::read_bytes(path, header.crc_offset, 4 * header.bricks)?;
    if crc32fast::hash(&crc_table) != header.crc_table_crc {
        return Err(bad(path, "brick checksum table is corrupted"));
    }
    Ok((macrocells, crc_table))
}

impl<T: Voxel> Grid<T> {
    /// Write the `grid` file of `volume` and open it.
    pub fn build_and_open(
        volume: &Volume<T>,
        params: GridParams,
        path: &Path,
        options: GridOptions,
    ) -> Result<Grid<T>, StructureError> {
        build(volume, params, path, &Progress::none())?;
        Grid::open(path, options)
    }

    /// Open a `grid` file; its voxel type must be `T`. The macrocell hierarchy is read into
    /// core; bricks are fetched on demand.
    pub fn open(path: &Path, options: GridOptions) -> Result<Grid<T>, StructureError> {
        let header = read_header(path)?;
        crate::format::check_voxel::<T>(path, header.volume.voxel)?;
        let dims = header.volume.dims.map(|d| d as usize);
        let shape = Shape::new(header.volume.dims.map(|d| d - 1), header.depth)?;
        let size = T::TYPE.size();
        let (raw, crc_table) = read_tables(path, &header)?;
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
        // Bricks are read and evicted in pages of the operating system's size when they are
        // smaller (several to a page, each still checked by its own CRC), so that evicting a
        // page frees its memory: see the module docs.
        let page = page_of_bricks(brick_bytes);
        let pf = PagedFile::open_with_page_size(path, page)?;
        let crcs = PageCrcs::from_le_bytes(first_brick, &crc_table);
        let cache = BlockingCache::new(
            pf,
            CacheConfig {
                budget_bytes: options.budget_bytes,
                trace: Some(Arc::new(IoTrace::new())),
                crcs: Some(if page == brick_bytes {
                    crcs
                } else {
                    crcs.per_unit(brick_bytes)
                }),
                ..CacheConfig::default()
            },
        )?;
        Ok(Grid {
            path: path.to_path_buf(),
            first_brick,
            brick_bytes,
            bricks_per_page_shift: (page / brick_bytes).trailing_zeros(),
            header,
            shape,
            levels,
            tables,
            cache,
            dims,
            query: Query::single(0.0),
        })
    }

    /// The volume's sample spacing.
    pub fn spacing(&self) -> [f32; 3] {
        self.header.volume.spacing
    }

    /// The file's header.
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

    /// Bytes of the bricks in core.
    fn loaded_bytes(&self) -> u64 {
        self.cache.pages().count_present() as u64
            * (self.tables.brick_samples() * T::TYPE.size()) as u64
    }

    /// Brick fetches so far.
    pub fn io_stats(&self) -> IoStats {
        self.cache.stats()
    }

    /// The first load error, if any.
    pub fn error(&self) -> Option<LoadError> {
        self.cache.error()
    }
}

impl<T: Voxel> Accelerator for Grid<T> {
    crate::accel::identity_methods!(
        self,
        "grid",
        dims: self.dims,
        spacing: Grid::spacing(self),
    );

    fn memory(&self) -> MemoryReport {
        let tables = (self.tables.x.len() + self.tables.y.len() + self.tables.z.len()) * 8;
        MemoryReport {
            structure_bytes: self.macrocell_bytes() + tables as u64,
            voxel_bytes: self.loaded_bytes(),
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
        stats.counted(|c| match self.walk(ray, c, false) {
            Err(()) => Outcome::Missing,
            Ok(best) => self.outcome(ray, &best, c),
        })
    }

    fn occluded<S: Stats>(&self, ray: &Ray, stats: &mut S) -> Visibility {
        // Any crossing will do, and no normal is needed.
        stats.counted(|c| match self.walk(ray, c, true) {
            Err(()) => Visibility::Missing,
            Ok(best) => best.visibility(),
        })
    }

    fn out_of_core(&self) -> Option<&dyn OutOfCore> {
        Some(self)
    }
}

impl<T: Voxel> OutOfCore for Grid<T> {
    crate::ooc::front_end_methods!(cache);

    fn residency(&self) -> Residency {
        Residency::paged(true, self.loaded_bytes())
    }

    /// The DataServer blocks until a brick is loaded: nothing is ever outstanding.
    fn wait_complete(&self, _timeout: std::time::Duration) -> bool {
        true
    }
}

crate::ooc::debug_path_and_header!(Grid);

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
            crate::catalog::ParamDoc::new(
                "depth",
                "3",
                "levels of the macrocell hierarchy including the cells (2 to 8)",
            ),
            crate::catalog::ParamDoc::new(
                "bricks",
                "4x4",
                "L1xL2: samples per level-1 brick, level-1 bricks per level-2 brick",
            ),
        ],
        variants: &[
            crate::catalog::Variant::params("depth2", "depth=2"),
            // Bricks of 2³ lines, so small volumes span many bricks, and a budget of one page
            // (bricks are read in pages of 4 KiB): larger volumes evict all the time.
            crate::catalog::Variant {
                budget_bytes: Some(4096),
                ..crate::catalog::Variant::params("tiny_budget", "bricks=2x2")
            },
        ],
        ..crate::catalog::Descriptor::DEFAULT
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
        let r = build(volume, params, out, &s.progress)?;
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
                r.macro_bytes as f64 / h.volume.dims.iter().product::<u64>() as f64
            ),
        })
    }
    fn file_info(path: &Path) -> Result<crate::catalog::FileInfo, StructureError> {
        let h = file::read_header(path)?;
        let (_, table) = read_tables(path, &h)?;
        let dims = h.volume.dims.map(|d| d as usize);
        let tables = Tables::new(dims, h.l1 as usize, h.l2 as usize);
        let brick_bytes = tables.brick_samples() * h.volume.voxel.size();
        if h.bricks_offset % brick_bytes as u64 != 0 {
            return Err(bad(path, "bricks do not start at a whole brick"));
        }
        // One checksum per brick: the file read brick by brick.
        let crcs = PageCrcs::from_le_bytes((h.bricks_offset / brick_bytes as u64) as usize, &table);
        let checked = crate::catalog::check_page_crcs(path, &crcs, brick_bytes)?;
        Ok(crate::catalog::FileInfo {
            version: VERSION,
            voxel: h.volume.voxel,
            dims: h.volume.dims,
            spacing: h.volume.spacing,
            meta: h.volume.meta.clone(),
            params: vec![
                ("depth", h.depth.to_string()),
                ("bricks", format!("{}x{}", h.l1, h.l2)),
                ("brick samples", format!("{}³", tables.edge)),
                ("bricks stored", h.bricks.to_string()),
                ("macrocell bytes", h.macro_bytes.to_string()),
            ],
            value_range: None,
            bytes: h.file_len,
            checked: vec![
                "header CRC and fields".into(),
                "macrocell CRC".into(),
                "brick checksum table CRC".into(),
                format!("{checked} brick CRCs"),
            ],
        })
    }
    fn file_head(path: &Path) -> Result<crate::catalog::FileHead, StructureError> {
        Ok(read_header(path)?.volume.into())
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
