//! The one cell solver: where a ray first meets the iso-surface of a trilinear cell.
//!
//! Exactly one ray/cell routine exists in isoaccel; structures differ only in which cells they
//! hand to it and in what order. That makes "identical hits" a bit-for-bit property.
//!
//! # Method (Marmitt et al., "Fast and Accurate Ray-Voxel Intersection Techniques for
//! Iso-Surface Ray Tracing", VMV 2004)
//!
//! 1. The cell's t-interval `[t0, t1]` is computed here ([`cell_interval`]), from the cell's box,
//!    with [`Ray::clip_box`] (the one plane formula), so neighbouring cells agree on their shared
//!    face. Cells the ray meets in a single point (`t0 == t1`, a ray through an edge or corner)
//!    are not cells it passes through and report nothing; the neighbours that share that point
//!    do. A single ray's walk of a leaf of several cells asks [`cell_interval`] before reading
//!    a cell's corners, and hands the solver the interval ([`intersect_cell_query_in`]).
//! 2. Along the ray, the trilinear field minus the iso-value is a cubic `f(s)`, `s = t - t0`;
//!    its coefficients are formed by interpolating along x, then y, then z (f64 arithmetic).
//! 3. The interval is split at the cubic's extrema (roots of `f'`), so each piece is monotone.
//! 4. The first piece whose ends have opposite signs (or a zero end) holds the first crossing;
//!    it is refined by linear interpolation of the bracket, then by Newton steps that are kept
//!    inside the shrinking bracket (on a monotone piece Newton converges quadratically; Marmitt's
//!    repeated linear interpolation alone needed many more steps for 1e-7 of the interval).
//!
//! Choices where the paper is silent: f64 for the cubic (the same speed as f32 for scalar code,
//! and exact enough for u16 data), a crossing exactly at `t0` counts (a ray starting on the
//! surface hits at once; shadow rays offset their `t_min`), a tangent touch counts when the
//! cubic's extremum evaluates to exactly zero, and a cell's interval ends at the largest finite
//! f32 (no f32 t lies beyond it: a crossing further along a ray of tiny direction components is
//! not reported, the one before it is, with a finite t).
//!
//! Normals come from central differences of the grid (one-sided at its borders), trilinearly
//! interpolated at the hit — the reason treelets carry one outer layer of voxels.
//!
//! # One ray at a time, in packets too (measured)
//!
//! The packet walks hand this solver each spanning cell once per ray of the packet that passes
//! through it. A solver over the packet's rays in SIMD lanes (issue 19) was built and measured,
//! and not kept. It packed the rays through the cell four f64 lanes at a time (one AVX2
//! register, detected at run time), did every lane's arithmetic exactly as here and replaced
//! each branch by per-lane selects; its images were `cmp`-identical to the single-ray path's.
//! Measured with `render --camera zoom --repeat 5 --threads 1` on rm 512³, iso 16, best of
//! 3–4 runs alternating the binaries:
//!
//! * the whole solver in lanes: treelet packets 0.88×. At that view the cells that two or
//!   more of a packet's 16 rays pass through are passed by 3.8 of them on average (42 % by
//!   two, 73 % by two to four), so groups of four run part empty; and every lane pays for the
//!   divisions and square root of every branch, where the scalar solver leaves most cells
//!   after the end-point test without them.
//! * only the cubic's coefficients in lanes, the roots per ray: treelet 1.03×, kdtree 1.04×,
//!   wald 1.01×, octree 0.90×; within noise, or worse.
//!
//! The solver is 21 % of treelet's packet samples at that view (closing notes of issue 19);
//! the walk (44 %) is where a packet's time goes.

use glam::Vec3;

use crate::accel::Query;
use crate::ray::Ray;

/// The eight corner values of a cell as f32; index bit 0 is +x, bit 1 is +y, bit 2 is +z.
pub type CellCorners = [f32; 8];

