//! `rm`: a stand-in for the LLNL Richtmyer–Meshkov data of the paper (its Figure 1 and Table 1:
//! time-step 270, 2048 × 2048 × 1920, 8-bit): a turbulent mixing layer between a heavy and a
//! light fluid, with fine structure all through the layer and a low-amplitude noise floor in
//! the fluids on either side, so that no region of the volume is exactly constant.
//!
//! # What is modelled, and from where
//!
//! The LLNL run is the simulation of Cohen et al., "Three-dimensional simulation of a
//! Richtmyer–Meshkov instability with a two-scale initial perturbation" (Phys. Fluids 14, 2002):
//! a shock drives a perturbed interface between two gases; the perturbation has a
//! long-wavelength part and a short-wavelength part; the interface grows into bubbles of light
//! fluid rising into the heavy one and spikes of heavy fluid falling into the light one, whose
//! tips roll up into mushroom caps, and at late times (time-step 270 is near the end of the
//! run) into a turbulent mixing layer whose width keeps growing (as `t^θ`, θ ≈ 0.3 in later
//! studies, e.g. Thornber et al., Phys. Fluids 29, 2017, who also find the plane-averaged
//! volume-fraction profiles self-similar when scaled by the layer width). Outside the layer the
//! fluids are not exactly uniform (the shock and its reflections leave low-amplitude
//! fluctuations). None of this is simulated; the field below is a procedural snapshot with
//! those features, deterministic from the seed:
//!
//! * **Two-scale perturbation, bubbles and spikes.** A noise sum `d` of 3D gradient noise
//!   ([`super::noise`]) octaves from the base wavelength `λ₀ = (m − 1) / `[`BASE_PERIODS`]
//!   (`m` the largest dimension: a few long modes) down to [`MIN_WAVELENGTH`] voxels, amplitude
//!   [`GAIN`]`^o`, with the octaves of wavelength in `[m/`[`SHORT_BAND`]`[1], m/`[`SHORT_BAND`]`[0]]`
//!   raised by [`SHORT_BOOST`] (the short-wavelength part). The interface is displaced by
//!   `D = A (1 − e^{−κd}) / κ`, `A = `[`AMPLITUDE`]` · (n_z − 1)`, `κ = `[`KAPPA`]: monotone but
//!   asymmetric, so heavy fluid falls in long narrow spikes and light fluid rises in broader,
//!   shorter bubbles.
//! * **Mushroom caps and folds.** `d` is evaluated at a domain-warped position
//!   `q = p + `[`WARP`]` · λ₀ · (w_x, w_y, w_z)(p)` (three noises of wavelength `λ₀`): the warp
//!   shears the spikes and bubbles sideways by different amounts at different heights, so tips
//!   overhang their stems and the interface folds over; being 3D, the noise also pinches off
//!   drops of one fluid in the other. (A shape model, not a vortex model.)
//! * **A diffuse, turbulent mixing layer.** With the signed height `s = (z − z_c) − D`
//!   (`z_c = `[`CENTRE`]` · (n_z − 1)`), the heavy fraction is `c = smoothstep(s / t)` over
//!   `[−t, t]`, `t = max(`[`MIN_TRANSITION`]`, `[`TRANSITION`]` · (n_z − 1))` voxels (it widens
//!   with the volume, as the real layer is resolved by more cells), and inside it the
//!   concentration fluctuates at the grid scale: `F · 4c(1 − c) · T(q)`, `F = `[`FLUCTUATION`],
//!   `T` two octaves of noise of wavelengths [`TURBULENCE_WAVELENGTH`] and half that (unmixed
//!   blobs of each fluid). `F ≤ (HEAVY − LIGHT)/4` keeps the value between the two fluids'.
//! * **Noise floor.** Everywhere a smooth noise `a(z) · n(p / `[`FLOOR_WAVELENGTH`]`)` is added,
//!   its amplitude `a` falling from [`FLOOR_NEAR`] u8 steps at the layer's centre height to
//!   [`FLOOR_FAR`] far from it (`a = FAR + (NEAR − FAR) · e^{−((z − z_c)/L)²}`,
//!   `L = `[`FLOOR_DECAY`]` · A`), plus a sparse speckle: in every cell of the global lattice of
//!   [`SPECKLE_CELL`]³ voxels one voxel, chosen by a hash of the cell and the seed, is raised or
//!   lowered by [`SPECKLE`] step — what 8-bit quantisation leaves of a fluctuation below one
//!   step (isolated voxels one step off; the smooth part adds small patches one step off, more
//!   of them near the layer). So no block of the 8³ lattice of a u8 volume is exactly constant
//!   (the tests check this), while most 2³ bricks far from the layer stay constant, as they
//!   must for the real data to compress as published: Friedrich et al. quote about 2.5 GB for
//!   Knoll's octree of the 8 GB time-step 270, a third of raw (see the octree module). A
//!   denser floor (one speckle per 4³ cell, so that *every* 8³ window is non-constant, with a
//!   smooth part of 2.5 steps) made the octree 1.18× raw at 256³: far from the real data. An
//!   8³ window off the lattice, far from the layer, can be constant. The light fluid stays below
//!   `LIGHT + FLOOR_NEAR + SPECKLE < 12`, well under the default iso-value.
//!
//! The value is `v = LIGHT + (HEAVY − LIGHT) · c + F · 4c(1 − c) · T + a · n + speckle`, clamped to the
//! natural range `[0, 255]` (already 8-bit units; the clamp is never reached with these
//! constants). The default iso-value `16` lies on the light side of the layer: the envelope of
//! the spikes and of the heavy blobs, a large connected surface crumpled at every scale down to
//! the grid.
//!
//! As in [`super::rm_plateau`], the warp and the octaves of wavelength at least
//! [`COARSE_MIN_WAVELENGTH`] voxels are evaluated on the x-lattice `x = `[`COARSE_STEP`]` · k'`
//! and interpolated linearly along x (part of the definition, so every path gives the same
//! samples), and the remaining octaves are skipped once the sample is certain to lie outside
//! the transition (`c` is then exactly 0 or 1, so neither `D` nor `T` matters); only the floor
//! noise is evaluated at every sample.

