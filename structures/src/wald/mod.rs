//! `wald`: the implicit min/max kd-tree out of core, with a memory-management unit asked at
//! every traversal step and every voxel access (Wald et al., "Faster Isosurface Ray Tracing
//! Using Implicit KD-Trees", TVCG 2005; the MMU of Dietrich/Wald et al. 2004–05).
//!
//! # What the papers say (Friedrich et al. 2007 §1.2, §3.2.1, §4.3)
//!
//! During each traversal step a request is sent to an MMU to check whether the next node is in
//! memory; if not, the request goes into a priority queue, a separate loader thread fetches the
//! data asynchronously and marks it present, and the pixel is coloured red until then. Data is
//! in depth-first order; only visible data is loaded; LLNL needed 8.0 GB in core for 7.5 GB of
//! data and about 18–20 minutes until a view was complete.
//!
//! # What this implementation does
//!
//! * **File** ([`mod@file`]): header, node ranges in depth-first pre-order, a brick table, and
//!   bricks of voxels (the samples of one kd-tree node each, at most one page, stored one after
//!   another). Opened with memmap2; the header and brick table are read into core (32 bytes per
//!   brick, in [`MemoryReport::structure_bytes`]). Every page has a CRC-32 in a table at the
//!   end of the file, checked by the loader as it reads the page: a corrupted page stays
//!   absent, its rays missing, and [`Accelerator::prepare`] reports the error.
//! * **MMU**: one presence bit per 4 KiB page ([`crate::ooc::Loader`]). Every node visit asks
//!   for the page of the node's record, every cell access for the page(s) its corners lie on
//!   (one bit test, two where the cell's corners straddle a page boundary: both are asked, and
//!   requested, before anything is read). A single ray accesses only the cells of a leaf's
//!   brick it passes through ([`crate::cell::cell_interval`]: on the rm 512³ zoom 4.2 cells
//!   and 176 MMU requests per pixel, against 15.6 and 206 when every spanning cell of the brick
//!   was read); a packet reads each cell of the brick once for its lanes. A miss queues the
//!   page with priority = the node's depth (shallowest first; bricks after every node; first
//!   come, first served among equals), ends the ray as [`Outcome::Missing`] and never blocks.
//!   The loader thread fetches with real reads (so a cold page cache costs disk time),
//!   merging adjacent queued pages, and marks pages present; a memory budget evicts least
//!   recently used pages (CLOCK over per-frame use epochs).
//! * **Normals** need the samples one layer around the hit cell, which may lie in neighbouring
//!   bricks: each is looked up through the MMU too, by the page the sample is on (a miss makes
//!   the ray missing), then the one normal routine runs on the gathered block, so normals equal
//!   the reference's bit for bit. A sample whose cell lies in the brick of the sample gathered
//!   before it is read from that brick without descending the tree to the brick level again.
//! * **Pages a brick straddles.** Bricks are stored back to back, so most of them straddle a
//!   page boundary (`rm` 512³, u8: 63 % of the 65 536 bricks; 34 % of all cells have a corner
//!   on a page other than their brick's first). The MMU is therefore asked for every page a
//!   cell's corners or a normal's sample is on, not for the brick's first page (before issue
//!   18 it was: a third of cell reads then touched pages the loader never read, faulted in
//!   through the mapping, outside the trace, the budget and the CRC check; `structures/tests/
//!   wald_file.rs` checks it). The other way, laying bricks out so that none straddles a page,
//!   was measured and not taken: bricks average 2 587 bytes, so no two share a page, and the
//!   file grows from 1.53× to 2.27× the raw volume (+48 %). Asking for the second page costs
//!   no measurable rays/s (rm 512³ overview, one thread, warm: 806–813 k rays/s before,
//!   811–822 k after); completing the cold view now loads 33.2 MB instead of 31.0 MB, the
//!   2.2 MB that were read unseen before.
//! * **Complete view**: [`OutOfCore::residency`] is complete when nothing requested is
//!   outstanding; a caller re-traces missing rays until none is missing (the renderer's
//!   "frames until complete").
//! * Default leaves hold up to 2³ cells (`leaf_cells = 2`): with one-cell leaves the node
//!   ranges alone take 2 bytes per voxel for u8, more than the data (see the closing notes).

