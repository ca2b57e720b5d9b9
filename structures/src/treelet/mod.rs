//! `treelet`: the out-of-core treelet kd-tree with levels of detail and breadth-first loading of
//! Friedrich, Wald, Günther, Marmitt and Slusallek, "Interactive Iso-Surface Ray Tracing of
//! Massive Volumetric Data Sets" (EGPGV 2007), the system this testbed exists for.
//!
//! # What the paper says
//!
//! * **Pre-process (§3.1, Figure 1).** A LOD hierarchy of the volume by a simple 3D Gaussian
//!   filter (no topology preservation); a min/max kd-tree per LOD level; the trees merged into
//!   one valid for every level "by joining the corresponding min/max intervals"; this tree and
//!   the LOD data decomposed into *treelets*: sub-trees of a fixed height N (the top-most may be
//!   shorter) with "a corresponding block of LOD voxels … or voxels from the original data set
//!   at the last treelet level, an ID …, and the number of voxels in each dimension"; one LOD
//!   level per treelet level; an outer layer of voxels in every block for central differences;
//!   min/max quantized to half the voxel bits (costing 5–10 % traversal speed).
//! * **File (§3.1, Figure 2).** Page based (4 KiB): several small treelets per page, larger ones
//!   padded to whole pages; all treelets of one level consecutive, in breadth-first order.
//!   Figure 2 sizes a treelet as `(2^N−1)·sizeof(voxel)/2` bytes of min/max, `w·b·h·sizeof(voxel)`
//!   of voxels, 8 bytes of id and 24 of dimensions.
//! * **Traversal (§3.2.1, Figure 3).** Wald's implicit kd-tree traversal, but one MMU request per
//!   treelet instead of per node, and no leaf test in the inner loop since a treelet's height is
//!   known; rays traverse as many treelet levels as are loaded and intersect the voxels of the
//!   deepest treelet reached.
//! * **Loading (§3.2.2).** The first treelet is loaded before rendering; a loader thread then
//!   sweeps the breadth-first file, checks the intervals of each loaded treelet's leaf nodes,
//!   and loads both children of a leaf whose interval holds the iso-value, marking them in a
//!   bit-table with one bit per page of the memory-mapped file; when a level is complete the
//!   render threads are told and use it from their next frame.
//! * **Results (§4).** LLNL 2048²×1920, 8 bit: heights 3/6/9 take 292/66/33 GB on disk and load
//!   in 120/30/5 min; height 9 is best; about 2× Wald's rendering speed.
//!
//! # Our reading, and what we chose where the paper is silent
//!
//! * **Geometry.** One implicit kd-tree over the finest cells ([`crate::kdtree::Schedule`], any
//!   dims, longest axis first) with `L + 1` node levels (the last are the leaves: cells, or 2³
//!   cells in [`Layout::Compact`]). Treelet levels cut these into runs of `N` kd levels from the
//!   bottom; the top run takes what is left (1 to N levels). A treelet of level `t` is the
//!   sub-tree of height `N` under one node of its first kd level; its bottom nodes are the
//!   *cells of level of detail `t`*, and their children are the roots of level `t + 1`. So a
//!   treelet has `2^(N-1)` LOD cells and `2^N` children, and between two LOD levels the cells
//!   shrink by `2^N` (about `2^(N/3)` per axis). DESIGN.md §4 reads it the same way; its check
//!   against Table 1 (8×8×4 cells, 11×11×7 samples with the halo, ≈ 4.4 bytes/voxel at N = 9)
//!   is `layout::tests::paper_figures_for_height_9`.
//! * **LOD cells on non-power-of-two grids.** The LOD samples sit at the kd-tree's part
//!   boundaries (`⌊p·n/2^d⌋` in voxels), so LOD cells are boxes of slightly different widths;
//!   a LOD cell is intersected by mapping the ray into the box's unit cube (t does not change)
//!   and calling the one cell solver. A LOD sample is the Gaussian-filtered volume at its voxel
//!   position, σ = half the level's mean cell width per axis, cut at ± one width, normalised
//!   over the samples inside the volume (an axis a level does not coarsen is not filtered).
//!   LOD normals: central differences on the LOD grid (divided by the sample distances),
//!   trilinearly interpolated, from the block's outer layer.
//! * **Stored node ranges.** Coarse treelets store all `2^N−1` nodes (the loader needs the
//!   bottom ones: they hold the intervals of all finer levels below them). The finest level's
//!   bottom nodes are the cells, whose range comes from the voxels (paper §2), so it stores
//!   `2^(N-1)−1` — which is Figure 2's `(2^N−1)/2` nodes of 8-bit data. Ranges are quantized
//!   conservatively ([`layout::Quant`]); merged ranges of a node join the original data and
//!   every LOD level whose cells lie at or below the node.
//! * **Integrity.** The header is checked field by field against the layout its dims and height
//!   imply; every data page has a CRC-32 in a table after the header, checked by the cache
//!   each time it reads the page ([`crate::ooc::PageCrcs`], as for `wald` and `grid`): a
//!   corrupted page stops loading with an error; the levels loaded so far stay usable.
//! * **MMU request per treelet.** Entering a treelet computes its address once
//!   ([`NodeSource::enter`]) and tests the bit of each page it covers (counted in
//!   `mmu_requests`); the nodes inside are read with no further check. A treelet within the
//!   loaded levels is always present; a failed test would end the ray as missing.
//! * **The leaf test.** The paper removes it from the inner loop because a treelet's height is
//!   known. Here all kd-tree structures share one walk (`kdtree::core::walk_to`), whose inner
//!   loop compares the node's level with the leaf level once per node, as `kdtree`'s does; as
//!   both pay it, the measured ratio to `kdtree` isolates the out-of-core scheme (quantized
//!   ranges, the per-treelet cursor, LOD leaves).
//! * **The loaded-levels counter.** The loader raises an atomic count of complete levels; the
//!   render threads read it at [`Accelerator::frame_start`] (and when
//!   [`Accelerator::wait_complete`] succeeds), so every ray of a frame uses the same level of
//!   detail, as in the paper. [`Treelet::set_level_cap`] limits the levels traversed (images
//!   of each LOD level).
//! * **Iso-value changes.** [`Accelerator::prepare`] loads the top treelet, sets the new query
//!   and restarts the sweep; loaded pages stay; several iso-values load the union.
//! * **Memory.** Loaded pages are never evicted: the paper loads the whole working set. With a
//!   budget ([`TreeletOptions::budget_bytes`]) the loader stops before a level that would
//!   exceed it and reports an error; rendering goes on at the levels loaded.

//!
//! # Measured (`rm`, iso 16, u8; the issue-4 note has the full tables and the commands)
//!
//! * Disk at height 9: 5.35× the raw volume in the paper layout (4.43× of it is record bytes,
//!   the rest is whole-records-per-page padding), 2.08× compact; heights 3 / 6 / 12: 39.2 /
//!   10.0 / 4.00× (compact 9.38 / 3.58 / 1.55×).
//! * Pre-process at height 9: 35 MB/s of raw voxels (paper layout; it writes 5.35 bytes per
//!   voxel to a 253 MB/s disk), 65–67 MB/s compact; 54 MB peak heap for 1024³.
//! * Working set 174 MB of 719 MB (512³, h9), 847 MB of 5.7 GB (1024³); cold loading 0.1–0.65 s,
//!   within 0.3–1.0× of a sequential read of as many bytes in 7 of 8 runs; first image after
//!   0.03–0.16 s.
//! * Fully loaded, one thread, against `kdtree` on the same rays: 0.98× / 0.86× (`rm` 512³
//!   overview / zoom), 0.94× / 0.88× (`attractor`); 1.34–1.78× `wald`. The 4-bit ranges visit
//!   up to 11 % more nodes (`cargo run --release --example treelet_figures -- rm 512`).

pub mod build;
pub mod layout;

use std::path::Path;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use glam::Vec3;

