//! The front-to-back traversal of the implicit kd-tree (see [`super::core`] for the tree, the
//! papers and our choices): the single-ray walk over a [`NodeSource`], the split of an inner
//! node, and the default leaf test. Its packet form is [`super::packet`].

use super::core::{Leaf, LeafWork, NodeSource, Schedule, MAX_LEVELS};
use crate::accel::{BestHit, Query, RayCounters};
use crate::cell::{cell_interval, test_cell_in};
use crate::ray::Ray;
use crate::stack::Stack;
use crate::volume::Voxel;

/// A pending far child on the traversal stack.
#[derive(Clone, Copy)]
pub(super) struct Entry<C> {
    /// The parent's cursor until the node is visited (see [`NodeSource::enter`]).
    pub(super) at: C,
    pub(super) index: u64,
    pub(super) parts: [u32; 3],
    pub(super) level: u32,
    pub(super) t0: f32,
    pub(super) t1: f32,
}

/// A node of a binary kd walk with its ray interval `[t0, t1]` (the kd-tree walk's [`Entry`],
/// the treelet walk's node).
pub(crate) trait Span: Copy {
    /// `t0` and `t1`, to set.
    fn t(&mut self) -> (&mut f32, &mut f32);
}

impl<C: Copy> Span for Entry<C> {
    #[inline(always)]
    fn t(&mut self) -> (&mut f32, &mut f32) {
        (&mut self.t0, &mut self.t1)
    }
}

/// The step of a binary kd walk at an inner node whose interval the ray crosses and whose
/// range is in the query: the child to go on with, the far child pushed onto `stack` if the
/// ray crosses both; `None` if it crosses neither (the walk pops). `[t0, t1]` is the node's
/// interval, `low` and `high` its children (still carrying it). A ray parallel to the split
/// plane goes on in the child it lies in, in both (low first) if it lies in the plane. The
/// kd-tree walk and the treelet walk both take it.
#[inline(always)]
pub(crate) fn split_step<N: Span, const K: usize>(
    ray: &Ray,
    a: usize,
    split: f32,
    [t0, t1]: [f32; 2],
    low: N,
    high: N,
    stack: &mut Stack<'_, N, K>,
) -> Option<N> {
    let d = ray.dir[a];
    if d == 0.0 {
        let o = ray.origin_minus(a, split);
        return Some(if o < 0.0 {
            low
        } else if o > 0.0 {
            high
        } else {
            // The ray lies in the split plane: both children.
            stack.push(high);
            low
        });
    }
    let ts = ray.plane_t(a, split);
    let (mut near, mut far) = if d > 0.0 { (low, high) } else { (high, low) };
    *near.t().1 = t1.min(ts);
    *far.t().0 = t0.max(ts);
    let go_near = ts > t0;
    let go_far = ts < t1;
    if go_near {
        if go_far {
            stack.push(far);
        }
        Some(near)
    } else if go_far {
        Some(far)
    } else {
        None
    }
}

/// How an inner node splits: its axis, the plane, and its children's parts.
pub(crate) struct Split {
    pub(crate) axis: usize,
    pub(crate) plane: f32,
    pub(crate) low: [u32; 3],
    pub(crate) high: [u32; 3],
}

impl Split {
    /// The split of the node of level `l` with `parts`.
    #[inline(always)]
    pub(crate) fn of(schedule: &Schedule, l: usize, parts: [u32; 3]) -> Split {
        let a = schedule.axis(l);
        let p = parts[a];
        // The children's parts, built by selection rather than by writing `parts[a]`: a store
        // at a run-time index forced the entry through memory and stalled the copy that
        // followed (measured: 12 % of the walk).
        let low: [u32; 3] = std::array::from_fn(|b| if b == a { 2 * p } else { parts[b] });
        Split {
            axis: a,
            plane: schedule.split(l, p as u64) as f32,
            low,
            high: std::array::from_fn(|b| low[b] + (b == a) as u32),
        }
    }
}

/// The walk met data that is not present (an out-of-core structure's MMU said no).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MissingData;

/// The result of a walk: the best crossing, or [`MissingData`].
pub type WalkResult = Result<BestHit, MissingData>;

/// Front-to-back traversal of the implicit tree (see the module docs), down to the schedule's
/// leaves. `any_hit` stops at the first crossing found (shadow rays).
#[inline]
pub fn walk<T: Voxel, S: NodeSource<T>>(
    schedule: &Schedule,
    source: &S,
    query: &Query,
    ray: &Ray,
    c: &mut RayCounters,
    any_hit: bool,
) -> WalkResult {
    walk_to(
        schedule,
        schedule.levels() as u32,
        source,
        query,
        ray,
        c,
        any_hit,
    )
}

