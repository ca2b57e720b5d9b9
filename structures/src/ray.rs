//! Rays in voxel space and the one formula for the t at which a ray crosses an axis plane.
//!
//! Every structure computes plane crossings with [`Ray::plane_t`], and the cell solver computes
//! a cell's t-interval with [`Ray::clip_box`], which uses the same formula. So two neighbouring
//! cells, or a kd-tree split plane and the cell face on it, agree on their shared plane bit for
//! bit, and "the set of cells a ray passes through" is the same set for every structure.

use glam::Vec3;

/// A ray `origin + t · dir` for `t` in the closed range `[t_min, t_max]`, in voxel space.
/// `dir` need not be unit length; `t` is measured in units of `dir`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub origin: Vec3,
    pub dir: Vec3,
    pub t_min: f32,
    pub t_max: f32,
    /// `1 / dir` per axis; `±inf` where a component is zero (never used for those axes).
    inv_dir: Vec3,
}

impl Ray {
    /// A ray over `[t_min, t_max]`. Components of `dir` equal to `-0.0` are treated as zero.
    #[inline]
    pub fn new(origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> Ray {
        let dir = Vec3::new(
            if dir.x == 0.0 { 0.0 } else { dir.x },
            if dir.y == 0.0 { 0.0 } else { dir.y },
            if dir.z == 0.0 { 0.0 } else { dir.z },
        );
        Ray {
            origin,
            dir,
            t_min,
            t_max,
            inv_dir: dir.recip(),
        }
    }

    /// A ray over `[0, +inf)`.
    #[inline]
    pub fn infinite(origin: Vec3, dir: Vec3) -> Ray {
        Ray::new(origin, dir, 0.0, f32::INFINITY)
    }

    /// The same ray over another t-range.
    #[inline]
    pub fn with_range(&self, t_min: f32, t_max: f32) -> Ray {
        Ray {
            t_min,
            t_max,
            ..*self
        }
    }

    /// `1 / dir` per axis.
    #[inline]
    pub fn inv_dir(&self) -> Vec3 {
        self.inv_dir
    }

    /// The point at parameter `t`.
    #[inline]
    pub fn at(&self, t: f32) -> Vec3 {
        self.origin + self.dir * t
    }

    /// The t at which the ray crosses the plane `x[axis] = coord`. This is *the* plane formula:
    /// every structure and the cell solver use it and nothing else. Only meaningful when
    /// `dir[axis] != 0`.
    #[inline(always)]
    pub fn plane_t(&self, axis: usize, coord: f32) -> f32 {
        (coord - self.origin[axis]) * self.inv_dir[axis]
    }

    /// The closed t-interval over which the ray lies in the closed box `[lo, hi]`, intersected
    /// with `[t_min, t_max]`; `(t0, t1)` with `t0 > t1` when they do not meet. An axis along
    /// which the ray does not move contributes all t when the origin lies within the slab
    /// (bounds included) and nothing otherwise.
    #[inline(always)]
    pub fn clip_box(&self, lo: [f32; 3], hi: [f32; 3]) -> (f32, f32) {
        let mut t0 = self.t_min;
        let mut t1 = self.t_max;
        for a in 0..3 {
            if self.dir[a] == 0.0 {
                let o = self.origin[a];
                if !(o >= lo[a] && o <= hi[a]) {
                    return (f32::INFINITY, f32::NEG_INFINITY);
                }
            } else {
                let ta = self.plane_t(a, lo[a]);
                let tb = self.plane_t(a, hi[a]);
                let (near, far) = if self.dir[a] > 0.0 {
                    (ta, tb)
                } else {
                    (tb, ta)
                };
                t0 = t0.max(near);
                t1 = t1.min(far);
            }
        }
        (t0, t1)
    }
}
