//! The renderer: a pinhole camera, rayon over 16×16 tiles, LQ (diffuse headlight) and HQ (Phong
//! with shadow rays to an area light, soft shadows accumulated over frames as the paper's
//! Figure 4), pixels whose data is not loaded painted red, and per-pixel counter images (as
//! pbrt's pixel statistics).
//!
//! The camera lives in world space (voxel space × spacing); rays are mapped to voxel space for
//! the structures, which keeps their t (a linear map), and normals are mapped back.

use std::path::Path;
use std::time::Instant;
use structures::accel::Tracing;

use glam::Vec3;
use rayon::prelude::*;
use structures::accel::{Accelerator, NoStats, Outcome, PerRay, RayCounters, Stats, Totals};
use structures::{Ray, Visibility};

/// Tile edge in pixels.
pub const TILE: usize = 16;

/// A pinhole camera in world space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub eye: Vec3,
    pub target: Vec3,
    pub up: Vec3,
    /// Vertical field of view, degrees.
    pub fov_y: f32,
}

/// The world-space box of a volume of `dims` samples with `spacing`.
pub fn world_box(dims: [usize; 3], spacing: [f32; 3]) -> (Vec3, Vec3) {
    let hi = Vec3::new(
        (dims[0] - 1) as f32 * spacing[0],
        (dims[1] - 1) as f32 * spacing[1],
        (dims[2] - 1) as f32 * spacing[2],
    );
    (Vec3::ZERO, hi)
}

impl Camera {
    /// The whole volume in view, from a raised diagonal (the paper's "overview").
    pub fn overview(dims: [usize; 3], spacing: [f32; 3]) -> Camera {
        let (lo, hi) = world_box(dims, spacing);
        let c = (lo + hi) * 0.5;
        let r = (hi - lo).length() * 0.5;
        let dir = Vec3::new(1.0, -1.4, 0.9).normalize();
        let fov_y: f32 = 40.0;
        let dist = r / (fov_y.to_radians() * 0.5).sin();
        Camera {
            eye: c + dir * dist,
            target: c,
            up: Vec3::Z,
            fov_y,
        }
    }

    /// A close view of part of the surface (the paper's "zoom"): the same direction, a quarter
    /// of the distance, aimed slightly off centre.
    pub fn zoom(dims: [usize; 3], spacing: [f32; 3]) -> Camera {
        let o = Camera::overview(dims, spacing);
        let (lo, hi) = world_box(dims, spacing);
        let target = o.target + (hi - lo) * Vec3::new(0.1, -0.1, 0.05);
        Camera {
            eye: target + (o.eye - o.target) * 0.3,
            target,
            ..o
        }
    }

    /// A named view: `overview` or `zoom`.
    pub fn named(name: &str, dims: [usize; 3], spacing: [f32; 3]) -> Option<Camera> {
        match name {
            "overview" => Some(Camera::overview(dims, spacing)),
            "zoom" => Some(Camera::zoom(dims, spacing)),
            _ => None,
        }
    }

    /// The basis (right, up, forward) of the view.
    fn basis(&self) -> (Vec3, Vec3, Vec3) {
        let f = (self.target - self.eye).normalize();
        let mut r = f.cross(self.up);
        if r.length_squared() < 1e-12 {
            r = f.cross(Vec3::X);
        }
        let r = r.normalize();
        let u = r.cross(f);
        (r, u, f)
    }

    /// The world-space ray through the centre of pixel `(x, y)` (y down) of a `w × h` image:
    /// origin and unit direction.
    pub fn primary(&self, x: usize, y: usize, w: usize, h: usize) -> (Vec3, Vec3) {
        let (r, u, f) = self.basis();
        let tan = (self.fov_y.to_radians() * 0.5).tan();
        let aspect = w as f32 / h as f32;
        let sx = ((x as f32 + 0.5) / w as f32 * 2.0 - 1.0) * tan * aspect;
        let sy = (1.0 - (y as f32 + 0.5) / h as f32 * 2.0) * tan;
        (self.eye, (f + r * sx + u * sy).normalize())
    }
}

