//! The paper's treelet traversal (§3.2.1, Figure 3): a walk specialised to the treelet file.
//!
//! The generic walk (`kdtree::walk::walk_to` over [`super::View`]) asks at every node whether
//! a new treelet starts there (`root_of[level]`), carries a cursor of the treelet's address and the
//! node's `(level, index)` in every pending entry, and compares the node's level with the leaf
//! level. Here the walk knows the treelets:
//!
//! * **One treelet at a time.** The walk stays in the current treelet (its record's address,
//!   its level, the kd level where it ends, its block's origin: a [`Frame`], set once when the
//!   treelet is entered). A node is its heap position in the treelet (`local`), so a node's
//!   range is one load from the record, and a pending entry is 28 bytes.
//! * **Leaving only at the bottom.** A node above the treelet's end level is split; a node at
//!   that level is the root of a child treelet (entered with one MMU check: the bits of its
//!   pages), or, in the deepest level traversed, a leaf: the finest cells, whose corners come
//!   from the block, or a cell of a coarser level of detail.
//! * **Frames by level.** Pending entries name their treelet by its level: entries on the stack
//!   never belong to a deeper treelet than the one being walked (a child treelet is entered
//!   from the top of the stack), so one frame per treelet level is all the walk keeps.
//!
//! The cells offered to the solver, the nodes visited and the counters are those of the generic
//! walk, in the same order (`tests.rs` checks hits and counters against it); the split planes,
//! intervals and the early-out (`t_near > best` only) are the same code.

use std::mem::MaybeUninit;

use super::layout::PAGE;
use super::walk::ray_in_box;
use super::Treelet;
use crate::accel::{BestHit, RayCounters};
use crate::cell::intersect_cell_query;
use crate::kdtree::core::MAX_LEVELS;
use crate::kdtree::walk::{split_step, Span};
use crate::kdtree::MissingData;
use crate::ray::Ray;
use crate::stack::Stack;
use crate::volume::Voxel;

/// Most treelet levels a file has: heights are at least 3 ([`super::HEIGHTS`]) and a tree
/// has at most [`MAX_LEVELS`] + 1 node levels.
pub(super) const MAX_TREELET_LEVELS: usize = MAX_LEVELS.div_ceil(3) + 1;

/// The treelet being walked at one treelet level.
#[derive(Clone, Copy)]
struct Frame {
    /// Byte offset of its record.
    base: usize,
    /// Its id (the index of its root node on its root's kd level).
    id: u64,
    /// Its treelet level.
    t: u32,
    /// kd level of its root.
    root: u32,
    /// kd level at which the walk leaves the treelet: a child treelet's roots (levels above
    /// the deepest traversed), else the leaves (finest cells or cells of its level of detail).
    end: u32,
    /// Block sample of the treelet's first voxel (see [`super::View::block_first`]).
    first: [u64; 3],
}

/// A node of the walk: its place in its treelet, its parts per axis and its ray interval.
#[derive(Clone, Copy)]
struct Node {
    /// Heap position in the treelet (`0` its root); at the treelet's end level, the children
    /// of its bottom nodes continue the numbering.
    local: u32,
    level: u16,
    /// Treelet level of its treelet (the [`Frame`] it belongs to).
    frame: u16,
    parts: [u32; 3],
    t0: f32,
    t1: f32,
}

impl Span for Node {
    #[inline(always)]
    fn t(&mut self) -> (&mut f32, &mut f32) {
        (&mut self.t0, &mut self.t1)
    }
}