pub use self::build::{build, plan_memory, BuildOptions, BuildReport, TreeletParams};
pub use self::layout::{Geometry, Layout, Quant, HEIGHTS, MAGIC, PAGE};
use self::layout::{Header, RECORD_HEAD};
use crate::accel::{
    Accelerator, BestHit, Hit, LevelsOfDetail, Lod, MemoryReport, OutOfCore, Outcome,
    PrepareReport, Query, RayCounters, Residency, Stats, StructureError, Visibility,
};
use crate::cell::{intersect_cell_query, normal_at, CellCorners, NormalBlock};
use crate::kdtree::{
    heap_index, test_leaf_cells, walk_to, Leaf, LeafWork, MissingData, NodeSource, Schedule,
};
use crate::ooc::{
    BlockingCache, CacheConfig, IoStats, IoTrace, LoadError, PageCrcs, PageTable, PagedFile,
    StepOutcome, Sweep, SweepStep, Sweeper,
};
use crate::ray::Ray;
use crate::volume::{Volume, Voxel};

/// Whether `path` starts like a treelet file (its magic bytes).
pub fn is_treelet_file(path: &Path) -> bool {
    crate::format::has_magic(path, MAGIC)
}

/// How a treelet file is opened.
#[derive(Clone, Copy, Debug, Default)]
pub struct TreeletOptions {
    /// Most bytes of treelets to load (`None`: the whole working set, as in the paper).
    pub budget_bytes: Option<u64>,
}

/// Per treelet level, what traversal needs (derived from the header).
#[derive(Clone, Debug)]
struct LevelTraversal {
    root: u32,
    bottom: u32,
    finest: bool,
    /// Splits per axis above the root and above the bottom.
    root_splits: [u32; 3],
    bottom_splits: [u32; 3],
    /// Byte offset of the voxel block in a record.
    voxels: usize,
    /// Strides of the block in bytes (x, y, z).
    strides: [usize; 3],
    /// `⌈2^64 / per_page⌉`: `id / per_page` as a multiply (see [`LevelTraversal::record_offset`]).
    per_page_magic: u128,
    layout: layout::Level,
}

impl LevelTraversal {
    /// [`layout::Level::record_offset`] without a division, since a record is found at every
    /// treelet entered (≈ 10 per zoomed-in ray; measured 663 → 695 k rays/s on `attractor` 256³
    /// zoom, one run each on a busy machine, so within noise). `q = ⌊id · ⌈2^64/d⌉ / 2^64⌋` is
    /// exact for `id < 2^64 / d²`, far beyond any treelet count (tested against the division).
    #[inline(always)]
    fn record_offset(&self, id: u64) -> u64 {
        let l = &self.layout;
        if l.per_page == 0 {
            return l.offset + id * l.record;
        }
        let page = ((id as u128 * self.per_page_magic) >> 64) as u64;
        let slot = id - page * l.per_page;
        l.offset + page * PAGE as u64 + slot * l.record
    }
}

/// The cursor of the walk: the treelet being traversed and the node's heap position in it.
#[derive(Clone, Copy, Debug)]
pub struct TreeletCursor {
    base: usize,
    local: u32,
    level: u32,
}

/// How loading for the current query went.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LoadReport {
    /// Seconds from [`Accelerator::prepare`] until each level was complete (`None`: not yet).
    pub level_seconds: Vec<Option<f64>>,
    /// Treelets the query needs, per level (levels swept so far).
    pub treelets: Vec<u64>,
    /// Pages those treelets cover, and their bytes.
    pub pages: u64,
    pub bytes: u64,
    /// Whether the sweep has finished.
    pub finished: bool,
    /// Why loading stopped early, if it did.
    pub error: Option<String>,
}

/// What the sweep found the current query needs so far (the rest of a [`LoadReport`] is the
/// sweeper's).
#[derive(Clone, Debug, Default)]
struct Swept {
    treelets: Vec<u64>,
    pages: u64,
    bytes: u64,
}

struct Shared {
    cache: BlockingCache,
    /// Pages covered by the page checksum table (verified by the cache as they are read).
    checked_pages: usize,
    header: Header,
    rt: Vec<LevelTraversal>,
    budget: Option<u64>,
    /// Levels the render threads use this frame.
    frame_levels: AtomicU32,
    cap: AtomicU32,
    report: Mutex<Swept>,
    /// The treelets the current query needs, per level (levels swept so far).
    needed: Mutex<Vec<Vec<u64>>>,
}

/// The treelet structure over a file (see the module docs).
pub struct Treelet<T: Voxel> {
    shared: Arc<Shared>,
    /// kd level → treelet level whose root it is (`u32::MAX` if none).
    root_of: [u32; crate::kdtree::core::MAX_LEVELS + 1],
    /// The decoded range of every one-byte node code (`u8` volumes: 4-bit min and max).
    code_ranges: Box<[[f32; 2]; 256]>,
    query: Query,
    /// The loader thread (levels complete for the current query, the handover of a new one).
    loader: Sweeper<Query>,
    _voxel: std::marker::PhantomData<T>,
}

impl<T: Voxel> Treelet<T> {
    /// Build a treelet file of `volume` at `path` and open it.
    pub fn build_and_open(
        volume: &Volume<T>,
        params: TreeletParams,
        path: &Path,
        options: TreeletOptions,
    ) -> Result<Treelet<T>, StructureError> {
        build(volume, params, path, BuildOptions::default())?;
        Treelet::open(path, options)
    }

    /// Open a treelet file; its voxel type must be `T`. Checks the header and the CRC table;
    /// data pages are checked as they are loaded.
    pub fn open(path: &Path, options: TreeletOptions) -> Result<Treelet<T>, StructureError> {
        let header = layout::read_header(path)?;
        let header_quant = header.quant;
        let bad = |why: String| StructureError::Format {
            path: path.to_path_buf(),
            why,
        };
        let g = &header.geometry;
        if g.voxel != T::TYPE {
            return Err(bad(format!(
                "holds {} voxels, opened as {}",
                g.voxel,
                T::TYPE
            )));
        }
        let file = PagedFile::open_with_page_size(path, PAGE)?;
        let table = file.bytes(PAGE..g.data_offset as usize);
        if crc32fast::hash(table) != header.crc_table_crc {
            return Err(bad("page checksum table is corrupted".into()));
        }
        let checked_pages = g.data_pages() as usize;
        let crcs = PageCrcs::from_le_bytes(
            (g.data_offset / PAGE as u64) as usize,
            &table[..4 * checked_pages],
        );
        let cache = BlockingCache::new(
            file,
            CacheConfig {
                crcs: Some(crcs),
                ..CacheConfig::default()
            },
        )?;
        let s = &g.schedule;
        let vs = g.voxel.size();
        let n = g.levels.len();
        let rt: Vec<LevelTraversal> = g
            .levels
            .iter()
            .enumerate()
            .map(|(t, l)| {
                let bx = l.block[0] as usize * vs;
                let by = l.block[1] as usize * bx;
                LevelTraversal {
                    root: l.root,
                    bottom: l.bottom(),
                    finest: t == n - 1,
                    root_splits: s.depths_at(l.root as usize),
                    bottom_splits: s.depths_at(l.bottom() as usize),
                    voxels: RECORD_HEAD + l.stored_nodes as usize * vs,
                    strides: [vs, bx, by],
                    per_page_magic: if l.per_page > 0 {
                        (1u128 << 64).div_ceil(l.per_page as u128)
                    } else {
                        0
                    },
                    layout: *l,
                }
            })
            .collect();
        let kd_levels = s.levels() + 1;
        let mut root_of = [u32::MAX; crate::kdtree::core::MAX_LEVELS + 1];
        debug_assert!(kd_levels <= root_of.len());
        for (t, l) in g.levels.iter().enumerate() {
            root_of[l.root as usize] = t as u32;
        }
        let shared = Arc::new(Shared {
            cache,
            checked_pages,
            rt,
            budget: options.budget_bytes,
            frame_levels: AtomicU32::new(1),
            cap: AtomicU32::new(u32::MAX),
            report: Mutex::new(Swept::default()),
            needed: Mutex::new(Vec::new()),
            header,
        });
        let step = TreeletSweep {
            shared: shared.clone(),
            current: Vec::new(),
            pages: 0,
        };
        let loader =
            Sweeper::new(n as u32, "treelet-loader", step).map_err(|e| StructureError::Io {
                path: path.to_path_buf(),
                source: e,
            })?;
        Ok(Treelet {
            shared,
            root_of,
            code_ranges: Box::new(std::array::from_fn(|b| header_quant.read(&[b as u8], 1))),
            query: Query::single(0.0),
            loader,
            _voxel: std::marker::PhantomData,
        })
    }

