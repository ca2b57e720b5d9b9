//! The identical-hits check: test volumes, iso-values and rays made from a seed, the
//! brute-force oracle that tests every cell, and the bit-for-bit comparison of outcomes.
//!
//! `tests/conformance.rs` drives these with proptest for every structure; `isoaccel compare`
//! uses them for its identical-hits column. Everything here is deterministic from its seed.

use glam::Vec3;
use structures::accel::Tracing;
use structures::accel::{Accelerator, BestHit, NoStats, Outcome, Query, Visibility};
use structures::catalog::{self, Settings};
use structures::cell::{corners_span, intersect_cell_query, normal_at};
use structures::{AnyVolume, Ray, Volume, Voxel, VoxelType};

/// SplitMix64: a small, fast, seedable generator (Steele, Lea, Flood 2014).
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed ^ 0x9E37_79B9_7F4A_7C15)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
    /// Uniform in `[lo, hi)`.
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }
    /// Uniform integer in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
    /// A random direction (not normalised).
    pub fn direction(&mut self) -> Vec3 {
        loop {
            let v = Vec3::new(
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
            );
            let l = v.length_squared();
            if l > 1e-4 && l <= 1.0 {
                return v;
            }
        }
    }
}

/// The kinds of test volume.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VolumeKind {
    /// Independent uniform values.
    Noise,
    /// A sum of a few random sinusoids.
    Smooth,
    /// Large constant blocks with few distinct values.
    Flat,
    /// A step across a random plane: steep gradients.
    Steep,
}

impl VolumeKind {
    pub const ALL: [VolumeKind; 4] = [
        VolumeKind::Noise,
        VolumeKind::Smooth,
        VolumeKind::Flat,
        VolumeKind::Steep,
    ];
}

/// Map a value in `[0, 1]` to the voxel type's test range: the full range of u8 and u16,
/// `[-1, 1]` for f32.
pub fn from_unit<T: Voxel>(u: f32) -> T {
    match T::TYPE {
        VoxelType::U8 => T::from_f32_saturating(u * 255.0),
        VoxelType::U16 => T::from_f32_saturating(u * 65535.0),
        VoxelType::F32 => T::from_f32_saturating(u * 2.0 - 1.0),
    }
}

/// A test volume of `dims` samples, deterministic from `(kind, seed)`.
pub fn test_volume<T: Voxel>(dims: [usize; 3], kind: VolumeKind, seed: u64) -> Volume<T> {
    let mut rng = Rng::new(seed);
    let build = |f: &mut dyn FnMut(usize, usize, usize) -> f32| {
        Volume::<T>::from_fn(dims, |i, j, k| from_unit::<T>(f(i, j, k).clamp(0.0, 1.0)))
            .expect("test dims are valid")
    };
    match kind {
        VolumeKind::Noise => {
            let mut r = rng.clone();
            build(&mut |_, _, _| r.unit())
        }
        VolumeKind::Smooth => {
            let waves: Vec<(Vec3, f32, f32)> = (0..3)
                .map(|_| {
                    (
                        rng.direction() * rng.range(0.2, 1.5),
                        rng.range(0.0, 6.3),
                        rng.range(0.1, 0.3),
                    )
                })
                .collect();
            build(&mut |i, j, k| {
                let p = Vec3::new(i as f32, j as f32, k as f32);
                0.5 + waves
                    .iter()
                    .map(|(f, ph, a)| a * (f.dot(p) + ph).sin())
                    .sum::<f32>()
            })
        }
        VolumeKind::Flat => {
            let block = 1 + rng.below(4);
            let levels: Vec<f32> = (0..3).map(|_| rng.unit()).collect();
            let salt = rng.next_u64();
            build(&mut |i, j, k| {
                let b =
                    ((i / block) * 73856093) ^ ((j / block) * 19349663) ^ ((k / block) * 83492791);
                let h = Rng::new(salt ^ b as u64).next_u64();
                levels[(h % 3) as usize]
            })
        }
        VolumeKind::Steep => {
            let n = rng.direction();
            let c = Vec3::new(
                rng.range(0.0, dims[0] as f32),
                rng.range(0.0, dims[1] as f32),
                rng.range(0.0, dims[2] as f32),
            );
            let (lo, hi) = (rng.range(0.0, 0.3), rng.range(0.7, 1.0));
            build(&mut |i, j, k| {
                if (Vec3::new(i as f32, j as f32, k as f32) - c).dot(n) > 0.0 {
                    hi
                } else {
                    lo
                }
            })
        }
    }
}