/// The voxel-space primary rays of a `w × h` view (row by row, y down) of a volume with
/// `spacing`: what benches and examples trace without shading.
pub fn view_rays(camera: &Camera, spacing: [f32; 3], w: usize, h: usize) -> Vec<Ray> {
    let inv = Vec3::from(spacing).recip();
    (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| {
            let (o, d) = camera.primary(x, y, w, h);
            Ray::infinite(o * inv, d * inv)
        })
        .collect()
}

/// Shading quality.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quality {
    /// Diffuse headlight, primary rays only.
    Lq,
    /// Phong with one shadow ray per pixel and frame to an area light.
    Hq,
}

/// What to render.
#[derive(Clone, Copy, Debug)]
pub struct Settings {
    pub width: usize,
    pub height: usize,
    pub camera: Camera,
    pub quality: Quality,
    /// World-space size of a voxel step per axis.
    pub spacing: [f32; 3],
    /// Keep per-pixel counters (slower than not).
    pub counters: bool,
}

/// One rendered frame.
#[derive(Clone, Debug)]
pub struct Frame {
    pub width: usize,
    pub height: usize,
    /// Linear RGB in [0, 1], row-major, y down.
    pub rgb: Vec<[f32; 3]>,
    /// Per-pixel counters (primary and shadow rays together), when asked for.
    pub counters: Option<Vec<RayCounters>>,
    /// Counters summed over the frame (zero unless `counters`).
    pub totals: Totals,
    /// Rays traced (primary plus shadow).
    pub rays: u64,
    /// Pixels whose primary ray hit the surface.
    pub hits: u64,
    /// Pixels painted red: their data was not loaded yet.
    pub missing: u64,
    /// Per pixel: [`PIXEL_BACKGROUND`], [`PIXEL_HIT`] or [`PIXEL_MISSING`].
    pub state: Vec<u8>,
    /// Wall-clock seconds of the frame.
    pub seconds: f64,
    /// Levels of detail usable when the frame started (a lower bound of those its rays used;
    /// [`Residency::lod_loaded`](structures::Residency)), and the structure's levels in all.
    pub lod_loaded: u8,
    pub lod_levels: u8,
}

const RED: [f32; 3] = [1.0, 0.0, 0.0];

/// A pixel whose primary ray missed the surface.
pub const PIXEL_BACKGROUND: u8 = 0;
/// A pixel whose primary ray hit the surface.
pub const PIXEL_HIT: u8 = 1;
/// A pixel whose data was not loaded yet (painted red).
pub const PIXEL_MISSING: u8 = 2;
const ALBEDO: [Vec3; 4] = [
    Vec3::new(0.85, 0.78, 0.62),
    Vec3::new(0.45, 0.65, 0.9),
    Vec3::new(0.6, 0.85, 0.5),
    Vec3::new(0.9, 0.55, 0.5),
];

fn background(y: usize, h: usize) -> [f32; 3] {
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

struct Mapping {
    inv_spacing: Vec3,
}

impl Mapping {
    fn ray(&self, o: Vec3, d: Vec3, t_min: f32, t_max: f32) -> Ray {
        Ray::new(o * self.inv_spacing, d * self.inv_spacing, t_min, t_max)
    }
    fn normal(&self, n: Vec3) -> Vec3 {
        (n * self.inv_spacing).normalize_or_zero()
    }
}

/// Shade pixel `(x, y)` of `frame`; returns the colour, whether the primary ray hit, and
/// whether it was missing. `rays` counts the rays traced.
fn shade<A: Accelerator, S: Stats>(
    acc: &A,
    s: &Settings,
    map: &Mapping,
    (x, y, frame): (usize, usize, u32),
    stats: &mut S,
    rays: &mut u64,
) -> ([f32; 3], bool, bool) {
    let (o, d) = s.camera.primary(x, y, s.width, s.height);
    let ray = map.ray(o, d, 0.0, f32::INFINITY);
    *rays += 1;
    let hit = match acc.intersect(&ray, stats) {
        Outcome::Hit(h) => h,
        Outcome::Miss => return (background(y, s.height), false, false),
        Outcome::Missing => return (RED, false, true),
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
            let (corner, ex, ey) = area_light(&s.camera);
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
                let shadow = map.ray(start, lp - start, 1e-4, 1.0);
                *rays += 1;
                match acc.occluded(&shadow, stats) {
                    Visibility::Occluded => ambient,
                    Visibility::Missing => return (RED, true, true),
                    Visibility::Clear => {
                        let r = (2.0 * ndl) * n - l;
                        let spec = r.dot(-d).max(0.0).powf(32.0) * 0.35;
                        ambient + albedo * 0.8 * ndl + Vec3::splat(spec)
                    }
                }
            }
        }
    };
    (c.to_array(), true, false)
}

