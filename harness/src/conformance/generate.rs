//! Test volumes, iso-values and rays, deterministic from a seed.

use super::*;
use crate::render::{PACKET_H, PACKET_W};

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

/// Rays in a bundle of [`ray_bundle`]: a whole packet of the packet traversals, laid out as
/// the renderer's ([`PACKET_W`] × [`PACKET_H`], one ray per lane).
pub const BUNDLE: usize = PACKET_W * PACKET_H;

/// A bundle of coherent rays, as a camera makes them for a block of pixels of one packet: one
/// origin (outside the box or inside it), directions towards a `PACKET_W × PACKET_H` grid of
/// points around a random point of the box, spaced from a hundredth of a cell to a few cells;
/// sometimes on lattice planes, sometimes with a t-range that ends inside.
pub fn ray_bundle(dims: [usize; 3], rng: &mut Rng) -> [Ray; BUNDLE] {
    let hi = Vec3::new(
        (dims[0] - 1) as f32,
        (dims[1] - 1) as f32,
        (dims[2] - 1) as f32,
    );
    let centre = hi * 0.5;
    let at = Vec3::new(
        rng.range(0.0, hi.x),
        rng.range(0.0, hi.y),
        rng.range(0.0, hi.z),
    );
    let eye = if rng.below(4) == 0 {
        Vec3::new(
            rng.range(0.0, hi.x),
            rng.range(0.0, hi.y),
            rng.range(0.0, hi.z),
        )
    } else {
        centre + rng.direction().normalize() * (hi.length() + 1.0 + rng.range(0.0, 8.0))
    };
    let f = (at - eye).normalize_or(Vec3::X);
    let r = f.any_orthonormal_vector();
    let u = f.cross(r);
    let step = 10f32.powf(rng.range(-2.0, 0.6));
    let lattice = rng.below(4) == 0;
    let t_max = if rng.below(4) == 0 {
        rng.range(0.3, 1.0)
    } else {
        f32::INFINITY
    };
    std::array::from_fn(|m| {
        let x = (m % PACKET_W) as f32 - (PACKET_W - 1) as f32 / 2.0;
        let y = (m / PACKET_W) as f32 - (PACKET_H - 1) as f32 / 2.0;
        let mut target = at + r * (x * step) + u * (y * step);
        if lattice {
            target = target.round();
        }
        let d = target - eye;
        Ray::new(eye, d, 0.0, t_max)
    })
}

/// A set of test rays for a volume of `dims`: `per_kind` bundles' worth of coherent rays
/// ([`ray_bundle`], first, so that each bundle is one packet of a run cut in [`BUNDLE`]s), then
/// `per_kind` rays of every kind.
pub fn test_rays(dims: [usize; 3], per_kind: usize, rng: &mut Rng) -> Vec<Ray> {
    let mut rays: Vec<Ray> = (0..per_kind.div_ceil(BUNDLE))
        .flat_map(|_| ray_bundle(dims, rng))
        .collect();
    rays.extend(
        RayKind::ALL
            .iter()
            .flat_map(|&kind| (0..per_kind).map(move |_| kind))
            .map(|kind| test_ray(dims, kind, rng)),
    );
    rays
}
