//! `rm`: a Richtmyer–Meshkov-like turbulent mixing layer (8-bit), in the spirit of the LLNL
//! simulation shown in the paper's Figure 1.
//!
//! Heavy fluid (value [`HEAVY`]) lies above light fluid (value [`LIGHT`]); the interface sits at
//! mid-height `z_c = (n_z − 1)/2` and is displaced by fractal Brownian motion of 3D gradient
//! noise ([`super::noise`]):
//!
//! * `d(p) = Σ_o g^o · n_o(p · 2^o / λ₀ + offset_o)`, octave `o = 0, 1, …` while the wavelength
//!   `λ₀ / 2^o ≥ 1.9` voxels (about two), with `λ₀ = (m − 1)/4` (`m` the largest dimension: four base
//!   wavelengths across), gain `g =` [`GAIN`], per-octave seeds and offsets from the seed;
//! * the displacement `D = A · (1 − e^{−κd}) / κ`, `A =` [`AMPLITUDE`]` · (n_z − 1)`,
//!   `κ =` [`KAPPA`]: monotone in `d` but asymmetric, so heavy fluid falls in long narrow
//!   *spikes* and light fluid rises in shorter, broader *bubbles*;
//! * the signed height `s = (z − z_c) − D` (voxels) and the value
//!   `v = LIGHT + (HEAVY − LIGHT) · smoothstep(s / t)` with `smoothstep` the cubic step from
//!   `−1` to `1` and half-width `t =` [`TRANSITION`] voxels: a thin smooth transition.
//!
//! Because the noise is 3D, the interface folds over itself, and drops of one fluid float in
//! the other. The mixing zone spans roughly the middle 40 % of z. The natural range is
//! `[0, 255]` (already 8-bit units); values are exactly `LIGHT` or `HEAVY` outside the mixing
//! zone. The default iso-value `16` lies just on the light side of the transition and gives a
//! large, detailed, connected surface.
//!
//! **Speed.** Every normalised octave lies in `[−1, 1]`, so after each octave the rest of the sum
//! is bounded by `Σ_{o' > o} g^{o'}`; once `s` is certain to lie outside `[−t, t]`, the sample is
//! pure fluid and the remaining octaves are skipped. Samples far from the interface cost one
//! comparison; the result is exactly that of the full sum.

use super::noise::{mix64, unit_f64, GradientNoise};
use super::Field;

/// Value of the heavy fluid (above the interface).
pub const HEAVY: f32 = 230.0;
/// Value of the light fluid (below the interface).
pub const LIGHT: f32 = 5.0;
/// Half-width of the transition, in voxels of `s`.
pub const TRANSITION: f32 = 1.5;
/// Displacement amplitude as a fraction of the z extent.
pub const AMPLITUDE: f32 = 0.3;
/// Amplitude ratio between successive octaves.
pub const GAIN: f32 = 0.5;
/// Asymmetry between spikes and bubbles (0 would be symmetric).
pub const KAPPA: f32 = 1.0;
/// Octaves are added while their wavelength is at least this many voxels.
pub const MIN_WAVELENGTH: f32 = 1.9;
/// Upper limit on the octave count (reached only beyond 2^17 voxels per axis).
pub const MAX_OCTAVES: usize = 16;

struct Octave {
    noise: GradientNoise,
    freq: f32,
    offset: [f32; 3],
    amp: f32,
    /// Bound on the sum of the octaves after this one.
    rest: f32,
}

pub(crate) struct Rm {
    octaves: Vec<Octave>,
    zc: f32,
    amp: f32,
}

