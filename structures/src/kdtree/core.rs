//! The implicit min/max kd-tree shared by `kdtree`, `wald` and `treelet`: the split
//! schedule, the per-node value ranges, and the front-to-back traversal.
//!
//! # What the papers say (Wald et al., TVCG 2005; Friedrich et al. 2007 §2)
//!
//! For a rectilinear grid the kd-tree nodes are not stored: they are given by the grid. All a
//! traversal needs is held in small per-level tables (split dimension and position); there is no
//! leaf flag because all leaves sit in the last level of the complete tree; only min/max per
//! inner node is stored, and leaf min/max is computed on the fly from the cell's voxels.
//!
//! # What we chose where they are silent
//!
//! * **Split schedule for arbitrary dims, without padding the data.** Along an axis with `n`
//!   cells that is split `d` times, part `p` covers cells `[⌊p·n/2^d⌋, ⌊(p+1)·n/2^d⌋)`. These
//!   boundaries are nested (level `d+1` contains those of level `d`), so the tree stays complete
//!   and implicit for any `n`, the split position of a node is one multiply and one shift, and no
//!   voxel is copied. An axis is split `m = ⌈log2(n / leaf_cells)⌉` times, so every leaf holds at
//!   most `leaf_cells` cells per axis; parts may be empty when `n` is not a power of two (an empty
//!   node has min > max and is always culled; for `n` just above a power of two this costs up to
//!   2× the nodes along that axis). Levels split the axis whose parts are currently longest
//!   (ties: x, then y, then z), so nodes stay close to cubes.
//! * **Storage.** Inner nodes in heap order (level `l`, index `i` at `2^l - 1 + i`), one
//!   `[T; 2]` (min, max in the voxel type) each. A node's range covers the samples of its cells
//!   (the cells' `+1` layer included), so culling is exact for the trilinear field.
//! * **Leaves** hold one cell (`leaf_cells = 1`, the papers') or up to 2³ cells (`leaf_cells =
//!   2`); every cell of a reached leaf whose corners span an iso-value goes to the solver.
//! * **Traversal**: the classic kd-tree front-to-back walk with a fixed-size stack of far
//!   children. Child intervals are formed with [`Ray::plane_t`] and `min`/`max`, which are exact,
//!   so a node's interval is bit-identical to [`Ray::clip_box`] of its box and every cell the
//!   contract says the ray passes through is reached: a child is entered when its interval has
//!   positive length; a ray lying in a split plane enters both children. Popped entries that start
//!   after the best crossing are skipped (`t_near > best`), equal ones are not (tie rule).
//! * **Missing data**: the walk is generic over a [`NodeSource`], which may answer "not
//!   present" (the `wald` MMU); the walk then ends the ray as missing.

use super::walk::{test_leaf_cells, MissingData};
use crate::accel::{BestHit, Query, RayCounters, StructureError};
use crate::cell::CellCorners;
use crate::ray::Ray;
use crate::volume::Voxel;

/// Most levels a tree can have (each level halves one axis; 63 levels exceed any addressable
/// volume).
pub const MAX_LEVELS: usize = 63;

/// The split schedule of an implicit kd-tree over a grid of cells.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Schedule {
    cells: [u64; 3],
    /// Splits of each axis over the whole tree.
    depth: [u8; 3],
    /// Split axis of each level.
    axis: Vec<u8>,
    /// Splits of the level's split axis made above that level.
    axis_depth: Vec<u8>,
    leaf_cells: u32,
}