struct TileOut {
    index: usize,
    rgb: Vec<[f32; 3]>,
    state: Vec<u8>,
    counters: Vec<RayCounters>,
    totals: Totals,
    rays: u64,
    hits: u64,
    missing: u64,
}

fn render_tile<A: Accelerator>(
    acc: &A,
    s: &Settings,
    map: &Mapping,
    index: usize,
    frame: u32,
    prev: Option<&Frame>,
) -> TileOut {
    let tiles_x = s.width.div_ceil(TILE);
    let (x0, y0) = ((index % tiles_x) * TILE, (index / tiles_x) * TILE);
    let (x1, y1) = ((x0 + TILE).min(s.width), (y0 + TILE).min(s.height));
    let mut out = TileOut {
        index,
        rgb: Vec::with_capacity((x1 - x0) * (y1 - y0)),
        state: Vec::with_capacity((x1 - x0) * (y1 - y0)),
        counters: Vec::new(),
        totals: Totals::default(),
        rays: 0,
        hits: 0,
        missing: 0,
    };
    for y in y0..y1 {
        for x in x0..x1 {
            // A pixel that is final in the previous round keeps its colour.
            if let Some(p) = prev.filter(|p| p.state[y * s.width + x] != PIXEL_MISSING) {
                let i = y * s.width + x;
                out.rgb.push(p.rgb[i]);
                out.state.push(p.state[i]);
                out.hits += (p.state[i] == PIXEL_HIT) as u64;
                if s.counters {
                    out.counters.push(RayCounters::default());
                }
                continue;
            }
            let (c, hit, missing) = if s.counters {
                let mut px = PerRay::default();
                let r = shade(acc, s, map, (x, y, frame), &mut px, &mut out.rays);
                let pc = px.take();
                out.totals.record(&pc);
                out.counters.push(pc);
                r
            } else {
                shade(acc, s, map, (x, y, frame), &mut NoStats, &mut out.rays)
            };
            out.rgb.push(c);
            out.state.push(if missing {
                PIXEL_MISSING
            } else if hit {
                PIXEL_HIT
            } else {
                PIXEL_BACKGROUND
            });
            out.hits += (hit && !missing) as u64;
            out.missing += missing as u64;
        }
    }
    out
}

/// Render one frame (frame number `frame` chooses the area-light samples in HQ).
pub fn render_frame<A: Accelerator>(acc: &A, s: &Settings, frame: u32) -> Frame {
    render_frame_over(acc, s, frame, None)
}

/// Rounds without fewer missing pixels after which [`render_until_complete`] gives up: a
/// memory budget smaller than one ray's working set never lets that ray complete.
pub const STALL_ROUNDS: u32 = 200;