/// An iso-value query for `volume`: an exact voxel value, the data's min or max, a value
/// between, a value outside the range, or several of these at once.
pub fn test_query<T: Voxel>(volume: &Volume<T>, rng: &mut Rng) -> Query {
    let (lo, hi) = volume.value_range();
    let (lo, hi) = (lo.to_f32(), hi.to_f32());
    let data = volume.data();
    let one = |rng: &mut Rng| -> f32 {
        match rng.below(6) {
            0 | 1 => data[rng.below(data.len())].to_f32(),
            2 => lo,
            3 => hi,
            4 => rng.range(lo, hi.max(lo)),
            _ => {
                if rng.below(2) == 0 {
                    lo - 1.0 - rng.unit()
                } else {
                    hi + 1.0 + rng.unit()
                }
            }
        }
    };
    let n = if rng.below(4) == 0 {
        2 + rng.below(2)
    } else {
        1
    };
    let isos: Vec<f32> = (0..n).map(|_| one(rng)).collect();
    Query::new(&isos).expect("finite iso-values")
}

/// The kinds of test ray.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RayKind {
    /// From outside the box, aimed at a point inside.
    Outside,
    /// Starting inside the box.
    Inside,
    /// Parallel to an axis, at a random position.
    AxisParallel,
    /// Lying in a cell face (one direction component zero, that origin coordinate integral).
    InFace,
    /// Along a cell edge (two components zero, those coordinates integral).
    AlongEdge,
    /// From one lattice point through others (through cell corners and edges).
    ThroughCorners,
    /// Almost parallel to a face.
    Grazing,
    /// A t-range that starts and ends inside cells.
    PartialRange,
    /// One or two direction components subnormal (below `f32::MIN_POSITIVE`, either sign) or
    /// `-0.0`, on rays that are otherwise oblique, axis-parallel or from lattice point to lattice
    /// point, often with the origin on a lattice plane of those axes; some start inside. The
    /// contract flushes such components to `+0.0` ([`Ray::new`]).
    Subnormal,
    /// Direction components that are tiny but normal (from `f32::MIN_POSITIVE` up), mixed as
    /// for [`RayKind::Subnormal`]; whole directions scaled down so that crossings lie at t up to
    /// about 1e37 (some with `t_max = f32::MAX`); origins far outside the box.
    Tiny,
}

impl RayKind {
    pub const ALL: [RayKind; 10] = [
        RayKind::Outside,
        RayKind::Inside,
        RayKind::AxisParallel,
        RayKind::InFace,
        RayKind::AlongEdge,
        RayKind::ThroughCorners,
        RayKind::Grazing,
        RayKind::PartialRange,
        RayKind::Subnormal,
        RayKind::Tiny,
    ];
}

/// A subnormal or zero direction component of random sign: the smallest and largest
/// subnormals, a few in between, random subnormal bits, `-0.0`.
fn subnormal_component(rng: &mut Rng) -> f32 {
    let v = match rng.below(7) {
        0 => f32::from_bits(1),
        1 => f32::from_bits(0x007F_FFFF),
        2 => 3e-41,
        3 => 7e-39,
        4 => 1e-40,
        5 => f32::from_bits(1 + rng.below(0x007F_FFFE) as u32),
        _ => return -0.0,
    };
    if rng.below(2) == 0 {
        v
    } else {
        -v
    }
}

/// A tiny normal direction component of random sign: `f32::MIN_POSITIVE`, a few times it, or
/// log-uniform in `[1e-37, 1e-6]`.
fn tiny_component(rng: &mut Rng) -> f32 {
    let v = match rng.below(4) {
        0 => f32::MIN_POSITIVE,
        1 => f32::MIN_POSITIVE * (1 + rng.below(16)) as f32,
        2 => 10f32.powf(rng.range(-37.0, -20.0)),
        _ => 10f32.powf(rng.range(-20.0, -6.0)),
    };
    if rng.below(2) == 0 {
        v
    } else {
        -v
    }
}

