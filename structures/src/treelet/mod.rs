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
//! * **MMU request per treelet.** Entering a treelet computes its address once (in either
//!   walk; [`crate::kdtree::NodeSource::enter`] in the generic one) and tests the bit of each
//!   page it covers (counted in `mmu_requests`); the nodes inside are read with no further
//!   check. A treelet within the loaded levels is always present; a failed test would end the
//!   ray as missing.
//! * **The traversal** (`specialised.rs`, [`Walk::Specialised`], the default). The paper
//!   removes the leaf test from the inner loop because a treelet's height is known. Our walk
//!   stays in one treelet at a time: the treelet's address, level, end level and block origin
//!   are set once when it is entered (with its one MMU request), a node is its heap position
//!   in the treelet, and a node is culled by one table load (`u8`: whether each of the 256
//!   node codes holds an iso-value, set by `prepare`). What remains per node is a compare of
//!   its level with the treelet's end level in a register (no `root_of` lookup, no cursor per
//!   pending entry), the test that sends the walk to a child treelet or to the leaves.
//!   Packets of rays take the same walk (`specialised/packet.rs`: the kd-tree family's packet walk over
//!   the treelets, one MMU check per treelet per packet, a subtree one ray still needs handed
//!   to that ray's specialised walk). [`Walk::Generic`] (`walk=generic`) traces the same file
//!   with the kd-tree walk all kd-tree structures share (`kdtree::walk::walk_to`, its packet
//!   form `kdtree::packet::walk_packet_to`; `walk.rs`); the two give the same hits and
//!   counters (`tests.rs`), and the conformance suite checks both, single rays and packets.
//! * **The loader thread** is an [`crate::ooc::Sweeper`] (its handshake with `prepare` and
//!   the publication of complete levels are checked under loom, `structures/tests/loom.rs`);
//!   what treelet plugs in is the step of one level (`loader.rs`: the children of the bottom
//!   nodes whose ranges hold an iso-value, their pages, the budget, the reads in file order).
//! * **The loaded-levels counter.** The loader raises an atomic count of complete levels; the
//!   render threads read it at [`OutOfCore::frame_start`] (and when
//!   [`OutOfCore::wait_complete`] succeeds), so every ray of a frame uses the same level of
//!   detail, as in the paper. [`Treelet::set_level_cap`] limits the levels traversed (images
//!   of each LOD level).
//! * **Iso-value changes.** [`Accelerator::prepare`] loads the top treelet, sets the new query
//!   and restarts the sweep; loaded pages stay (within the budget); several iso-values load
//!   the union.
//! * **Memory.** Without a budget loaded pages are never evicted: the paper loads the whole
//!   working set. With a budget ([`TreeletOptions::budget_bytes`], `--memory`) the loader stops
//!   before a level whose working set (of the current query) would exceed it and reports an
//!   error; rendering goes on at the levels loaded. Pages of iso-values no longer queried are
//!   evicted to make room, least recently queried first: every `prepare` starts an epoch of
//!   the cache, the sweep notes each page the current query needs in it (loaded or found
//!   present), and the cache evicts only pages of earlier epochs
//!   ([`crate::ooc::CacheConfig::keep_epoch`]), so no page a ray of the current query reads is
//!   evicted. So a long session stays within the budget; an iso-value asked for again after
//!   its pages went is loaded again.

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
//! * The two walks (issue 19; `treelet_figures -- rm 512 16 15`, thread CPU time, a machine
//!   loaded to 10 runnable threads on 2 cores): specialised 998 k / 289 k rays/s (`rm` 512³
//!   overview / zoom), generic 996 k / 289 k: the same. Both are 1.04× / 0.87× `kdtree` and
//!   1.53× / 1.78× `wald`. The per-node work the specialised walk removes (the `root_of`
//!   lookup, the cursor in every pending entry, the range decode) is not what a node costs
//!   here: in `perf` the walk's time sits on the loads of node codes and the branches on them
//!   (cull, near/far), which both walks have; the test of a node's level against a register
//!   costs no more than the generic walk's test against the leaf level.
//! * Packets and single rays (`render --repeat 5 --threads 1`, `rm` 512³ file fully loaded,
//!   overview / zoom, medians of 3 interleaved runs): specialised packets 1.90 M / 655 k
//!   rays/s, generic packets 1.95 M / 704 k (0.97× / 0.93×); specialised single rays 1.47 M /
//!   399 k, generic 1.40 M / 358 k (1.05× / 1.11×). Images byte-identical in all four. The
//!   paper's traversal gains a little for single rays and loses a little in packets; in a
//!   `perf` profile of the zoom packets 59 % of the time is in the walk (everything inlined
//!   into it) and 20 % in the cell solver; which step of the walk costs the packet
//!   difference was not measured. After the packet lane masks became SSE compares
//!   (`kdtree::packet::lanes_where!`; `render --repeat 3 --threads 1`, best of two rounds):
//!   specialised packets 2.35 M / 850 k, generic 2.30 M / 823 k (1.02× / 1.03×); single rays
//!   1.64 M / 428 k against 1.62 M / 409 k (1.01× / 1.05×).
//! * Since normals gather only the 32 samples they read ([`crate::cell::NormalBlock`]; `wald`
//!   read each of the 64 through its MMU), `wald` is 1.11–1.36× faster, and the ratios to it
//!   fell: single rays (`render --repeat 3 --threads 1`, best of 2, one series of all
//!   structures) treelet 1.43 M / 371 k, `kdtree` 1.54 M / 420 k, `wald` 989 k / 214 k:
//!   treelet 0.93× / 0.88× `kdtree` and 1.45× / 1.73× `wald`. The paper's ≈2× (§4.3) sets
//!   its frame rates against those Wald et al. published for their out-of-core system; here
//!   both structures run fully loaded on the same rays, and 2× is not reached.