pub mod file;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use crate::accel::{
    each_ray, Accelerator, BestHit, MemoryReport, OutOfCore, Outcome, PrepareReport, Query,
    RayCounters, Residency, Stats, StructureError, Visibility,
};
use crate::cell::{CellCorners, NormalBlock};
use crate::kdtree::{
    for_packets, preorder_index, walk, walk_packet_to, Leaf, NodeSource, Schedule, WalkResult,
    LANES,
};
use crate::ooc::{CacheConfig, IoStats, IoTrace, Loader, PagedFile};
use crate::progress::Progress;
use crate::ray::Ray;
use crate::volume::{Volume, Voxel};

pub use file::{build, is_wald_file, BuildReport, Header};

/// Parameters of a `wald` build.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WaldParams {
    /// Most cells per leaf per axis.
    pub leaf_cells: u32,
}

impl Default for WaldParams {
    fn default() -> Self {
        WaldParams { leaf_cells: 2 }
    }
}

/// How a `wald` file is opened.
#[derive(Clone, Debug, Default)]
pub struct WaldOptions {
    /// Most bytes in core at once (`None`: no limit).
    pub budget_bytes: Option<u64>,
    /// Start the loader paused (tests).
    pub start_paused: bool,
}

/// The out-of-core implicit kd-tree.
pub struct Wald<T: Voxel> {
    path: PathBuf,
    header: Header,
    schedule: Schedule,
    bricks: Vec<file::Brick>,
    loader: Loader,
    query: Query,
    dims: [usize; 3],
    _t: std::marker::PhantomData<T>,
}

impl<T: Voxel> Wald<T> {
    /// Write the `wald` file of `volume` and open it.
    pub fn build_and_open(
        volume: &Volume<T>,
        params: WaldParams,
        path: &Path,
        options: WaldOptions,
    ) -> Result<Wald<T>, StructureError> {
        build(volume, params.leaf_cells, path, &Progress::none())?;
        Wald::open(path, options)
    }

    /// Open a `wald` file; its voxel type must be `T`.
    pub fn open(path: &Path, options: WaldOptions) -> Result<Wald<T>, StructureError> {
        let (header, bricks, crcs) = file::read_meta(path)?;
        crate::format::check_voxel::<T>(path, header.volume.voxel)?;
        let dims = header.volume.dims.map(|d| d as usize);
        let schedule = Schedule::new(dims.map(|d| d - 1), header.leaf_cells)?;
        let pf = PagedFile::open_with_page_size(path, file::PAGE)?;
        let loader = Loader::new(
            pf,
            CacheConfig {
                budget_bytes: options.budget_bytes,
                start_paused: options.start_paused,
                trace: Some(Arc::new(IoTrace::new())),
                crcs: Some(crcs),
                ..CacheConfig::default()
            },
        )?;
        Ok(Wald {
            path: path.to_path_buf(),
            header,
            schedule,
            bricks,
            loader,
            query: Query::single(0.0),
            dims,
            _t: std::marker::PhantomData,
        })
    }

    /// The file's header.
    /// The volume's sample spacing.
    pub fn spacing(&self) -> [f32; 3] {
        self.header.volume.spacing
    }

    pub fn header(&self) -> &Header {
        &self.header
    }

    /// The loader (statistics, trace, pause/resume, cold-cache control).
    pub fn loader(&self) -> &Loader {
        &self.loader
    }

    /// Reads and bytes so far.
    pub fn io_stats(&self) -> IoStats {
        self.loader.stats()
    }

    /// The MMU check of `page`; on a miss the page is requested with `priority`.
    #[inline(always)]
    fn mmu(&self, page: usize, priority: u64, c: &mut RayCounters) -> bool {
        c.mmu_requests += 1;
        if self.loader.access(page) {
            return true;
        }
        c.mmu_misses += 1;
        self.loader.request(page, priority);
        false
    }

    /// The voxel or range value at `offset`; its page must have passed [`Wald::mmu`] in this
    /// frame (every caller checks it first).
    #[inline(always)]
    fn read(&self, offset: usize) -> T {
        let s = T::TYPE.size();
        // SAFETY: the page holding these bytes (a value never straddles a page: pages are a
        // multiple of every voxel size and values are aligned to theirs) passed the MMU check
        // in this frame, so it is present and kept until the next `frame_start`, which the
        // renderer calls only between frames (`Loader::advance_epoch`).
        #[allow(unsafe_code)]
        let bytes = unsafe { self.loader.file().bytes(offset..offset + s) };
        T::from_bytes(bytes, true)
    }

