//! Moving the viewer's camera: orbit about the target, pan in the view plane, dolly towards
//! the target, and fly (eye and target together). Z is up, as in the renderer's named views.
//! Steps are relative to the scene (the volume's world-box diagonal, the distance to the
//! target), so the same keys work on any volume.

use glam::Vec3;
use harness::render::Camera;

/// Radians of orbit per pixel dragged.
const ORBIT_PER_PIXEL: f32 = 0.008;
/// The steepest elevation of an orbit (just short of straight above or below).
const MAX_ELEVATION: f32 = 1.52;
/// Distance kept per wheel step towards the target.
const DOLLY_PER_STEP: f32 = 0.85;
/// A fly key moves the camera by this fraction of the scene's diagonal.
const FLY_STEP: f32 = 0.03;

/// Right, up and forward of a camera (unit vectors).
pub fn basis(c: &Camera) -> (Vec3, Vec3, Vec3) {
    let f = (c.target - c.eye).normalize_or(Vec3::Y);
    let mut r = f.cross(c.up);
    if r.length_squared() < 1e-12 {
        r = f.cross(Vec3::X);
    }
    let r = r.normalize();
    (r, r.cross(f), f)
}

/// Orbit the eye about the target by a drag of `(dx, dy)` pixels: right turns the scene to
/// the right, down tilts the view up; the elevation stops short of the poles.
pub fn orbit(c: &mut Camera, dx: f32, dy: f32) {
    let off = c.eye - c.target;
    let r = off.length();
    if r <= 0.0 {
        return;
    }
    let az = off.y.atan2(off.x) - dx * ORBIT_PER_PIXEL;
    let el = ((off.z / r).clamp(-1.0, 1.0).asin() + dy * ORBIT_PER_PIXEL)
        .clamp(-MAX_ELEVATION, MAX_ELEVATION);
    c.eye = c.target + r * Vec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
}

/// Pan by a drag of `(dx, dy)` pixels in an image `height` pixels high: the point under the
/// cursor at the target's depth follows the cursor.
pub fn pan(c: &mut Camera, dx: f32, dy: f32, height: usize) {
    let (r, u, _) = basis(c);
    let dist = (c.target - c.eye).length();
    let per_pixel = 2.0 * dist * (c.fov_y.to_radians() * 0.5).tan() / height.max(1) as f32;
    let d = (-r * dx + u * dy) * per_pixel;
    c.eye += d;
    c.target += d;
}

/// Dolly `steps` wheel steps towards the target (negative: away); never onto the target.
pub fn dolly(c: &mut Camera, steps: f32, diagonal: f32) {
    let off = c.eye - c.target;
    let min = (diagonal * 1e-3).max(1e-3);
    // The length apart from the direction: a factor that underflows keeps the direction.
    let len = (off.length() * DOLLY_PER_STEP.powf(steps)).clamp(min, f32::MAX);
    c.eye = c.target + off.normalize_or(Vec3::X) * len;
}

/// Fly: move eye and target by `(forward, right, up)` steps (up is world Z).
pub fn fly(c: &mut Camera, forward: f32, right: f32, up: f32, diagonal: f32) {
    let (r, _, f) = basis(c);
    let d = (f * forward + r * right + Vec3::Z * up) * (FLY_STEP * diagonal);
    c.eye += d;
    c.target += d;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Camera {
        Camera::overview([32; 3], [1.0; 3])
    }

    #[test]
    fn orbit_keeps_distance_and_target() {
        let mut c = cam();
        let (d, t) = ((c.eye - c.target).length(), c.target);
        orbit(&mut c, 40.0, -25.0);
        assert!(((c.eye - c.target).length() - d).abs() < 1e-3 * d);
        assert_eq!(c.target, t);
        assert_ne!(c.eye, cam().eye);
        // Far past the pole: the elevation stops short of it.
        orbit(&mut c, 0.0, 1e4);
        let (_, _, f) = basis(&c);
        assert!(f.z > -1.0 && f.z < -0.99, "{f}");
    }

    #[test]
    fn pan_and_fly_move_eye_and_target_together() {
        let mut c = cam();
        let off = c.eye - c.target;
        pan(&mut c, 10.0, 5.0, 480);
        assert!((c.eye - c.target - off).length() < 1e-3);
        assert_ne!(c.target, cam().target);
        let before = c;
        fly(&mut c, 1.0, 0.0, 0.0, 55.0);
        let moved = c.eye - before.eye;
        let (_, _, f) = basis(&before);
        assert!((moved.length() - FLY_STEP * 55.0).abs() < 1e-3);
        assert!(moved.normalize().dot(f) > 0.999);
    }

    #[test]
    fn dolly_approaches_but_never_reaches_the_target() {
        let mut c = cam();
        let d = (c.eye - c.target).length();
        dolly(&mut c, 1.0, 55.0);
        assert!(((c.eye - c.target).length() - d * DOLLY_PER_STEP).abs() < 1e-3);
        dolly(&mut c, 1e3, 55.0);
        assert!((c.eye - c.target).length() >= 55.0e-3 * 0.999);
        dolly(&mut c, -2.0, 55.0);
        assert!((c.eye - c.target).length() > 55.0e-3);
    }
}