/// A test ray of `kind` for a volume of `dims` samples.
pub fn test_ray(dims: [usize; 3], kind: RayKind, rng: &mut Rng) -> Ray {
    let hi = Vec3::new(
        (dims[0] - 1) as f32,
        (dims[1] - 1) as f32,
        (dims[2] - 1) as f32,
    );
    let centre = hi * 0.5;
    let inside = |rng: &mut Rng| {
        Vec3::new(
            rng.range(0.0, hi.x),
            rng.range(0.0, hi.y),
            rng.range(0.0, hi.z),
        )
    };
    let lattice = |rng: &mut Rng, a: usize| rng.below(dims[a]) as f32;
    let outside = |rng: &mut Rng| centre + rng.direction().normalize() * (hi.length() + 1.0);
    match kind {
        RayKind::Outside => {
            let o = outside(rng);
            let target = inside(rng);
            let scale = [1.0, 0.37, 5.0][rng.below(3)];
            Ray::infinite(o, (target - o) * scale)
        }
        RayKind::Inside => {
            let o = inside(rng);
            Ray::infinite(o, rng.direction())
        }
        RayKind::AxisParallel | RayKind::InFace | RayKind::AlongEdge => {
            let a = rng.below(3);
            let mut o = inside(rng);
            let (b, c) = ((a + 1) % 3, (a + 2) % 3);
            if kind != RayKind::AxisParallel {
                o[b] = lattice(rng, b);
            }
            if kind == RayKind::AlongEdge {
                o[c] = lattice(rng, c);
            }
            let mut d = Vec3::ZERO;
            let sign = if rng.below(2) == 0 { 1.0 } else { -1.0 };
            d[a] = sign * rng.range(0.5, 2.0);
            if kind == RayKind::InFace && rng.below(2) == 0 {
                // Oblique within the face plane.
                d[c] = rng.range(-1.0, 1.0);
            }
            o[a] = if sign > 0.0 { -1.5 } else { hi[a] + 1.5 };
            Ray::infinite(o, d)
        }
        RayKind::ThroughCorners => {
            let p = Vec3::new(lattice(rng, 0), lattice(rng, 1), lattice(rng, 2));
            let q = Vec3::new(lattice(rng, 0), lattice(rng, 1), lattice(rng, 2));
            let d = if p == q { Vec3::ONE } else { q - p };
            Ray::infinite(p - d * 2.0, d)
        }
        RayKind::Grazing => {
            let a = rng.below(3);
            let mut o = inside(rng);
            let mut d = rng.direction();
            d[a] = rng.range(-1e-5, 1e-5);
            if rng.below(2) == 0 {
                o[a] = lattice(rng, a);
            }
            Ray::infinite(o - d * (hi.length() + 2.0), d)
        }
        RayKind::PartialRange => {
            let o = outside(rng);
            let target = inside(rng);
            let d = target - o;
            let t0 = rng.range(0.5, 1.0);
            let t1 = t0 + rng.range(0.0, 0.5);
            Ray::new(o, d, t0, t1)
        }
        RayKind::Subnormal | RayKind::Tiny => {
            let small = |rng: &mut Rng| {
                if kind == RayKind::Subnormal {
                    subnormal_component(rng)
                } else {
                    tiny_component(rng)
                }
            };
            let mut p = inside(rng);
            // A base direction: oblique, axis-parallel, or from lattice point to lattice point.
            let main = rng.below(3);
            let mut d = match rng.below(3) {
                0 => rng.direction(),
                1 => {
                    let mut d = Vec3::ZERO;
                    d[main] = if rng.below(2) == 0 { 1.0 } else { -1.0 } * rng.range(0.5, 2.0);
                    d
                }
                _ => {
                    p = Vec3::new(lattice(rng, 0), lattice(rng, 1), lattice(rng, 2));
                    let q = Vec3::new(lattice(rng, 0), lattice(rng, 1), lattice(rng, 2));
                    if p == q {
                        Vec3::ONE
                    } else {
                        q - p
                    }
                }
            };
            // One or both of the other axes get a small component; the main one stays large.
            if d[main].abs() < 0.25 {
                d[main] = if d[main] < 0.0 { -1.0 } else { 1.0 };
            }
            for a in [(main + 1) % 3, (main + 2) % 3] {
                if rng.below(3) != 0 {
                    d[a] = small(rng);
                    if rng.below(2) == 0 {
                        p[a] = lattice(rng, a);
                    }
                }
            }
            let mut t_max = f32::INFINITY;
            if kind == RayKind::Tiny && rng.below(3) == 0 {
                // Everything tiny: crossings at very large t.
                d *= 10f32.powf(-rng.range(6.0, 36.0));
                if rng.below(2) == 0 {
                    t_max = f32::MAX;
                }
            }
            let reach = (hi.length() + 2.0) / d.abs().max_element();
            let o = match rng.below(4) {
                // Starting inside, at the chosen point.
                0 => p,
                // Far outside (along the large components).
                1 if kind == RayKind::Tiny => p - d * reach * 10f32.powf(rng.range(1.0, 5.0)),
                _ => p - d * reach,
            };
            Ray::new(o, d, 0.0, t_max)
        }
    }
}

