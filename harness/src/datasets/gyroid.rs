//! `gyroid`: the gyroid triply periodic surface.
//!
//! `g = sin X cos Y + sin Y cos Z + sin Z cos X` with `(X, Y, Z) = 2π P (i, j, k) / (m − 1)`,
//! `P = 4` periods across the largest axis (`m` samples); the scale is the same on every axis.
//! `|g| ≤ 1.5`, so the natural range is `[−1.5, 1.5]`; the default iso-value is `0` (`127.5` in
//! u8, `32767.5` in u16).

use std::f32::consts::PI;

use super::Field;

/// Periods across the largest axis.
pub const PERIODS: f32 = 4.0;

pub(crate) struct Gyroid {
    /// Radians per voxel.
    scale: f32,
}

impl Gyroid {
    pub(crate) fn new(dims: [usize; 3]) -> Self {
        let m = dims[0].max(dims[1]).max(dims[2]);
        Gyroid {
            scale: 2.0 * PI * PERIODS / (m - 1) as f32,
        }
    }
}

impl Field for Gyroid {
    fn span(&self, i0: usize, j: usize, k: usize, out: &mut [f32]) {
        let (sy, cy) = (j as f32 * self.scale).sin_cos();
        let (sz, cz) = (k as f32 * self.scale).sin_cos();
        let yz = sy * cz;
        for (n, o) in out.iter_mut().enumerate() {
            let (sx, cx) = ((i0 + n) as f32 * self.scale).sin_cos();
            *o = sx * cy + yz + sz * cx;
        }
    }
}
