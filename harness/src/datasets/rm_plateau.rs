//! `rm-plateau`: the first Richtmyer–Meshkov stand-in (8-bit), called `rm` until the turbulent
//! field of [`super::rm`] took that name; kept unchanged (the same samples for the same seed) so
//! that earlier measurements can be repeated. Its fluids are exactly constant away from a thin
//! interface, which flatters the octree's compression and every structure's working set
//! (see [`super::rm`] for the field meant to look like the LLNL data).
//!
//! Heavy fluid (value [`HEAVY`]) lies above light fluid (value [`LIGHT`]); the interface sits
//! near mid-height, at `z_c = (n_z − 1)(½ + `[`CENTRE_SHIFT`]` · `[`AMPLITUDE`]`)`, and is
//! displaced by fractal Brownian motion of 3D gradient noise ([`super::noise`]) evaluated at a
//! domain-warped position (which rolls the interface over into mushroom-like lobes):
//!
//! * the base wavelength `λ₀ = (m − 1) / `[`BASE_PERIODS`] voxels, `m` the largest dimension;
//! * the warped position `q = p + `[`WARP`]` · λ₀ · (w_x(p), w_y(p), w_z(p))`, three independent
//!   noises of wavelength `λ₀`;
//! * the noise sum `d = Σ_o g^o · n_o(q · 2^o / λ₀ + offset_o)`, octave `o = 0, 1, …` while the
//!   wavelength `λ₀ / 2^o ≥ 1.9` voxels (so the finest is 1.9–3.8 voxels), gain `g =` [`GAIN`],
//!   per-octave seeds and offsets from the seed;
//! * the displacement `D = A · (1 − e^{−κd}) / κ`, `A =` [`AMPLITUDE`]` · (n_z − 1)`,
//!   `κ =` [`KAPPA`]: monotone in `d` but asymmetric, so heavy fluid falls in long narrow
//!   *spikes* and light fluid rises in shorter, broader *bubbles*;
//! * the signed height `s = (z − z_c) − D` (voxels) and the value
//!   `v = LIGHT + (HEAVY − LIGHT) · smoothstep(s / t)` with `smoothstep` the cubic step from
//!   `−1` to `1` and half-width `t =` [`TRANSITION`] voxels: a thin smooth transition.
//!
//! The warp and the octaves with wavelength ≥ [`COARSE_MIN_WAVELENGTH`] voxels are evaluated on
//! the x-lattice `x = `[`COARSE_STEP`]` · m` and interpolated linearly along x (they are smooth at
//! that scale); this is part of the definition, so every path gives the same samples.
//!
//! Because the noise is 3D and warped, the interface folds over itself and drops of one fluid
//! float in the other. The mixing zone spans roughly the middle half of z. The natural range is
//! `[0, 255]` (already 8-bit units); values are exactly `LIGHT` or `HEAVY` away from the mixing
//! zone. The default iso-value `16` lies just on the light side of the transition and gives a
//! large, detailed, connected surface.
//!
//! **Speed.** Every normalised octave lies in `[−1, 1]`, so after each octave the rest of the sum
//! is bounded by `Σ_{o' > o} g^{o'}`; once `s` is certain to lie outside `[−t, t]`, the sample is
//! pure fluid and the remaining octaves are skipped (a margin of `10⁻³` on `d` covers rounding,
//! so the result is that of the full sum). Rows that no displacement can reach are filled at once.

use super::interface::{displacement, inverse_displacement, Interface, Octave, Sample};
use super::Field;

