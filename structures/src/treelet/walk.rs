//! The walk over a treelet file: [`View`], the file as the shared kd-tree walk
//! (`kdtree::walk::walk_to`) reads it, with a cursor per treelet ([`TreeletCursor`]) and one
//! MMU request per treelet entered; its leaves are finest cells, with corners from the
//! treelet's block, or the LOD cells of a coarser level, intersected as boxes.

use std::sync::atomic::Ordering;

use glam::Vec3;

use super::layout::{Quant, PAGE, RECORD_HEAD};
use super::{LevelTraversal, Treelet, Walk};
use crate::accel::{BestHit, RayCounters, Stats};
use crate::cell::{intersect_cell_query, CellCorners};
use crate::kdtree::packet::{lanes, test_leaf_cells_packet};
use crate::kdtree::{
    test_leaf_cells, walk_packet_to, walk_to, Lanes, Leaf, LeafWork, MissingData, NodeSource,
    PacketWork, Schedule, WalkResult,
};
use crate::ooc::{PageTable, PageView};
use crate::ray::Ray;
use crate::volume::Voxel;

/// The cursor of the walk: the treelet being traversed and the node's heap position in it.
#[derive(Clone, Copy, Debug)]
pub struct TreeletCursor {
    base: usize,
    local: u32,
    level: u32,
}

impl<T: Voxel> Treelet<T> {
    /// Levels traversed by rays of the current frame.
    pub(super) fn levels_now(&self) -> u32 {
        let sh = &self.shared;
        let f = sh.frame_levels.load(Ordering::Acquire);
        f.min(sh.cap.load(Ordering::Relaxed))
            .clamp(1, sh.rt.len() as u32)
    }

    /// The file's bytes by offset, for this frame's rays.
    #[inline(always)]
    pub(super) fn bytes(&self) -> PageView<'_> {
        // SAFETY: rays read only the treelets of levels complete for the current query (the
        // walk enters a treelet only when its level is complete and its parent's bottom node
        // holds an iso-value, which is how the sweep chose the treelets it loaded). Those
        // pages are present and kept: the sweep noted them as used in the query's epoch,
        // which the cache never evicts (`CacheConfig::keep_epoch`), and loads write only
        // absent pages.
        #[allow(unsafe_code)]
        unsafe {
            self.shared.cache.file().view()
        }
    }

    /// What traversal reads, gathered once per ray.
    #[inline(always)]
    pub(super) fn view(&self) -> View<'_, T> {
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

    pub(super) fn schedule(&self) -> &Schedule {
        &self.shared.header.geometry.schedule
    }

    /// The walk of a ray over the levels of the current frame (with the walk chosen by
    /// [`Treelet::set_walk`]) and the deepest level traversed.
    #[inline(always)]
    pub(super) fn walk<S: Stats>(
        &self,
        ray: &Ray,
        c: &mut RayCounters,
        any_hit: bool,
    ) -> (Result<BestHit, MissingData>, usize) {
        let t = self.levels_now() as usize - 1;
        if self.walk == Walk::Specialised {
            // Counters only when they are kept.
            let best = if S::ENABLED {
                self.walk_specialised::<true>(t, ray, c, any_hit)
            } else {
                self.walk_specialised::<false>(t, ray, c, any_hit)
            };
            return (best, t);
        }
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

impl<T: Voxel> Treelet<T> {
    /// [`Treelet::walk`] of a packet of up to [`LANES`](crate::kdtree::LANES) rays (`out[l]` for `rays[l]`); returns
    /// the level of detail walked, the same for all of them.
    pub(super) fn walk_packet(&self, rays: &[Ray], any_hit: bool, out: &mut [WalkResult]) -> usize {
        let t = self.levels_now() as usize - 1;
        if self.walk == Walk::Specialised {
            self.walk_packet_specialised(t, rays, any_hit, out);
            return t;
        }
        let leaf_level = self.shared.rt[t].bottom;
        walk_packet_to(
            self.schedule(),
            leaf_level,
            &self.view(),
            &self.query,
            rays,
            any_hit,
            out,
        );
        t
    }
}

/// The ray mapped into the unit cube of the box `[lo, hi]` (same t).
pub(super) fn ray_in_box(ray: &Ray, lo: [f32; 3], hi: [f32; 3]) -> Ray {
    let lo = Vec3::from(lo);
    let size = Vec3::from(hi) - lo;
    Ray::new(
        (ray.to_frame(ray.origin) - lo) / size,
        ray.dir / size,
        ray.t_min,
        ray.t_max,
    )
}

/// A treelet file as the walk reads it: borrowed once per ray, so that a node read is one
/// bounds-checked load from the mapping (reaching the mapping through the shared state at
/// every node cost a chain of dependent loads).
pub struct View<'a, T> {
    bytes: PageView<'a>,
    pub(super) rt: &'a [LevelTraversal],
    root_of: &'a [u32; crate::kdtree::core::MAX_LEVELS + 1],
    code_ranges: &'a [[f32; 2]; 256],
    quant: Quant,
    pub(super) schedule: &'a Schedule,
    pub(super) pages: &'a PageTable,
    _voxel: std::marker::PhantomData<T>,
}