impl Schedule {
    /// The schedule for `cells` cells per axis, with leaves of at most `leaf_cells` cells per
    /// axis (1 or more). Axes must have between 1 and 2^31 - 1 cells.
    pub fn new(cells: [usize; 3], leaf_cells: u32) -> Result<Schedule, StructureError> {
        if leaf_cells == 0 {
            return Err(StructureError::Invalid(
                "kd-tree leaves must hold at least one cell per axis".into(),
            ));
        }
        if !cells.iter().all(|n| (1..(1 << 31)).contains(n)) {
            return Err(StructureError::Invalid(format!(
                "the kd-tree handles 1 to 2^31 - 1 cells per axis, not {cells:?}"
            )));
        }
        let mut depth = [0u8; 3];
        for a in 0..3 {
            // Smallest m with n / 2^m ≤ leaf_cells.
            while (cells[a] as u64).div_ceil(1u64 << depth[a]) > leaf_cells as u64 {
                depth[a] += 1;
            }
        }
        // Each axis has < 2^31 cells, so at most 31 splits: 93 levels in theory, but a tree
        // deeper than 63 levels would need more than 2^63 cells, which no volume in memory has.
        let levels = depth.iter().map(|&d| d as usize).sum::<usize>();
        if levels > MAX_LEVELS {
            return Err(StructureError::Invalid(format!(
                "a kd-tree over {cells:?} cells would need {levels} levels (at most {MAX_LEVELS})"
            )));
        }
        let mut used = [0u8; 3];
        let mut axis = Vec::with_capacity(levels);
        let mut axis_depth = Vec::with_capacity(levels);
        for _ in 0..levels {
            // The axis whose parts are longest now (ties: lowest axis).
            let mut best = usize::MAX;
            let mut best_len = 0f64;
            for a in 0..3 {
                if used[a] < depth[a] {
                    let len = cells[a] as f64 / (1u64 << used[a]) as f64;
                    if best == usize::MAX || len > best_len {
                        best = a;
                        best_len = len;
                    }
                }
            }
            axis.push(best as u8);
            axis_depth.push(used[best]);
            used[best] += 1;
        }
        Ok(Schedule {
            cells: cells.map(|n| n as u64),
            depth,
            axis,
            axis_depth,
            leaf_cells,
        })
    }

    /// Levels of inner nodes (the leaves are level `levels()`).
    #[inline]
    pub fn levels(&self) -> usize {
        self.axis.len()
    }

    /// Number of inner nodes (`2^levels - 1`).
    pub fn inner_nodes(&self) -> usize {
        (1usize << self.levels()) - 1
    }

    /// Largest number of cells a leaf holds per axis.
    pub fn leaf_cells(&self) -> u32 {
        self.leaf_cells
    }

    /// Cells per axis.
    pub fn cells(&self) -> [u64; 3] {
        self.cells
    }

    /// The interval `(t0, t1)` of `ray` in the box of the cells, `[0, cells]`, when it has
    /// positive length: the root's interval a walk starts with. `None` when the ray misses the
    /// box or only touches it.
    #[inline(always)]
    pub fn clip(&self, ray: &Ray) -> Option<(f32, f32)> {
        let c = self.cells;
        let (t0, t1) = ray.clip_box([0.0; 3], [c[0] as f32, c[1] as f32, c[2] as f32]);
        (t0.partial_cmp(&t1) == Some(std::cmp::Ordering::Less)).then_some((t0, t1))
    }

    /// Splits of each axis over the whole tree.
    pub fn depth(&self) -> [u8; 3] {
        self.depth
    }

    /// The split axis of level `l`.
    #[inline(always)]
    pub fn axis(&self, l: usize) -> usize {
        self.axis[l] as usize
    }

    /// Boundary `p` of the `2^d` parts of axis `a`: `⌊p·n/2^d⌋`.
    #[inline(always)]
    pub fn boundary(&self, a: usize, p: u64, d: u32) -> u64 {
        (p * self.cells[a]) >> d
    }

    /// The cells `[lo, hi)` per axis of the leaf (a node of the last level) whose parts are
    /// `parts`.
    #[inline(always)]
    pub fn leaf_cell_range(&self, parts: [u32; 3]) -> ([u64; 3], [u64; 3]) {
        let d = self.depth;
        (
            std::array::from_fn(|a| self.boundary(a, parts[a] as u64, d[a] as u32)),
            std::array::from_fn(|a| self.boundary(a, parts[a] as u64 + 1, d[a] as u32)),
        )
    }

    /// The split position (a cell boundary) of a node at level `l` whose part along the split
    /// axis is `p`.
    #[inline(always)]
    pub fn split(&self, l: usize, p: u64) -> u64 {
        let a = self.axis[l] as usize;
        self.boundary(a, 2 * p + 1, self.axis_depth[l] as u32 + 1)
    }

    /// The parts along each axis of node `i` at level `l`.
    pub fn parts(&self, l: usize, i: u64) -> [u64; 3] {
        let mut p = [0u64; 3];
        for lev in 0..l {
            let bit = (i >> (l - 1 - lev)) & 1;
            let a = self.axis[lev] as usize;
            p[a] = 2 * p[a] + bit;
        }
        p
    }

    /// The index at level `l` of the node whose parts along each axis are `p` (the inverse of
    /// [`Schedule::parts`]).
    pub fn index_of_parts(&self, l: usize, p: [u64; 3]) -> u64 {
        let d = self.depths_at(l);
        let mut used = [0u32; 3];
        let mut index = 0u64;
        for lev in 0..l {
            let a = self.axis[lev] as usize;
            used[a] += 1;
            index = 2 * index + ((p[a] >> (d[a] - used[a])) & 1);
        }
        index
    }

