//! Hash-based 3D gradient noise, deterministic from a seed, with no tables or global state.
//!
//! A lattice corner `(x, y, z)` gets a pseudo-random gradient chosen by a 32-bit hash of the
//! corner and the seed from the twelve cube-edge directions `(±1, ±1, 0)/√2`, … (all of unit
//! length). The noise at `p` is the sum of the eight corners' `g · (p − corner)` weighted by the
//! quintic fade `6t⁵ − 15t⁴ + 10t³` per axis, so it is C² and zero at every lattice point.
//!
//! **Bound.** With unit gradients `|n(p)| ≤ Σ w_c |p − c| ≤ sqrt(Σ_axes (1−s)f² + s(1−f)²)` (Jensen,
//! the weights sum to one), and `(1−s)f² + s(1−f)² ≤ 1/4` on `[0, 1]` because the quintic fade
//! `s(f)` lies below `f` on `[0, ½]` (and symmetrically above it on `[½, 1]`). Hence
//! `|n| ≤ √3/2`, and [`GradientNoise::sample`] divides by that, so its result lies in `[−1, 1]`.
//! Generators rely on this bound to skip evaluation where the result cannot matter.

/// One octave of 3D gradient noise: `sample(p)` lies in `[−1, 1]`.
#[derive(Clone, Copy, Debug)]
pub struct GradientNoise {
    seed: u32,
}

/// x components of the gradient directions before the `1/√2` scale (12 cube edges, the first
/// four repeated so the table has 16 entries and is indexed by four hash bits).
const GX: [f32; 16] = [
    1., -1., 1., -1., 1., -1., 1., -1., 0., 0., 0., 0., 1., -1., 0., 0.,
];
const GY: [f32; 16] = [
    1., 1., -1., -1., 0., 0., 0., 0., 1., -1., 1., -1., 1., 1., -1., -1.,
];
const GZ: [f32; 16] = [
    0., 0., 0., 0., 1., 1., -1., -1., 1., 1., -1., -1., 0., 0., 1., -1.,
];

/// `1/√2` (gradient length) divided by `√3/2` (the bound of the unit-gradient noise).
const NORMALISE: f32 = 0.816_496_6;

/// Mix 64 bits into well-distributed 64 bits (the SplitMix64 finaliser).
pub fn mix64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