/// Render until no pixel is missing (out-of-core structures): each round re-traces only the
/// pixels still missing and keeps the others, then waits up to `wait` for the loader before
/// the next round. `on_round` sees every round's frame (red pixels filling in). Returns the
/// final frame and the number of rounds; stops after `max_rounds`, or after [`STALL_ROUNDS`]
/// rounds without progress, even if pixels are still missing (check [`Frame::missing`]).
/// In-core structures finish in one round. A structure with levels of detail is rendered
/// whole once per level as its levels complete (the coarse-to-fine sequence of the treelet
/// paper's Figure 1), until the finest is complete or its loading stops.
pub fn render_until_complete<A: Accelerator>(
    acc: &A,
    s: &Settings,
    max_rounds: u32,
    wait: std::time::Duration,
    mut on_round: impl FnMut(u32, &Frame),
) -> (Frame, u32) {
    // A structure with levels of detail (`treelet`) never misses a pixel: it renders the
    // levels loaded so far. Its image is rendered whole again while the frame shown was
    // rendered with fewer than all levels.
    let mut f = render_frame_over(acc, s, 0, None);
    on_round(0, &f);
    let mut rounds = 1;
    let (mut fewest, mut since) = (f.missing, 0);
    loop {
        let lod_pending = f.lod_loaded < f.lod_levels;
        if (f.missing == 0 && !lod_pending) || rounds >= max_rounds || since >= STALL_ROUNDS {
            break;
        }
        let next = if lod_pending {
            // Wait until more levels are usable than the frame had (or all are), as long as
            // bytes keep arriving, then render every pixel again.
            let (mut bytes, mut idle) = (acc.residency().loaded_bytes, 0);
            while acc.residency().lod_loaded <= f.lod_loaded && !acc.wait_complete(wait) {
                let now = acc.residency().loaded_bytes;
                idle = if now == bytes { idle + 1 } else { 0 };
                bytes = now;
                if idle >= STALL_ROUNDS {
                    break;
                }
            }
            if acc.residency().lod_loaded <= f.lod_loaded {
                since = STALL_ROUNDS; // loading has stopped (an error or a budget)
            }
            render_frame_over(acc, s, 0, None)
        } else {
            acc.wait_complete(wait);
            render_frame_over(acc, s, 0, Some(&f))
        };
        let (rays, seconds) = (f.rays + next.rays, f.seconds + next.seconds);
        let mut totals = f.totals;
        totals.merge(&next.totals);
        f = Frame {
            rays,
            seconds,
            totals,
            ..next
        };
        on_round(rounds, &f);
        rounds += 1;
        if lod_pending {
            continue;
        }
        if f.missing < fewest {
            (fewest, since) = (f.missing, 0);
        } else {
            since += 1;
        }
    }
    (f, rounds)
}

/// [`render_frame`], keeping the pixels of `prev` that are not missing.
fn render_frame_over<A: Accelerator>(
    acc: &A,
    s: &Settings,
    frame: u32,
    prev: Option<&Frame>,
) -> Frame {
    assert!(s.width > 0 && s.height > 0, "image size must be positive");
    let start = Instant::now();
    // Read before `frame_start`, which may only see more levels.
    let residency = acc.residency();
    acc.frame_start();
    let map = Mapping {
        inv_spacing: Vec3::from(s.spacing).recip(),
    };
    let tiles = s.width.div_ceil(TILE) * s.height.div_ceil(TILE);
    let outs: Vec<TileOut> = (0..tiles)
        .into_par_iter()
        .map(|i| render_tile(acc, s, &map, i, frame, prev))
        .collect();
    let n = s.width * s.height;
    let mut rgb = vec![[0.0; 3]; n];
    let mut state = vec![PIXEL_BACKGROUND; n];
    let mut counters = s.counters.then(|| vec![RayCounters::default(); n]);
    let mut f = Frame {
        width: s.width,
        height: s.height,
        rgb: Vec::new(),
        counters: None,
        totals: Totals::default(),
        rays: 0,
        hits: 0,
        missing: 0,
        state: Vec::new(),
        seconds: 0.0,
        lod_loaded: residency.lod_loaded,
        lod_levels: residency.lod_levels,
    };
    let tiles_x = s.width.div_ceil(TILE);
    for t in outs {
        let (x0, y0) = ((t.index % tiles_x) * TILE, (t.index / tiles_x) * TILE);
        let tw = (x0 + TILE).min(s.width) - x0;
        for (m, c) in t.rgb.iter().enumerate() {
            let p = (y0 + m / tw) * s.width + x0 + m % tw;
            rgb[p] = *c;
            state[p] = t.state[m];
            if let Some(cs) = counters.as_mut() {
                cs[p] = t.counters[m];
            }
        }
        f.totals.merge(&t.totals);
        f.rays += t.rays;
        f.hits += t.hits;
        f.missing += t.missing;
    }
    f.rgb = rgb;
    f.state = state;
    f.counters = counters;
    f.seconds = start.elapsed().as_secs_f64();
    f
}