use super::interface::{displacement, inverse_displacement, Interface, Octave, Sample};
use super::noise::mix64;
use super::Field;

/// Value of the heavy fluid (above the layer), before the noise floor.
pub const HEAVY: f32 = 220.0;
/// Value of the light fluid (below the layer), before the noise floor.
pub const LIGHT: f32 = 8.0;
/// Base wavelengths across the largest axis (the long-wavelength modes).
pub const BASE_PERIODS: f32 = 4.0;
/// Amplitude ratio between successive octaves.
pub const GAIN: f32 = 0.6;
/// Octaves whose wavelength lies in `[m / SHORT_BAND[1], m / SHORT_BAND[0]]` voxels (`m` the
/// largest dimension) form the short-wavelength part of the perturbation.
pub const SHORT_BAND: [f32; 2] = [12.0, 48.0];
/// Extra relative amplitude of the short-wavelength octaves.
pub const SHORT_BOOST: f32 = 1.0;
/// Octaves are added while their wavelength is at least this many voxels.
pub const MIN_WAVELENGTH: f32 = 1.9;
/// Upper limit on the octave count (reached only beyond 2^17 voxels per axis).
pub const MAX_OCTAVES: usize = 16;
/// Displacement amplitude as a fraction of the z extent.
pub const AMPLITUDE: f32 = 0.28;
/// Asymmetry between spikes and bubbles (0 would be symmetric).
pub const KAPPA: f32 = 1.0;
/// Height of the undisplaced interface, as a fraction of the z extent (above the middle, as
/// spikes reach further than bubbles).
pub const CENTRE: f32 = 0.58;
/// Domain warp amplitude, in base wavelengths.
pub const WARP: f32 = 0.3;
/// Half-width of the transition as a fraction of the z extent …
pub const TRANSITION: f32 = 0.012;
/// … and at least this many voxels.
pub const MIN_TRANSITION: f32 = 2.0;
/// Amplitude of the concentration fluctuations in the layer (natural units).
pub const FLUCTUATION: f32 = 40.0;
/// Wavelength of the concentration fluctuations, in voxels.
pub const TURBULENCE_WAVELENGTH: f32 = 5.0;
/// Noise floor amplitude at the layer's centre height (natural units, i.e. u8 steps).
pub const FLOOR_NEAR: f32 = 1.2;
/// Noise floor amplitude far from the layer (below half a step: on its own it rarely changes
/// a u8 sample).
pub const FLOOR_FAR: f32 = 0.6;
/// Edge of the cells of the speckle lattice, in voxels: each cell has one speckled voxel.
pub const SPECKLE_CELL: usize = 8;
/// What a speckle adds or subtracts (natural units).
pub const SPECKLE: f32 = 1.0;
/// Decay length of the floor amplitude, in units of the displacement amplitude `A`.
pub const FLOOR_DECAY: f32 = 1.0;
/// Wavelength of the noise floor, in voxels.
pub const FLOOR_WAVELENGTH: f32 = 8.0;
/// The lattice of the coarse octaves, shared with the other Richtmyer–Meshkov field.
pub use super::interface::{COARSE_MIN_WAVELENGTH, COARSE_STEP};