    /// The file's layout.
    pub fn geometry(&self) -> &Geometry {
        &self.shared.header.geometry
    }

    /// The volume's sample spacing.
    pub fn spacing(&self) -> [f32; 3] {
        self.shared.header.spacing
    }

    /// Number of treelet (and LOD) levels.
    pub fn levels(&self) -> u32 {
        self.shared.rt.len() as u32
    }

    /// Traverse at most `cap` levels (`None`: all loaded); takes effect at the next frame.
    pub fn set_level_cap(&self, cap: Option<u32>) {
        self.shared
            .cap
            .store(cap.unwrap_or(u32::MAX).max(1), Ordering::Relaxed);
    }

    /// How loading for the current query went so far.
    pub fn load_report(&self) -> LoadReport {
        let status = self.loader.status();
        let swept = lock(&self.shared.report).clone();
        LoadReport {
            level_seconds: status.level_seconds,
            treelets: swept.treelets,
            pages: swept.pages,
            bytes: swept.bytes,
            finished: status.finished,
            error: status.error,
        }
    }

    /// The ids of the treelets the current query needs, per level, as far as the loader has
    /// swept (each level's are loaded once the level is complete).
    pub fn needed_treelets(&self) -> Vec<Vec<u64>> {
        lock(&self.shared.needed).clone()
    }

    /// Whether every page of treelet `id` of level `t` is present.
    pub fn is_loaded(&self, t: usize, id: u64) -> bool {
        let l = &self.shared.rt[t].layout;
        let o = l.record_offset(id) as usize;
        (o / PAGE..=(o + l.record as usize - 1) / PAGE).all(|p| self.shared.cache.is_present(p))
    }

    /// Reads made so far.
    pub fn io_stats(&self) -> IoStats {
        self.shared.cache.stats()
    }

    /// Levels traversed by rays of the current frame.
    fn levels_now(&self) -> u32 {
        let sh = &self.shared;
        let f = sh.frame_levels.load(Ordering::Acquire);
        f.min(sh.cap.load(Ordering::Relaxed))
            .clamp(1, sh.rt.len() as u32)
    }

    #[inline(always)]
    fn bytes(&self) -> &[u8] {
        self.shared
            .cache
            .file()
            .bytes(0..self.shared.cache.file().len())
    }

    /// What traversal reads, gathered once per ray.
    #[inline(always)]
    fn view(&self) -> View<'_, T> {
        let sh = &*self.shared;
        View {
            bytes: self.bytes(),
            rt: &sh.rt,
            root_of: &self.root_of,
            code_ranges: &self.code_ranges,
            quant: sh.header.quant,
            schedule: &sh.header.geometry.schedule,
            pages: sh.cache.pages(),
            _voxel: std::marker::PhantomData,
        }
    }

    fn schedule(&self) -> &Schedule {
        &self.shared.header.geometry.schedule
    }

    /// The base of the record of the treelet of level `t` holding part `p` (as in
    /// [`Treelet::block_first`]).
    fn record_of_part(&self, t: usize, p: [u64; 3]) -> usize {
        let rt = &self.shared.rt[t];
        let s = self.schedule();
        let from = if rt.finest {
            s.depth().map(|d| d as u32)
        } else {
            rt.bottom_splits
        };
        let root_parts: [u64; 3] = std::array::from_fn(|a| p[a] >> (from[a] - rt.root_splits[a]));
        let id = s.index_of_parts(rt.root as usize, root_parts);
        rt.layout.record_offset(id) as usize
    }

    /// The normal at a hit in a finest cell.
    fn finest_normal(&self, cell: [u32; 3], position: Vec3) -> Option<Vec3> {
        let t = self.shared.rt.len() - 1;
        let rt = &self.shared.rt[t];
        let s = self.schedule();
        let d = s.depth();
        let p: [u64; 3] = std::array::from_fn(|a| s.part_of_cell(a, cell[a] as u64, d[a] as u32));
        let base = self.record_of_part(t, p);
        let view = self.view();
        let first = view.block_first(rt, p);
        let dims = self.shared.header.geometry.dims.map(|d| d as usize);
        let samples = rt.layout.block;
        let block = NormalBlock::gather(cell, dims, |i, j, k| {
            let q = [i as u64, j as u64, k as u64];
            if (0..3).any(|a| q[a] < first[a] || q[a] - first[a] >= samples[a] as u64) {
                return None;
            }
            Some(view.sample(
                base,
                rt,
                (q[0] - first[0]) as usize,
                (q[1] - first[1]) as usize,
                (q[2] - first[2]) as usize,
            ))
        })?;
        Some(normal_at(&block, cell, position))
    }

    /// The normal at a hit in LOD cell `p` of level `t`: central differences on the LOD grid,
    /// divided by the sample distances, trilinearly interpolated.
    fn lod_normal(&self, t: usize, p: [u32; 3], position: Vec3) -> Vec3 {
        let rt = &self.shared.rt[t];
        let s = self.schedule();
        let p = p.map(|x| x as u64);
        let base = self.record_of_part(t, p);
        let view = self.view();
        let first = view.block_first(rt, p);
        let last: [u64; 3] = std::array::from_fn(|a| 1u64 << rt.bottom_splits[a]);
        let pos = |a: usize, q: u64| s.boundary(a, q, rt.bottom_splits[a]) as f32;
        let value = |q: [u64; 3]| {
            view.sample(
                base,
                rt,
                (q[0] - first[0]) as usize,
                (q[1] - first[1]) as usize,
                (q[2] - first[2]) as usize,
            )
        };
        let gradient = |q: [u64; 3]| -> Vec3 {
            let mut g = [0f32; 3];
            for a in 0..3 {
                let lo = if q[a] > 0 { q[a] - 1 } else { q[a] };
                let hi = if q[a] < last[a] { q[a] + 1 } else { q[a] };
                let dist = pos(a, hi) - pos(a, lo);
                if dist > 0.0 {
                    let (mut ql, mut qh) = (q, q);
                    ql[a] = lo;
                    qh[a] = hi;
                    g[a] = (value(qh) - value(ql)) / dist;
                }
            }
            Vec3::from(g)
        };
        let lo: [f32; 3] = std::array::from_fn(|a| pos(a, p[a]));
        let hi: [f32; 3] = std::array::from_fn(|a| pos(a, p[a] + 1));
        let u: [f32; 3] = std::array::from_fn(|a| {
            let w = hi[a] - lo[a];
            if w > 0.0 {
                ((position[a] - lo[a]) / w).clamp(0.0, 1.0)
            } else {
                0.0
            }
        });
        let mut n = Vec3::ZERO;
        for corner in 0..8u64 {
            let b = [corner & 1, (corner >> 1) & 1, (corner >> 2) & 1];
            let w: f32 = (0..3)
                .map(|a| if b[a] == 1 { u[a] } else { 1.0 - u[a] })
                .product();
            n += w * gradient([p[0] + b[0], p[1] + b[1], p[2] + b[2]]);
        }
        n.normalize_or_zero()
    }

    fn walk(
        &self,
        ray: &Ray,
        c: &mut RayCounters,
        any_hit: bool,
    ) -> (Result<BestHit, MissingData>, usize) {
        let t = self.levels_now() as usize - 1;
        let leaf_level = self.shared.rt[t].bottom;
        (
            walk_to(
                self.schedule(),
                leaf_level,
                &self.view(),
                &self.query,
                ray,
                c,
                any_hit,
            ),
            t,
        )
    }
}