/// The contract's first hit found by testing every cell of the volume: the oracle against
/// which `reference` itself is checked.
pub fn brute_force<T: Voxel>(volume: &Volume<T>, query: &Query, ray: &Ray) -> Outcome {
    let mut best = BestHit::new();
    let cd = volume.cell_dims();
    for k in 0..cd[2] as u32 {
        for j in 0..cd[1] as u32 {
            for i in 0..cd[0] as u32 {
                let cell = [i, j, k];
                let corners = volume.cell_corners(cell);
                if !corners_span(&corners, query) {
                    continue;
                }
                if let Some((t, iso)) = intersect_cell_query(ray, cell, &corners, query) {
                    best.offer(t, cell, iso);
                }
            }
        }
    }
    best.outcome(ray, |cell, p| Some(normal_at(volume, cell, p)))
}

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
/// ([`cell_interval_f64`]), and the crossings are the sign changes of the field sampled at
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

/// `Ok` when two outcomes are identical bit for bit (t, cell, LOD, iso index, position and
/// normal); otherwise a description of the difference.
pub fn same_outcome(got: &Outcome, want: &Outcome) -> Result<(), String> {
    fn bits(v: Vec3) -> [u32; 3] {
        [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()]
    }
    match (got, want) {
        (Outcome::Hit(a), Outcome::Hit(b)) => {
            if a.t.to_bits() == b.t.to_bits()
                && a.cell == b.cell
                && a.lod == b.lod
                && a.iso_index == b.iso_index
                && bits(a.position) == bits(b.position)
                && bits(a.normal) == bits(b.normal)
            {
                Ok(())
            } else {
                Err(format!("hit differs: got {a:?}, want {b:?}"))
            }
        }
        (a, b) if a == b => Ok(()),
        (a, b) => Err(format!("outcome differs: got {a:?}, want {b:?}")),
    }
}

/// Trace `ray` until its outcome is not [`Outcome::Missing`]: out-of-core structures load what
/// a missing ray asked for, and [`Accelerator::wait_complete`] waits for that. Gives up (and
/// returns `Missing`) after `tries` rounds.
pub fn trace_complete<A: Accelerator>(acc: &A, ray: &Ray, tries: usize) -> Outcome {
    let mut out = acc.intersect(ray, &mut NoStats);
    for _ in 0..tries {
        if out != Outcome::Missing {
            break;
        }
        acc.wait_complete(std::time::Duration::from_secs(10));
        out = acc.intersect(ray, &mut NoStats);
    }
    out
}

/// [`trace_complete`] for shadow rays.
pub fn occluded_complete<A: Accelerator>(acc: &A, ray: &Ray, tries: usize) -> Visibility {
    let mut v = acc.occluded(ray, &mut NoStats);
    for _ in 0..tries {
        if v != Visibility::Missing {
            break;
        }
        acc.wait_complete(std::time::Duration::from_secs(10));
        v = acc.occluded(ray, &mut NoStats);
    }
    v
}

/// Rounds of loading a ray may take in [`compare_structures`]: a ray needs at most one page per
/// node level and a few bricks, so this bound is never the reason for a failure.
pub const TRACE_TRIES: usize = 1000;

/// Trace `rays` through `subject` and `oracle` (both prepared for the same query) and report
/// the first ray whose outcomes differ. Out-of-core subjects are traced until complete.
pub fn compare_structures<A: Accelerator, B: Accelerator>(
    subject: &A,
    oracle: &B,
    rays: &[Ray],
) -> Result<(), String> {
    let want: Vec<Outcome> = rays
        .iter()
        .map(|r| oracle.intersect(r, &mut NoStats))
        .collect();
    compare_outcomes(subject, &want, rays).map_err(|e| format!("{e} (oracle {})", oracle.name()))
}