    /// The brick holding cell `cell` (found by descending the schedule to the brick level).
    fn brick_of_cell(&self, cell: [usize; 3]) -> usize {
        let s = &self.schedule;
        let mut parts = [0u64; 3];
        let mut index = 0u64;
        for l in 0..self.header.brick_level as usize {
            let a = s.axis(l);
            let split = s.split(l, parts[a]);
            let high = cell[a] as u64 >= split;
            parts[a] = 2 * parts[a] + high as u64;
            index = 2 * index + high as u64;
        }
        index as usize
    }

    /// Sample `(i, j, k)` through the MMU (any brick that holds it). `last` is the brick the
    /// previous sample of the same gather came from: when it holds this sample's cell too, it
    /// is this sample's brick (bricks partition the cells), and the descent to the brick level
    /// is skipped. (Descending for each of a normal's 32 samples took 38 % of wald's packet
    /// rendering time at zoom; the same brick, the same bytes and the same MMU requests.)
    fn sample_via_mmu(
        &self,
        [i, j, k]: [usize; 3],
        last: &mut Option<usize>,
        c: &mut RayCounters,
    ) -> Option<f32> {
        let cell = [
            i.min(self.dims[0] - 2),
            j.min(self.dims[1] - 2),
            k.min(self.dims[2] - 2),
        ];
        let holds = |b: &file::Brick| {
            (0..3).all(|a| {
                let (lo, n) = (b.lo[a] as usize, b.size[a] as usize);
                cell[a] >= lo && cell[a] + 1 < lo + n
            })
        };
        let bi = match *last {
            Some(bi) if holds(&self.bricks[bi]) => bi,
            _ => self.brick_of_cell(cell),
        };
        *last = Some(bi);
        let b = &self.bricks[bi];
        let (x, y, z) = (
            i - b.lo[0] as usize,
            j - b.lo[1] as usize,
            k - b.lo[2] as usize,
        );
        let idx = x + b.size[0] as usize * (y + b.size[1] as usize * z);
        // The page of this sample, not of the brick's start: a brick may straddle two pages.
        // A sample never straddles one (bricks are aligned to the voxel size, which divides
        // the page size).
        let offset = b.offset as usize + idx * T::TYPE.size();
        if !self.mmu(offset / file::PAGE, self.header.levels as u64 + 1, c) {
            return None;
        }
        Some(self.read(offset).to_f32())
    }

    /// The packet walk of `rays`, [`LANES`] at a time, without counters: each ray's walk result
    /// (`any_hit`: any crossing will do) becomes its output through `each`.
    #[inline(always)]
    fn walk_packets<O>(
        &self,
        rays: &[Ray],
        out: &mut [O],
        any_hit: bool,
        mut each: impl FnMut(&Ray, WalkResult) -> O,
    ) {
        let levels = self.schedule.levels() as u32;
        for_packets(rays, out, |rs, os| {
            let mut w = [Ok(BestHit::new()); LANES];
            walk_packet_to(
                &self.schedule,
                levels,
                self,
                &self.query,
                rs,
                any_hit,
                &mut w,
            );
            for ((r, o), w) in rs.iter().zip(os).zip(w) {
                *o = each(r, w);
            }
        });
    }

    fn finish(&self, ray: &Ray, best: crate::accel::BestHit, c: &mut RayCounters) -> Outcome {
        best.outcome(ray, |cell, p| {
            let mut last = None;
            let block = NormalBlock::gather(cell, self.dims, |i, j, k| {
                self.sample_via_mmu([i, j, k], &mut last, c)
            })?;
            Some(block.normal(cell, p))
        })
    }
}

impl<T: Voxel> NodeSource<T> for Wald<T> {
    type Cursor = ();
    #[inline(always)]
    fn root(&self) {}
    #[inline(always)]
    fn node(&self, _: (), level: u32, index: u64, c: &mut RayCounters) -> Option<[f32; 2]> {
        let pre = preorder_index(self.header.levels, level, index) as usize;
        let s = T::TYPE.size();
        let offset = self.header.nodes_offset as usize + pre * 2 * s;
        if !self.mmu(offset / file::PAGE, level as u64, c) {
            return None;
        }
        Some([self.read(offset).to_f32(), self.read(offset + s).to_f32()])
    }

