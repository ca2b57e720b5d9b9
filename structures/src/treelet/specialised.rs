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
use super::walk::{ray_in_box, View};
use super::Treelet;
use crate::accel::{BestHit, Query, RayCounters};
use crate::cell::{cell_interval, intersect_cell_query, intersect_cell_query_in, CellCorners};
use crate::kdtree::core::MAX_LEVELS;
use crate::kdtree::walk::{split_step, Span};
use crate::kdtree::MissingData;
use crate::ray::Ray;
use crate::stack::Stack;
use crate::volume::Voxel;

mod packet;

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

impl Node {
    /// `n` moved to heap position `local`, kd level `level` and parts `parts`.
    #[inline(always)]
    fn at(n: Node, local: u32, level: u16, parts: [u32; 3]) -> Node {
        Node {
            local,
            level,
            parts,
            ..n
        }
    }
}

impl Span for Node {
    #[inline(always)]
    fn t(&mut self) -> (&mut f32, &mut f32) {
        (&mut self.t0, &mut self.t1)
    }
}

/// What a specialised walk reads, gathered once per call: the view of the file, the query, the
/// per-level splits and the deepest treelet level traversed. The single-ray walk and the packet
/// walk (`specialised/packet.rs`) share its steps, so both do the same arithmetic on the same nodes.
struct Walker<'a, T> {
    v: View<'a, T>,
    query: &'a Query,
    splits: &'a [(u8, u8); MAX_LEVELS + 1],
    code_in_query: &'a [bool; 256],
    cells: [u64; 3],
    depth: [u8; 3],
    /// The deepest treelet level traversed.
    t_last: usize,
}

/// How a node of a treelet splits: its axis, the plane, and its two children.
struct Children<N> {
    axis: usize,
    plane: f32,
    low: N,
    high: N,
}

/// Where a cell of a leaf is solved.
enum At<P> {
    /// A finest cell, in place; what the walk's `pass` said of it (the ray's interval in it).
    Finest(P),
    /// A cell of a coarser level of detail, on its box `(lo, hi)`.
    Box([f32; 3], [f32; 3]),
}

/// Count one event when `COUNT` (the walks without counters compile without them).
macro_rules! count {
    ($c:ident . $f:ident) => {
        if COUNT {
            $c.$f += 1;
        }
    };
}

impl<T: Voxel> Treelet<T> {
    /// The [`Walker`] over the levels `0..=t_last`.
    #[inline(always)]
    fn walker(&self, t_last: usize) -> Walker<'_, T> {
        let v = self.view();
        let s = v.schedule;
        Walker {
            v,
            query: &self.query,
            splits: &self.splits,
            code_in_query: &self.code_in_query,
            cells: s.cells(),
            depth: s.depth(),
            t_last,
        }
    }

    /// The specialised walk over the levels `0..=t_last` (see the module docs).
    pub(super) fn walk_specialised<const COUNT: bool>(
        &self,
        t_last: usize,
        ray: &Ray,
        c: &mut RayCounters,
        any_hit: bool,
    ) -> Result<BestHit, MissingData> {
        let w = self.walker(t_last);
        let mut best = BestHit::new();
        let Some((t0, t1)) = w.v.schedule.clip(ray) else {
            return Ok(best);
        };
        let fr = w
            .enter::<COUNT>(0, 0, [0; 3], c)
            .inspect_err(|_| count!(c.nodes))?;
        let root = Node {
            local: 0,
            level: 0,
            frame: 0,
            parts: [0; 3],
            t0,
            t1,
        };
        w.walk_from::<COUNT>(ray, c, any_hit, root, fr, &mut best)?;
        Ok(best)
    }
}