/// A uniform value in `[0, 1)` from a hash.
pub fn unit_f64(h: u64) -> f64 {
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

#[inline]
fn hash3(seed: u32, x: i32, y: i32, z: i32) -> u32 {
    let mut h = seed
        .wrapping_add((x as u32).wrapping_mul(0x8da6_b343))
        .wrapping_add((y as u32).wrapping_mul(0xd816_3841))
        .wrapping_add((z as u32).wrapping_mul(0xcb1a_b31f));
    // murmur3's 32-bit finaliser: every input bit affects every output bit.
    h ^= h >> 16;
    h = h.wrapping_mul(0x85eb_ca6b);
    h ^= h >> 13;
    h = h.wrapping_mul(0xc2b2_ae35);
    h ^ (h >> 16)
}

/// `⌊v⌋` for `|v| < 2³¹` (without a call to `floorf` on targets lacking SSE4.1).
#[inline]
fn floor_i32(v: f32) -> i32 {
    let t = v as i32;
    if v < t as f32 {
        t - 1
    } else {
        t
    }
}

#[inline]
fn fade(t: f32) -> f32 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

#[inline]
fn lerp(a: f32, b: f32, t: f32) -> f32 {
    a + t * (b - a)
}

#[inline]
fn grad(h: u32, dx: f32, dy: f32, dz: f32) -> f32 {
    let g = (h >> 28) as usize; // top bits: the best mixed ones
    GX[g] * dx + GY[g] * dy + GZ[g] * dz
}

impl GradientNoise {
    /// A noise function for `seed` (any 64-bit value; different seeds give unrelated noise).
    pub fn new(seed: u64) -> Self {
        GradientNoise {
            seed: (mix64(seed) >> 32) as u32,
        }
    }

    /// The noise at `p`, in `[−1, 1]` (lattice spacing 1).
    #[inline]
    pub fn sample(&self, p: [f32; 3]) -> f32 {
        let (x0, y0, z0) = (floor_i32(p[0]), floor_i32(p[1]), floor_i32(p[2]));
        let (fx, fy, fz) = (p[0] - x0 as f32, p[1] - y0 as f32, p[2] - z0 as f32);
        let (gx, gy, gz) = (fx - 1.0, fy - 1.0, fz - 1.0);
        let s = self.seed;
        let (x1, y1, z1) = (x0.wrapping_add(1), y0.wrapping_add(1), z0.wrapping_add(1));
        let n000 = grad(hash3(s, x0, y0, z0), fx, fy, fz);
        let n100 = grad(hash3(s, x1, y0, z0), gx, fy, fz);
        let n010 = grad(hash3(s, x0, y1, z0), fx, gy, fz);
        let n110 = grad(hash3(s, x1, y1, z0), gx, gy, fz);
        let n001 = grad(hash3(s, x0, y0, z1), fx, fy, gz);
        let n101 = grad(hash3(s, x1, y0, z1), gx, fy, gz);
        let n011 = grad(hash3(s, x0, y1, z1), fx, gy, gz);
        let n111 = grad(hash3(s, x1, y1, z1), gx, gy, gz);
        let (u, v, w) = (fade(fx), fade(fy), fade(fz));
        let a = lerp(lerp(n000, n100, u), lerp(n010, n110, u), v);
        let b = lerp(lerp(n001, n101, u), lerp(n011, n111, u), v);
        (lerp(a, b, w) * NORMALISE).clamp(-1.0, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_bounded_deterministic_and_not_constant() {
        let n = GradientNoise::new(7);
        let (mut lo, mut hi, mut sum2) = (f32::MAX, f32::MIN, 0.0f64);
        let mut count = 0;
        for i in 0..40 {
            for j in 0..40 {
                for k in 0..40 {
                    let p = [
                        i as f32 * 0.137 - 2.0,
                        j as f32 * 0.291,
                        k as f32 * 0.173 + 5.0,
                    ];
                    let v = n.sample(p);
                    assert_eq!(v.to_bits(), GradientNoise::new(7).sample(p).to_bits());
                    lo = lo.min(v);
                    hi = hi.max(v);
                    sum2 += (v as f64).powi(2);
                    count += 1;
                }
            }
        }
        assert!((-1.0..=1.0).contains(&lo) && (-1.0..=1.0).contains(&hi));
        let rms = (sum2 / count as f64).sqrt();
        assert!(hi - lo > 0.8, "noise range {lo}..{hi} too small");
        assert!(rms > 0.1, "noise rms {rms} too small");
        // Zero at lattice points.
        assert_eq!(n.sample([3.0, -2.0, 9.0]), 0.0);
        for v in [-2.5f32, -2.0, -0.5, 0.0, 0.5, 7.0, 7.999] {
            assert_eq!(floor_i32(v), v.floor() as i32);
        }
        // A different seed gives different noise.
        let m = GradientNoise::new(8);
        assert_ne!(n.sample([0.3, 0.4, 0.5]), m.sample([0.3, 0.4, 0.5]));
    }

    #[test]
    fn fade_lies_below_identity_on_first_half() {
        // The bound in the module docs rests on this inequality.
        for i in 0..=1000 {
            let f = i as f32 / 2000.0;
            assert!(fade(f) <= f + 1e-7, "fade({f}) = {} > {f}", fade(f));
            let h = (1.0 - fade(f)) * f * f + fade(f) * (1.0 - f) * (1.0 - f);
            assert!(h <= 0.25 + 1e-6);
        }
    }
}