    #[inline(always)]
    fn corners(&self, leaf: &Leaf<()>, cell: [u32; 3], c: &mut RayCounters) -> Option<CellCorners> {
        let shift = self.header.levels - self.header.brick_level;
        let b = &self.bricks[(leaf.index >> shift) as usize];
        let s = T::TYPE.size();
        let (sx, sy) = (b.size[0] as usize, b.size[1] as usize);
        let base = b.offset as usize
            + ((cell[0] - b.lo[0]) as usize
                + sx * ((cell[1] - b.lo[1]) as usize + sy * (cell[2] - b.lo[2]) as usize))
                * s;
        let (dx, dy, dz) = (s, sx * s, sx * sy * s);
        // The corners lie between the first and the last one; a brick is at most a page, so
        // that is one page or two. Both are asked for (and requested when absent) before
        // either is read, so one round loads both.
        let (first, last) = (base / file::PAGE, (base + dx + dy + dz) / file::PAGE);
        debug_assert!(last <= first + 1, "a brick spans at most two pages");
        let priority = self.header.levels as u64 + 1;
        let first_present = self.mmu(first, priority, c);
        let last_present = last == first || self.mmu(last, priority, c);
        if !(first_present && last_present) {
            return None;
        }
        let r = |o: usize| self.read(base + o).to_f32();
        Some([
            r(0),
            r(dx),
            r(dy),
            r(dx + dy),
            r(dz),
            r(dx + dz),
            r(dy + dz),
            r(dx + dy + dz),
        ])
    }
}

impl<T: Voxel> Accelerator for Wald<T> {
    crate::accel::identity_methods!(
        self,
        "wald",
        dims: self.dims,
        spacing: Wald::spacing(self),
    );

    fn memory(&self) -> MemoryReport {
        let present = self.loader.pages().count_present() as u64 * file::PAGE as u64;
        MemoryReport {
            structure_bytes: (self.bricks.len() * std::mem::size_of::<file::Brick>()) as u64
                + self.loader.pages().byte_size() as u64 * 2
                + 4 * self.header.checked_pages().len() as u64,
            voxel_bytes: present,
            disk_bytes: Some(self.header.file_len),
        }
    }

    fn prepare(&mut self, query: &Query) -> Result<PrepareReport, StructureError> {
        // Loading is driven by the rays: nothing to start; what is loaded stays. Requests
        // queued for another query are dropped: its rays are no longer traced, and the new
        // query's rays ask again for what they need.
        if *query != self.query {
            self.loader.cancel_pending();
        }
        self.query = *query;
        if let Some(e) = self.loader.error() {
            return Err(e.into());
        }
        Ok(PrepareReport::default())
    }

    fn query(&self) -> &Query {
        &self.query
    }

    fn intersect<S: Stats>(&self, ray: &Ray, stats: &mut S) -> Outcome {
        stats.counted(
            |c| match walk(&self.schedule, self, &self.query, ray, c, false) {
                Ok(best) => self.finish(ray, best, c),
                Err(_) => Outcome::Missing,
            },
        )
    }

    fn occluded<S: Stats>(&self, ray: &Ray, stats: &mut S) -> Visibility {
        stats.counted(
            |c| match walk(&self.schedule, self, &self.query, ray, c, true) {
                Ok(b) => b.visibility(),
                Err(_) => Visibility::Missing,
            },
        )
    }

    fn intersect_packet<S: Stats>(&self, rays: &[Ray], out: &mut [Outcome], stats: &mut S) {
        if S::ENABLED {
            return each_ray(rays, out, |ray| self.intersect(ray, stats));
        }
        let mut c = RayCounters::default();
        self.walk_packets(rays, out, false, |r, w| match w {
            Ok(best) => self.finish(r, best, &mut c),
            Err(_) => Outcome::Missing,
        });
    }