impl<T: Voxel> Treelet<T> {
    /// The specialised walk over the levels `0..=t_last` (see the module docs).
    pub(super) fn walk_specialised<const COUNT: bool>(
        &self,
        t_last: usize,
        ray: &Ray,
        c: &mut RayCounters,
        any_hit: bool,
    ) -> Result<BestHit, MissingData> {
        let v = self.view();
        let s = v.schedule;
        let rt = v.rt;
        let query = &self.query;
        let splits = &self.splits;
        let mut best = BestHit::new();
        let Some((t0, t1)) = s.clip(ray) else {
            return Ok(best);
        };
        let cells = s.cells();
        let depth = s.depth();
        let code_in_query = &*self.code_in_query;
        // Whether the node at `local` of the treelet at `base` may hold the surface.
        let node_in_query = |base: usize, local: u32| {
            if T::TYPE.size() == 1 {
                code_in_query[v.code(base, local) as usize]
            } else {
                let [mn, mx] = v.range(base, local);
                query.any_in(mn, mx)
            }
        };
        macro_rules! count {
            ($c:ident . $f:ident) => {
                if COUNT {
                    $c.$f += 1;
                }
            };
        }
        // The frame of treelet `id` of level `t`, whose root has parts `p`: its address, its
        // block's origin, one MMU request (the bits of its pages).
        let enter = |t: usize, id: u64, p: [u32; 3], c: &mut RayCounters| {
            let r = &rt[t];
            let base = r.record_offset(id) as usize;
            let last = base + r.layout.record as usize - 1;
            count!(c.mmu_requests);
            if !(base / PAGE..=last / PAGE).all(|page| v.pages.is_present(page)) {
                count!(c.mmu_misses);
                return Err(MissingData);
            }
            let first = std::array::from_fn(|a| {
                let lo = if r.finest {
                    s.boundary(a, p[a] as u64, r.root_splits[a])
                } else {
                    (p[a] as u64) << (r.bottom_splits[a] - r.root_splits[a])
                };
                lo.saturating_sub(1)
            });
            Ok(Frame {
                base,
                id,
                t: t as u32,
                root: r.root,
                end: if t < t_last { r.bottom + 1 } else { r.bottom },
                first,
            })
        };
        let mut frames = [const { MaybeUninit::<Frame>::uninit() }; MAX_TREELET_LEVELS];
        let mut slots = Stack::<Node, { MAX_LEVELS + 1 }>::slots();
        let mut stack = Stack::new(&mut slots);
        let mut cur = Node {
            local: 0,
            level: 0,
            frame: 0,
            parts: [0; 3],
            t0,
            t1,
        };
        let mut fr = enter(0, 0, [0; 3], c).inspect_err(|_| count!(c.nodes))?;
        frames[0].write(fr);
        'walk: loop {
            if cur.t0 <= best.t() {
                count!(c.nodes);
                // The node, tested again as the root of the child treelet it enters.
                'node: loop {
                    let level = cur.level as u32;
                    if level < fr.end {
                        // A node of the treelet: its stored range, then its children.
                        if !node_in_query(fr.base, cur.local) {
                            break 'node;
                        }
                        let (a, shift) = splits[level as usize & MAX_LEVELS];
                        let a = a as usize;
                        let p = cur.parts[a];
                        // Below 2^31 (a cell boundary), so the same f32 through i32.
                        let split = (((2 * p as u64 + 1) * cells[a]) >> shift) as i32 as f32;
                        let lp: [u32; 3] =
                            std::array::from_fn(|b| if b == a { 2 * p } else { cur.parts[b] });
                        let hp: [u32; 3] = std::array::from_fn(|b| lp[b] + (b == a) as u32);
                        let low = Node {
                            local: 2 * cur.local + 1,
                            level: cur.level + 1,
                            parts: lp,
                            ..cur
                        };
                        let high = Node {
                            local: low.local + 1,
                            parts: hp,
                            ..low
                        };
                        let t = [cur.t0, cur.t1];
                        let Some(next) = split_step(ray, a, split, t, low, high, &mut stack) else {
                            break 'node;
                        };
                        cur = next;
                        continue 'walk;
                    }
                    if (fr.t as usize) < t_last {
                        // The root of a child treelet: enter it (one MMU request), then test
                        // the node again as that treelet's root.
                        let h = fr.end - fr.root;
                        let id = (fr.id << h) + (cur.local - ((1u32 << h) - 1)) as u64;
                        let t = fr.t as usize + 1;
                        fr = enter(t, id, cur.parts, c)?;
                        frames[t].write(fr);
                        cur.local = 0;
                        cur.frame = t as u16;
                        continue 'node;
                    }
                    count!(c.leaves);
                    let r = &rt[fr.t as usize];
                    if r.finest {
                        // The cells of the leaf, corners from the treelet's block.
                        let lo: [u64; 3] = std::array::from_fn(|a| {
                            s.boundary(a, cur.parts[a] as u64, depth[a] as u32)
                        });
                        let hi: [u64; 3] = std::array::from_fn(|a| {
                            s.boundary(a, cur.parts[a] as u64 + 1, depth[a] as u32)
                        });
                        for k in lo[2]..hi[2] {
                            for j in lo[1]..hi[1] {
                                for i in lo[0]..hi[0] {
                                    let cell = [i as u32, j as u32, k as u32];
                                    let q = [i - fr.first[0], j - fr.first[1], k - fr.first[2]]
                                        .map(|x| x as usize);
                                    let corners = v.cell_corners(fr.base, r, q);
                                    if crate::cell::corners_span(&corners, query) {
                                        count!(c.cells);
                                        if let Some((t, iso)) =
                                            intersect_cell_query(ray, cell, &corners, query)
                                        {
                                            count!(c.cell_hits);
                                            best.offer(t, cell, iso);
                                        }
                                    }
                                }
                            }
                        }
                    } else {
                        // A cell of a coarser level of detail: its stored range, then the
                        // solver on its box.
                        if node_in_query(fr.base, cur.local) {
                            let p = cur.parts.map(|x| x as u64);
                            let (corners, lo, hi) = v.lod_cell(fr.base, r, p, fr.first);
                            if (0..3).all(|a| hi[a] > lo[a])
                                && crate::cell::corners_span(&corners, query)
                            {
                                count!(c.cells);
                                let mapped = ray_in_box(ray, lo, hi);
                                if let Some((t, iso)) =
                                    intersect_cell_query(&mapped, [0, 0, 0], &corners, query)
                                {
                                    count!(c.cell_hits);
                                    best.offer(t, cur.parts, iso);
                                }
                            }
                        }
                    }
                    if any_hit && best.found() {
                        return Ok(best);
                    }
                    break 'node;
                }
            }
            // At most one entry is pushed per kd level on the way down: the stack holds them.
            match stack.pop() {
                Some(next) => cur = next,
                None => break,
            }
            if cur.frame as u32 != fr.t {
                // SAFETY: an entry of treelet level `f` was pushed while walking the frame of
                // level `f`, which was written when that treelet was entered; it is not
                // overwritten while the entry is pending, since a frame of level `f` is only
                // written on entering a child of the frame of level `f - 1`, which happens at
                // the top of the stack, above every pending entry of level `f` (none are left).
                fr = unsafe { frames[cur.frame as usize].assume_init() };
            }
        }
        Ok(best)
    }
}
