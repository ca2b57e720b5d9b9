//! The octree's traversal: children from the parent's per-child ranges, the front-to-back walk
//! with its path, bricks and neighbours located through the path, cells at full resolution or
//! at a level of detail, and the hit's normal.

use super::*;

impl<T: Voxel> Octree<T> {
    #[inline(always)]
    pub(super) fn bytes(&self) -> &[u8] {
        self.body.bytes()
    }

    #[inline(always)]
    pub(super) fn read(&self, o: usize) -> T {
        let b = std::mem::size_of::<T>();
        T::from_bytes(&self.bytes()[o..o + b], true)
    }

    /// Child `c` of stored node `n` (whose children have exponent `e - 1`).
    #[inline(always)]
    pub(super) fn node_child(&self, n: u32, e: u32, c: usize) -> Child<T> {
        let b = std::mem::size_of::<T>();
        let nb = 5 + 24 * b;
        let o = n as usize * nb;
        // One bounds check for the whole node (the validating pass made it always pass).
        let node = &self.bytes()[o..o + nb];
        let at = 5 + 3 * b * c;
        let v = &node[at..at + 3 * b];
        let (min, max, rep) = (
            T::from_bytes(&v[..b], true),
            T::from_bytes(&v[b..2 * b], true),
            T::from_bytes(&v[2 * b..], true),
        );
        let r = if min < max {
            let first = u32::from_le_bytes([node[0], node[1], node[2], node[3]]);
            let mask = node[4] as u32;
            let idx = first + (mask & ((1u32 << c) - 1)).count_ones();
            if e > 2 {
                Ref::Node(idx)
            } else {
                Ref::Brick(idx)
            }
        } else if min == max {
            Ref::Const(min)
        } else {
            Ref::Empty
        };
        Child { min, max, rep, r }
    }

    /// Child `c` of node `(r, e, p)`.
    #[inline(always)]
    pub(super) fn child(&self, r: Ref<T>, e: u32, p: [u32; 3], c: usize) -> Child<T> {
        match r {
            Ref::Node(n) => self.node_child(n, e, c),
            Ref::Const(v) => {
                let g = self.grids[e as usize - 1];
                let inside = (0..3).all(|a| ((2 * p[a] as u64) | ((c as u64 >> a) & 1)) < g[a]);
                let r = if inside { Ref::Const(v) } else { Ref::Empty };
                Child {
                    min: v,
                    max: v,
                    rep: v,
                    r,
                }
            }
            _ => Child {
                min: T::MAX,
                max: T::MIN,
                rep: T::MIN,
                r: Ref::Empty,
            },
        }
    }

    /// Voxel `idx` (0..8, x fastest) of brick `b`.
    #[inline(always)]
    pub(super) fn brick_voxel(&self, b: u32, idx: usize) -> T {
        let s = std::mem::size_of::<T>();
        self.read(self.layout.bricks_offset() as usize + (b as usize * 8 + idx) * s)
    }