    fn occluded_packet<S: Stats>(&self, rays: &[Ray], out: &mut [Visibility], stats: &mut S) {
        if S::ENABLED {
            return each_ray(rays, out, |ray| self.occluded(ray, stats));
        }
        self.walk_packets(rays, out, true, |_, w| match w {
            Ok(b) => b.visibility(),
            Err(_) => Visibility::Missing,
        });
    }

    fn out_of_core(&self) -> Option<&dyn OutOfCore> {
        Some(self)
    }
}

impl<T: Voxel> OutOfCore for Wald<T> {
    crate::ooc::front_end_methods!(loader);

    fn residency(&self) -> Residency {
        Residency::paged(
            self.loader.is_idle(),
            self.loader.pages().count_present() as u64 * file::PAGE as u64,
        )
    }

    fn wait_complete(&self, timeout: Duration) -> bool {
        self.loader.wait_idle(timeout)
    }
}

crate::ooc::debug_path_and_header!(Wald);

/// The catalog's entry for [`Wald`].
pub struct WaldKind;

impl crate::catalog::Structure for WaldKind {
    const DESCRIPTOR: crate::catalog::Descriptor = crate::catalog::Descriptor {
        name: "wald",
        summary: "Wald et al. 2005 out of core: the kd-tree in a file, an MMU asked at every node",
        file: Some(crate::catalog::FileKind {
            magic: file::MAGIC,
            extension: "wald",
        }),
        out_of_core: true,
        params: &[crate::catalog::ParamDoc::new(
            "leaf",
            "2",
            "most cells per leaf per axis",
        )],
        variants: &[
            crate::catalog::Variant::params("cells", "leaf=1"),
            crate::catalog::Variant {
                budget_bytes: Some(8 * file::PAGE as u64),
                ..crate::catalog::Variant::params("tiny_budget", "")
            },
        ],
        ..crate::catalog::Descriptor::DEFAULT
    };
    type Accel<T: Voxel> = Wald<T>;
    fn write_file<T: Voxel>(
        volume: &Volume<T>,
        out: &Path,
        s: &crate::catalog::Settings,
    ) -> Result<crate::catalog::Written, StructureError> {
        let leaf = s.params.get("leaf", WaldParams::default().leaf_cells)?;
        let r = file::build(volume, leaf, out, &s.progress)?;
        let h = &r.header;
        Ok(crate::catalog::Written {
            seconds: r.seconds,
            bytes: h.file_len,
            detail: format!(
                "{} kd levels, leaves of ≤{}³ cells, {} bricks at level {}, nodes {:.1} MB",
                h.levels,
                h.leaf_cells,
                h.bricks,
                h.brick_level,
                h.nodes_bytes as f64 / 1e6
            ),
        })
    }
    fn file_head(path: &Path) -> Result<crate::catalog::FileHead, StructureError> {
        Ok(file::read_meta(path)?.0.volume.into())
    }
    fn file_info(path: &Path) -> Result<crate::catalog::FileInfo, StructureError> {
        // The header, the page checksum table (by its CRC) and the brick table.
        let (h, bricks, crcs) = file::read_meta(path)?;
        let pages = crate::catalog::check_page_crcs(path, &crcs, file::PAGE)?;
        Ok(crate::catalog::FileInfo {
            version: file::VERSION,
            voxel: h.volume.voxel,
            dims: h.volume.dims,
            spacing: h.volume.spacing,
            meta: h.volume.meta.clone(),
            params: vec![
                ("leaf cells", format!("≤{}³", h.leaf_cells)),
                ("kd levels", h.levels.to_string()),
                ("brick level", h.brick_level.to_string()),
                ("bricks", bricks.len().to_string()),
                ("node bytes", h.nodes_bytes.to_string()),
                ("page bytes", file::PAGE.to_string()),
            ],
            value_range: None,
            bytes: h.file_len,
            checked: vec![
                "header CRC and fields".into(),
                "page checksum table CRC".into(),
                "brick table".into(),
                format!("{pages} page CRCs (nodes, brick table, bricks)"),
            ],
        })
    }
    fn open_file<T: Voxel>(
        path: &Path,
        s: &crate::catalog::Settings,
    ) -> Result<Wald<T>, StructureError> {
        Wald::open(
            path,
            WaldOptions {
                budget_bytes: s.budget_bytes,
                ..WaldOptions::default()
            },
        )
    }
}