mod accel;
pub mod build;
pub mod layout;
mod loader;
mod open;
mod shade;
mod specialised;
#[cfg(test)]
mod tests;
mod walk;

use std::path::Path;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

pub use self::build::{build, plan_memory, BuildOptions, BuildReport, TreeletParams};
use self::layout::Header;
pub use self::layout::{Geometry, Layout, Quant, HEIGHTS, MAGIC, PAGE};
use self::loader::Swept;
pub use self::walk::{TreeletCursor, View};
use crate::accel::{
    each_ray, Accelerator, BestHit, Hit, LevelsOfDetail, Lod, MemoryReport, OutOfCore, Outcome,
    PrepareReport, Query, Residency, Stats, StructureError, Visibility,
};
use crate::kdtree::{for_packets, MissingData, LANES};
use crate::ooc::{BlockingCache, IoStats, IoTrace, PageCrcs, Sweeper};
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

/// Which traversal rays take (the catalog's parameter `walk`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Walk {
    /// The paper's: specialised to the treelets (`specialised.rs`).
    #[default]
    Specialised,
    /// The kd-tree walk all kd-tree structures share, over the file as a `NodeSource`
    /// (`walk.rs`).
    Generic,
}

impl std::str::FromStr for Walk {
    type Err = StructureError;
    fn from_str(s: &str) -> Result<Walk, StructureError> {
        match s {
            "specialised" => Ok(Walk::Specialised),
            "generic" => Ok(Walk::Generic),
            other => Err(StructureError::Invalid(format!(
                "parameter `walk`: `{other}` is neither specialised nor generic"
            ))),
        }
    }
}

impl std::fmt::Display for Walk {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Walk::Specialised => "specialised",
            Walk::Generic => "generic",
        })
    }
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
    /// A paused loader (feature `fault-injection`, [`Treelet::hold_loading`]): the sweep waits
    /// before each level below the top while this is set.
    #[cfg(feature = "fault-injection")]
    hold: std::sync::atomic::AtomicBool,
}

/// The treelet structure over a file (see the module docs).
pub struct Treelet<T: Voxel> {
    shared: Arc<Shared>,
    /// kd level → treelet level whose root it is (`u32::MAX` if none).
    root_of: [u32; crate::kdtree::core::MAX_LEVELS + 1],
    /// The decoded range of every one-byte node code (`u8` volumes: 4-bit min and max).
    code_ranges: Box<[[f32; 2]; 256]>,
    /// Per kd level: the split axis and the shift of its split position (the specialised
    /// walk's [`crate::kdtree::Schedule::split`] without the schedule's tables).
    splits: [(u8, u8); crate::kdtree::core::MAX_LEVELS + 1],
    /// Per one-byte node code, whether its range holds an iso-value of the query (`u8`
    /// volumes; set by `prepare`): the specialised walk's cull test is one load.
    code_in_query: Box<[bool; 256]>,
    walk: Walk,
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

