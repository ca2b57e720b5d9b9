//! Shading: LQ (diffuse headlight) and HQ (Phong with one shadow ray to an area light, its
//! samples jittered per pixel and frame), the background, and red for data not loaded yet.

use glam::Vec3;
use structures::accel::{Accelerator, Outcome, Stats};
use structures::{Ray, Visibility};

use super::{Camera, Pixels, Settings};

/// Shading quality.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quality {
    /// Diffuse headlight, primary rays only.
    Lq,
    /// Phong with one shadow ray per pixel and frame to an area light.
    Hq,
}

const RED: [f32; 3] = [1.0, 0.0, 0.0];
const ALBEDO: [Vec3; 4] = [
    Vec3::new(0.85, 0.78, 0.62),
    Vec3::new(0.45, 0.65, 0.9),
    Vec3::new(0.6, 0.85, 0.5),
    Vec3::new(0.9, 0.55, 0.5),
];

pub(super) fn background(y: usize, h: usize) -> [f32; 3] {
    let s = y as f32 / h as f32;
    [0.08 + 0.06 * s, 0.09 + 0.06 * s, 0.12 + 0.08 * s]
}

/// A deterministic per-pixel, per-frame pair of numbers in [0, 1) (for the light samples).
fn jitter(x: usize, y: usize, frame: u32) -> (f32, f32) {
    let mut r = crate::conformance::Rng::new(
        (x as u64) << 40 ^ (y as u64) << 20 ^ frame as u64 ^ 0xD1B5_4A32_D192_ED03,
    );
    // Stratify over frames in a 4×4 grid cycle, jittered within the stratum.
    let s = (frame % 16) as f32;
    (
        (s % 4.0 + r.unit()) / 4.0,
        ((s / 4.0).floor() + r.unit()) / 4.0,
    )
}

/// The square area light of an HQ view: above and to the side of the camera.
fn area_light(camera: &Camera) -> (Vec3, Vec3, Vec3) {
    let (r, u, f) = camera.basis();
    let dist = (camera.target - camera.eye).length();
    let centre = camera.eye + u * dist * 0.8 - r * dist * 0.5 + f * dist * 0.2;
    let size = dist * 0.25;
    (centre - (r + u) * size * 0.5, r * size, u * size)
}

/// What every pixel of a frame shares: voxel-space mapping, primary rays, the area light.
pub(super) struct Mapping {
    pub(super) inv_spacing: Vec3,
    pixels: Pixels,
    light: (Vec3, Vec3, Vec3),
}

impl Mapping {
    pub(super) fn new(s: &Settings) -> Mapping {
        Mapping {
            inv_spacing: Vec3::from(s.spacing).recip(),
            pixels: s.camera.pixels(s.width, s.height),
            light: area_light(&s.camera),
        }
    }

    fn ray(&self, o: Vec3, d: Vec3, t_min: f32, t_max: f32) -> Ray {
        Ray::new(o * self.inv_spacing, d * self.inv_spacing, t_min, t_max)
    }
    fn normal(&self, n: Vec3) -> Vec3 {
        (n * self.inv_spacing).normalize_or_zero()
    }
}

/// What a primary ray's outcome leads to: the pixel's final colour, or a shadow ray to trace
/// before it is known (HQ).
pub(super) enum Pending {
    /// Colour, whether the primary ray hit, whether data was missing.
    Done([f32; 3], bool, bool),
    /// The shadow ray, the colour if it is occluded and the colour if it is clear.
    Shadow { ray: Ray, shadowed: Vec3, lit: Vec3 },
}

impl Mapping {
    /// The primary ray of pixel `(x, y)`: world-space origin and direction, and the ray in
    /// voxel space.
    #[inline]
    pub(super) fn primary(&self, x: usize, y: usize) -> (Vec3, Vec3, Ray) {
        let (o, d) = self.pixels.primary(x, y);
        (o, d, self.ray(o, d, 0.0, f32::INFINITY))
    }
}

/// Shade what the primary ray of pixel `(x, y)` of `frame`, from `o` along `d` (world space),
/// found: a final colour, or the shadow ray the colour waits for.
pub(super) fn surface(
    s: &Settings,
    map: &Mapping,
    (x, y, frame): (usize, usize, u32),
    (o, d): (Vec3, Vec3),
    outcome: &Outcome,
) -> Pending {
    let hit = match outcome {
        Outcome::Hit(h) => h,
        Outcome::Miss => return Pending::Done(background(y, s.height), false, false),
        Outcome::Missing => return Pending::Done(RED, false, true),
    };
    let mut n = map.normal(hit.normal);
    if n == Vec3::ZERO {
        n = -d;
    }
    if n.dot(d) > 0.0 {
        n = -n;
    }
    let albedo = ALBEDO[hit.iso_index as usize % ALBEDO.len()];
    let c = match s.quality {
        Quality::Lq => albedo * (0.15 + 0.85 * n.dot(-d).max(0.0)),
        Quality::Hq => {
            let p = o + d * hit.t; // world space: t is shared by both spaces
            let (corner, ex, ey) = map.light;
            let (jx, jy) = jitter(x, y, frame);
            let lp = corner + ex * jx + ey * jy;
            let to_light = lp - p;
            let l = to_light.normalize();
            let ndl = n.dot(l);
            let ambient = albedo * 0.12;
            if ndl <= 0.0 {
                ambient
            } else {
                // Offset the shadow ray's start along the normal by 1/20 of a voxel: the interpolated
                // gradient is not the exact surface normal, and a smaller offset shows shadow acne.
                let eps = 0.05 * s.spacing.iter().copied().fold(f32::MAX, f32::min);
                let start = p + n * eps;
                let r = (2.0 * ndl) * n - l;
                let spec = r.dot(-d).max(0.0).powf(32.0) * 0.35;
                return Pending::Shadow {
                    ray: map.ray(start, lp - start, 1e-4, 1.0),
                    shadowed: ambient,
                    lit: ambient + albedo * 0.8 * ndl + Vec3::splat(spec),
                };
            }
        }
    };
    Pending::Done(c.to_array(), true, false)
}

/// The pixel's colour once its shadow ray's visibility is known.
pub(super) fn finish(shadowed: Vec3, lit: Vec3, v: Visibility) -> ([f32; 3], bool, bool) {
    match v {
        Visibility::Occluded => (shadowed.to_array(), true, false),
        Visibility::Missing => (RED, true, true),
        Visibility::Clear => (lit.to_array(), true, false),
    }
}

/// Shade pixel `(x, y)` of `frame` with single rays; returns the colour, whether the primary
/// ray hit, and whether it was missing. `rays` counts the rays traced.
pub(super) fn shade<A: Accelerator, S: Stats>(
    acc: &A,
    s: &Settings,
    map: &Mapping,
    (x, y, frame): (usize, usize, u32),
    stats: &mut S,
    rays: &mut u64,
) -> ([f32; 3], bool, bool) {
    let (o, d, ray) = map.primary(x, y);
    *rays += 1;
    let outcome = acc.intersect(&ray, stats);
    match surface(s, map, (x, y, frame), (o, d), &outcome) {
        Pending::Done(c, hit, missing) => (c, hit, missing),
        Pending::Shadow { ray, shadowed, lit } => {
            *rays += 1;
            finish(shadowed, lit, acc.occluded(&ray, stats))
        }
    }
}
