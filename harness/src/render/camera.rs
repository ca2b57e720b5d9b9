//! The pinhole camera: named views, primary rays, and the voxel-space rays of a view.

use glam::Vec3;
use structures::Ray;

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
    pub(super) fn basis(&self) -> (Vec3, Vec3, Vec3) {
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
        self.pixels(w, h).primary(x, y)
    }

    /// The primary rays of a `w × h` image, with the view's basis and field of view computed
    /// once (per ray they cost 3–7 % of a frame: measured with `perf` on `rm` 512³).
    pub fn pixels(&self, w: usize, h: usize) -> Pixels {
        let (r, u, f) = self.basis();
        Pixels {
            eye: self.eye,
            r,
            u,
            f,
            tan: (self.fov_y.to_radians() * 0.5).tan(),
            aspect: w as f32 / h as f32,
            w: w as f32,
            h: h as f32,
        }
    }
}

/// The primary rays of one image size ([`Camera::pixels`]).
#[derive(Clone, Copy, Debug)]
pub struct Pixels {
    eye: Vec3,
    r: Vec3,
    u: Vec3,
    f: Vec3,
    tan: f32,
    aspect: f32,
    w: f32,
    h: f32,
}

impl Pixels {
    /// Origin and unit direction of the ray through the centre of pixel `(x, y)` (y down).
    #[inline]
    pub fn primary(&self, x: usize, y: usize) -> (Vec3, Vec3) {
        let sx = ((x as f32 + 0.5) / self.w * 2.0 - 1.0) * self.tan * self.aspect;
        let sy = (1.0 - (y as f32 + 0.5) / self.h * 2.0) * self.tan;
        (self.eye, (self.f + self.r * sx + self.u * sy).normalize())
    }
}

/// The voxel-space primary rays of a `w × h` view (row by row, y down) of a volume with
/// `spacing`: what benches and examples trace without shading.
pub fn view_rays(camera: &Camera, spacing: [f32; 3], w: usize, h: usize) -> Vec<Ray> {
    let inv = Vec3::from(spacing).recip();
    let pixels = camera.pixels(w, h);
    (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| {
            let (o, d) = pixels.primary(x, y);
            Ray::infinite(o * inv, d * inv)
        })
        .collect()
}

/// Pixels across a packet: the renderer traces blocks of `PACKET_W × PACKET_H` pixels together
/// ([`structures::accel::Accelerator::intersect_packet`]), one ray per lane
/// ([`structures::kdtree::LANES`]).
pub const PACKET_W: usize = 4;
/// Pixels down a packet (see [`PACKET_W`]).
pub const PACKET_H: usize = 4;
const _: () = assert!(PACKET_W * PACKET_H == structures::kdtree::LANES);

/// [`view_rays`] in blocks of [`PACKET_W`] × [`PACKET_H`] pixels (row-major blocks, row-major
/// pixels in a block; blocks at the right and bottom edges are cut short): the packets the
/// renderer traces. Runs of [`structures::kdtree::LANES`] are whole blocks when `w` is a
/// multiple of `PACKET_W` and `h` of `PACKET_H`.
pub fn view_ray_blocks(camera: &Camera, spacing: [f32; 3], w: usize, h: usize) -> Vec<Ray> {
    let rays = view_rays(camera, spacing, w, h);
    let mut out = Vec::with_capacity(rays.len());
    for by in (0..h).step_by(PACKET_H) {
        for bx in (0..w).step_by(PACKET_W) {
            for y in by..(by + PACKET_H).min(h) {
                for x in bx..(bx + PACKET_W).min(w) {
                    out.push(rays[y * w + x]);
                }
            }
        }
    }
    out
}