/// Value of the heavy fluid (above the interface).
pub const HEAVY: f32 = 230.0;
/// Value of the light fluid (below the interface).
pub const LIGHT: f32 = 5.0;
/// Half-width of the transition, in voxels of `s`.
pub const TRANSITION: f32 = 1.5;
/// Displacement amplitude as a fraction of the z extent.
pub const AMPLITUDE: f32 = 0.45;
/// Amplitude ratio between successive octaves.
pub const GAIN: f32 = 0.55;
/// Asymmetry between spikes and bubbles (0 would be symmetric).
pub const KAPPA: f32 = 1.0;
/// Octaves are added while their wavelength is at least this many voxels.
pub const MIN_WAVELENGTH: f32 = 1.9;
/// The interface is raised by this fraction of the amplitude, which centres the mixing zone
/// (the asymmetric displacement pulls it down on average).
pub const CENTRE_SHIFT: f32 = 0.1;
/// Base wavelengths across the largest axis.
pub const BASE_PERIODS: f32 = 6.0;
/// Domain warp amplitude, in base wavelengths.
pub const WARP: f32 = 0.3;
/// Domain warp wavelength, in base wavelengths.
pub const WARP_WAVELENGTH: f32 = 1.0;
/// The lattice of the coarse octaves, shared with the other Richtmyer–Meshkov field.
pub use super::interface::{COARSE_MIN_WAVELENGTH, COARSE_STEP};
/// Upper limit on the octave count (reached only beyond 2^17 voxels per axis).
pub const MAX_OCTAVES: usize = 16;

pub(crate) struct RmPlateau {
    /// The displacement noise, with the domain warp (three noise functions at the base
    /// frequency), the first octaves on the x-lattice of COARSE_STEP voxels.
    interface: Interface,
    zc: f32,
    amp: f32,
}

impl RmPlateau {
    pub(crate) fn new(dims: [usize; 3], seed: u64) -> Self {
        let m = dims[0].max(dims[1]).max(dims[2]);
        let lambda0 = ((m - 1) as f32 / BASE_PERIODS).max(MIN_WAVELENGTH);
        let warp = [0u64, 1, 2].map(|a| {
            Octave::new(
                seed,
                a.wrapping_add(0x5741_5250),
                lambda0 * WARP_WAVELENGTH,
                1.0,
            )
        });
        let mut octaves = Vec::new();
        let mut wavelength = lambda0;
        let mut amp = 1.0;
        while octaves.len() < MAX_OCTAVES && (octaves.is_empty() || wavelength >= MIN_WAVELENGTH) {
            let o = octaves.len() as u64;
            octaves.push(Octave::new(seed, o.wrapping_add(0x524d), wavelength, amp));
            wavelength *= 0.5;
            amp *= GAIN;
        }
        RmPlateau {
            interface: Interface::new(octaves, warp, WARP * lambda0),
            zc: (dims[2] - 1) as f32 * (0.5 + CENTRE_SHIFT * AMPLITUDE),
            amp: AMPLITUDE * (dims[2] - 1) as f32,
        }
    }

    /// The number of noise octaves.
    #[cfg(test)]
    pub(crate) fn octave_count(&self) -> usize {
        self.interface.octaves.len()
    }

    /// The wavelength of the finest octave, in voxels.
    #[cfg(test)]
    pub(crate) fn finest_wavelength(&self) -> f32 {
        1.0 / self
            .interface
            .octaves
            .last()
            .expect("at least one octave")
            .freq
    }
}

#[inline]
fn fluid(s: f32) -> f32 {
    let x = ((s / TRANSITION + 1.0) * 0.5).clamp(0.0, 1.0);
    LIGHT + (HEAVY - LIGHT) * (x * x * (3.0 - 2.0 * x))
}

impl Field for RmPlateau {
    fn span(&self, i0: usize, j: usize, k: usize, out: &mut [f32]) {
        let dz = k as f32 - self.zc;
        // s = dz - D(d) >= t (pure heavy) exactly when d <= heavy_below, and s <= -t (pure
        // light) exactly when d >= light_above. EPS covers rounding in the sum and in D, so a
        // sample decided early is also pure fluid by the full formula.
        let heavy_below = inverse_displacement(self.amp, KAPPA, dz - TRANSITION) - EPS;
        let light_above = inverse_displacement(self.amp, KAPPA, dz + TRANSITION) + EPS;
        let (y, z, len) = (j as f32, k as f32, out.len());
        self.interface
            .span(i0, y, z, len, heavy_below, light_above, |n, sample| {
                out[n] = match sample {
                    Sample::Heavy => HEAVY,
                    Sample::Light => LIGHT,
                    Sample::Layer { d, .. } => fluid(dz - displacement(self.amp, KAPPA, d)),
                };
            });
    }
}

/// Safety margin on the noise sum for the early decisions (the sum is at most ~2).
const EPS: f32 = 1e-3;