/// Render `frames` frames and average them (progressive soft shadows in HQ); `on_frame` sees
/// the running average after each frame.
pub fn render_progressive<A: Accelerator>(
    acc: &A,
    s: &Settings,
    frames: u32,
    mut on_frame: impl FnMut(u32, &Frame),
) -> Frame {
    let mut acc_frame = render_frame(acc, s, 0);
    on_frame(0, &acc_frame);
    for k in 1..frames.max(1) {
        let f = render_frame(acc, s, k);
        let w = 1.0 / (k + 1) as f32;
        for (a, b) in acc_frame.rgb.iter_mut().zip(&f.rgb) {
            for c in 0..3 {
                a[c] += (b[c] - a[c]) * w;
            }
        }
        acc_frame.totals.merge(&f.totals);
        acc_frame.rays += f.rays;
        acc_frame.seconds += f.seconds;
        acc_frame.missing = f.missing;
        acc_frame.hits = f.hits;
        on_frame(k, &acc_frame);
    }
    acc_frame
}

fn to_srgb8(v: f32) -> u8 {
    let v = v.clamp(0.0, 1.0);
    let s = if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0 + 0.5) as u8
}

impl Frame {
    /// The frame as an 8-bit sRGB image.
    pub fn to_image(&self) -> image::RgbImage {
        image::RgbImage::from_fn(self.width as u32, self.height as u32, |x, y| {
            let c = self.rgb[y as usize * self.width + x as usize];
            image::Rgb([to_srgb8(c[0]), to_srgb8(c[1]), to_srgb8(c[2])])
        })
    }

    /// A heat map of one per-pixel counter (`None` when counters were not kept), scaled to the
    /// frame's maximum; black is zero.
    pub fn heat_map(&self, counter: fn(&RayCounters) -> u32) -> Option<image::RgbImage> {
        let cs = self.counters.as_ref()?;
        let max = cs.iter().map(counter).max().unwrap_or(0).max(1) as f32;
        Some(image::RgbImage::from_fn(
            self.width as u32,
            self.height as u32,
            |x, y| {
                let v = counter(&cs[y as usize * self.width + x as usize]) as f32 / max;
                image::Rgb(heat(v))
            },
        ))
    }

    /// Root-mean-square difference of two frames' colours (8-bit sRGB units) and the fraction
    /// of pixels that differ by more than 1/255 in some channel ([`image_difference`]).
    pub fn difference(&self, other: &Frame) -> (f64, f64) {
        image_difference(&self.to_image(), &other.to_image())
    }
}

/// Root-mean-square difference of two images of the same size (8-bit units) and the fraction
/// of pixels that differ by more than 1 in some channel.
pub fn image_difference(a: &image::RgbImage, b: &image::RgbImage) -> (f64, f64) {
    assert_eq!(a.dimensions(), b.dimensions(), "images of different sizes");
    let mut se = 0.0f64;
    let mut wrong = 0usize;
    for (p, q) in a.pixels().zip(b.pixels()) {
        let mut differs = false;
        for c in 0..3 {
            let d = p[c] as f64 - q[c] as f64;
            se += d * d;
            differs |= d.abs() > 1.0;
        }
        wrong += differs as usize;
    }
    let n = (a.width() as f64 * a.height() as f64).max(1.0);
    ((se / (3.0 * n)).sqrt(), wrong as f64 / n)
}