impl<T: Voxel> View<'_, T> {
    #[inline(always)]
    pub(super) fn sample(
        &self,
        base: usize,
        rt: &LevelTraversal,
        x: usize,
        y: usize,
        z: usize,
    ) -> f32 {
        let o = base + rt.voxels + x * rt.strides[0] + y * rt.strides[1] + z * rt.strides[2];
        T::from_bytes(&self.bytes[o..o + rt.strides[0]], true).to_f32()
    }

    /// `len` bytes of the mapping from `offset` on.
    #[inline(always)]
    pub(super) fn bytes(&self, offset: usize, len: usize) -> &[u8] {
        &self.bytes[offset..offset + len]
    }

    /// The eight corners of the cell whose lower corner is block sample `q`: one slice of the
    /// mapping covering all eight, then fixed offsets (measured no faster than eight separate
    /// reads on `rm` 512³ zoom, 350 against 363 k rays/s; kept as the one corner read).
    #[inline(always)]
    pub(super) fn cell_corners(
        &self,
        base: usize,
        rt: &LevelTraversal,
        q: [usize; 3],
    ) -> CellCorners {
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
    pub(super) fn block_first(&self, rt: &LevelTraversal, p: [u64; 3]) -> [u64; 3] {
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

    /// The one-byte code of the node at heap position `local` of the treelet whose record
    /// starts at `base` (`u8` volumes: 4-bit min and max).
    #[inline(always)]
    pub(super) fn code(&self, base: usize, local: u32) -> u8 {
        self.bytes[base + RECORD_HEAD + local as usize]
    }

    /// `[min, max]` of the node at heap position `local` of the treelet whose record starts
    /// at `base`.
    #[inline(always)]
    pub(super) fn range(&self, base: usize, local: u32) -> [f32; 2] {
        let vs = T::TYPE.size();
        let o = base + RECORD_HEAD + local as usize * vs;
        if vs == 1 {
            return self.code_ranges[self.bytes[o] as usize];
        }
        self.quant.read(&self.bytes[o..o + vs], vs)
    }

    /// The eight corner samples of LOD cell `p` of level `t` and its box in voxel space, in
    /// the treelet whose record starts at `base` and whose block starts at sample `first`
    /// ([`View::block_first`]).
    pub(super) fn lod_cell(
        &self,
        base: usize,
        rt: &LevelTraversal,
        p: [u64; 3],
        first: [u64; 3],
    ) -> (CellCorners, [f32; 3], [f32; 3]) {
        let s = self.schedule;
        let q: [usize; 3] = std::array::from_fn(|a| (p[a] - first[a]) as usize);
        let mut corners = [0f32; 8];
        for (c, v) in corners.iter_mut().enumerate() {
            *v = self.sample(
                base,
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
        Some(self.range(at.base, at.local))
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
        let first = self.block_first(rt, p);
        let (corners, lo, hi) = self.lod_cell(leaf.at.base, rt, p, first);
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

    /// Finest cells: corners read once for the packet. Coarser levels of detail: each active
    /// ray on its own, as [`NodeSource::leaf`] tests it.
    #[inline(always)]
    fn leaf_packet(
        &self,
        s: &Schedule,
        leaf: &Leaf<TreeletCursor>,
        w: &mut PacketWork<'_>,
    ) -> Lanes {
        if self.rt[leaf.at.level as usize].finest {
            return test_leaf_cells_packet(s, self, leaf, w);
        }
        let mut missing = 0;
        for l in lanes(w.mask) {
            let mut work = LeafWork {
                query: w.query,
                ray: &w.rays[l],
                best: &mut w.best[l],
                c: w.c,
            };
            if self.leaf(s, leaf, &mut work).is_err() {
                missing |= 1 << l;
            }
        }
        missing
    }
}