    /// Fill `out` (dims `od`, origin `lo`, level-`t` coordinates) over `[lo, hi)` with what
    /// node `(r, e, p)` holds there: voxels for `t = 0`, `rep`s of the nodes of exponent `t`
    /// otherwise.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn fill(
        &self,
        r: Ref<T>,
        rep: T,
        e: u32,
        p: [u64; 3],
        t: u32,
        lo: [u64; 3],
        hi: [u64; 3],
        out: &mut [T],
        od: [usize; 3],
    ) {
        let sh = e - t;
        let a: [u64; 3] = std::array::from_fn(|x| (p[x] << sh).max(lo[x]));
        let b: [u64; 3] = std::array::from_fn(|x| ((p[x] + 1) << sh).min(hi[x]));
        if (0..3).any(|x| a[x] >= b[x]) {
            return;
        }
        let at = |i: u64, j: u64, k: u64| {
            (i - lo[0]) as usize + od[0] * ((j - lo[1]) as usize + od[1] * (k - lo[2]) as usize)
        };
        match r {
            Ref::Empty => {}
            Ref::Const(v) => {
                for k in a[2]..b[2] {
                    for j in a[1]..b[1] {
                        for i in a[0]..b[0] {
                            out[at(i, j, k)] = v;
                        }
                    }
                }
            }
            _ if e == t => out[at(p[0], p[1], p[2])] = rep,
            Ref::Brick(bi) => {
                for k in a[2]..b[2] {
                    for j in a[1]..b[1] {
                        for i in a[0]..b[0] {
                            let idx = (i & 1) | ((j & 1) << 1) | ((k & 1) << 2);
                            out[at(i, j, k)] = self.brick_voxel(bi, idx as usize);
                        }
                    }
                }
            }
            Ref::Node(n) => {
                for c in 0..8usize {
                    let q: [u64; 3] = std::array::from_fn(|x| 2 * p[x] + ((c as u64 >> x) & 1));
                    let csh = sh - 1;
                    if (0..3).any(|x| (q[x] << csh) >= b[x] || ((q[x] + 1) << csh) <= a[x]) {
                        continue;
                    }
                    let ch = self.node_child(n, e, c);
                    self.fill(ch.r, ch.rep, e - 1, q, t, lo, hi, out, od);
                }
            }
        }
    }

    /// Whether the walk stops at a node of exponent `e` entered at `t0`.
    #[inline(always)]
    pub(super) fn stops(&self, lod: Lod, e: u32, t0: f32, dir_len: f32) -> bool {
        match lod {
            Lod::Full => false,
            Lod::Level(l) => e == l as u32,
            Lod::Footprint { angle } => ((1u64 << e) as f32) <= angle * t0 * dir_len,
        }
    }

    /// The node of exponent `t` at `q` (coordinates at `t`) and its rep, found by descending
    /// from the lowest node on `path` (above `from`) that holds it; `path[from]` is a node of
    /// exponent `from ≥ t` on the way to a neighbour of `q`, or an ancestor of `q`.
    #[inline(always)]
    pub(super) fn locate_at(
        &self,
        path: &WalkPath<T>,
        from: u32,
        t: u32,
        q: [u64; 3],
    ) -> (Ref<T>, T) {
        let (_, p0, _) = path[from as usize];
        let mut e = from;
        while (0..3).any(|a| (q[a] >> (e - t)) != p0[a] as u64 >> (e - from)) {
            e += 1;
        }
        let (mut r, _, mut rep) = path[e as usize];
        while e > t {
            match r {
                Ref::Node(n) => {
                    let ci = (0..3).fold(0usize, |acc, a| {
                        acc | ((((q[a] >> (e - 1 - t)) & 1) as usize) << a)
                    });
                    let ch = self.node_child(n, e, ci);
                    r = ch.r;
                    rep = ch.rep;
                    e -= 1;
                }
                Ref::Const(v) => return (r, v),
                _ => return (r, rep),
            }
        }
        (r, rep)
    }

    /// The rep of node `q` of exponent `e < root_e`, read from its parent's entries; the parent
    /// is located from `path` (whose node at `e + 1` is on the way to a neighbour of `q`), and
    /// `cache` keeps the last parent so that siblings cost one read each.
    #[inline(always)]
    pub(super) fn rep_at(
        &self,
        path: &WalkPath<T>,
        e: u32,
        q: [u64; 3],
        cache: &mut Option<([u64; 3], Ref<T>)>,
    ) -> T {
        let pq = q.map(|x| x >> 1);
        let parent = match *cache {
            Some((at, r)) if at == pq => r,
            _ => {
                let (r, _) = self.locate_at(path, e + 1, e + 1, pq);
                *cache = Some((pq, r));
                r
            }
        };
        let ci = (0..3).fold(0usize, |acc, a| acc | (((q[a] & 1) as usize) << a));
        match parent {
            Ref::Node(n) => self.node_child(n, e + 1, ci).rep,
            Ref::Const(v) => v,
            // Bricks have no child entries and empty nodes hold no node (never asked for).
            _ => T::MIN,
        }
    }

    /// The 2³ voxels of a located brick (a constant child gives its value eight times; an
    /// empty one, outside the volume, zeros that are never read).
    #[inline(always)]
    pub(super) fn brick_values(&self, r: Ref<T>) -> [T; 8] {
        let bs = std::mem::size_of::<T>();
        match r {
            Ref::Brick(b) => {
                let o = self.layout.bricks_offset() as usize + b as usize * 8 * bs;
                let bytes = &self.bytes()[o..o + 8 * bs];
                std::array::from_fn(|n| T::from_bytes(&bytes[n * bs..(n + 1) * bs], true))
            }
            Ref::Const(v) => [v; 8],
            _ => [T::default(); 8],
        }
    }

    /// The 3³ samples of brick `p`'s cells (its own 2³ and the +1 layer) into `block`
    /// (x fastest), from the bricks `p + d` whose bit `d` is set in `needed`; the path is the
    /// walk's (brick `p` at exponent 1).
    #[inline(always)]
    pub(super) fn leaf_block(
        &self,
        path: &WalkPath<T>,
        p: [u64; 3],
        needed: u8,
        block: &mut [T; 27],
    ) {
        let dims = self.layout.volume.dims;
        for dn in 0..8usize {
            if needed & (1 << dn) == 0 {
                continue;
            }
            let dd = [dn & 1, (dn >> 1) & 1, dn >> 2];
            let q: [u64; 3] = std::array::from_fn(|a| p[a] + dd[a] as u64);
            if (0..3).any(|a| 2 * q[a] >= dims[a]) {
                continue;
            }
            let (r, _) = if dn == 0 {
                (path[1].0, path[1].2)
            } else {
                self.locate_at(path, 1, 1, q)
            };
            let vals = self.brick_values(r);
            // Brick offset d = 0 fills block 0..2, d = 1 fills block 2 (its voxel 0).
            let n: [usize; 3] = std::array::from_fn(|a| 2 - dd[a]);
            for z in 0..n[2] {
                for y in 0..n[1] {
                    for x in 0..n[0] {
                        let bx = 2 * dd[0] + x;
                        let by = 2 * dd[1] + y;
                        let bz = 2 * dd[2] + z;
                        block[bx + 3 * (by + 3 * bz)] = vals[x | (y << 1) | (z << 2)];
                    }
                }
            }
        }
    }

    /// The voxels `[lo, hi)` into `out` (dims `od`, origin `lo`) that [`normal_at`] reads for
    /// `cell` (those with at most one coordinate outside the cell's corners), brick by brick,
    /// each brick located from `path` (whose node at `from` is a brick's ancestor at that
    /// exponent). Bricks holding none of those samples are skipped; their voxels stay unset.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub(super) fn gather_voxels(
        &self,
        path: &WalkPath<T>,
        from: u32,
        lo: [u64; 3],
        hi: [u64; 3],
        cell: [u64; 3],
        out: &mut [T],
        od: [usize; 3],
    ) {
        for bz in lo[2] >> 1..=(hi[2] - 1) >> 1 {
            for by in lo[1] >> 1..=(hi[1] - 1) >> 1 {
                for bx in lo[0] >> 1..=(hi[0] - 1) >> 1 {
                    let q = [bx, by, bz];
                    // Axes along which the brick misses the cell's corners [c, c + 1].
                    let off = (0..3)
                        .filter(|&a| 2 * q[a] + 1 < cell[a] || 2 * q[a] > cell[a] + 1)
                        .count();
                    if off > 1 {
                        continue;
                    }
                    let (r, _) = self.locate_at(path, from, 1, q);
                    let vals = self.brick_values(r);
                    let a: [u64; 3] = std::array::from_fn(|x| (2 * q[x]).max(lo[x]));
                    let b: [u64; 3] = std::array::from_fn(|x| (2 * q[x] + 2).min(hi[x]));
                    for k in a[2]..b[2] {
                        for j in a[1]..b[1] {
                            for i in a[0]..b[0] {
                                let o = (i - lo[0]) as usize
                                    + od[0] * ((j - lo[1]) as usize + od[1] * (k - lo[2]) as usize);
                                out[o] = vals[((i & 1) | ((j & 1) << 1) | ((k & 1) << 2)) as usize];
                            }
                        }
                    }
                }
            }
        }
    }

    /// The ray's intervals in the eight children of node `(e, p)` with interval `[t0, t1]`:
    /// `(start, end)` per child, `start < end` for those it passes through. Built from the
    /// split planes with [`Ray::plane_t`] and exact `min`/`max`, so a child's interval is the
    /// one [`Ray::clip_box`] gives its box (the cells of a brick included).
    #[inline(always)]
    pub(super) fn split(ray: &Ray, e: u32, p: [u64; 3], t0: f32, t1: f32) -> [(f32, f32); 8] {
        let half = 1u64 << (e - 1);
        let mut lo_iv = [(t0, t1); 3];
        let mut hi_iv = [(t0, t1); 3];
        for a in 0..3 {
            let mid = ((p[a] << e) + half) as f32;
            let dd = ray.dir[a];
            if dd == 0.0 {
                let o = ray.origin_minus(a, mid);
                if o > 0.0 {
                    lo_iv[a] = (f32::INFINITY, f32::NEG_INFINITY);
                }
                if o < 0.0 {
                    hi_iv[a] = (f32::INFINITY, f32::NEG_INFINITY);
                }
            } else {
                let ts = ray.plane_t(a, mid);
                let (near, far) = if dd > 0.0 {
                    (&mut lo_iv[a], &mut hi_iv[a])
                } else {
                    (&mut hi_iv[a], &mut lo_iv[a])
                };
                near.1 = ts;
                far.0 = ts;
            }
        }
        std::array::from_fn(|ci| {
            let pick = |a: usize| {
                if (ci >> a) & 1 == 1 {
                    hi_iv[a]
                } else {
                    lo_iv[a]
                }
            };
            let (x, y, z) = (pick(0), pick(1), pick(2));
            (t0.max(x.0).max(y.0).max(z.0), t1.min(x.1).min(y.1).min(z.1))
        })
    }

    /// Front-to-back walk (module docs); the best crossing and the exponent it was found at
    /// (the normal's gather finds the path to it again, [`Octree::hit_path`]).
    pub(super) fn walk(&self, ray: &Ray, c: &mut RayCounters, any_hit: bool) -> (BestHit, u32) {
        let mut best = BestHit::new();
        let mut best_e = 0u32;
        if let Some(root) = self.root_entry(ray) {
            let mut path = [(Ref::<T>::Empty, [0u32; 3], T::MIN); MAX_E + 1];
            let mut w = SingleWalk {
                best: &mut best,
                best_e: &mut best_e,
                path: &mut path,
                c,
                any_hit,
            };
            self.walk_from(ray, root, &mut w);
        }
        (best, best_e)
    }

    /// The root's stack entry for `ray`: its interval in the volume's box, or `None` when the
    /// ray misses the box or the root holds no iso-value of the query.
    #[inline(always)]
    pub(super) fn root_entry(&self, ray: &Ray) -> Option<Entry<T>> {
        let d = self.layout.volume.dims;
        let hi = [(d[0] - 1) as f32, (d[1] - 1) as f32, (d[2] - 1) as f32];
        let (t0, t1) = ray.clip_box([0.0; 3], hi);
        if t0.partial_cmp(&t1) != Some(std::cmp::Ordering::Less)
            || !self
                .query
                .any_in(self.root.min.to_f32(), self.root.max.to_f32())
        {
            return None;
        }
        Some(Entry {
            r: self.root.r,
            rep: self.root.rep,
            e: self.layout.root_e,
            p: [0; 3],
            t0,
            t1,
        })
    }

    /// The walk of [`Octree::walk`] from node `cur` on: `w.path` holds `cur`'s ancestors, `w.best`
    /// the crossing found so far; the subtree of `cur` is walked front to back (the packet walk
    /// hands a subtree that only one of its rays still needs to this).
    pub(super) fn walk_from(&self, ray: &Ray, mut cur: Entry<T>, w: &mut SingleWalk<'_, T>) {
        let SingleWalk {
            best,
            best_e,
            path,
            c,
            any_hit,
        } = w;
        let any_hit = *any_hit;
        let cells = self.layout.volume.dims.map(|x| x - 1);
        let dir_len = ray.dir.length();
        let lod = LevelsOfDetail::lod(self);
        let query = &self.query;
        let mut slots = Stack::<Entry<T>, STACK>::slots();
        let mut stack = Stack::new(&mut slots);
        'walk: loop {
            'node: {
                if cur.t0 > best.t() {
                    break 'node;
                }
                c.nodes += 1;
                let e = cur.e;
                path[e as usize] = (cur.r, cur.p, cur.rep);
                let p = cur.p.map(|x| x as u64);
                if self.stops(lod, e, cur.t0, dir_len) {
                    self.lod_cell(ray, path, e, p, best, best_e, c);
                } else if e == 1 {
                    c.leaves += 1;
                    let lo = p.map(|x| 2 * x);
                    // The brick's cells are its "children": skip those the ray does not pass,
                    // and fetch only the neighbour bricks the passed cells reach into (cell
                    // (i, j, k) of the brick needs bricks p + d for d ≤ (i, j, k)).
                    let iv = Self::split(ray, 1, p, cur.t0, cur.t1);
                    let mut needed = 0u8;
                    for (ci, &(s, t)) in iv.iter().enumerate() {
                        if s < t {
                            needed |= REACH[ci];
                        }
                    }
                    let mut block = [T::default(); 27];
                    self.leaf_block(path, p, needed, &mut block);
                    let before = best.get();
                    for (ci, &(s, t)) in iv.iter().enumerate() {
                        let (i, j, k) = (ci & 1, (ci >> 1) & 1, ci >> 2);
                        let cell = [lo[0] + i as u64, lo[1] + j as u64, lo[2] + k as u64];
                        if s.partial_cmp(&t) != Some(std::cmp::Ordering::Less)
                            || (0..3).any(|a| cell[a] >= cells[a])
                        {
                            continue;
                        }
                        let corners: CellCorners = std::array::from_fn(|n| {
                            let (x, y, z) = (i + (n & 1), j + ((n >> 1) & 1), k + (n >> 2));
                            block[x + 3 * (y + 3 * z)].to_f32()
                        });
                        let cell = cell.map(|x| x as u32);
                        test_cell(ray, cell, &corners, query, best, c);
                    }
                    if best.get() != before {
                        **best_e = 0;
                    }
                } else {
                    let iv = Self::split(ray, e, p, cur.t0, cur.t1);
                    let mut kids = [MaybeUninit::<Entry<T>>::uninit(); 8];
                    let mut nk = 0usize;
                    for (ci, &(s, t)) in iv.iter().enumerate() {
                        if s.partial_cmp(&t) != Some(std::cmp::Ordering::Less) {
                            continue;
                        }
                        let ch = self.child(cur.r, e, cur.p, ci);
                        if matches!(ch.r, Ref::Empty)
                            || !query.any_in(ch.min.to_f32(), ch.max.to_f32())
                        {
                            continue;
                        }
                        let q: [u32; 3] =
                            std::array::from_fn(|a| 2 * cur.p[a] + ((ci >> a) & 1) as u32);
                        let entry = Entry {
                            r: ch.r,
                            rep: ch.rep,
                            e: e - 1,
                            p: q,
                            t0: s,
                            t1: t,
                        };
                        // Insertion by entry t (front to back).
                        let mut at = nk;
                        while at > 0 {
                            // SAFETY: slots below `nk` were written.
                            let prev = unsafe { kids[at - 1].assume_init() };
                            if prev.t0 <= s {
                                break;
                            }
                            kids[at].write(prev);
                            at -= 1;
                        }
                        kids[at].write(entry);
                        nk += 1;
                    }
                    if nk > 0 {
                        for k in (1..nk).rev() {
                            // SAFETY: slots below `nk` were written.
                            stack.push(unsafe { kids[k].assume_init() });
                        }
                        // SAFETY: nk > 0, slot 0 was written.
                        cur = unsafe { kids[0].assume_init() };
                        continue 'walk;
                    }
                }
                if any_hit && best.found() {
                    return;
                }
            }
            // A node pushes at most 7 children and the walk descends at most `root_e ≤ MAX_E`
            // levels: fewer than 7 · (MAX_E + 1) < STACK entries are ever pending.
            match stack.pop() {
                Some(next) => cur = next,
                None => break,
            }
        }
    }
}

/// What a single-ray walk works on: its best crossing (and the exponent it was found at), the
/// path of nodes down to the current one, its counters.
pub(super) struct SingleWalk<'a, T> {
    pub best: &'a mut BestHit,
    pub best_e: &'a mut u32,
    pub path: &'a mut WalkPath<T>,
    pub c: &'a mut RayCounters,
    /// Stop at the first crossing found (shadow rays).
    pub any_hit: bool,
}
