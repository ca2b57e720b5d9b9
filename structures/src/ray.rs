//! Rays in voxel space and the one formula for the t at which a ray crosses an axis plane.
//!
//! Every structure computes plane crossings with [`Ray::plane_t`], and the cell solver computes
//! a cell's t-interval with [`Ray::clip_box`], which uses the same formula. So two neighbouring
//! cells, or a kd-tree split plane and the cell face on it, agree on their shared plane bit for
//! bit, and "the set of cells a ray passes through" is the same set for every structure.
//!
//! # Frames
//!
//! A structure built over a part of a volume (data-parallel rendering, [`crate::part`]) counts
//! its cells from the part's first sample, `shift` samples into the volume. Mapping the ray
//! into that frame (`origin - shift`) would round, and the part's hits would then differ from
//! the whole volume's in the last bit. Instead a ray keeps its origin in the volume's frame
//! and carries the structure's offset ([`Ray::in_frame`]): every formula below adds the offset
//! to the structure's (integer) coordinate first, which is exact, so a plane crossing, a cell's
//! interval and the solver's cubic are the very numbers the whole volume gives. The offset is
//! zero for every other ray, and `c + 0.0 == c` keeps those bit for bit what they were.

use glam::Vec3;

/// A ray `origin + t · dir` for `t` in the closed range `[t_min, t_max]`, in voxel space.
/// `dir` need not be unit length; `t` is measured in units of `dir`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub origin: Vec3,
    pub dir: Vec3,
    pub t_min: f32,
    pub t_max: f32,
    /// `1 / dir` per axis; `+inf` where a component is zero (never used for those axes), finite
    /// elsewhere (components are zero or normal, see [`Ray::new`]).
    inv_dir: Vec3,
    /// The offset of the traversed structure's frame in the ray's (integers; zero unless
    /// [`Ray::in_frame`] set it): the structure's coordinate `c` is `c + shift` here.
    shift: Vec3,
}

impl Ray {
    /// A ray over `[t_min, t_max]`.
    ///
    /// Components of `dir` whose magnitude is below `f32::MIN_POSITIVE` — `-0.0` and the
    /// subnormals of either sign — are flushed to `+0.0`: the ray does not move along that
    /// axis (the contract in [`crate::accel`]). Without this, `1 / d` of a subnormal `d` is
    /// infinite and plane crossings `(c - o) · inf` are infinite or NaN, on which structures
    /// cannot agree. Normal components, however tiny, are kept: their `1 / d` is finite.
    #[inline]
    pub fn new(origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> Ray {
        let flush = |d: f32| if d.abs() < f32::MIN_POSITIVE { 0.0 } else { d };
        let dir = Vec3::new(flush(dir.x), flush(dir.y), flush(dir.z));
        Ray {
            origin,
            dir,
            t_min,
            t_max,
            inv_dir: dir.recip(),
            shift: Vec3::ZERO,
        }
    }

    /// The same ray, for a structure whose frame starts `shift` samples into the ray's frame
    /// (a part of a volume, see the module docs). Each component is an integer below 2^24, so
    /// `c + shift` is exact for every structure coordinate `c`.
    #[inline]
    pub fn in_frame(&self, shift: [u32; 3]) -> Ray {
        debug_assert!(shift.iter().all(|&s| s < 1 << 24));
        Ray {
            shift: Vec3::new(shift[0] as f32, shift[1] as f32, shift[2] as f32),
            ..*self
        }
    }

    /// The offset of the structure's frame in the ray's ([`Ray::in_frame`]; zero by default).
    #[inline(always)]
    pub fn shift(&self) -> Vec3 {
        self.shift
    }

    /// `origin[axis]` minus the structure coordinate `coord`, in the ray's frame: its sign says
    /// on which side of the plane `x[axis] = coord` the origin lies (zero: in it), as
    /// `origin - coord` does for an unshifted ray.
    #[inline(always)]
    pub fn origin_minus(&self, axis: usize, coord: f32) -> f32 {
        self.origin[axis] - (coord + self.shift[axis])
    }

    /// A point of the ray's frame in the structure's (`p - shift`). Exact for a point at or
    /// past the frame's start on every axis and below 2^24 (a hit inside the structure's cells).
    #[inline(always)]
    pub fn to_frame(&self, p: Vec3) -> Vec3 {
        p - self.shift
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
    /// `dir[axis] != 0`. `coord` is in the structure's frame (see the module docs).
    #[inline(always)]
    pub fn plane_t(&self, axis: usize, coord: f32) -> f32 {
        ((coord + self.shift[axis]) - self.origin[axis]) * self.inv_dir[axis]
    }

    /// The closed t-interval over which the ray lies in the closed box `[lo, hi]`, intersected
    /// with `[t_min, t_max]`; `(t0, t1)` with `t0 > t1` when they do not meet. An axis along
    /// which the ray does not move contributes all t when the origin lies within the slab
    /// (bounds included) and nothing otherwise. The box is in the structure's frame.
    #[inline(always)]
    pub fn clip_box(&self, lo: [f32; 3], hi: [f32; 3]) -> (f32, f32) {
        let mut t0 = self.t_min;
        let mut t1 = self.t_max;
        for a in 0..3 {
            if self.dir[a] == 0.0 {
                let (below, above) = (self.origin_minus(a, lo[a]), self.origin_minus(a, hi[a]));
                if !(below >= 0.0 && above <= 0.0) {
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Subnormal components and `-0.0` become `+0.0`; normal ones, down to `f32::MIN_POSITIVE`,
    /// stay, and their `1 / d` is finite.
    #[test]
    fn subnormal_components_are_flushed_to_zero() {
        let largest_subnormal = f32::from_bits(0x007F_FFFF);
        for d in [
            f32::from_bits(1),
            -f32::from_bits(1),
            3e-41,
            -3e-41,
            -7e-39,
            largest_subnormal,
            -largest_subnormal,
            -0.0,
        ] {
            let r = Ray::infinite(Vec3::new(1.0, 2.0, 3.0), Vec3::new(d, 1.0, -d));
            assert_eq!(r.dir.x.to_bits(), 0, "{d:e}");
            assert_eq!(r.dir.z.to_bits(), 0, "{d:e}");
            assert_eq!(r.inv_dir().x, f32::INFINITY);
            // The clipped interval is that of a ray in the plane x = 1: no NaN.
            let (t0, t1) = r.clip_box([0.0, 0.0, 0.0], [1.0, 4.0, 4.0]);
            assert_eq!((t0, t1), (0.0, 2.0), "{d:e}");
        }
        for d in [f32::MIN_POSITIVE, -f32::MIN_POSITIVE, 1e-30, -2.5e-38] {
            let r = Ray::infinite(Vec3::ZERO, Vec3::new(d, 1.0, 0.0));
            assert_eq!(r.dir.x, d);
            assert!(r.inv_dir().x.is_finite(), "{d:e}");
            assert_eq!(r.with_range(1.0, 2.0).dir.x, d);
        }
    }
}