/// [`walk`], treating the nodes of level `leaf_level` (at most the schedule's leaf level) as
/// leaves and handing them to [`NodeSource::leaf`]: `treelet` stops at the deepest level of
/// detail loaded.
#[inline]
pub fn walk_to<T: Voxel, S: NodeSource<T>>(
    schedule: &Schedule,
    leaf_level: u32,
    source: &S,
    query: &Query,
    ray: &Ray,
    c: &mut RayCounters,
    any_hit: bool,
) -> WalkResult {
    debug_assert!(leaf_level as usize <= schedule.levels());
    let mut best = BestHit::new();
    let Some((t0, t1)) = schedule.clip(ray) else {
        return Ok(best);
    };
    let root = Entry {
        at: source.root(),
        index: 0,
        parts: [0; 3],
        level: 0,
        t0,
        t1,
    };
    walk_from(
        schedule, leaf_level, source, query, ray, c, any_hit, root, &mut best,
    )?;
    Ok(best)
}

/// The walk of the subtree of node `start` (not yet visited; its interval `[t0, t1]` has
/// positive length), continuing from the best crossing `best`: exactly what [`walk_to`] does
/// from the moment it takes `start` until it has finished that subtree. The packet walk hands
/// a subtree that only one of its rays still needs to it.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn walk_from<T: Voxel, S: NodeSource<T>>(
    schedule: &Schedule,
    leaf_level: u32,
    source: &S,
    query: &Query,
    ray: &Ray,
    c: &mut RayCounters,
    any_hit: bool,
    start: Entry<S::Cursor>,
    best: &mut BestHit,
) -> Result<(), MissingData> {
    let levels = leaf_level;
    let mut slots = Stack::<Entry<S::Cursor>, { MAX_LEVELS + 1 }>::slots();
    let mut stack = Stack::new(&mut slots);
    let mut cur = start;
    'walk: loop {
        // `cur` is a node whose interval has positive length; skip it if it starts after the
        // best crossing so far.
        if cur.t0 <= best.t() {
            c.nodes += 1;
            let at = source
                .enter(cur.at, cur.level, cur.index, c)
                .ok_or(MissingData)?;
            if cur.level == levels {
                c.leaves += 1;
                let leaf = Leaf::new(at, cur.level, cur.index, cur.parts);
                let mut work = LeafWork {
                    query,
                    ray,
                    best,
                    c,
                };
                source.leaf(schedule, &leaf, &mut work)?;
                if any_hit && best.found() {
                    return Ok(());
                }
            } else {
                let l = cur.level as usize;
                let [mn, mx] = source
                    .node(at, cur.level, cur.index, c)
                    .ok_or(MissingData)?;
                if query.any_in(mn, mx) {
                    let Split {
                        axis: a,
                        plane: split,
                        low: lp,
                        high: hp,
                    } = Split::of(schedule, l, cur.parts);
                    let low = Entry {
                        at,
                        level: cur.level + 1,
                        index: 2 * cur.index,
                        parts: lp,
                        ..cur
                    };
                    let high = Entry {
                        index: 2 * cur.index + 1,
                        parts: hp,
                        ..low
                    };
                    let t = [cur.t0, cur.t1];
                    if let Some(next) = split_step(ray, a, split, t, low, high, &mut stack) {
                        cur = next;
                        continue 'walk;
                    }
                }
            }
        }
        // At most one entry is pushed per level on the way down: the stack holds them all.
        match stack.pop() {
            Some(next) => cur = next,
            None => break,
        }
    }
    Ok(())
}

/// Test every cell of a leaf of the schedule's leaf level (the default [`NodeSource::leaf`]).
#[inline(always)]
pub fn test_leaf_cells<T: Voxel, S: NodeSource<T> + ?Sized>(
    schedule: &Schedule,
    source: &S,
    leaf: &Leaf<S::Cursor>,
    w: &mut LeafWork<'_>,
) -> Result<(), MissingData> {
    let (lo, hi) = schedule.leaf_cell_range(leaf.parts);
    for k in lo[2]..hi[2] {
        for j in lo[1]..hi[1] {
            for i in lo[0]..hi[0] {
                let cell = [i as u32, j as u32, k as u32];
                // Only the cells the ray passes through are read (and, out of core, asked of
                // the MMU).
                let Some(span) = cell_interval(w.ray, cell) else {
                    continue;
                };
                let corners = source.corners(leaf, cell, w.c).ok_or(MissingData)?;
                test_cell_in(w.ray, cell, span, &corners, w.query, w.best, w.c);
            }
        }
    }
    Ok(())
}
