//! The independent oracle: every cell, f64 cell intervals, dense sampling plus bisection, and
//! the tolerance its comparison with the solver's hits needs.

use super::*;

/// Samples per cell interval of the independent oracle ([`sampled_crossings`]).
pub const SAMPLES_PER_CELL: usize = 512;

/// A crossing of the iso-surface found by [`sampled_crossings`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampledCrossing {
    /// Ray parameter of the crossing (f64 bisection of a sign change).
    pub t: f64,
    pub cell: [u32; 3],
    pub iso_index: u8,
    /// How far a solver's t may be from `t` and still be this crossing.
    pub tol: f64,
    /// The cell's t-interval (f64).
    pub interval: (f64, f64),
    /// Too close to call: within [`boundary_tolerance`] of the cell's boundary or within `tol`
    /// of an end of the ray's t-range (which cell holds the crossing, and whether it is in the
    /// range, depends on rounding there), part of a double crossing (two sign changes closer than
    /// 2e-3 of the cell's interval: a near-tangent touch), or a sample on the iso-value (within
    /// `1e-12` of the cell's largest corner distance from it) followed by more (the field equal
    /// to the iso-value along the ray).
    pub ambiguous: bool,
}

/// The closed t-interval over which `ray` lies in cell `cell`, within its t-range (and within
/// `±f32::MAX`), computed in f64 by dividing (not with [`Ray::plane_t`]); `None` when it is
/// empty or a single point.
fn cell_interval_f64(ray: &Ray, cell: [u32; 3]) -> Option<(f64, f64)> {
    let (mut t0, mut t1) = f32_range(ray);
    for (a, &c) in cell.iter().enumerate() {
        let (lo, hi) = (c as f64, c as f64 + 1.0);
        let o = ray.origin[a] as f64;
        let d = ray.dir[a] as f64;
        if d == 0.0 {
            if o < lo || o > hi {
                return None;
            }
        } else {
            let (ta, tb) = ((lo - o) / d, (hi - o) / d);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
    }
    (t0 < t1).then_some((t0, t1))
}

/// The ray's t-range as f64, within the finite f32 numbers (no f32 t lies beyond them).
fn f32_range(ray: &Ray) -> (f64, f64) {
    let max = f32::MAX as f64;
    ((ray.t_min as f64).max(-max), (ray.t_max as f64).min(max))
}

/// The trilinear field of a cell (corner values as f64, corner bit 0 is +x) at `u` in the
/// cell's local coordinates.
fn trilinear_f64(c: &[f64; 8], u: [f64; 3]) -> f64 {
    let lerp = |a: f64, b: f64, w: f64| a + (b - a) * w;
    let x = [
        lerp(c[0], c[1], u[0]),
        lerp(c[2], c[3], u[0]),
        lerp(c[4], c[5], u[0]),
        lerp(c[6], c[7], u[0]),
    ];
    lerp(lerp(x[0], x[1], u[1]), lerp(x[2], x[3], u[1]), u[2])
}

/// The field minus `iso` along `ray` at `t`, in cell `cell`.
fn field_along(c: &[f64; 8], ray: &Ray, cell: [u32; 3], t: f64, iso: f64) -> f64 {
    let u: [f64; 3] =
        std::array::from_fn(|a| ray.origin[a] as f64 + t * ray.dir[a] as f64 - cell[a] as f64);
    trilinear_f64(c, u) - iso
}

/// Every crossing of the query's iso-values along `ray`, found independently of the structures'
/// code: every cell of the volume is tested (no DDA), the cell's interval is computed in f64
/// (`cell_interval_f64`), and the crossings are the sign changes of the field sampled at
/// [`SAMPLES_PER_CELL`] points of the interval, refined by bisection in f64 (no cubic, no
/// Newton; as `tests/solver.rs` checks the solver). Sign changes narrower than a sampling step
/// are not seen.
pub fn sampled_crossings<T: Voxel>(
    volume: &Volume<T>,
    query: &Query,
    ray: &Ray,
) -> Vec<SampledCrossing> {
    let mut out = Vec::new();
    let cd = volume.cell_dims();
    let pos_tol = boundary_tolerance(volume.dims(), ray);
    for k in 0..cd[2] as u32 {
        for j in 0..cd[1] as u32 {
            for i in 0..cd[0] as u32 {
                let cell = [i, j, k];
                let Some((t0, t1)) = cell_interval_f64(ray, cell) else {
                    continue;
                };
                if !t1.is_finite() {
                    continue;
                }
                let c: [f64; 8] = std::array::from_fn(|n| {
                    let [x, y, z] = [n & 1, (n >> 1) & 1, (n >> 2) & 1];
                    volume
                        .get(i as usize + x, j as usize + y, k as usize + z)
                        .to_f32() as f64
                });
                for (idx, &iso) in query.isos().iter().enumerate() {
                    let iso = (iso as f64, idx as u8);
                    crossings_in_cell(&c, ray, cell, (t0, t1), iso, pos_tol, &mut out);
                }
            }
        }
    }
    out
}

fn crossings_in_cell(
    c: &[f64; 8],
    ray: &Ray,
    cell: [u32; 3],
    (t0, t1): (f64, f64),
    (iso, iso_index): (f64, u8),
    pos_tol: f64,
    out: &mut Vec<SampledCrossing>,
) {
    let lo = c.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = c.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if iso < lo || iso > hi {
        return;
    }
    let w = t1 - t0;
    // Within f64 rounding of the iso-value counts as on it (the field of a ray lying a
    // subnormal distance off a face whose corners equal the iso-value changes sign at random).
    let noise = 1e-12 * c.iter().fold(0.0f64, |m, v| m.max((v - iso).abs()));
    let f = |t: f64| {
        let v = field_along(c, ray, cell, t, iso);
        if v.abs() <= noise {
            0.0
        } else {
            v
        }
    };
    let at = |n: usize| {
        if n == SAMPLES_PER_CELL {
            t1
        } else {
            t0 + w * n as f64 / SAMPLES_PER_CELL as f64
        }
    };
    let mut roots: Vec<(f64, bool)> = Vec::new();
    let mut fa = f(t0);
    let mut n = 0;
    while n < SAMPLES_PER_CELL {
        let a = at(n);
        if fa == 0.0 {
            // A run of samples exactly on the iso-value counts once, at its start.
            let mut m = n;
            while m < SAMPLES_PER_CELL && f(at(m + 1)) == 0.0 {
                m += 1;
            }
            roots.push((a, m > n));
            n = m + 1;
            fa = f(at(n.min(SAMPLES_PER_CELL)));
            continue;
        }
        let b = at(n + 1);
        let fb = f(b);
        if fb != 0.0 && (fa < 0.0) != (fb < 0.0) {
            let (mut l, mut h, mut fl) = (a, b, fa);
            for _ in 0..100 {
                let m = 0.5 * (l + h);
                let fm = f(m);
                if fm == 0.0 || m <= l || m >= h {
                    l = m;
                    h = m;
                    break;
                }
                if (fm < 0.0) == (fl < 0.0) {
                    l = m;
                    fl = fm;
                } else {
                    h = m;
                }
            }
            roots.push((0.5 * (l + h), false));
        }
        fa = fb;
        n += 1;
    }
    if n == SAMPLES_PER_CELL && fa == 0.0 {
        roots.push((t1, false));
    }
    let ulps = 8.0 * f32::EPSILON as f64;
    for (r, (t, flat)) in roots.iter().enumerate() {
        let tol = 1e-4 * w + ulps * t.abs();
        let (t_min, t_max) = f32_range(ray);
        let in_range_end = t - t_min <= tol || t_max - t <= tol;
        let double = roots
            .iter()
            .enumerate()
            .any(|(q, (u, _))| q != r && (u - t).abs() <= 2e-3 * w);
        out.push(SampledCrossing {
            t: *t,
            cell,
            iso_index,
            tol,
            interval: (t0, t1),
            ambiguous: in_range_end
                || boundary_distance(ray, cell, *t) <= pos_tol
                || double
                || *flat,
        });
    }
}

/// How far `ray.at(t)` (in f64) lies from the boundary of `cell`'s box, along the axes the ray
/// moves along (negative outside). Along the others the ray's coordinate is exact.
fn boundary_distance(ray: &Ray, cell: [u32; 3], t: f64) -> f64 {
    (0..3)
        .filter(|&a| ray.dir[a] != 0.0)
        .map(|a| {
            let p = ray.origin[a] as f64 + t * ray.dir[a] as f64;
            let lo = cell[a] as f64;
            (p - lo).min(lo + 1.0 - p)
        })
        .fold(f64::INFINITY, f64::min)
}

/// The corner values of `cell` as f64, and the largest distance of one from `iso`.
fn corners_f64<T: Voxel>(volume: &Volume<T>, cell: [u32; 3], iso: f64) -> ([f64; 8], f64) {
    let [i, j, k] = cell.map(|v| v as usize);
    let c: [f64; 8] = std::array::from_fn(|n| {
        volume
            .get(i + (n & 1), j + ((n >> 1) & 1), k + ((n >> 2) & 1))
            .to_f32() as f64
    });
    let scale = c.iter().fold(0.0f64, |m, v| m.max((v - iso).abs()));
    (c, scale)
}

/// The distance (voxels) within which [`agrees_with_sampling`] treats a point as on a cell
/// boundary: `1e-4` plus what rounding the ray's f32 plane crossings can move a boundary by, 16
/// f32 ulps of the largest coordinate involved (the origin's, or the volume's extent).
pub fn boundary_tolerance(dims: [usize; 3], ray: &Ray) -> f64 {
    let extent = dims.iter().copied().max().unwrap_or(1) as f64;
    let far = ray.origin.abs().max_element() as f64;
    1e-4 + 16.0 * f32::EPSILON as f64 * (far + extent)
}

/// `Ok` when `got` (a structure's outcome for `ray`) is the first hit that the independent
/// oracle [`sampled_crossings`] finds, within its tolerance; otherwise why not.
///
/// The two cannot agree bit for bit (a different root finder, f64 instead of f32 intervals),
/// so the rule is:
///
/// * a **miss** is right when every sampled crossing is ambiguous (see [`SampledCrossing`]);
/// * a **hit** at `t` must not come after the first unambiguous crossing by more than its
///   tolerance (`1e-4` of the cell's t-interval plus 8 f32 ulps of t; the solver stops
///   when a Newton step is below `1e-4` of the interval, so it is closer), and it must be
///   explained: `ray.at(t)` in its cell (or no further out than [`boundary_tolerance`]: there
///   the f32 plane crossings decide), and a sampled crossing of the same cell and iso-value
///   within that tolerance of `t`, or else a real root: the cell's field at `t` within
///   `1e-4 + 4 · boundary_tolerance` of the cell's largest corner distance from the
///   iso-value (a double crossing narrower than a sampling step or a tangent touch that the
///   sampler stepped over; the second term is what the rounding of a far origin's f32 plane
///   crossings and t moves a point by, times a bound on the field's slope).
///
/// So a structure that misses a crossing, stops early, reports a crossing of the wrong cell or
/// iso-value, or a t off by more than the tolerance fails, except where the crossing is within
/// the tolerance of a cell boundary, of the t-range's ends or of another crossing.
pub fn agrees_with_sampling<T: Voxel>(
    volume: &Volume<T>,
    query: &Query,
    ray: &Ray,
    got: &Outcome,
) -> Result<(), String> {
    let crossings = sampled_crossings(volume, query, ray);
    let first = crossings
        .iter()
        .filter(|c| !c.ambiguous)
        .min_by(|a, b| a.t.total_cmp(&b.t));
    match got {
        Outcome::Missing => Err("an in-core structure reported missing data".into()),
        Outcome::Miss => match first {
            None => Ok(()),
            Some(c) => Err(format!("missed the crossing {c:?}")),
        },
        Outcome::Hit(h) => {
            let t = h.t as f64;
            if let Some(c) = first {
                if t > c.t + c.tol {
                    return Err(format!(
                        "hit at t {t} in {:?}, after the crossing {c:?}",
                        h.cell
                    ));
                }
            }
            let pos_tol = boundary_tolerance(volume.dims(), ray);
            if boundary_distance(ray, h.cell, t) < -pos_tol {
                return Err(format!("hit {h:?} lies outside its cell"));
            }
            let matched = crossings.iter().any(|c| {
                c.cell == h.cell && c.iso_index == h.iso_index && (c.t - t).abs() <= c.tol
            });
            if matched {
                return Ok(());
            }
            let iso = query.isos()[h.iso_index as usize] as f64;
            let (c, scale) = corners_f64(volume, h.cell, iso);
            let f = field_along(&c, ray, h.cell, t, iso);
            if f.abs() <= (1e-4 + 4.0 * pos_tol) * scale {
                Ok(())
            } else {
                Err(format!(
                    "hit {h:?} matches no sampled crossing and the field there is {f} off the \
                     iso-value (sampled: {crossings:?})"
                ))
            }
        }
    }
}