/// Safety margin on the noise sum for the early decisions (the sum is at most ~3).
const EPS: f32 = 1e-3;

pub(crate) struct Rm {
    /// The displacement noise (the first octaves on the x-lattice of COARSE_STEP voxels).
    interface: Interface,
    /// The two octaves of the concentration fluctuations.
    turbulence: [Octave; 2],
    floor: Octave,
    speckle_seed: u64,
    zc: f32,
    amp: f32,
    transition: f32,
    floor_decay: f32,
}

impl Rm {
    pub(crate) fn new(dims: [usize; 3], seed: u64) -> Self {
        // Tags distinct from rm-plateau's, so the two fields share no noise.
        const TAG: u64 = 0x524d_5455_5242; // "RMTURB"
        let m = dims[0].max(dims[1]).max(dims[2]);
        let mf = (m - 1).max(1) as f32;
        let ext_z = (dims[2] - 1) as f32;
        let lambda0 = (mf / BASE_PERIODS).max(MIN_WAVELENGTH);
        let short = [mf / SHORT_BAND[1], mf / SHORT_BAND[0]];
        let mut octaves = Vec::new();
        let (mut wavelength, mut gain) = (lambda0, 1.0f32);
        while octaves.len() < MAX_OCTAVES && (octaves.is_empty() || wavelength >= MIN_WAVELENGTH) {
            let boost = if (short[0]..=short[1]).contains(&wavelength) {
                1.0 + SHORT_BOOST
            } else {
                1.0
            };
            let o = octaves.len() as u64;
            octaves.push(Octave::new(seed, TAG + o, wavelength, gain * boost));
            wavelength *= 0.5;
            gain *= GAIN;
        }
        let amp = AMPLITUDE * ext_z;
        let warp = [0u64, 1, 2].map(|a| Octave::new(seed, TAG + 0x100 + a, lambda0, 1.0));
        Rm {
            interface: Interface::new(octaves, warp, WARP * lambda0),
            turbulence: [
                Octave::new(seed, TAG + 0x200, TURBULENCE_WAVELENGTH, 1.0),
                Octave::new(seed, TAG + 0x201, 0.5 * TURBULENCE_WAVELENGTH, 0.5),
            ],
            floor: Octave::new(seed, TAG + 0x300, FLOOR_WAVELENGTH, 1.0),
            speckle_seed: mix64(seed ^ mix64(TAG + 0x400)),
            zc: CENTRE * ext_z,
            amp,
            transition: (TRANSITION * ext_z).max(MIN_TRANSITION),
            floor_decay: (FLOOR_DECAY * amp).max(1.0),
        }
    }