/// Smallest and largest of the corner values.
#[inline(always)]
pub fn corner_range(c: &CellCorners) -> (f32, f32) {
    let mut lo = c[0];
    let mut hi = c[0];
    for &v in &c[1..] {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    (lo, hi)
}

/// Refinement steps at most; Newton inside a monotone bracket usually stops after 2 to 4.
const MAX_REFINE: usize = 16;

/// The cubic `a s³ + b s² + c s + d` of the field along the ray, minus the iso-value.
#[derive(Clone, Copy, Debug)]
struct Cubic {
    a: f64,
    b: f64,
    c: f64,
    d: f64,
}

impl Cubic {
    #[inline(always)]
    fn eval(&self, s: f64) -> f64 {
        ((self.a * s + self.b) * s + self.c) * s + self.d
    }
}

/// Linear functions `p + q s` multiplied and added, as coefficient arrays.
#[inline(always)]
fn lerp_lin(e0: [f64; 2], e1: [f64; 2], w: [f64; 2]) -> [f64; 3] {
    // e0 + (e1 - e0) * w, with w = w0 + w1 s.
    let d = [e1[0] - e0[0], e1[1] - e0[1]];
    [
        e0[0] + d[0] * w[0],
        e0[1] + d[0] * w[1] + d[1] * w[0],
        d[1] * w[1],
    ]
}

#[inline(always)]
fn lerp_quad(g0: [f64; 3], g1: [f64; 3], w: [f64; 2]) -> [f64; 4] {
    let d = [g1[0] - g0[0], g1[1] - g0[1], g1[2] - g0[2]];
    [
        g0[0] + d[0] * w[0],
        g0[1] + d[0] * w[1] + d[1] * w[0],
        g0[2] + d[1] * w[1] + d[2] * w[0],
        d[2] * w[1],
    ]
}

/// The cubic of the cell field along `p0 + s · dir` (local coordinates of the cell), minus `iso`.
#[inline(always)]
fn cubic_along(c: &CellCorners, p0: [f64; 3], dir: [f64; 3], iso: f64) -> Cubic {
    let wx = [p0[0], dir[0]];
    let wy = [p0[1], dir[1]];
    let wz = [p0[2], dir[2]];
    let c = c.map(|v| v as f64 - iso);
    // Along x, for each (y, z) edge: constant value plus slope times wx.
    let ex = |a: f64, b: f64| -> [f64; 2] {
        let d = b - a;
        [a + d * wx[0], d * wx[1]]
    };
    let e00 = ex(c[0], c[1]);
    let e10 = ex(c[2], c[3]);
    let e01 = ex(c[4], c[5]);
    let e11 = ex(c[6], c[7]);
    let g0 = lerp_lin(e00, e10, wy);
    let g1 = lerp_lin(e01, e11, wy);
    let f = lerp_quad(g0, g1, wz);
    Cubic {
        a: f[3],
        b: f[2],
        c: f[1],
        d: f[0],
    }
}

/// Roots of `f'(s) = 3a s² + 2b s + c` strictly inside `(0, len)`, ascending.
#[inline(always)]
fn extrema(f: &Cubic, len: f64) -> ([f64; 2], usize) {
    let (qa, qb, qc) = (3.0 * f.a, 2.0 * f.b, f.c);
    let mut r = [0.0f64; 2];
    let mut n = 0;
    let mut push = |s: f64| {
        if s > 0.0 && s < len {
            r[n] = s;
            n += 1;
        }
    };
    if qa == 0.0 {
        if qb != 0.0 {
            push(-qc / qb);
        }
    } else {
        let disc = qb * qb - 4.0 * qa * qc;
        if disc <= 0.0 {
            // f' has no real root or a double one: f is monotone.
            return (r, 0);
        }
        // Cheap tests before the square root: when f' has the same sign at both ends, it has
        // either no root inside or two, and two only when its vertex lies inside.
        let g_len = (qa * len + qb) * len + qc;
        if (qc > 0.0) == (g_len > 0.0) {
            let (v, a2) = (-qb, 2.0 * qa * len);
            let vertex_inside = if qa > 0.0 {
                v > 0.0 && v < a2
            } else {
                v < 0.0 && v > a2
            };
            if !vertex_inside {
                return (r, 0);
            }
        }
        {
            let sq = disc.sqrt();
            // Numerically stable pair of roots.
            let q = -0.5 * (qb + if qb >= 0.0 { sq } else { -sq });
            if q != 0.0 {
                let (x0, x1) = (q / qa, qc / q);
                let (lo, hi) = if x0 <= x1 { (x0, x1) } else { (x1, x0) };
                push(lo);
                if hi != lo {
                    push(hi);
                }
            } else {
                // qb == 0 and disc == 0: a double root at 0, which is not inside (0, len).
            }
        }
    }
    (r, n)
}

/// The root of `f` in the bracket `[sa, sb]` (`fa`, `fb` of opposite sign, `f` monotone on
/// it): one step of linear interpolation, then Newton steps kept inside the shrinking bracket
/// (a step leaving it falls back to bisecting the bracket). Stops when a step is below `tol`.
#[inline(always)]
fn refine(f: &Cubic, mut sa: f64, mut sb: f64, mut fa: f64, fb: f64, tol: f64) -> f64 {
    if fb == 0.0 {
        return sb;
    }
    let mut s = (sa * fb - sb * fa) / (fb - fa);
    if !(s >= sa && s <= sb) {
        s = 0.5 * (sa + sb);
    }
    for _ in 0..MAX_REFINE {
        let fs = f.eval(s);
        if fs == 0.0 {
            return s;
        }
        if (fs < 0.0) == (fa < 0.0) {
            sa = s;
            fa = fs;
        } else {
            sb = s;
        }
        let slope = (3.0 * f.a * s + 2.0 * f.b) * s + f.c;
        let mut next = s - fs / slope;
        if !(next > sa && next < sb) {
            // Bisection, not linear interpolation: with one end of the bracket kept (a flat
            // stretch next to the root) interpolation creeps towards the root by a fraction of
            // the bracket per step and ran out of steps 0.3 voxel short of it.
            next = 0.5 * (sa + sb);
        }
        let step = (next - s).abs();
        s = next;
        if step <= tol || sb - sa <= tol {
            break;
        }
    }
    s
}

/// The first crossing of the cubic on `[0, len]`, if any.
#[inline(always)]
fn first_root(f: &Cubic, len: f64) -> Option<f64> {
    let (ext, n) = extrema(f, len);
    let mut sa = 0.0;
    let mut fa = f.d;
    if fa == 0.0 {
        return Some(0.0);
    }
    for sb in ext[..n].iter().copied().chain(std::iter::once(len)) {
        let fb = f.eval(sb);
        if (fa < 0.0) != (fb < 0.0) || fb == 0.0 {
            return Some(refine(f, sa, sb, fa, fb, 1e-4 * len));
        }
        sa = sb;
        fa = fb;
    }
    None
}

/// The t of the first crossing of the iso-value `iso` inside cell `cell` (whose corner values
/// are `corners`) along `ray`, within the ray's range. `None` when the corner values all lie on
/// one side of `iso`, when the ray does not pass through the cell (meets it in at most a point),
/// or when the field along the ray does not reach `iso`.
#[inline]
pub fn intersect_cell(ray: &Ray, cell: [u32; 3], corners: &CellCorners, iso: f32) -> Option<f32> {
    let (lo, hi) = corner_range(corners);
    if iso < lo || iso > hi {
        return None;
    }
    solve(ray, cell, cell_interval(ray, cell)?, corners, iso)
}

/// The t-interval `(t0, t1)`, `t0 < t1`, over which `ray` passes through cell `cell` within
/// its range; `None` when it meets the cell in at most a point or not at all. The solver
/// works on this interval and on no cell without one, so a single ray's walk of a leaf of
/// several cells asks it first and reads the corners only of the cells the ray passes
/// through (what the solver would do with the others is to report nothing).
#[inline(always)]
pub fn cell_interval(ray: &Ray, cell: [u32; 3]) -> Option<(f32, f32)> {
    let lo = cell.map(|c| c as f32);
    let hi = [lo[0] + 1.0, lo[1] + 1.0, lo[2] + 1.0];
    let (t0, t1) = ray.clip_box(lo, hi);
    // Only cells passed through over an interval of positive length (NaN counts as none).
    if t0.partial_cmp(&t1) != Some(std::cmp::Ordering::Less) {
        return None;
    }
    // No f32 t lies beyond the finite numbers: of a cell whose entry or exit overflows (a ray
    // of tiny direction components far from it), the part the ray reaches within them. (An
    // infinite end made the cubic's interval infinite: a "crossing" at t = inf, its position
    // NaN.)
    let (t0, t1) = (t0.max(-f32::MAX), t1.min(f32::MAX));
    (t0 < t1).then_some((t0, t1))
}

/// The solver on cell `cell` over its interval `(t0, t1)` ([`cell_interval`]).
#[inline(always)]
fn solve(
    ray: &Ray,
    cell: [u32; 3],
    (t0, t1): (f32, f32),
    corners: &CellCorners,
    iso: f32,
) -> Option<f32> {
    let lo = cell.map(|c| c as f32);
    let t0d = t0 as f64;
    let d = [ray.dir.x as f64, ray.dir.y as f64, ray.dir.z as f64];
    // The cell's corner in the ray's frame (exact: integers; see `Ray::in_frame`).
    let sh = ray.shift();
    let c0 = [lo[0] + sh.x, lo[1] + sh.y, lo[2] + sh.z];
    let p0 = [
        ray.origin.x as f64 + t0d * d[0] - c0[0] as f64,
        ray.origin.y as f64 + t0d * d[1] - c0[1] as f64,
        ray.origin.z as f64 + t0d * d[2] - c0[2] as f64,
    ];
    let len = (t1 - t0) as f64;
    let f = cubic_along(corners, p0, d, iso as f64);
    let s = first_root(&f, len)?;
    let t = (t0d + s) as f32;
    Some(t.clamp(t0, t1))
}

/// The first crossing of any of the query's iso-values in the cell: `(t, iso index)`, the
/// smallest t and, for equal t, the lowest index.
#[inline]
pub fn intersect_cell_query(
    ray: &Ray,
    cell: [u32; 3],
    corners: &CellCorners,
    query: &Query,
) -> Option<(f32, u8)> {
    intersect_cell_query_in(ray, cell, cell_interval(ray, cell)?, corners, query)
}

/// [`intersect_cell_query`] on the cell's interval `span`, already asked of
/// [`cell_interval`] (a leaf asks it before reading the cell's corners).
#[inline]
pub fn intersect_cell_query_in(
    ray: &Ray,
    cell: [u32; 3],
    span: (f32, f32),
    corners: &CellCorners,
    query: &Query,
) -> Option<(f32, u8)> {
    let (lo, hi) = corner_range(corners);
    let mut best: Option<(f32, u8)> = None;
    for (idx, &iso) in query.isos().iter().enumerate() {
        if iso < lo || iso > hi {
            continue;
        }
        if let Some(t) = solve(ray, cell, span, corners, iso) {
            if best.is_none_or(|(bt, _)| t < bt) {
                best = Some((t, idx as u8));
            }
        }
    }
    best
}

/// The cell step every structure shares: when the cell's corner values span an iso-value and
/// the ray passes through it ([`cell_interval`]), hand it to the solver (counted in `c.cells`)
/// and offer its crossing to `best` (counted in `c.cell_hits`).
#[inline(always)]
pub fn test_cell(
    ray: &Ray,
    cell: [u32; 3],
    corners: &CellCorners,
    query: &Query,
    best: &mut crate::accel::BestHit,
    c: &mut crate::accel::RayCounters,
) {
    // The corner test first: most cells a DDA steps through span no iso-value.
    if !corners_span(corners, query) {
        return;
    }
    if let Some(span) = cell_interval(ray, cell) {
        solve_counted(ray, cell, span, corners, query, best, c);
    }
}

/// [`test_cell`] on a cell whose interval `span` the caller has asked of [`cell_interval`]
/// (a leaf of several cells, before reading each one's corners).
#[inline(always)]
pub fn test_cell_in(
    ray: &Ray,
    cell: [u32; 3],
    span: (f32, f32),
    corners: &CellCorners,
    query: &Query,
    best: &mut crate::accel::BestHit,
    c: &mut crate::accel::RayCounters,
) {
    if corners_span(corners, query) {
        solve_counted(ray, cell, span, corners, query, best, c);
    }
}

/// The solver on a cell that passed both tests of [`test_cell`], counted.
#[inline(always)]
fn solve_counted(
    ray: &Ray,
    cell: [u32; 3],
    span: (f32, f32),
    corners: &CellCorners,
    query: &Query,
    best: &mut crate::accel::BestHit,
    c: &mut crate::accel::RayCounters,
) {
    c.cells += 1;
    if let Some((t, iso)) = intersect_cell_query_in(ray, cell, span, corners, query) {
        c.cell_hits += 1;
        best.offer(t, cell, iso);
    }
}

/// Whether the cell's corner values span any of the query's iso-values (a cell that does not
/// cannot contain the surface and is not handed to the solver).
#[inline(always)]
pub fn corners_span(corners: &CellCorners, query: &Query) -> bool {
    let (lo, hi) = corner_range(corners);
    query.any_in(lo, hi)
}

/// A grid of samples that normals can be computed from: the whole volume, or a block of it
/// (a treelet's voxels with their outer layer).
pub trait SampleGrid {
    /// Samples per axis of the whole volume (for one-sided differences at its borders).
    fn volume_dims(&self) -> [usize; 3];
    /// The sample at global index `(i, j, k)`; only called within one voxel of a cell the
    /// grid holds.
    fn sample(&self, i: usize, j: usize, k: usize) -> f32;
}

impl<T: crate::volume::Voxel> SampleGrid for crate::volume::Volume<T> {
    #[inline]
    fn volume_dims(&self) -> [usize; 3] {
        self.dims()
    }
    #[inline]
    fn sample(&self, i: usize, j: usize, k: usize) -> f32 {
        self.get(i, j, k).to_f32()
    }
}

/// The gradient at sample `(i, j, k)`: central differences, one-sided at the volume's borders.
#[inline]
pub fn sample_gradient<G: SampleGrid + ?Sized>(g: &G, i: usize, j: usize, k: usize) -> Vec3 {
    let n = g.volume_dims();
    let idx = [i, j, k];
    let mut out = [0.0f32; 3];
    for a in 0..3 {
        let at = |x: usize| {
            let mut p = idx;
            p[a] = x;
            g.sample(p[0], p[1], p[2])
        };
        let x = idx[a];
        out[a] = if x == 0 {
            at(1) - at(0)
        } else if x + 1 >= n[a] {
            at(x) - at(x - 1)
        } else {
            0.5 * (at(x + 1) - at(x - 1))
        };
    }
    Vec3::from(out)
}

/// The unit normal at `position` (voxel space) inside `cell`: the corner gradients
/// trilinearly interpolated and normalised; it points towards increasing values. Zero when
/// the gradient vanishes.
pub fn normal_at<G: SampleGrid + ?Sized>(g: &G, cell: [u32; 3], position: Vec3) -> Vec3 {
    let (i, j, k) = (cell[0] as usize, cell[1] as usize, cell[2] as usize);
    let u = (position - Vec3::new(i as f32, j as f32, k as f32)).clamp(Vec3::ZERO, Vec3::ONE);
    let mut n = Vec3::ZERO;
    for corner in 0..8 {
        let (dx, dy, dz) = (corner & 1, (corner >> 1) & 1, (corner >> 2) & 1);
        let w = (if dx == 1 { u.x } else { 1.0 - u.x })
            * (if dy == 1 { u.y } else { 1.0 - u.y })
            * (if dz == 1 { u.z } else { 1.0 - u.z });
        n += w * sample_gradient(g, i + dx, j + dy, k + dz);
    }
    n.normalize_or_zero()
}

/// [`normal_at`] on a volume in memory, bit for bit: for a cell at least one sample away from
/// every border (every corner gradient a central difference), the samples are read from the
/// volume's slice at fixed offsets instead of through [`SampleGrid::sample`] one by one (the
/// same values and the same arithmetic in the same order); other cells take [`normal_at`].
pub fn volume_normal_at<T: crate::volume::Voxel>(
    v: &crate::volume::Volume<T>,
    cell: [u32; 3],
    position: Vec3,
) -> Vec3 {
    let n = v.dims();
    if !interior_cell(n, cell) {
        return normal_at(v, cell, position);
    }
    let (i, j, k) = (cell[0] as usize, cell[1] as usize, cell[2] as usize);
    let (sy, sz) = (n[0], n[0] * n[1]);
    let data = v.data();
    // The 4×4×4 block from sample (i-1, j-1, k-1): one slice, then fixed offsets.
    let first = (i - 1) + (j - 1) * sy + (k - 1) * sz;
    let block = &data[first..=first + 3 + 3 * sy + 3 * sz];
    interior_normal(
        |x, y, z| block[x + y * sy + z * sz].to_f32(),
        cell,
        position,
    )
}

/// Whether every corner gradient of `cell` in a volume of `dims` samples is a central
/// difference (the cell is at least one sample away from every border), so that
/// [`interior_normal`] gives its [`normal_at`].
#[inline(always)]
pub fn interior_cell(dims: [usize; 3], cell: [u32; 3]) -> bool {
    (0..3).all(|a| cell[a] > 0 && cell[a] as usize + 3 <= dims[a])
}

/// [`normal_at`] of an [`interior_cell`], bit for bit, from its 4×4×4 block: `at(x, y, z)` is
/// the sample `(i - 1 + x, j - 1 + y, k - 1 + z)` for `cell = (i, j, k)`. The same samples and
/// the same arithmetic in the same order as [`normal_at`]; only where they are read from
/// differs (a volume's slice, a treelet's record).
#[inline(always)]
pub fn interior_normal(
    at: impl Fn(usize, usize, usize) -> f32,
    cell: [u32; 3],
    position: Vec3,
) -> Vec3 {
    let corner0 = Vec3::new(cell[0] as f32, cell[1] as f32, cell[2] as f32);
    let u = (position - corner0).clamp(Vec3::ZERO, Vec3::ONE);
    let mut out = Vec3::ZERO;
    for corner in 0..8 {
        let (dx, dy, dz) = (corner & 1, (corner >> 1) & 1, (corner >> 2) & 1);
        let w = (if dx == 1 { u.x } else { 1.0 - u.x })
            * (if dy == 1 { u.y } else { 1.0 - u.y })
            * (if dz == 1 { u.z } else { 1.0 - u.z });
        // Block coordinates of the corner sample.
        let (x, y, z) = (1 + dx, 1 + dy, 1 + dz);
        let g = Vec3::new(
            0.5 * (at(x + 1, y, z) - at(x - 1, y, z)),
            0.5 * (at(x, y + 1, z) - at(x, y - 1, z)),
            0.5 * (at(x, y, z + 1) - at(x, y, z - 1)),
        );
        out += w * g;
    }
    out.normalize_or_zero()
}

/// The samples around a cell that [`normal_at`] reads, gathered from any source: within the
/// 4×4×4 block of the cell's corners and one more layer on every side (clamped to the volume),
/// the 32 with at most one coordinate outside the corners' (a corner gradient differences
/// along one axis at a time); the block's 24 edge and 8 corner samples are never read, so
/// never gathered (they hold 0). Structures whose voxels are not one in-core volume (bricks,
/// treelets, out-of-core pages) gather this block and call [`NormalBlock::normal`] (which is
/// [`normal_at`], bit for bit) on it, so their normals are bit-identical to the reference's.
/// Gathering 32 samples instead of 64 (each one a page lookup for `wald`, whose MMU serves
/// every sample): `wald` 512³ rm zoom packets 262 k → 357 k rays/s, single rays 177 k →
/// 219 k; overview packets 1.05 M → 1.30 M; `grid` 1.02×; images identical (`render
/// --repeat 5 --threads 1`, iso 16, best of 4 interleaved runs).
#[derive(Clone, Debug)]
pub struct NormalBlock {
    origin: [usize; 3],
    dims: [usize; 3],
    values: [f32; 64],
}

impl NormalBlock {
    /// Gather the block of `cell` in a volume of `dims` samples; `sample(i, j, k)` returns a
    /// sample or `None` (not loaded), and the first `None` ends the gathering. It is asked only
    /// for the samples [`normal_at`] reads (type docs).
    #[inline]
    pub fn gather(
        cell: [u32; 3],
        dims: [usize; 3],
        mut sample: impl FnMut(usize, usize, usize) -> Option<f32>,
    ) -> Option<NormalBlock> {
        let origin: [usize; 3] = std::array::from_fn(|a| (cell[a] as usize).saturating_sub(1));
        let mut values = [0.0f32; 64];
        for z in 0..4 {
            for y in 0..4 {
                for x in 0..4 {
                    let (i, j, k) = (origin[0] + x, origin[1] + y, origin[2] + z);
                    // Off the cell's corners along how many axes.
                    let off = |a: usize, v: usize| {
                        (v < cell[a] as usize || v > cell[a] as usize + 1) as u8
                    };
                    if i < dims[0]
                        && j < dims[1]
                        && k < dims[2]
                        && off(0, i) + off(1, j) + off(2, k) <= 1
                    {
                        values[Self::slot(x, y, z)] = sample(i, j, k)?;
                    }
                }
            }
        }
        Some(NormalBlock {
            origin,
            dims,
            values,
        })
    }

    /// Where block coordinates `(x, y, z)` (from the block's first sample) are stored.
    #[inline(always)]
    fn slot(x: usize, y: usize, z: usize) -> usize {
        x + 4 * (y + 4 * z)
    }

    /// [`normal_at`] on this block, bit for bit: for an [`interior_cell`], by
    /// [`interior_normal`] from the block at fixed offsets (the same samples and arithmetic,
    /// without `normal_at`'s per-sample border tests). Measured against `normal_at` on the
    /// block (`render --repeat 5 --threads 1`, rm 512³, iso 16, 3–4 rounds, images
    /// identical): `wald` packets 1.08× (zoom) and 1.05× (overview), `grid` 1.01× and 1.04×.
    #[inline]
    pub fn normal(&self, cell: [u32; 3], position: Vec3) -> Vec3 {
        if interior_cell(self.dims, cell) {
            interior_normal(|x, y, z| self.values[Self::slot(x, y, z)], cell, position)
        } else {
            normal_at(self, cell, position)
        }
    }
}

impl SampleGrid for NormalBlock {
    #[inline]
    fn volume_dims(&self) -> [usize; 3] {
        self.dims
    }
    #[inline]
    fn sample(&self, i: usize, j: usize, k: usize) -> f32 {
        let (x, y, z) = (i - self.origin[0], j - self.origin[1], k - self.origin[2]);
        self.values[Self::slot(x, y, z)]
    }
}

/// The trilinear field of a cell at local coordinates `u` in `[0,1]³` (f64, for tests and
/// checks; the solver never calls it).
pub fn trilinear(c: &CellCorners, u: [f64; 3]) -> f64 {
    let mut v = 0.0;
    for (corner, &cv) in c.iter().enumerate() {
        let w = |bit: usize, x: f64| if (corner >> bit) & 1 == 1 { x } else { 1.0 - x };
        v += cv as f64 * w(0, u[0]) * w(1, u[1]) * w(2, u[2]);
    }
    v
}

#[cfg(test)]
mod tests;
