//! The noise-displaced interface both Richtmyer–Meshkov stand-ins are made of ([`super::rm`]
//! and [`super::rm_plateau`], which define its constants and what lies on either side): the
//! octaves of gradient noise, the domain warp, the coarse octaves evaluated on an x-lattice and
//! interpolated, and the early decisions that skip the octaves once a sample is certain to be
//! pure fluid. Each field keeps its own seeds and constants, so its samples are unchanged.

use super::noise::{mix64, unit_f64, GradientNoise};

/// See [`COARSE_MIN_WAVELENGTH`].
pub const COARSE_STEP: usize = 4;
/// The warp and the octaves of wavelength at least this many voxels are evaluated every
/// [`COARSE_STEP`] voxels along x and linearly interpolated in between.
pub const COARSE_MIN_WAVELENGTH: f32 = 32.0;

/// One octave of gradient noise.
pub(super) struct Octave {
    noise: GradientNoise,
    pub(super) freq: f32,
    offset: [f32; 3],
    pub(super) amp: f32,
    /// Bound on the sum of the octaves after this one (set by [`Interface::new`]).
    rest: f32,
}

impl Octave {
    /// The octave of wavelength `wavelength` voxels and amplitude `amp`, its noise and offset
    /// drawn from `seed` and `tag`.
    pub(super) fn new(seed: u64, tag: u64, wavelength: f32, amp: f32) -> Self {
        let h = mix64(seed ^ mix64(tag));
        Octave {
            noise: GradientNoise::new(h),
            freq: 1.0 / wavelength,
            offset: [1, 2, 3].map(|a| (unit_f64(mix64(h ^ a)) * 256.0) as f32),
            amp,
            rest: 0.0,
        }
    }

    #[inline]
    pub(super) fn sample(&self, p: [f32; 3]) -> f32 {
        self.noise.sample([
            p[0] * self.freq + self.offset[0],
            p[1] * self.freq + self.offset[1],
            p[2] * self.freq + self.offset[2],
        ])
    }
}

/// What the interface is at one sample.
pub(super) enum Sample {
    /// Certainly above the transition layer.
    Heavy,
    /// Certainly below it.
    Light,
    /// The whole noise sum `d`, at the warped point `q`: the caller decides.
    Layer { d: f32, q: [f32; 3] },
}

/// The displacement noise: octaves summed at a warped point, the first `coarse` of them on the
/// x-lattice of [`COARSE_STEP`] voxels.
pub(super) struct Interface {
    pub(super) octaves: Vec<Octave>,
    coarse: usize,
    warp: [Octave; 3],
    warp_amp: f32,
}

impl Interface {
    /// The octaves (coarsest first) of wavelength at least [`COARSE_MIN_WAVELENGTH`] voxels go
    /// on the lattice; the warp moves a point by `warp_amp` times the warp octaves.
    pub(super) fn new(mut octaves: Vec<Octave>, warp: [Octave; 3], warp_amp: f32) -> Self {
        let coarse = octaves
            .iter()
            .take_while(|o| 1.0 / o.freq >= COARSE_MIN_WAVELENGTH)
            .count();
        let mut rest = 0.0;
        for oct in octaves.iter_mut().rev() {
            oct.rest = rest;
            rest += oct.amp;
        }
        Interface {
            octaves,
            coarse,
            warp,
            warp_amp,
        }
    }

    /// Bound on the whole noise sum.
    pub(super) fn total_bound(&self) -> f32 {
        self.octaves[0].amp + self.octaves[0].rest
    }

    /// Warp `p`, and sum the coarse octaves at the warped point: `[w_x, w_y, w_z, d_coarse]`.
    fn coarse_at(&self, p: [f32; 3]) -> [f32; 4] {
        let w = self
            .warp
            .each_ref()
            .map(|oct| self.warp_amp * oct.sample(p));
        let q = [p[0] + w[0], p[1] + w[1], p[2] + w[2]];
        let mut d = 0.0f32;
        for oct in &self.octaves[..self.coarse] {
            d += oct.amp * oct.sample(q);
        }
        [w[0], w[1], w[2], d]
    }

    /// The `len` samples from `x = i0` at height `(y, z)`, each handed to `f` with its index
    /// in the span: pure fluid once the noise sum is certain to lie at most `heavy_below`
    /// (heavy) or at least `light_above` (light), else the whole sum.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn span(
        &self,
        i0: usize,
        y: f32,
        z: f32,
        len: usize,
        heavy_below: f32,
        light_above: f32,
        mut f: impl FnMut(usize, Sample),
    ) {
        let b = self.total_bound();
        // The whole span is one fluid when even the extreme displacements cannot reach it.
        if b <= heavy_below || -b >= light_above {
            for n in 0..len {
                f(
                    n,
                    if b <= heavy_below {
                        Sample::Heavy
                    } else {
                        Sample::Light
                    },
                );
            }
            return;
        }
        // The warp and the coarse octaves on the lattice x = COARSE_STEP · m (global, so the values do
        // not depend on where spans start), linearly interpolated in between.
        let step = COARSE_STEP;
        let m0 = i0 / step;
        let m1 = (i0 + len - 1) / step + 1;
        let lattice: Vec<[f32; 4]> = (m0..=m1)
            .map(|m| self.coarse_at([(m * step) as f32, y, z]))
            .collect();
        let rest = match self.coarse {
            0 => b,
            c => self.octaves[c - 1].rest,
        };
        let inv_step = 1.0 / step as f32;
        for n in 0..len {
            let i = i0 + n;
            let (a, c) = (lattice[i / step - m0], lattice[i / step - m0 + 1]);
            let t = (i % step) as f32 * inv_step;
            let mut d = a[3] + t * (c[3] - a[3]);
            if d + rest <= heavy_below {
                f(n, Sample::Heavy);
                continue;
            }
            if d - rest >= light_above {
                f(n, Sample::Light);
                continue;
            }
            let q = [
                i as f32 + a[0] + t * (c[0] - a[0]),
                y + a[1] + t * (c[1] - a[1]),
                z + a[2] + t * (c[2] - a[2]),
            ];
            let mut decided = None;
            for oct in &self.octaves[self.coarse..] {
                d += oct.amp * oct.sample(q);
                if d + oct.rest <= heavy_below {
                    decided = Some(Sample::Heavy);
                    break;
                }
                if d - oct.rest >= light_above {
                    decided = Some(Sample::Light);
                    break;
                }
            }
            f(n, decided.unwrap_or(Sample::Layer { d, q }));
        }
    }
}

/// The displacement in voxels for a noise sum `d`: `amp · (1 − e^{−κd}) / κ`.
#[inline]
pub(super) fn displacement(amp: f32, kappa: f32, d: f32) -> f32 {
    amp * (1.0 - (-kappa * d).exp()) / kappa
}

/// The noise sum whose displacement is `y` voxels (`+∞` beyond the supremum `amp/κ`): the
/// inverse of [`displacement`].
pub(super) fn inverse_displacement(amp: f32, kappa: f32, y: f32) -> f32 {
    let a = 1.0 - kappa * y / amp;
    if a <= 0.0 {
        f32::INFINITY
    } else {
        -a.ln() / kappa
    }
}