    /// The number of noise octaves of the displacement.
    #[cfg(test)]
    pub(crate) fn octave_count(&self) -> usize {
        self.interface.octaves.len()
    }

    /// The wavelengths of the octaves raised as the short-wavelength part.
    #[cfg(test)]
    pub(crate) fn short_wavelengths(&self) -> Vec<f32> {
        let octaves = &self.interface.octaves;
        let mut g = octaves[0].amp;
        let mut out = Vec::new();
        for o in octaves {
            if o.amp > g * 1.5 {
                out.push(1.0 / o.freq);
            }
            g *= GAIN;
        }
        out
    }

    /// The half-width of the transition, in voxels.
    #[cfg(test)]
    pub(crate) fn transition(&self) -> f32 {
        self.transition
    }

    /// The height of the undisplaced interface, in voxels.
    #[cfg(test)]
    pub(crate) fn centre(&self) -> f32 {
        self.zc
    }

    /// The noise floor amplitude at height `z`.
    fn floor_amplitude(&self, z: f32) -> f32 {
        let u = (z - self.zc) / self.floor_decay;
        FLOOR_FAR + (FLOOR_NEAR - FLOOR_FAR) * (-u * u).exp()
    }

    /// The value in the layer for signed height `s` (inside `(−t, t)`) at warped point `q`.
    fn mixed(&self, s: f32, q: [f32; 3]) -> f32 {
        let x = ((s / self.transition + 1.0) * 0.5).clamp(0.0, 1.0);
        let c = x * x * (3.0 - 2.0 * x);
        let [t0, t1] = &self.turbulence;
        let turb = (t0.sample(q) + t1.amp * t1.sample(q)) / (1.0 + t1.amp);
        LIGHT + (HEAVY - LIGHT) * c + FLUCTUATION * 4.0 * c * (1.0 - c) * turb
    }
}

impl Rm {
    /// The speckle at voxel `(i, j, k)`: `±SPECKLE` at the one chosen voxel of its cell.
    #[inline]
    fn speckle(&self, i: usize, j: usize, k: usize) -> f32 {
        const C: usize = SPECKLE_CELL;
        let cell = (i / C) as u64 | ((j / C) as u64) << 21 | ((k / C) as u64) << 42;
        let h = mix64(self.speckle_seed ^ cell);
        let pick = (h % (C * C * C) as u64) as usize;
        let at = (i % C) + C * ((j % C) + C * (k % C));
        if at != pick {
            0.0
        } else if h >> 63 == 0 {
            SPECKLE
        } else {
            -SPECKLE
        }
    }
}

impl Field for Rm {
    fn span(&self, i0: usize, j: usize, k: usize, out: &mut [f32]) {
        let (y, z) = (j as f32, k as f32);
        let dz = z - self.zc;
        let t = self.transition;
        // s = dz − D(d) ≥ t (pure heavy) exactly when d ≤ heavy_below, and s ≤ −t (pure light)
        // exactly when d ≥ light_above; EPS covers rounding, so a sample decided early is also
        // pure by the full formula.
        let heavy_below = inverse_displacement(self.amp, KAPPA, dz - t) - EPS;
        let light_above = inverse_displacement(self.amp, KAPPA, dz + t) + EPS;
        let floor_amp = self.floor_amplitude(z);
        let floor =
            |i: usize| floor_amp * self.floor.sample([i as f32, y, z]) + self.speckle(i, j, k);
        let len = out.len();
        self.interface
            .span(i0, y, z, len, heavy_below, light_above, |n, sample| {
                let v = match sample {
                    Sample::Heavy => HEAVY,
                    Sample::Light => LIGHT,
                    Sample::Layer { d, q } => {
                        let s = dz - displacement(self.amp, KAPPA, d);
                        if s >= t {
                            HEAVY
                        } else if s <= -t {
                            LIGHT
                        } else {
                            self.mixed(s, q)
                        }
                    }
                };
                out[n] = (v + floor(i0 + n)).clamp(0.0, 255.0);
            });
    }
}