/// The ray mapped into the unit cube of the box `[lo, hi]` (same t).
fn ray_in_box(ray: &Ray, lo: [f32; 3], hi: [f32; 3]) -> Ray {
    let lo = Vec3::from(lo);
    let size = Vec3::from(hi) - lo;
    Ray::new(
        (ray.origin - lo) / size,
        ray.dir / size,
        ray.t_min,
        ray.t_max,
    )
}

/// A treelet file as the walk reads it: borrowed once per ray, so that a node read is one
/// bounds-checked load from the mapping (reaching the mapping through the shared state at
/// every node cost a chain of dependent loads).
pub struct View<'a, T> {
    bytes: &'a [u8],
    rt: &'a [LevelTraversal],
    root_of: &'a [u32; crate::kdtree::core::MAX_LEVELS + 1],
    code_ranges: &'a [[f32; 2]; 256],
    quant: Quant,
    schedule: &'a Schedule,
    pages: &'a PageTable,
    _voxel: std::marker::PhantomData<T>,
}

impl<T: Voxel> View<'_, T> {
    #[inline(always)]
    fn sample(&self, base: usize, rt: &LevelTraversal, x: usize, y: usize, z: usize) -> f32 {
        let o = base + rt.voxels + x * rt.strides[0] + y * rt.strides[1] + z * rt.strides[2];
        T::from_bytes(&self.bytes[o..o + rt.strides[0]], true).to_f32()
    }

    /// The eight corners of the cell whose lower corner is block sample `q`: one slice of the
    /// mapping covering all eight, then fixed offsets (measured no faster than eight separate
    /// reads on `rm` 512³ zoom, 350 against 363 k rays/s; kept as the one corner read).
    #[inline(always)]
    fn cell_corners(&self, base: usize, rt: &LevelTraversal, q: [usize; 3]) -> CellCorners {
        let [sx, sy, sz] = rt.strides;
        let o = base + rt.voxels + q[0] * sx + q[1] * sy + q[2] * sz;
        let cell = &self.bytes[o..o + sx + sy + sz + sx];
        let at = |off: usize| T::from_bytes(&cell[off..off + sx], true).to_f32();
        [
            at(0),
            at(sx),
            at(sy),
            at(sx + sy),
            at(sz),
            at(sx + sz),
            at(sy + sz),
            at(sx + sy + sz),
        ]
    }

    /// First sample of the block of the treelet whose region holds part `p` (at the level's
    /// bottom depth for coarse levels, at the leaf depth for the finest).
    #[inline(always)]
    fn block_first(&self, rt: &LevelTraversal, p: [u64; 3]) -> [u64; 3] {
        let s = self.schedule;
        let d = s.depth();
        std::array::from_fn(|a| {
            let lo = if rt.finest {
                let root_part = p[a] >> (d[a] as u32 - rt.root_splits[a]);
                s.boundary(a, root_part, rt.root_splits[a])
            } else {
                let shift = rt.bottom_splits[a] - rt.root_splits[a];
                (p[a] >> shift) << shift
            };
            lo.saturating_sub(1)
        })
    }

    /// The eight corner samples of LOD cell `p` of level `t` and its box in voxel space.
    fn lod_cell(
        &self,
        at: &TreeletCursor,
        rt: &LevelTraversal,
        p: [u64; 3],
    ) -> (CellCorners, [f32; 3], [f32; 3]) {
        let s = self.schedule;
        let first = self.block_first(rt, p);
        let q: [usize; 3] = std::array::from_fn(|a| (p[a] - first[a]) as usize);
        let mut corners = [0f32; 8];
        for (c, v) in corners.iter_mut().enumerate() {
            *v = self.sample(
                at.base,
                rt,
                q[0] + (c & 1),
                q[1] + ((c >> 1) & 1),
                q[2] + ((c >> 2) & 1),
            );
        }
        let lo = std::array::from_fn(|a| s.boundary(a, p[a], rt.bottom_splits[a]) as f32);
        let hi = std::array::from_fn(|a| s.boundary(a, p[a] + 1, rt.bottom_splits[a]) as f32);
        (corners, lo, hi)
    }
}

impl<T: Voxel> NodeSource<T> for View<'_, T> {
    type Cursor = TreeletCursor;

    #[inline(always)]
    fn root(&self) -> TreeletCursor {
        TreeletCursor {
            base: 0,
            local: 0,
            level: 0,
        }
    }

    #[inline(always)]
    fn enter(
        &self,
        parent: TreeletCursor,
        level: u32,
        index: u64,
        c: &mut RayCounters,
    ) -> Option<TreeletCursor> {
        let t = self.root_of[level as usize & crate::kdtree::core::MAX_LEVELS];
        if t == u32::MAX {
            return Some(TreeletCursor {
                local: 2 * parent.local + 1 + (index & 1) as u32,
                ..parent
            });
        }
        // A new treelet: its address, and one MMU request (the bits of its pages).
        let rt = &self.rt[t as usize];
        let base = rt.record_offset(index) as usize;
        let last = base + rt.layout.record as usize - 1;
        c.mmu_requests += 1;
        if !(base / PAGE..=last / PAGE).all(|p| self.pages.is_present(p)) {
            c.mmu_misses += 1;
            return None;
        }
        Some(TreeletCursor {
            base,
            local: 0,
            level: t,
        })
    }

    #[inline(always)]
    fn node(
        &self,
        at: TreeletCursor,
        _level: u32,
        _index: u64,
        _: &mut RayCounters,
    ) -> Option<[f32; 2]> {
        let vs = T::TYPE.size();
        let o = at.base + RECORD_HEAD + at.local as usize * vs;
        if vs == 1 {
            return Some(self.code_ranges[self.bytes[o] as usize]);
        }
        Some(self.quant.read(&self.bytes[o..o + vs], vs))
    }

    #[inline(always)]
    fn corners(
        &self,
        leaf: &Leaf<TreeletCursor>,
        cell: [u32; 3],
        _: &mut RayCounters,
    ) -> Option<CellCorners> {
        let rt = &self.rt[leaf.at.level as usize];
        let first = self.block_first(rt, leaf.parts.map(|x| x as u64));
        let q: [usize; 3] = std::array::from_fn(|a| (cell[a] as u64 - first[a]) as usize);
        Some(self.cell_corners(leaf.at.base, rt, q))
    }

    #[inline(always)]
    fn leaf(
        &self,
        s: &Schedule,
        leaf: &Leaf<TreeletCursor>,
        w: &mut LeafWork<'_>,
    ) -> Result<(), MissingData> {
        let rt = &self.rt[leaf.at.level as usize];
        if rt.finest {
            // The cells of the leaf, corners from the treelet's block.
            return test_leaf_cells(s, self, leaf, w);
        }
        // A cell of a coarser level of detail: its stored range, then the solver on the box.
        let [mn, mx] = self
            .node(leaf.at, leaf.level, leaf.index, w.c)
            .ok_or(MissingData)?;
        if !w.query.any_in(mn, mx) {
            return Ok(());
        }
        let p = leaf.parts.map(|x| x as u64);
        let (corners, lo, hi) = self.lod_cell(&leaf.at, rt, p);
        if (0..3).any(|a| hi[a] <= lo[a]) || !crate::cell::corners_span(&corners, w.query) {
            return Ok(());
        }
        w.c.cells += 1;
        let mapped = ray_in_box(w.ray, lo, hi);
        if let Some((t, iso)) = intersect_cell_query(&mapped, [0, 0, 0], &corners, w.query) {
            w.c.cell_hits += 1;
            w.best.offer(t, leaf.parts, iso);
        }
        Ok(())
    }
}