    /// The part of the `2^d` parts of axis `a` that holds cell `c`: the largest `p` with
    /// `⌊p·n/2^d⌋ ≤ c`, that is `⌈(c+1)·2^d / n⌉ - 1`.
    #[inline]
    pub fn part_of_cell(&self, a: usize, c: u64, d: u32) -> u64 {
        ((c + 1) << d).div_ceil(self.cells[a]) - 1
    }

    /// Splits of each axis above level `l`.
    pub fn depths_at(&self, l: usize) -> [u32; 3] {
        let mut d = [0u32; 3];
        for lev in 0..l {
            d[self.axis[lev] as usize] += 1;
        }
        d
    }

    /// The cell range `[lo, hi)` per axis of node `i` at level `l`.
    pub fn node_cells(&self, l: usize, i: u64) -> ([u64; 3], [u64; 3]) {
        let p = self.parts(l, i);
        let d = self.depths_at(l);
        let lo = std::array::from_fn(|a| self.boundary(a, p[a], d[a]));
        let hi = std::array::from_fn(|a| self.boundary(a, p[a] + 1, d[a]));
        (lo, hi)
    }
}

/// Where the walk gets node ranges and cell corners from. In-core structures always answer;
/// out-of-core ones may answer `None` (not present: the ray is missing).
///
/// A [`NodeSource::Cursor`] travels with the walk: `()` for structures that find a node from
/// `(level, index)` alone; for `treelet`, the current treelet's address and the node's place in
/// it, so that a treelet's address is computed (and its presence checked) once per treelet
/// entered, not once per node. A pending node carries its parent's cursor and
/// [`NodeSource::enter`] turns it into the node's own when (and only when) the node is visited.
pub trait NodeSource<T: Voxel> {
    /// What the walk carries from a node to its children.
    type Cursor: Copy;
    /// The cursor handed to [`NodeSource::enter`] for the root.
    fn root(&self) -> Self::Cursor;
    /// The cursor of node `index` of `level`, whose parent's cursor is `parent`, when the walk
    /// visits it; `None` when its data is not present (the ray is missing).
    #[inline(always)]
    fn enter(
        &self,
        parent: Self::Cursor,
        level: u32,
        index: u64,
        c: &mut RayCounters,
    ) -> Option<Self::Cursor> {
        let _ = (level, index, c);
        Some(parent)
    }
    /// `[min, max]` of inner node `index` of level `level`, counting MMU requests in `c` if any.
    /// [`heap_index`] and [`preorder_index`] turn the pair into a storage position. An empty
    /// node answers `min > max`.
    fn node(
        &self,
        at: Self::Cursor,
        level: u32,
        index: u64,
        c: &mut RayCounters,
    ) -> Option<[f32; 2]>;
    /// The corner values of `cell`, which lies in `leaf` (a node of the schedule's leaf level).
    fn corners(
        &self,
        leaf: &Leaf<Self::Cursor>,
        cell: [u32; 3],
        c: &mut RayCounters,
    ) -> Option<CellCorners>;
    /// Test a node of the walk's leaf level: by default every cell of the leaf, with corners
    /// from [`NodeSource::corners`]. `treelet` overrides it for its coarse levels of detail.
    #[inline(always)]
    fn leaf(
        &self,
        schedule: &Schedule,
        leaf: &Leaf<Self::Cursor>,
        work: &mut LeafWork<'_>,
    ) -> Result<(), MissingData> {
        test_leaf_cells(schedule, self, leaf, work)
    }
    /// [`NodeSource::leaf`] for the active rays of a packet
    /// ([`walk_packet_to`](super::packet::walk_packet_to)); returns the lanes whose data was
    /// missing. By default every cell of the leaf, its corners read once for all rays.
    /// `treelet` overrides it for its coarse levels of detail.
    #[inline(always)]
    fn leaf_packet(
        &self,
        schedule: &Schedule,
        leaf: &Leaf<Self::Cursor>,
        work: &mut super::packet::PacketWork<'_>,
    ) -> super::packet::Lanes {
        super::packet::test_leaf_cells_packet(schedule, self, leaf, work)
    }
}