/// Trace `rays` through `subject` (prepared) and report the first ray whose outcome differs
/// from `want`; shadow rays must be occluded exactly where `want` is a hit.
pub fn compare_outcomes<A: Accelerator>(
    subject: &A,
    want: &[Outcome],
    rays: &[Ray],
) -> Result<(), String> {
    for (n, (ray, want)) in rays.iter().zip(want).enumerate() {
        let got = trace_complete(subject, ray, TRACE_TRIES);
        let context = || {
            format!(
                "ray {n} {ray:?} ({}, query {:?})",
                subject.name(),
                subject.query()
            )
        };
        same_outcome(&got, want).map_err(|e| format!("{}: {e}", context()))?;
        let vis = occluded_complete(subject, ray, TRACE_TRIES);
        let want_vis = match want {
            Outcome::Hit(_) => Visibility::Occluded,
            Outcome::Miss => Visibility::Clear,
            Outcome::Missing => Visibility::Missing,
        };
        if vis != want_vis {
            return Err(format!(
                "{}: occluded says {vis:?}, intersect of the oracle {want:?}",
                context()
            ));
        }
    }
    Ok(())
}

/// How one structure of the catalog is checked: its name, settings, and whether it is opened
/// from its file.
#[derive(Clone, Debug)]
pub struct Subject {
    pub name: &'static str,
    pub label: String,
    pub settings: Settings,
    pub from_file: bool,
}

/// Every structure of the catalog with its default settings, then with each of its
/// descriptor's [`Variant`](structures::catalog::Variant)s; `reference` (the oracle) left out.
pub fn catalog_subjects() -> Vec<Subject> {
    let mut out = Vec::new();
    for d in catalog::DESCRIPTORS
        .iter()
        .filter(|d| d.name != "reference")
    {
        out.push(Subject {
            name: d.name,
            label: d.name.to_string(),
            settings: Settings::default(),
            from_file: false,
        });
        for v in d.variants {
            out.push(Subject {
                name: d.name,
                label: format!("{} {}", d.name, v.label),
                settings: Settings::of_variant(v).expect("a catalog variant's settings parse"),
                from_file: v.from_file,
            });
        }
    }
    out
}

/// Prepares a structure for a query and compares it with the oracle's outcomes.
struct Compare<'a> {
    query: &'a Query,
    rays: &'a [Ray],
    want: &'a [Outcome],
}

impl catalog::Visit for Compare<'_> {
    type Out = Result<(), String>;
    fn visit<A: Accelerator, T: Voxel>(self, mut acc: A, _: f64) -> Self::Out {
        acc.prepare(self.query).map_err(|e| e.to_string())?;
        if !acc.wait_complete(std::time::Duration::from_secs(60)) {
            return Err(format!("{}: not complete after 60 s", acc.name()));
        }
        compare_outcomes(&acc, self.want, self.rays)
    }
}

/// The oracle's outcomes.
struct Trace<'a> {
    query: &'a Query,
    rays: &'a [Ray],
}

impl catalog::Visit for Trace<'_> {
    type Out = Result<Vec<Outcome>, String>;
    fn visit<A: Accelerator, T: Voxel>(self, mut acc: A, _: f64) -> Self::Out {
        acc.prepare(self.query).map_err(|e| e.to_string())?;
        Ok(self
            .rays
            .iter()
            .map(|r| trace_complete(&acc, r, TRACE_TRIES))
            .collect())
    }
}

/// `reference`'s outcomes for `rays` on `volume`.
pub fn reference_outcomes(
    volume: &AnyVolume,
    query: &Query,
    rays: &[Ray],
) -> Result<Vec<Outcome>, String> {
    catalog::build(
        "reference",
        volume.clone(),
        &Settings::default(),
        Trace { query, rays },
    )
    .map_err(|e| e.to_string())?
}

/// Check `subject` against the oracle's outcomes `want` for `rays` on `volume`.
pub fn check_subject(
    subject: &Subject,
    volume: &AnyVolume,
    query: &Query,
    rays: &[Ray],
    want: &[Outcome],
) -> Result<(), String> {
    let compare = Compare { query, rays, want };
    let named = |e: String| format!("{}: {e}", subject.label);
    if subject.from_file {
        let tmp = catalog::TempFile::new(subject.name);
        catalog::write_file(subject.name, volume, &tmp.0, &subject.settings)
            .map_err(|e| named(e.to_string()))?;
        let (d, voxel) = catalog::recognise(&tmp.0)
            .map_err(|e| named(e.to_string()))?
            .ok_or_else(|| named("its file is not recognised".into()))?;
        catalog::open(d.name, &tmp.0, voxel, &subject.settings, compare)
            .map_err(|e| named(e.to_string()))?
            .map_err(named)
    } else {
        catalog::build(subject.name, volume.clone(), &subject.settings, compare)
            .map_err(|e| named(e.to_string()))?
            .map_err(named)
    }
}