fn lock<X>(m: &Mutex<X>) -> std::sync::MutexGuard<'_, X> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Shared {
    /// Make the pages of `runs` present; the cache checks each page against its CRC as it
    /// reads it (a page failing is a [`crate::ooc::LoadError::Corrupt`] naming the file).
    fn load(&self, runs: &[std::ops::Range<usize>]) -> Result<(), LoadError> {
        for r in runs {
            self.cache.load_range(r.clone())?;
        }
        Ok(())
    }

    /// The page runs covering the records of `ids` (sorted) at level `t`, adjacent pages merged.
    fn runs(&self, t: usize, ids: &[u64]) -> Vec<std::ops::Range<usize>> {
        let l = &self.rt[t].layout;
        let mut runs: Vec<std::ops::Range<usize>> = Vec::new();
        for &id in ids {
            let o = l.record_offset(id) as usize;
            let r = o / PAGE..(o + l.record as usize - 1) / PAGE + 1;
            match runs.last_mut() {
                Some(last) if r.start <= last.end => last.end = last.end.max(r.end),
                _ => runs.push(r),
            }
        }
        runs
    }

    /// The children to load below the treelets `ids` of level `t`: both children of every
    /// bottom node whose range holds an iso-value.
    fn children(&self, t: usize, ids: &[u64], query: &Query) -> Vec<u64> {
        let rt = &self.rt[t];
        let vs = self.header.geometry.voxel.size();
        let h = rt.layout.height;
        let bytes = self.cache.file().bytes(0..self.cache.file().len());
        let mut out = Vec::new();
        for &id in ids {
            let base = rt.layout.record_offset(id) as usize;
            for j in 0..(1u64 << (h - 1)) {
                let o = base + RECORD_HEAD + heap_index(h - 1, j) * vs;
                let [mn, mx] = self.header.quant.read(&bytes[o..o + vs], vs);
                if query.any_in(mn, mx) {
                    let b = (id << (h - 1)) + j;
                    out.push(2 * b);
                    out.push(2 * b + 1);
                }
            }
        }
        out
    }
}

/// The treelet part of the loader's sweep ([`crate::ooc::Sweeper`] runs it): the treelets each
/// level needs (both children of every bottom node whose range holds an iso-value), their
/// pages, the budget, and loading them in file order.
struct TreeletSweep {
    shared: Arc<Shared>,
    /// The treelets of the level complete last.
    current: Vec<u64>,
    /// Pages of the treelets of the levels so far.
    pages: u64,
}

impl SweepStep<Query> for TreeletSweep {
    fn begin(&mut self, _query: &Query) {
        self.current = vec![0];
        self.pages = self
            .shared
            .runs(0, &self.current)
            .iter()
            .map(|r| r.len() as u64)
            .sum::<u64>();
    }

    fn level(&mut self, level: u32, query: &Query, sweep: &Sweep<'_>) -> StepOutcome {
        let sh = &*self.shared;
        let t = level as usize - 1;
        let pages = self.pages;
        let next = sh.children(t, &self.current, query);
        let runs = sh.runs(t + 1, &next);
        let new_pages: u64 = runs.iter().map(|r| r.len() as u64).sum();
        {
            let mut r = lock(&sh.report);
            r.treelets.push(next.len() as u64);
            r.pages = pages + new_pages;
            r.bytes = (pages + new_pages) * PAGE as u64;
        }
        if let Some(b) = sh.budget {
            if (pages + new_pages) * PAGE as u64 > b {
                return StepOutcome::Failed(format!(
                    "the working set needs {} MiB up to level {}, more than the {} MiB \
                     budget: rendering stays at {} levels of detail",
                    ((pages + new_pages) * PAGE as u64) >> 20,
                    t + 1,
                    b >> 20,
                    t + 1
                ));
            }
        }
        self.pages += new_pages;
        lock(&sh.needed).push(next.clone());
        // Load in file order, in runs, checking between runs for a new query. The runs of
        // the next window are announced to the operating system first, so that it has
        // several reads in flight while this thread copies the current ones.
        let file = sh.cache.file();
        let chunks: Vec<&[std::ops::Range<usize>]> = runs.chunks(64).collect();
        let announce = |c: &[std::ops::Range<usize>]| {
            for r in c {
                let _ = file.will_need(r.clone());
            }
        };
        if let Some(c) = chunks.first() {
            announce(c);
        }
        for (k, chunk) in chunks.iter().enumerate() {
            if sweep.is_stale() {
                return StepOutcome::Abandoned;
            }
            if let Some(c) = chunks.get(k + 1) {
                announce(c);
            }
            if let Err(e) = sh.load(chunk) {
                return StepOutcome::Failed(e.to_string());
            }
        }
        self.current = next;
        StepOutcome::Complete
    }
}

impl<T: Voxel> Accelerator for Treelet<T> {
    fn name(&self) -> &'static str {
        "treelet"
    }

    fn dims(&self) -> [usize; 3] {
        self.geometry().dims.map(|d| d as usize)
    }

    fn spacing(&self) -> [f32; 3] {
        Treelet::spacing(self)
    }

    fn memory(&self) -> MemoryReport {
        let sh = &self.shared;
        MemoryReport {
            structure_bytes: (sh.checked_pages * 4 + sh.cache.pages().byte_size()) as u64,
            voxel_bytes: sh.cache.pages().count_present() as u64 * PAGE as u64,
            disk_bytes: Some(self.geometry().file_len),
        }
    }

    fn prepare(&mut self, query: &Query) -> Result<PrepareReport, StructureError> {
        let start = Instant::now();
        let sh = &*self.shared;
        self.query = *query;
        // The sweeper stops the running sweep and waits until it has stopped; the top treelet
        // is loaded before anything is traced; then the sweeper hands the loader the new query.
        self.loader
            .prepare(*query, || -> Result<(), StructureError> {
                let top = sh.runs(0, &[0]);
                let top_pages = top.iter().map(|r| r.len() as u64).sum::<u64>();
                *lock(&sh.report) = Swept {
                    treelets: vec![1],
                    pages: top_pages,
                    bytes: top_pages * PAGE as u64,
                };
                *lock(&sh.needed) = vec![vec![0]];
                sh.load(&top)?;
                sh.frame_levels.store(1, Ordering::Release);
                Ok(())
            })?;
        Ok(PrepareReport {
            seconds: start.elapsed().as_secs_f64(),
        })
    }

    fn query(&self) -> &Query {
        &self.query
    }

    fn intersect<S: Stats>(&self, ray: &Ray, stats: &mut S) -> Outcome {
        let mut c = RayCounters::default();
        let (best, t) = self.walk(ray, &mut c, false);
        stats.record(&c);
        let Ok(best) = best else {
            return Outcome::Missing;
        };
        let rt = &self.shared.rt[t];
        if rt.finest {
            return best.outcome(ray, |cell, p| self.finest_normal(cell, p));
        }
        match best.get() {
            None => Outcome::Miss,
            Some((th, cell, iso_index)) => {
                let position = ray.at(th);
                Outcome::Hit(Hit {
                    t: th,
                    cell,
                    lod: (self.shared.rt.len() - 1 - t) as u8,
                    iso_index,
                    position,
                    normal: self.lod_normal(t, cell, position),
                })
            }
        }
    }

    fn occluded<S: Stats>(&self, ray: &Ray, stats: &mut S) -> Visibility {
        let mut c = RayCounters::default();
        let (best, _) = self.walk(ray, &mut c, true);
        stats.record(&c);
        match best {
            Ok(b) if b.found() => Visibility::Occluded,
            Ok(_) => Visibility::Clear,
            Err(MissingData) => Visibility::Missing,
        }
    }

    fn out_of_core(&self) -> Option<&dyn OutOfCore> {
        Some(self)
    }

    fn levels_of_detail(&self) -> Option<&dyn LevelsOfDetail> {
        Some(self)
    }
}