impl<T: Voxel> Walker<'_, T> {
    /// Whether the node at `local` of the treelet at `base` may hold the surface.
    #[inline(always)]
    fn node_in_query(&self, base: usize, local: u32) -> bool {
        if T::TYPE.size() == 1 {
            self.code_in_query[self.v.code(base, local) as usize]
        } else {
            let [mn, mx] = self.v.range(base, local);
            self.query.any_in(mn, mx)
        }
    }

    /// The frame of treelet `id` of level `t`, whose root has parts `p`: its address, its
    /// block's origin, one MMU request (the bits of its pages).
    #[inline(always)]
    fn enter<const COUNT: bool>(
        &self,
        t: usize,
        id: u64,
        p: [u32; 3],
        c: &mut RayCounters,
    ) -> Result<Frame, MissingData> {
        let (v, s) = (&self.v, self.v.schedule);
        let r = &v.rt[t];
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
            end: if t < self.t_last {
                r.bottom + 1
            } else {
                r.bottom
            },
            first,
        })
    }

    /// The children of `cur`, a node of a treelet above its end level: the split of its kd
    /// level, each child's heap position, level and parts (the rest as `cur`). Generic over the
    /// node with `place` building a child: a version taking a `Node` and building its children
    /// in place measured 4–10 % slower in both walks (`render --repeat 5 --threads 1`, rm 512³).
    #[inline(always)]
    fn children<N: Copy>(
        &self,
        cur: N,
        local: u32,
        level: u16,
        parts: [u32; 3],
        place: impl Fn(N, u32, u16, [u32; 3]) -> N,
    ) -> Children<N> {
        let (a, shift) = self.splits[level as usize & MAX_LEVELS];
        let a = a as usize;
        let p = parts[a];
        // Below 2^31 (a cell boundary), so the same f32 through i32.
        let plane = (((2 * p as u64 + 1) * self.cells[a]) >> shift) as i32 as f32;
        let lp: [u32; 3] = std::array::from_fn(|b| if b == a { 2 * p } else { parts[b] });
        let hp: [u32; 3] = std::array::from_fn(|b| lp[b] + (b == a) as u32);
        let low = place(cur, 2 * local + 1, level + 1, lp);
        Children {
            axis: a,
            plane,
            low,
            high: place(low, 2 * local + 2, level + 1, hp),
        }
    }

    /// The id and treelet level of the child treelet whose root is the node at `local` of
    /// frame `fr`'s bottom.
    #[inline(always)]
    fn child_treelet(fr: &Frame, local: u32) -> (usize, u64) {
        let h = fr.end - fr.root;
        let id = (fr.id << h) + (local - ((1u32 << h) - 1)) as u64;
        (fr.t as usize + 1, id)
    }

    /// The lowest and highest cell (exclusive) of the finest leaf with parts `parts`.
    #[inline(always)]
    fn leaf_cells(&self, parts: [u32; 3]) -> ([u64; 3], [u64; 3]) {
        let s = self.v.schedule;
        let d = self.depth;
        (
            std::array::from_fn(|a| s.boundary(a, parts[a] as u64, d[a] as u32)),
            std::array::from_fn(|a| s.boundary(a, parts[a] as u64 + 1, d[a] as u32)),
        )
    }

    /// Hand each cell of the leaf at `local` (parts `parts`) of frame `fr` that spans an
    /// iso-value to `offer`, with its corners and where it is solved ([`At`]). A finest cell's
    /// corners are read only when `pass` returns something for it (the ray or rays passing
    /// through it, [`crate::cell::cell_interval`]), which `offer` is given back.
    #[inline(always)]
    fn leaf_cells_spanning<P>(
        &self,
        fr: &Frame,
        local: u32,
        parts: [u32; 3],
        mut pass: impl FnMut([u32; 3]) -> Option<P>,
        mut offer: impl FnMut([u32; 3], &CellCorners, At<P>),
    ) {
        let v = &self.v;
        let r = &v.rt[fr.t as usize];
        if r.finest {
            // The cells of the leaf, corners from the treelet's block.
            let (lo, hi) = self.leaf_cells(parts);
            for k in lo[2]..hi[2] {
                for j in lo[1]..hi[1] {
                    for i in lo[0]..hi[0] {
                        let cell = [i as u32, j as u32, k as u32];
                        let Some(passing) = pass(cell) else {
                            continue;
                        };
                        let q =
                            [i - fr.first[0], j - fr.first[1], k - fr.first[2]].map(|x| x as usize);
                        let corners = v.cell_corners(fr.base, r, q);
                        if crate::cell::corners_span(&corners, self.query) {
                            offer(cell, &corners, At::Finest(passing));
                        }
                    }
                }
            }
        } else if self.node_in_query(fr.base, local) {
            // A cell of a coarser level of detail: its stored range, then the solver on its
            // box.
            let p = parts.map(|x| x as u64);
            let (corners, lo, hi) = v.lod_cell(fr.base, r, p, fr.first);
            if (0..3).all(|a| hi[a] > lo[a]) && crate::cell::corners_span(&corners, self.query) {
                offer(parts, &corners, At::Box(lo, hi));
            }
        }
    }

    /// The solver on one cell `leaf_cells_spanning` offered, for `ray`: the crossing's t and the
    /// index of its iso-value.
    #[inline(always)]
    fn solve(
        &self,
        ray: &Ray,
        cell: [u32; 3],
        corners: &CellCorners,
        at: At<(f32, f32)>,
    ) -> Option<(f32, u8)> {
        match at {
            At::Finest(span) => intersect_cell_query_in(ray, cell, span, corners, self.query),
            At::Box(lo, hi) => {
                intersect_cell_query(&ray_in_box(ray, lo, hi), [0, 0, 0], corners, self.query)
            }
        }
    }

    /// The walk of the subtree of `start` (a node of frame `fr`, not yet visited), continuing
    /// from the best crossing `best`: what [`Treelet::walk_specialised`] does from the moment it
    /// takes `start` until it has finished that subtree. The packet walk hands a subtree that
    /// only one of its rays still needs to it.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn walk_from<const COUNT: bool>(
        &self,
        ray: &Ray,
        c: &mut RayCounters,
        any_hit: bool,
        start: Node,
        mut fr: Frame,
        best: &mut BestHit,
    ) -> Result<(), MissingData> {
        debug_assert_eq!(start.frame as u32, fr.t);
        let mut frames = [const { MaybeUninit::<Frame>::uninit() }; MAX_TREELET_LEVELS];
        frames[fr.t as usize].write(fr);
        let mut slots = Stack::<Node, { MAX_LEVELS + 1 }>::slots();
        let mut stack = Stack::new(&mut slots);
        let mut cur = start;
        'walk: loop {
            if cur.t0 <= best.t() {
                count!(c.nodes);
                // The node, tested again as the root of the child treelet it enters.
                'node: loop {
                    if (cur.level as u32) < fr.end {
                        // A node of the treelet: its stored range, then its children.
                        if !self.node_in_query(fr.base, cur.local) {
                            break 'node;
                        }
                        let ch = self.children(cur, cur.local, cur.level, cur.parts, Node::at);
                        let t = [cur.t0, cur.t1];
                        let (a, split) = (ch.axis, ch.plane);
                        let Some(next) = split_step(ray, a, split, t, ch.low, ch.high, &mut stack)
                        else {
                            break 'node;
                        };
                        cur = next;
                        continue 'walk;
                    }
                    if (fr.t as usize) < self.t_last {
                        // The root of a child treelet: enter it (one MMU request), then test
                        // the node again as that treelet's root.
                        let (t, id) = Self::child_treelet(&fr, cur.local);
                        fr = self.enter::<COUNT>(t, id, cur.parts, c)?;
                        frames[t].write(fr);
                        cur.local = 0;
                        cur.frame = t as u16;
                        continue 'node;
                    }
                    count!(c.leaves);
                    self.leaf_cells_spanning(
                        &fr,
                        cur.local,
                        cur.parts,
                        |cell| cell_interval(ray, cell),
                        |cell, corners, at| {
                            count!(c.cells);
                            if let Some((t, iso)) = self.solve(ray, cell, corners, at) {
                                count!(c.cell_hits);
                                best.offer(t, cell, iso);
                            }
                        },
                    );
                    if any_hit && best.found() {
                        return Ok(());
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
                // level `f`, which was written when that treelet was entered (or, for the
                // start's, above); it is not overwritten while the entry is pending, since a
                // frame of level `f` is only written on entering a child of the frame of level
                // `f - 1`, which happens at the top of the stack, above every pending entry of
                // level `f` (none are left). No entry is of a level below the start's.
                fr = unsafe { frames[cur.frame as usize].assume_init() };
            }
        }
        Ok(())
    }
}
