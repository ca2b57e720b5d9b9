//! `sphere`: a distance field.
//!
//! `v(i, j, k) = |(i, j, k) − c| / h` with `c = (dims − 1) / 2` the volume centre and
//! `h = min(c)` half the smallest extent, in voxels. `v = 0` at the centre and `√3` at the
//! corners of a cube; the natural range is `[0, 2]` (larger values, at the corners of very
//! elongated volumes, saturate in u8/u16). The default iso-value `0.8` (`102` in u8, `26214` in
//! u16) is a sphere of radius `0.8·h` voxels, which fits inside any volume.

use super::Field;

/// The distance field of [`self`](self).
pub(crate) struct Sphere {
    centre: [f32; 3],
    inv_h: f32,
}

impl Sphere {
    pub(crate) fn new(dims: [usize; 3]) -> Self {
        let centre = dims.map(|d| (d - 1) as f32 * 0.5);
        let h = centre[0].min(centre[1]).min(centre[2]);
        Sphere {
            centre,
            inv_h: 1.0 / h,
        }
    }
}

impl Field for Sphere {
    fn span(&self, i0: usize, j: usize, k: usize, out: &mut [f32]) {
        let dy = j as f32 - self.centre[1];
        let dz = k as f32 - self.centre[2];
        let yz = dy * dy + dz * dz;
        for (n, o) in out.iter_mut().enumerate() {
            let dx = (i0 + n) as f32 - self.centre[0];
            *o = (dx * dx + yz).sqrt() * self.inv_h;
        }
    }
}