impl<T: Voxel> LevelsOfDetail for Treelet<T> {
    fn levels(&self) -> u32 {
        Treelet::levels(self)
    }

    fn lod(&self) -> Lod {
        let levels = Treelet::levels(self);
        match self.shared.cap.load(Ordering::Relaxed) {
            cap if cap < levels => Lod::Level((levels - cap).min(255) as u8),
            _ => Lod::Full,
        }
    }

    /// `Level(L)` traces the `levels - L` coarsest levels (at least the top one); treelet has
    /// no footprint rule.
    fn set_lod(&self, lod: Lod) -> Result<(), StructureError> {
        let levels = Treelet::levels(self);
        match lod {
            Lod::Full | Lod::Level(0) => self.set_level_cap(None),
            Lod::Level(l) => self.set_level_cap(Some(levels.saturating_sub(l as u32).max(1))),
            Lod::Footprint { .. } => {
                return Err(StructureError::Invalid(
                    "treelet has levels of detail but no footprint rule (use --lod)".into(),
                ))
            }
        }
        Ok(())
    }
}

impl<T: Voxel> OutOfCore for Treelet<T> {
    fn residency(&self) -> Residency {
        let sh = &self.shared;
        let levels = sh.rt.len() as u32;
        let loaded = self.loader.levels_done();
        let r = lock(&sh.report);
        Residency {
            complete: loaded >= levels,
            loaded_bytes: sh.cache.pages().count_present() as u64 * PAGE as u64,
            // The sweep is over once the last level is complete.
            needed_bytes: (loaded >= levels).then_some(r.bytes),
            lod_loaded: loaded.min(255) as u8,
            lod_levels: levels.min(255) as u8,
        }
    }

    fn frame_start(&self) {
        let sh = &self.shared;
        sh.frame_levels
            .store(self.loader.levels_done().max(1), Ordering::Release);
    }

    fn load_error(&self) -> Option<String> {
        self.loader.error()
    }

    fn io_trace(&self) -> &IoTrace {
        self.shared.cache.trace()
    }

    fn wait_complete(&self, timeout: Duration) -> bool {
        if !self.loader.wait_complete(timeout) {
            return false;
        }
        self.frame_start();
        true
    }
}

/// The catalog's entry for [`Treelet`].
pub struct TreeletKind;

impl crate::catalog::Structure for TreeletKind {
    const DESCRIPTOR: crate::catalog::Descriptor = crate::catalog::Descriptor {
        name: "treelet",
        summary: "Friedrich et al. 2007: LOD, treelets in a page file, a breadth-first loader",
        file: Some(crate::catalog::FileKind {
            magic: MAGIC,
            extension: "treelet",
        }),
        out_of_core: true,
        params: &[
            crate::catalog::ParamDoc {
                key: "height",
                default: "9",
                help: "kd-tree levels per treelet (3 to 12; the paper's best is 9)",
            },
            crate::catalog::ParamDoc {
                key: "layout",
                default: "paper",
                help: "paper (leaves are cells, whole records per page) or compact \
                       (leaves of 2³ cells, records back to back)",
            },
        ],
        variants: &[
            crate::catalog::Variant {
                label: "h3",
                params: "height=3",
                budget_bytes: None,
                from_file: false,
            },
            crate::catalog::Variant {
                label: "compact",
                params: "height=4,layout=compact",
                budget_bytes: None,
                from_file: false,
            },
        ],
        max_samples: None,
    };
    type Accel<T: Voxel> = Treelet<T>;
    fn write_file<T: Voxel>(
        volume: &Volume<T>,
        out: &Path,
        s: &crate::catalog::Settings,
    ) -> Result<crate::catalog::Written, StructureError> {
        let d = TreeletParams::default();
        let layout = match s.params.raw("layout") {
            None => d.layout,
            Some("paper") => Layout::Paper,
            Some("compact") => Layout::Compact,
            Some(other) => {
                return Err(StructureError::Invalid(format!(
                    "parameter `layout`: `{other}` is neither paper nor compact"
                )))
            }
        };
        let p = TreeletParams {
            height: s.params.get("height", d.height)?,
            layout,
        };
        let mut options = BuildOptions {
            progress: s.progress,
            ..BuildOptions::default()
        };
        if let Some(b) = s.build_budget_bytes {
            options.budget_bytes = b;
        }
        let r = build(volume, p, out, options)?;
        let levels: Vec<String> = r.treelets.iter().map(|n| n.to_string()).collect();
        Ok(crate::catalog::Written {
            seconds: r.total_seconds,
            bytes: r.disk_bytes,
            detail: format!(
                "height {}, {} layout, {} levels of treelets ({}), {:.2}× the raw volume; \
                 {:.1} MB/s of raw voxels; LOD {:.2} s, ranges {:.2} s, treelets {:.2} s; \
                 planned memory {:.1} MB",
                p.height,
                p.layout,
                r.treelets.len(),
                levels.join(" / "),
                r.disk_bytes as f64 / r.raw_bytes as f64,
                r.raw_bytes as f64 / 1e6 / r.total_seconds.max(1e-9),
                r.lod_seconds,
                r.ranges_seconds,
                r.write_seconds,
                r.planned_memory as f64 / 1e6
            ),
        })
    }
    fn file_voxel(path: &Path) -> Result<crate::volume::VoxelType, StructureError> {
        Ok(layout::read_header(path)?.geometry.voxel)
    }
    fn open_file<T: Voxel>(
        path: &Path,
        s: &crate::catalog::Settings,
    ) -> Result<Treelet<T>, StructureError> {
        Treelet::open(
            path,
            TreeletOptions {
                budget_bytes: s.budget_bytes,
            },
        )
    }
}

#[cfg(test)]
mod tests {
    use super::build::lod_levels;
    use super::*;
    use crate::accel::NoStats;
    use crate::cell::trilinear;
    use crate::reference::Reference;
    use proptest::prelude::*;

    fn open_temp<T: Voxel>(v: &Volume<T>, height: u32, layout: Layout) -> Treelet<T> {
        open_with(v, height, layout, TreeletOptions::default())
    }

    fn open_with<T: Voxel>(
        v: &Volume<T>,
        height: u32,
        layout: Layout,
        options: TreeletOptions,
    ) -> Treelet<T> {
        let dir = tempfile::tempdir().unwrap();
        Treelet::build_and_open(
            v,
            TreeletParams { height, layout },
            &dir.path().join("t.treelet"),
            options,
        )
        .unwrap()
    }