/// A perceptually ordered dark-to-bright colour ramp (black, purple, orange, yellow-white).
pub fn heat(v: f32) -> [u8; 3] {
    const STOPS: [(f32, [f32; 3]); 5] = [
        (0.0, [0.0, 0.0, 0.0]),
        (0.25, [0.30, 0.05, 0.45]),
        (0.5, [0.75, 0.20, 0.35]),
        (0.75, [0.98, 0.55, 0.10]),
        (1.0, [0.99, 0.98, 0.75]),
    ];
    let v = v.clamp(0.0, 1.0);
    for w in STOPS.windows(2) {
        let ((a, ca), (b, cb)) = (w[0], w[1]);
        if v <= b {
            let s = (v - a) / (b - a);
            let c: [f32; 3] = std::array::from_fn(|i| ca[i] + (cb[i] - ca[i]) * s);
            return c.map(|x| (x * 255.0 + 0.5) as u8);
        }
    }
    [252, 250, 191]
}

/// Save an image as PNG under a temporary name, then rename it into place.
pub fn save_png(img: &image::RgbImage, path: &Path) -> Result<(), image::ImageError> {
    let tmp = structures::volume::temp_name(path);
    let r = img
        .save_with_format(&tmp, image::ImageFormat::Png)
        .and_then(|_| std::fs::rename(&tmp, path).map_err(image::ImageError::IoError));
    if r.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;
    use structures::{Query, Reference, Volume};

    fn sphere_ref() -> Reference<f32> {
        let c = Vec3::splat(8.0);
        let v = Volume::<f32>::from_fn([17, 17, 17], |i, j, k| {
            (Vec3::new(i as f32, j as f32, k as f32) - c).length()
        })
        .unwrap();
        let mut r = Reference::new(Arc::new(v));
        structures::Accelerator::prepare(&mut r, &Query::single(5.0)).unwrap();
        r
    }

    #[test]
    fn sphere_frame_hits_the_middle_not_the_corners() {
        let r = sphere_ref();
        let s = Settings {
            width: 40,
            height: 30,
            camera: Camera::overview([17; 3], [1.0; 3]),
            quality: Quality::Lq,
            spacing: [1.0; 3],
            counters: true,
        };
        let f = render_frame(&r, &s, 0);
        let centre = f.rgb[15 * 40 + 20];
        assert_ne!(centre, background(15, 30), "centre pixel misses the sphere");
        assert_eq!(f.rgb[0], background(0, 30), "corner pixel hits something");
        assert!(f.hits > 40 && f.hits < 600, "{} hits", f.hits);
        assert_eq!(f.missing, 0);
        let cs = f.counters.as_ref().unwrap();
        assert!(cs[15 * 40 + 20].cells > 0);
        assert_eq!(f.totals.rays, 1200);
        assert!(f.heat_map(|c| c.nodes).is_some());
    }

    #[test]
    fn hq_accumulates_and_traces_shadow_rays() {
        let r = sphere_ref();
        let s = Settings {
            width: 24,
            height: 24,
            camera: Camera::overview([17; 3], [1.0; 3]),
            quality: Quality::Hq,
            spacing: [1.0; 3],
            counters: false,
        };
        let mut seen = 0;
        let f = render_progressive(&r, &s, 4, |_, _| seen += 1);
        assert_eq!(seen, 4);
        assert!(f.rays > 4 * 24 * 24, "no shadow rays: {}", f.rays);
    }

    #[test]
    fn difference_of_identical_frames_is_zero() {
        let r = sphere_ref();
        let s = Settings {
            width: 16,
            height: 16,
            camera: Camera::zoom([17; 3], [1.0; 3]),
            quality: Quality::Lq,
            spacing: [1.0; 3],
            counters: false,
        };
        let a = render_frame(&r, &s, 0);
        let b = render_frame(&r, &s, 0);
        assert_eq!(a.difference(&b), (0.0, 0.0));
        let mut c = b.clone();
        c.rgb[0] = [1.0, 1.0, 1.0];
        let (rmse, wrong) = a.difference(&c);
        assert!(rmse > 0.0 && (wrong - 1.0 / 256.0).abs() < 1e-12);
    }
}
