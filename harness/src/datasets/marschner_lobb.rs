//! `marschner-lobb`: the test signal of Marschner & Lobb, "An evaluation of reconstruction
//! filters for volume rendering" (Visualization 1994).
//!
//! On `[−1, 1]³` (sample `i` of `n` at `x = 2i/(n − 1) − 1`, per axis):
//!
//! `ρ(x, y, z) = (1 − sin(πz/2) + α (1 + ρ_r(√(x² + y²)))) / (2 (1 + α))`,
//! `ρ_r(r) = cos(2π f_M cos(πr/2))`, with `f_M = 6`, `α = 0.25`.
//!
//! The natural range is `[0, 1]`; the default iso-value is `0.5` (`127.5` in u8, `32767.5` in
//! u16).

use std::f32::consts::PI;

use super::Field;

/// Modulation frequency.
pub const F_M: f32 = 6.0;
/// Modulation amplitude.
pub const ALPHA: f32 = 0.25;

/// The Marschner–Lobb signal at `(x, y, z)` in `[−1, 1]³`.
pub fn rho(x: f32, y: f32, z: f32) -> f32 {
    let r = (x * x + y * y).sqrt();
    let rho_r = (2.0 * PI * F_M * (PI * r * 0.5).cos()).cos();
    (1.0 - (PI * z * 0.5).sin() + ALPHA * (1.0 + rho_r)) / (2.0 * (1.0 + ALPHA))
}

pub(crate) struct MarschnerLobb {
    /// `2 / (n − 1)` per axis.
    step: [f32; 3],
}

impl MarschnerLobb {
    pub(crate) fn new(dims: [usize; 3]) -> Self {
        MarschnerLobb {
            step: dims.map(|d| 2.0 / (d - 1) as f32),
        }
    }
}

impl Field for MarschnerLobb {
    fn span(&self, i0: usize, j: usize, k: usize, out: &mut [f32]) {
        let y = j as f32 * self.step[1] - 1.0;
        let z = k as f32 * self.step[2] - 1.0;
        for (n, o) in out.iter_mut().enumerate() {
            let x = (i0 + n) as f32 * self.step[0] - 1.0;
            *o = rho(x, y, z);
        }
    }
}