    /// A volume with structure at several scales, so coarse levels differ from fine ones.
    fn test_volume(dims: [usize; 3], seed: u64) -> Volume<u8> {
        let mut state = seed | 1;
        let mut noise = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state % 64) as f32
        };
        let n: Vec<f32> = (0..dims.iter().product::<usize>())
            .map(|_| noise())
            .collect();
        Volume::from_fn(dims, |i, j, k| {
            let smooth =
                100.0 + 80.0 * ((i as f32 * 0.4).sin() * (j as f32 * 0.3 + k as f32 * 0.2).cos());
            (smooth + n[i + dims[0] * (j + dims[1] * k)]).clamp(0.0, 255.0) as u8
        })
        .unwrap()
    }

    /// Rays through the volume from all sides.
    fn rays(dims: [usize; 3], n: usize, seed: u64) -> Vec<Ray> {
        let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        let mut r = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f32 / (1u64 << 53) as f32
        };
        let size = Vec3::new(dims[0] as f32, dims[1] as f32, dims[2] as f32);
        (0..n)
            .map(|_| {
                let target = Vec3::new(r(), r(), r()) * (size - 1.0);
                let dir = Vec3::new(r() - 0.5, r() - 0.5, r() - 0.5).normalize_or(Vec3::Z);
                Ray::infinite(target - dir * size.length(), dir)
            })
            .collect()
    }

    /// The treelets the quantized merged ranges say a query needs, computed by brute force:
    /// a node's range is every sample of every level of detail (and of the original data) at
    /// or below it, over the node's box.
    fn predicted(v: &Volume<u8>, g: &Geometry, q: &Query) -> Vec<Vec<u64>> {
        let s = &g.schedule;
        let (lo, hi) = v.value_range();
        let lods = lod_levels(v, g, (lo.to_f32(), hi.to_f32()), false);
        let quant = Quant::new(g.voxel, lo.to_f32(), hi.to_f32());
        let range_of = |t_from: usize, level: u32, index: u64| -> [f32; 2] {
            let (clo, chi) = s.node_cells(level as usize, index);
            let (mut mn, mut mx) = (f32::INFINITY, f32::NEG_INFINITY);
            if (0..3).any(|a| clo[a] >= chi[a]) {
                return [mn, mx];
            }
            for k in clo[2]..=chi[2] {
                for j in clo[1]..=chi[1] {
                    for i in clo[0]..=chi[0] {
                        let x = v.get(i as usize, j as usize, k as usize).to_f32();
                        mn = mn.min(x);
                        mx = mx.max(x);
                    }
                }
            }
            for lod in &lods[t_from.min(lods.len())..] {
                for (idx, &val) in lod.values.iter().enumerate() {
                    let p = [
                        idx % lod.samples[0],
                        (idx / lod.samples[0]) % lod.samples[1],
                        idx / (lod.samples[0] * lod.samples[1]),
                    ];
                    let inside =
                        (0..3).all(|a| (clo[a]..=chi[a]).contains(&lod.positions[a][p[a]]));
                    if inside {
                        mn = mn.min(val.to_f32());
                        mx = mx.max(val.to_f32());
                    }
                }
            }
            let mut b = [0u8; 1];
            quant.write(mn, mx, &mut b);
            quant.read(&b, 1)
        };
        let mut out = vec![vec![0u64]];
        for t in 0..g.levels.len() - 1 {
            let l = &g.levels[t];
            let mut next = Vec::new();
            for &id in &out[t] {
                for j in 0..(1u64 << (l.height - 1)) {
                    let b = (id << (l.height - 1)) + j;
                    let [mn, mx] = range_of(t, l.bottom(), b);
                    if q.any_in(mn, mx) {
                        next.extend([2 * b, 2 * b + 1]);
                    }
                }
            }
            out.push(next);
        }
        out
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        /// The loader loads exactly the treelets the quantized min/max predicts, and nothing
        /// else; with everything loaded the hits are the reference's.
        #[test]
        fn loads_exactly_the_predicted_treelets(
            dims in [3usize..24, 3usize..24, 3usize..24],
            seed in any::<u64>(),
            height in 3u32..6,
            compact in any::<bool>(),
            iso in 20f32..230.0,
        ) {
            let v = test_volume(dims, seed);
            let layout = if compact { Layout::Compact } else { Layout::Paper };
            let mut t = open_temp(&v, height, layout);
            let q = Query::single(iso);
            t.prepare(&q).unwrap();
            prop_assert!(t.wait_complete(Duration::from_secs(30)));
            let want = predicted(&v, t.geometry(), &q);
            prop_assert_eq!(&t.needed_treelets(), &want);
            let g = t.geometry().clone();
            let mut pages = std::collections::BTreeSet::new();
            for (lev, ids) in want.iter().enumerate() {
                for &id in ids {
                    prop_assert!(t.is_loaded(lev, id), "level {} treelet {} not loaded", lev, id);
                    let l = &g.levels[lev];
                    let o = l.record_offset(id) as usize;
                    pages.extend(o / PAGE..=(o + l.record as usize - 1) / PAGE);
                }
            }
            prop_assert_eq!(t.shared.cache.pages().count_present(), pages.len(), "pages beyond the needed ones");
            let mut r = Reference::new(Arc::new(v.clone()));
            r.prepare(&q).unwrap();
            for ray in rays(dims, 64, seed) {
                prop_assert_eq!(t.intersect(&ray, &mut NoStats), r.intersect(&ray, &mut NoStats));
            }
        }

        /// A hit at a coarser level of detail lies in its LOD cell, on that level's surface.
        #[test]
        fn lod_hits_lie_on_their_level(
            dims in [6usize..28, 6usize..28, 6usize..28],
            seed in any::<u64>(),
            height in 3u32..5,
            iso in 60f32..200.0,
        ) {
            let v = test_volume(dims, seed);
            let mut t = open_temp(&v, height, Layout::Paper);
            let q = Query::single(iso);
            t.prepare(&q).unwrap();
            prop_assert!(t.wait_complete(Duration::from_secs(30)));
            let g = t.geometry().clone();
            let (lo, hi) = v.value_range();
            let lods = lod_levels(&v, &g, (lo.to_f32(), hi.to_f32()), false);
            let levels = t.levels();
            for cap in 1..levels {
                t.set_level_cap(Some(cap));
                t.frame_start();
                let lod = (levels - cap) as u8;
                for ray in rays(dims, 64, seed ^ cap as u64) {
                    let Outcome::Hit(h) = t.intersect(&ray, &mut NoStats) else { continue };
                    prop_assert_eq!(h.lod, lod);
                    let l = &lods[cap as usize - 1];
                    let p = h.cell.map(|x| x as usize);
                    let box_lo: [f32; 3] = std::array::from_fn(|a| l.positions[a][p[a]] as f32);
                    let box_hi: [f32; 3] = std::array::from_fn(|a| l.positions[a][p[a] + 1] as f32);
                    let mut corners = [0f32; 8];
                    for (c, x) in corners.iter_mut().enumerate() {
                        *x = l.get([(p[0] + (c & 1)) as u64, (p[1] + ((c >> 1) & 1)) as u64, (p[2] + ((c >> 2) & 1)) as u64]).to_f32();
                    }
                    let u: [f64; 3] = std::array::from_fn(|a| {
                        ((h.position[a] - box_lo[a]) / (box_hi[a] - box_lo[a])) as f64
                    });
                    prop_assert!(u.iter().all(|&x| (-1e-3..=1.0 + 1e-3).contains(&x)), "hit {:?} outside its cell {:?}..{:?}", h.position, box_lo, box_hi);
                    let f = trilinear(&corners, u.map(|x| x.clamp(0.0, 1.0)));
                    prop_assert!((f - iso as f64).abs() < 0.05, "field {} at a hit for iso {}", f, iso);
                }
            }
            // A coarse level may smooth the surface away, so hits are not required here; the
            // next test checks that they exist where they must.
        }
    }

    /// Every level of detail of a large sphere shows the sphere, but the coarsest: there the
    /// Gaussian (σ = 10 voxels) has flattened the peak below the iso-value.
    #[test]
    fn every_level_of_detail_renders_the_sphere() {
        let dims = [41, 37, 45];
        let c = Vec3::new(20.0, 18.0, 22.0);
        let v = Volume::<u8>::from_fn(dims, |i, j, k| {
            let d = (Vec3::new(i as f32, j as f32, k as f32) - c).length();
            (255.0 - 8.0 * d).clamp(0.0, 255.0) as u8
        })
        .unwrap();
        let mut t = open_temp(&v, 4, Layout::Paper);
        t.prepare(&Query::single(128.0)).unwrap();
        assert!(t.wait_complete(Duration::from_secs(30)));
        let levels = t.levels();
        assert!(levels >= 3, "{levels} levels");
        for cap in 1..=levels {
            t.set_level_cap(Some(cap));
            t.frame_start();
            let mut hits = 0;
            for ray in rays(dims, 100, 4) {
                let ray = Ray::infinite(ray.origin, (c - ray.origin).normalize());
                if let Outcome::Hit(h) = t.intersect(&ray, &mut NoStats) {
                    assert_eq!(h.lod as u32, levels - cap);
                    // The sphere of radius 15.9 (coarser levels blur it a little).
                    let r = (h.position - c).length();
                    assert!((r - 15.9).abs() < 4.0, "level cap {cap}: radius {r}");
                    hits += 1;
                }
            }
            if cap == 1 {
                assert_eq!(hits, 0, "the top level's samples are all below 128");
            } else {
                assert!(
                    hits >= 95,
                    "level cap {cap}: {hits} of 100 rays at the centre hit"
                );
            }
        }
    }

    #[test]
    fn record_offsets_without_division_match_the_layout() {
        let v = test_volume([40, 33, 29], 1);
        for (h, layout) in [
            (3, Layout::Paper),
            (5, Layout::Paper),
            (9, Layout::Paper),
            (4, Layout::Compact),
        ] {
            let t = open_temp(&v, h, layout);
            for rt in &t.shared.rt {
                let l = &rt.layout;
                let ids =
                    (0..l.count.min(5000)).chain([l.count - 1, (1 << 40) + 12345, (1 << 40) - 1]);
                for id in ids {
                    assert_eq!(
                        rt.record_offset(id),
                        l.record_offset(id),
                        "id {id} of {l:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn changing_the_query_keeps_what_is_loaded_and_loads_the_union() {
        let dims = [30, 22, 17];
        let v = test_volume(dims, 5);
        let mut t = open_temp(&v, 4, Layout::Paper);
        let mut r = Reference::new(Arc::new(v.clone()));
        let a = Query::single(90.0);
        t.prepare(&a).unwrap();
        assert!(t.wait_complete(Duration::from_secs(30)));
        let after_a = t.shared.cache.pages().count_present();
        let both = Query::new(&[90.0, 170.0]).unwrap();
        t.prepare(&both).unwrap();
        assert!(t.wait_complete(Duration::from_secs(30)));
        let after_both = t.shared.cache.pages().count_present();
        assert!(after_both >= after_a);
        assert_eq!(t.needed_treelets(), predicted(&v, t.geometry(), &both));
        r.prepare(&both).unwrap();
        for ray in rays(dims, 200, 9) {
            assert_eq!(
                t.intersect(&ray, &mut NoStats),
                r.intersect(&ray, &mut NoStats)
            );
        }
        // Back to the first query: nothing more to read.
        let reads = t.io_stats().reads;
        t.prepare(&a).unwrap();
        assert!(t.wait_complete(Duration::from_secs(30)));
        assert_eq!(t.io_stats().reads, reads);
    }

    #[test]
    fn a_budget_below_the_working_set_stops_loading_with_an_error() {
        let dims = [40, 40, 40];
        let v = test_volume(dims, 3);
        let mut t = open_with(
            &v,
            3,
            Layout::Paper,
            TreeletOptions {
                budget_bytes: Some(2 * PAGE as u64),
            },
        );
        t.prepare(&Query::single(120.0)).unwrap();
        assert!(!t.wait_complete(Duration::from_secs(30)));
        let e = t.load_report().error.expect("an error");
        assert!(e.contains("budget"), "{e}");
        assert!(!t.residency().complete);
        // Rendering goes on at the levels loaded.
        t.frame_start();
        for ray in rays(dims, 50, 1) {
            if let Outcome::Hit(h) = t.intersect(&ray, &mut NoStats) {
                assert!(h.lod > 0);
            }
        }
    }

    fn build_file(dir: &Path) -> std::path::PathBuf {
        let v = test_volume([19, 14, 11], 2);
        let path = dir.join("x.treelet");
        build(
            &v,
            TreeletParams {
                height: 3,
                layout: Layout::Paper,
            },
            &path,
            BuildOptions::default(),
        )
        .unwrap();
        path
    }

    fn open_error(path: &Path) -> String {
        match Treelet::<u8>::open(path, TreeletOptions::default()) {
            Ok(_) => panic!("{} opened", path.display()),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn bad_files_give_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let path = build_file(dir.path());
        let good = std::fs::read(&path).unwrap();
        let g = layout::read_header(&path).unwrap().geometry;
        let bad = dir.path().join("bad.treelet");
        // Truncated at every section boundary and inside sections.
        let mut cuts = vec![0, 7, 100, PAGE - 1, PAGE, g.data_offset as usize];
        cuts.extend(g.levels.iter().map(|l| l.offset as usize + 1));
        cuts.push(good.len() - 1);
        for cut in cuts {
            std::fs::write(&bad, &good[..cut]).unwrap();
            let e = open_error(&bad);
            assert!(
                e.contains("shorter") || e.contains("truncated"),
                "cut at {cut}: {e}"
            );
        }
        // A flipped header byte fails the header checksum; with the checksum made to match,
        // each field is still checked against the layout the dims and height imply.
        for (at, why) in [
            (0, "magic"),
            (8, "version"),
            (20, "checksum"),
            (110, "checksum"),
        ] {
            let mut b = good.clone();
            b[at] ^= 0x5A;
            std::fs::write(&bad, &b).unwrap();
            let e = open_error(&bad);
            assert!(e.contains(why), "byte {at}: {e}");
        }
        let crc_at = PAGE - 4;
        for (at, why) in [
            (12, "voxel type"),
            (13, "layout"),
            (15, "height"),
            (20, "dims"),
            (72, "layout does not match"),
            (96 + 16, "level 0"),
            (96 + 64 + 32, "level 1"),
        ] {
            let mut b = good.clone();
            b[at] ^= 0x5A;
            let crc = crc32fast::hash(&b[..crc_at]);
            b[crc_at..PAGE].copy_from_slice(&crc.to_le_bytes());
            std::fs::write(&bad, &b).unwrap();
            let e = open_error(&bad);
            assert!(e.contains(why), "byte {at}: {e}");
        }
        // The checksum table.
        let mut b = good.clone();
        b[PAGE + 3] ^= 1;
        std::fs::write(&bad, &b).unwrap();
        assert!(open_error(&bad).contains("checksum table"));
        // Wrong voxel type.
        let e = match Treelet::<u16>::open(&path, TreeletOptions::default()) {
            Ok(_) => panic!("opened as u16"),
            Err(e) => e.to_string(),
        };
        assert!(e.contains("u8"), "{e}");
        // A flipped byte in every data page: the page is refused when it is loaded, never
        // used (the top treelet's page fails `prepare`, any other stops the loader).
        let pages = (g.data_offset as usize..good.len()).step_by(PAGE);
        let (mut refused, mut total) = (0, 0);
        for (n, page) in pages.enumerate() {
            total += 1;
            let mut b = good.clone();
            b[page + (n * 37) % PAGE] ^= 0x10;
            std::fs::write(&bad, &b).unwrap();
            let mut t = Treelet::<u8>::open(&bad, TreeletOptions::default()).unwrap();
            // An iso-value range that needs every treelet.
            let q = Query::new(&[1.0, 60.0, 120.0, 180.0, 240.0]).unwrap();
            match t.prepare(&q) {
                Err(e) => {
                    assert!(e.to_string().contains("checksum"), "{e}");
                    refused += 1;
                }
                Ok(_) => {
                    let done = t.wait_complete(Duration::from_secs(30));
                    let report = t.load_report();
                    let needed_page = t.needed_treelets().iter().enumerate().any(|(lev, ids)| {
                        let l = &g.levels[lev];
                        ids.iter().any(|&id| {
                            let o = l.record_offset(id) as usize;
                            (o..o + l.record as usize).contains(&(page + (n * 37) % PAGE))
                        })
                    });
                    if needed_page {
                        assert!(!done, "page {n} corrupted but loading completed");
                        assert!(report.error.unwrap().contains("checksum"));
                        refused += 1;
                    }
                }
            }
        }
        assert!(
            refused > total / 2,
            "only {refused} of {total} corrupted pages were refused"
        );
        // Not a treelet file.
        std::fs::write(&bad, vec![7u8; 3 * PAGE]).unwrap();
        assert!(open_error(&bad).contains("not a treelet file"));
    }
}