    /// The query rays answer for, and the node codes whose ranges hold one of its values.
    fn set_query(&mut self, query: Query) {
        self.query = query;
        for (code, slot) in self.code_in_query.iter_mut().enumerate() {
            let [mn, mx] = self.code_ranges[code];
            *slot = query.any_in(mn, mx);
        }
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

    /// Pause (`true`) or resume the loader's sweep (feature `fault-injection`, for tests that
    /// need frames rendered before the finer levels arrive): while held, the sweep waits before
    /// each level below the top (`prepare` still loads the top level, and a query change still
    /// stops the waiting sweep).
    #[cfg(feature = "fault-injection")]
    pub fn hold_loading(&self, hold: bool) {
        self.shared
            .hold
            .store(hold, std::sync::atomic::Ordering::SeqCst);
    }

    /// Traverse at most `cap` levels (`None`: all loaded); takes effect at the next frame.
    pub fn set_level_cap(&self, cap: Option<u32>) {
        self.shared
            .cap
            .store(cap.unwrap_or(u32::MAX).max(1), Ordering::Relaxed);
    }

    /// The traversal rays take from now on.
    pub fn set_walk(&mut self, walk: Walk) {
        self.walk = walk;
    }

    /// The traversal rays take.
    pub fn walk_kind(&self) -> Walk {
        self.walk
    }

    /// Reads made so far.
    pub fn io_stats(&self) -> IoStats {
        self.shared.cache.stats()
    }
}

fn lock<X>(m: &Mutex<X>) -> std::sync::MutexGuard<'_, X> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The catalog parameter `walk` (default: specialised).
fn walk_param(s: &crate::catalog::Settings) -> Result<Walk, StructureError> {
    s.params.raw("walk").map_or(Ok(Walk::default()), str::parse)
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
            crate::catalog::ParamDoc::new(
                "height",
                "9",
                "kd-tree levels per treelet (3 to 12; the paper's best is 9)",
            ),
            crate::catalog::ParamDoc::new(
                "layout",
                "paper",
                "paper (leaves are cells, whole records per page) or compact \
                 (leaves of 2³ cells, records back to back)",
            ),
            crate::catalog::ParamDoc::new(
                "walk",
                "specialised",
                "specialised (the paper's: one treelet at a time, one MMU check per \
                 treelet) or generic (the kd-tree walk kdtree and wald share); \
                 the same hits",
            ),
        ],
        variants: &[
            crate::catalog::Variant::params("h3", "height=3"),
            crate::catalog::Variant::params("compact", "height=4,layout=compact"),
            crate::catalog::Variant::params("generic", "walk=generic"),
            crate::catalog::Variant::params("h3-generic", "height=3,walk=generic"),
            crate::catalog::Variant::params(
                "compact-generic",
                "height=4,layout=compact,walk=generic",
            ),
        ],
        ..crate::catalog::Descriptor::DEFAULT
    };
    type Accel<T: Voxel> = Treelet<T>;
    fn write_file<T: Voxel>(
        volume: &Volume<T>,
        out: &Path,
        s: &crate::catalog::Settings,
    ) -> Result<crate::catalog::Written, StructureError> {
        let d = TreeletParams::default();
        let layout = s.params.either(
            "layout",
            d.layout,
            [("paper", Layout::Paper), ("compact", Layout::Compact)],
        )?;
        let p = TreeletParams {
            height: s.params.get("height", d.height)?,
            layout,
        };
        // The walk is chosen when the file is opened; a bad value is an error here too.
        walk_param(s)?;
        let mut options = BuildOptions {
            progress: s.progress.clone(),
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
    fn file_head(path: &Path) -> Result<crate::catalog::FileHead, StructureError> {
        let h = layout::read_header(path)?;
        Ok(crate::catalog::FileHead {
            voxel: h.geometry.voxel,
            meta: h.meta,
        })
    }
    fn file_info(path: &Path) -> Result<crate::catalog::FileInfo, StructureError> {
        let header = layout::read_header(path)?;
        let g = &header.geometry;
        let table = crate::catalog::read_bytes(path, PAGE as u64, g.data_offset - PAGE as u64)?;
        if crc32fast::hash(&table) != header.crc_table_crc {
            return Err(crate::format::bad(path, "page checksum table is corrupted"));
        }
        let covered = g.data_pages() as usize;
        let crcs = PageCrcs::from_le_bytes(
            (g.data_offset / PAGE as u64) as usize,
            &table[..4 * covered],
        );
        let pages = crate::catalog::check_page_crcs(path, &crcs, PAGE)?;
        let kd_levels: Vec<String> = g.levels.iter().map(|l| l.count.to_string()).collect();
        Ok(crate::catalog::FileInfo {
            version: layout::VERSION,
            voxel: g.voxel,
            dims: g.dims,
            spacing: header.spacing,
            meta: header.meta.clone(),
            params: vec![
                ("height", g.height.to_string()),
                ("layout", g.layout.to_string()),
                ("leaf cells", format!("{}³", g.layout.leaf_cells())),
                ("kd levels", g.schedule.levels().to_string()),
                ("treelet levels", g.levels.len().to_string()),
                ("treelets per level", kd_levels.join(" / ")),
                ("page bytes", PAGE.to_string()),
            ],
            value_range: None,
            bytes: g.file_len,
            checked: vec![
                "header CRC and fields".into(),
                "page checksum table CRC".into(),
                format!("{pages} data page CRCs"),
            ],
        })
    }
    fn open_file<T: Voxel>(
        path: &Path,
        s: &crate::catalog::Settings,
    ) -> Result<Treelet<T>, StructureError> {
        let walk = walk_param(s)?;
        let mut t = Treelet::open(
            path,
            TreeletOptions {
                budget_bytes: s.budget_bytes,
            },
        )?;
        t.set_walk(walk);
        Ok(t)
    }
}