/// A set of test rays of every kind for a volume of `dims`.
pub fn test_rays(dims: [usize; 3], per_kind: usize, rng: &mut Rng) -> Vec<Ray> {
    RayKind::ALL
        .iter()
        .flat_map(|&kind| (0..per_kind).map(move |_| kind))
        .map(|kind| test_ray(dims, kind, rng))
        .collect()
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use structures::Reference;

    use super::*;
    use structures::Hit;

    /// Rays with subnormal, `-0.0` and tiny normal direction components (and crossings at very
    /// large t) get the reference's hits from every structure. Before subnormal components were
    /// flushed to zero, 1/d was infinite for them and plane crossings NaN, and `kdtree`, `wald`,
    /// `treelet`, `octree` and `bvh` disagreed with `reference` on many of these rays.
    #[test]
    fn subnormal_and_tiny_directions_agree_with_reference() {
        let mut failures = Vec::new();
        for (n, (dims, kind)) in [
            ([9usize, 7, 11], VolumeKind::Noise),
            ([12, 12, 12], VolumeKind::Smooth),
            ([6, 13, 5], VolumeKind::Steep),
            ([10, 8, 9], VolumeKind::Flat),
        ]
        .into_iter()
        .enumerate()
        {
            let seed = 77 + n as u64;
            let v = test_volume::<u16>(dims, kind, seed);
            let mut rng = Rng::new(seed);
            let q = test_query(&v, &mut rng);
            let v = AnyVolume::from(v);
            for ray_kind in [RayKind::Subnormal, RayKind::Tiny] {
                let rays: Vec<Ray> = (0..200)
                    .map(|_| test_ray(dims, ray_kind, &mut rng))
                    .collect();
                let want = reference_outcomes(&v, &q, &rays).unwrap();
                // Every structure of the catalog, with each of its variants.
                for subject in catalog_subjects() {
                    if let Err(e) = check_subject(&subject, &v, &q, &rays, &want) {
                        failures.push(format!("{dims:?} {kind:?}, {ray_kind:?} rays: {e}"));
                    }
                }
            }
        }
        assert!(
            failures.is_empty(),
            "disagreeing rays:\n{}",
            failures.join("\n")
        );
    }

    /// The sampling check accepts the solver's hit and rejects a miss, a t off by 1e-3, a
    /// crossing of the wrong cell or iso-value (so a structure wrong in any of these fails it).
    #[test]
    fn the_sampling_check_rejects_wrong_outcomes() {
        // Value x² + y + z over a 6×5×4 volume: a curved surface.
        let v = Volume::<f32>::from_fn([6, 5, 4], |i, j, k| {
            (i * i) as f32 * 0.1 + j as f32 * 0.2 + k as f32 * 0.3
        })
        .unwrap();
        let q = Query::new(&[1.3, 1.9]).unwrap();
        let ray = Ray::infinite(Vec3::new(-1.0, 1.3, 0.7), Vec3::new(1.0, 0.11, 0.07));
        let mut r = Reference::new(Arc::new(v.clone()));
        r.prepare(&q).unwrap();
        let got = r.intersect(&ray, &mut NoStats);
        agrees_with_sampling(&v, &q, &ray, &got).unwrap();
        let h = *got.hit().expect("the ray crosses the surface");
        let bad = [
            Outcome::Miss,
            Outcome::Hit(Hit { t: h.t + 1e-3, ..h }),
            Outcome::Hit(Hit { t: h.t - 1e-3, ..h }),
            Outcome::Hit(Hit {
                cell: [h.cell[0] + 1, h.cell[1], h.cell[2]],
                ..h
            }),
            Outcome::Hit(Hit {
                iso_index: 1 - h.iso_index,
                ..h
            }),
        ];
        for b in bad {
            assert!(
                agrees_with_sampling(&v, &q, &ray, &b).is_err(),
                "{b:?} passed"
            );
        }
    }
}