/// A node of the walk's leaf level.
#[derive(Clone, Copy, Debug)]
pub struct Leaf<C> {
    pub at: C,
    pub level: u32,
    pub index: u64,
    /// Parts along each axis (see [`Schedule::parts`]).
    pub parts: [u32; 3],
}

impl<C> Leaf<C> {
    /// Node `(level, index)` with `parts`, entered at `at`.
    #[inline(always)]
    pub fn new(at: C, level: u32, index: u64, parts: [u32; 3]) -> Leaf<C> {
        Leaf {
            at,
            level,
            index,
            parts,
        }
    }
}

/// What a leaf test works on: the query, the ray, the best crossing so far and the counters.
pub struct LeafWork<'a> {
    pub query: &'a Query,
    pub ray: &'a Ray,
    pub best: &'a mut BestHit,
    pub c: &'a mut RayCounters,
}

/// Position of node `(level, index)` in heap (level-by-level) order: `2^level - 1 + index`.
#[inline(always)]
pub fn heap_index(level: u32, index: u64) -> usize {
    ((1u64 << level) - 1 + index) as usize
}

/// Position of node `(level, index)` in depth-first pre-order of a complete tree with `levels`
/// inner levels: the path to the node goes down once per level (`+1`) and, at each right turn
/// at level `k`, skips the left subtree (`2^(levels-k-1) - 1` nodes). Summed over the bits of
/// `index`, that is `level + (index << (levels - level)) - popcount(index)`.
#[inline(always)]
pub fn preorder_index(levels: u32, level: u32, index: u64) -> u64 {
    level as u64 + (index << (levels - level)) - index.count_ones() as u64
}

/// Min/max of every inner node, built from a volume: heap order, `[min, max]` per node.
pub fn build_ranges<T: Voxel>(
    volume: &crate::volume::Volume<T>,
    schedule: &Schedule,
) -> Vec<[T; 2]> {
    build_ranges_to(volume, schedule, schedule.levels())
}