impl Rm {
    pub(crate) fn new(dims: [usize; 3], seed: u64) -> Self {
        let m = dims[0].max(dims[1]).max(dims[2]);
        let lambda0 = ((m - 1) as f32 / 4.0).max(MIN_WAVELENGTH);
        let mut octaves = Vec::new();
        let mut wavelength = lambda0;
        let mut amp = 1.0;
        while octaves.len() < MAX_OCTAVES && (octaves.is_empty() || wavelength >= MIN_WAVELENGTH) {
            let o = octaves.len() as u64;
            let h = mix64(seed ^ mix64(o.wrapping_add(0x524d)));
            let offset = [1, 2, 3].map(|a| (unit_f64(mix64(h ^ a)) * 256.0) as f32);
            octaves.push(Octave {
                noise: GradientNoise::new(h),
                freq: 1.0 / wavelength,
                offset,
                amp,
                rest: 0.0,
            });
            wavelength *= 0.5;
            amp *= GAIN;
        }
        let mut rest = 0.0;
        for oct in octaves.iter_mut().rev() {
            oct.rest = rest;
            rest += oct.amp;
        }
        Rm {
            octaves,
            zc: (dims[2] - 1) as f32 * 0.5,
            amp: AMPLITUDE * (dims[2] - 1) as f32,
        }
    }

    /// The number of noise octaves.
    #[cfg(test)]
    pub(crate) fn octave_count(&self) -> usize {
        self.octaves.len()
    }

    /// Displacement in voxels for a noise sum `d`.
    #[inline]
    fn displacement(&self, d: f32) -> f32 {
        self.amp * (1.0 - (-KAPPA * d).exp()) / KAPPA
    }

    /// The noise sum whose displacement is `y` voxels (`+∞` beyond the displacement's supremum
    /// `A/κ`): the inverse of [`Rm::displacement`].
    fn inverse_displacement(&self, y: f32) -> f32 {
        let a = 1.0 - KAPPA * y / self.amp;
        if a <= 0.0 {
            f32::INFINITY
        } else {
            -a.ln() / KAPPA
        }
    }

    /// Bound on the whole noise sum.
    fn total_bound(&self) -> f32 {
        self.octaves[0].amp + self.octaves[0].rest
    }
}

#[inline]
fn fluid(s: f32) -> f32 {
    let x = ((s / TRANSITION + 1.0) * 0.5).clamp(0.0, 1.0);
    LIGHT + (HEAVY - LIGHT) * (x * x * (3.0 - 2.0 * x))
}

impl Field for Rm {
    fn span(&self, i0: usize, j: usize, k: usize, out: &mut [f32]) {
        let dz = k as f32 - self.zc;
        // s = dz - D(d) >= t (pure heavy) exactly when d <= heavy_below, and s <= -t (pure
        // light) exactly when d >= light_above. EPS covers rounding in the sum and in D, so a
        // sample decided early is also pure fluid by the full formula.
        let heavy_below = self.inverse_displacement(dz - TRANSITION) - EPS;
        let light_above = self.inverse_displacement(dz + TRANSITION) + EPS;
        let b = self.total_bound();
        // The whole span is one fluid when even the extreme displacements cannot reach it.
        if b <= heavy_below {
            out.fill(HEAVY);
            return;
        }
        if -b >= light_above {
            out.fill(LIGHT);
            return;
        }
        let (y, z) = (j as f32, k as f32);
        for (n, o) in out.iter_mut().enumerate() {
            let x = (i0 + n) as f32;
            let mut d = 0.0f32;
            let mut value = None;
            for oct in &self.octaves {
                let p = [
                    x * oct.freq + oct.offset[0],
                    y * oct.freq + oct.offset[1],
                    z * oct.freq + oct.offset[2],
                ];
                d += oct.amp * oct.noise.sample(p);
                if d + oct.rest <= heavy_below {
                    value = Some(HEAVY);
                    break;
                }
                if d - oct.rest >= light_above {
                    value = Some(LIGHT);
                    break;
                }
            }
            *o = value.unwrap_or_else(|| fluid(dz - self.displacement(d)));
        }
    }
}

/// Safety margin on the noise sum for the early decisions (the sum is at most ~2).
const EPS: f32 = 1e-3;