/// Min/max of the nodes of levels `0..levels` only (`treelet` keeps the upper part of the tree
/// in memory and computes the rest treelet by treelet).
pub fn build_ranges_to<T: Voxel>(
    volume: &crate::volume::Volume<T>,
    schedule: &Schedule,
    levels: usize,
) -> Vec<[T; 2]> {
    use rayon::prelude::*;
    assert!(levels <= schedule.levels());
    let mut nodes = vec![[T::MAX, T::MIN]; (1usize << levels) - 1];
    if levels == 0 {
        return nodes;
    }
    /// Visit the nodes of level `last` under node `(l, parts)` in index order, carrying their
    /// parts down (decoding them per node cost as much as the scan itself).
    fn fill_level<T: Voxel>(
        s: &Schedule,
        l: usize,
        parts: [u64; 3],
        last: usize,
        out: &mut [[T; 2]],
        scan: &(dyn Fn([u64; 3]) -> [T; 2] + Sync),
    ) {
        if l == last {
            out[0] = scan(parts);
            return;
        }
        let a = s.axis(l);
        let mut low = parts;
        low[a] *= 2;
        let mut high = low;
        high[a] += 1;
        let (left, right) = out.split_at_mut(out.len() / 2);
        if l < 12 {
            rayon::join(
                || fill_level(s, l + 1, low, last, left, scan),
                || fill_level(s, l + 1, high, last, right, scan),
            );
        } else {
            fill_level(s, l + 1, low, last, left, scan);
            fill_level(s, l + 1, high, last, right, scan);
        }
    }
    // The deepest inner level from the samples of each node's cells.
    let last = levels - 1;
    let first = (1usize << last) - 1;
    let d = schedule.depths_at(last);
    let scan = |p: [u64; 3]| -> [T; 2] {
        let lo: [u64; 3] = std::array::from_fn(|a| schedule.boundary(a, p[a], d[a]));
        let hi: [u64; 3] = std::array::from_fn(|a| schedule.boundary(a, p[a] + 1, d[a]));
        if (0..3).any(|a| lo[a] >= hi[a]) {
            return [T::MAX, T::MIN]; // an empty node is never entered
        }
        volume.box_range(lo, hi)
    };
    fill_level(schedule, 0, [0; 3], last, &mut nodes[first..], &scan);
    // Upper levels by joining the children's intervals.
    for l in (0..last).rev() {
        let (upper, lower) = nodes.split_at_mut((1usize << (l + 1)) - 1);
        let level = &mut upper[(1usize << l) - 1..];
        level.par_iter_mut().enumerate().for_each(|(i, slot)| {
            let a = lower[2 * i];
            let b = lower[2 * i + 1];
            *slot = [a[0].min_v(b[0]), a[1].max_v(b[1])];
        });
    }
    nodes
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule_partitions_every_axis_into_nested_parts() {
        for n in [1usize, 2, 3, 5, 7, 8, 19, 36, 37, 64, 100] {
            for leaf in [1u32, 2] {
                let s = Schedule::new([n, 3, 1], leaf).unwrap();
                let d = s.depth()[0] as u32;
                // Leaves hold at most `leaf` cells and cover [0, n) exactly.
                let mut covered = 0;
                for p in 0..(1u64 << d) {
                    let (a, b) = (s.boundary(0, p, d), s.boundary(0, p + 1, d));
                    assert!(b >= a && b - a <= leaf as u64, "n {n} part {p}: {a}..{b}");
                    covered += b - a;
                }
                assert_eq!(covered, n as u64);
                // Nested: level d boundaries are level d+1 boundaries.
                for p in 0..=(1u64 << d) {
                    assert_eq!(s.boundary(0, p, d), s.boundary(0, 2 * p, d + 1));
                }
            }
        }
    }

    #[test]
    fn preorder_matches_a_depth_first_walk() {
        let levels = 5u32;
        let mut order = Vec::new();
        fn dfs(l: u32, i: u64, levels: u32, out: &mut Vec<(u32, u64)>) {
            if l == levels {
                return;
            }
            out.push((l, i));
            dfs(l + 1, 2 * i, levels, out);
            dfs(l + 1, 2 * i + 1, levels, out);
        }
        dfs(0, 0, levels, &mut order);
        assert_eq!(order.len(), (1 << levels) - 1);
        for (pos, &(l, i)) in order.iter().enumerate() {
            assert_eq!(preorder_index(levels, l, i), pos as u64, "node ({l}, {i})");
            assert!(heap_index(l, i) < order.len());
        }
    }

    #[test]
    fn parts_and_indices_are_inverse() {
        for cells in [[5usize, 3, 7], [8, 8, 8], [13, 1, 2]] {
            let s = Schedule::new(cells, 1).unwrap();
            for l in 0..=s.levels() {
                for i in 0..(1u64 << l) {
                    assert_eq!(s.index_of_parts(l, s.parts(l, i)), i);
                }
            }
            let d = s.depth();
            for a in 0..3 {
                for c in 0..cells[a] as u64 {
                    let p = s.part_of_cell(a, c, d[a] as u32);
                    let (lo, hi) = (
                        s.boundary(a, p, d[a] as u32),
                        s.boundary(a, p + 1, d[a] as u32),
                    );
                    assert!(
                        lo <= c && c < hi,
                        "cell {c} of {}: part {p} = {lo}..{hi}",
                        cells[a]
                    );
                }
            }
        }
    }

    #[test]
    fn longest_axis_first() {
        let s = Schedule::new([8, 2, 4], 1).unwrap();
        assert_eq!(s.levels(), 3 + 1 + 2);
        assert_eq!(s.axis(0), 0); // 8 cells
        assert_eq!(s.axis(1), 0); // 4 vs 2 vs 4: x first on ties
        assert_eq!(s.axis(2), 2);
        let (lo, hi) = s.node_cells(s.levels(), 0);
        assert_eq!((lo, hi), ([0, 0, 0], [1, 1, 1]));
    }

    #[test]
    fn ranges_cover_node_samples() {
        let v = crate::volume::Volume::<u8>::from_fn([6, 5, 4], |i, j, k| {
            (i * 7 + j * 3 + k * 11) as u8
        })
        .unwrap();
        let s = Schedule::new(v.cell_dims(), 1).unwrap();
        let r = build_ranges(&v, &s);
        assert_eq!(r[0], [0, 5 * 7 + 4 * 3 + 3 * 11]);
        // Every node's range contains all samples of its cells.
        for l in 0..s.levels() {
            for i in 0..(1u64 << l) {
                let (lo, hi) = s.node_cells(l, i);
                let [mn, mx] = r[(1usize << l) - 1 + i as usize];
                if (0..3).any(|a| lo[a] >= hi[a]) {
                    assert!(mn > mx);
                    continue;
                }
                for k in lo[2]..=hi[2] {
                    for j in lo[1]..=hi[1] {
                        for i2 in lo[0]..=hi[0] {
                            let x = v.get(i2 as usize, j as usize, k as usize);
                            assert!(mn <= x && x <= mx);
                        }
                    }
                }
            }
        }
    }
}
