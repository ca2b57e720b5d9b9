//! `attractor`: three strange attractors splatted as a smooth 8-bit density, like the paper's
//! synthetic "Attractor" data set.
//!
//! Each attractor is integrated with classic fourth-order Runge–Kutta at a fixed step in its
//! own time units (f64, sequential, so the trajectory is the same for every volume size and
//! thread count; the seed perturbs the initial point), a transient is discarded, and the
//! trajectory is fitted (uniform scale, centred) into its region of the volume, keeping a
//! margin of the kernel radius so the regions never share a non-zero sample:
//!
//! | attractor | equations | parameters | region (fractions of the extent) |
//! |-----------|-----------|------------|-----------------------------------|
//! | Lorenz    | `ẋ = σ(y − x)`, `ẏ = x(ρ − z) − y`, `ż = xy − βz` | `σ = 10, ρ = 28, β = 8/3` | `x < ½, y < ½` |
//! | Rössler   | `ẋ = −y − z`, `ẏ = x + ay`, `ż = b + z(x − c)` | `a = b = 0.2, c = 5.7` | `x ≥ ½, y < ½` |
//! | Thomas    | `ẋ = sin y − bx`, `ẏ = sin z − by`, `ż = sin x − bz` | `b = 0.208186` | `y ≥ ½` |
//!
//! (all regions span the whole z range). The trajectory, as a polyline in voxel space, is
//! resampled at a spacing of at most `σ_k / 2` (so the point count grows with the volume size
//! until the kernel grows with it, and the tubes are continuous at any size). Every point
//! carries the weight `G · ds / (√(2π) σ_k)` (`ds` its share of the polyline, `G =` [`GAIN`]), so
//! an isolated straight stretch of trajectory has a peak density of `G`. The density at a sample
//! is `D = Σ w (exp(−r²/2σ_k²) − exp(−8))` over the points within `r < 4σ_k` (a Gaussian kernel,
//! shifted to reach zero at the cut-off), and the value is `v = 255 · (1 − e^{−D})`.
//!
//! The kernel width is `σ_k = max(1, S / 600)` voxels with `S` the smallest side of a region,
//! so the tubes keep their relative thickness on large volumes. At the default iso-value `25`
//! (the paper's) an isolated tube has a radius of about `2.4 σ_k`. The natural range is
//! `[0, 255]` (8-bit units).
//!
//! **Memory.** The points are stored once, sorted into bins of `⌈4σ_k⌉` voxels in y and z, and
//! each x-row sums the points of the few bins around it (in a fixed order, so the result does
//! not depend on how rows are split between threads). Since the spacing is `σ_k/2` and
//! `σ_k ≥ S/600`, the point count is at most `1200 ×` (the trajectory's length in units of `S`),
//! a constant: about 280 000 points (16 bytes each plus an 8-byte bin key, under 10 MB with the
//! temporary sort order) for every volume size from about 1200³ up, fewer below (75 000 at 64³).
//! The recorded trajectories (75 000 steps of three f64) are dropped after resampling.

use super::noise::{mix64, unit_f64};
use super::Field;

/// Peak density of an isolated straight tube.
pub const GAIN: f32 = 2.0;
/// Kernel cut-off radius in units of σ_k.
pub const CUTOFF_SIGMAS: f32 = 4.0;
/// Regions are `S / SIGMA_DIVISOR` voxels wide per σ_k (but σ_k is at least one voxel).
pub const SIGMA_DIVISOR: f64 = 600.0;

/// One of the three attractors.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum System {
    Lorenz,
    Rossler,
    Thomas,
}

impl System {
    /// All three, in region order.
    pub const ALL: [System; 3] = [System::Lorenz, System::Rossler, System::Thomas];

    fn deriv(self, s: [f64; 3]) -> [f64; 3] {
        let [x, y, z] = s;
        match self {
            System::Lorenz => {
                let (sigma, rho, beta) = (10.0, 28.0, 8.0 / 3.0);
                [sigma * (y - x), x * (rho - z) - y, x * y - beta * z]
            }
            System::Rossler => {
                let (a, b, c) = (0.2, 0.2, 5.7);
                [-y - z, x + a * y, b + z * (x - c)]
            }
            System::Thomas => {
                let b = 0.208186;
                [y.sin() - b * x, z.sin() - b * y, x.sin() - b * z]
            }
        }
    }

    /// (start point, time step, transient steps, recorded steps).
    fn schedule(self) -> ([f64; 3], f64, usize, usize) {
        match self {
            System::Lorenz => ([1.0, 1.0, 20.0], 0.002, 5_000, 20_000),
            System::Rossler => ([1.0, 1.0, 0.0], 0.005, 10_000, 40_000),
            System::Thomas => ([0.1, 0.0, -0.1], 0.02, 5_000, 15_000),
        }
    }

    /// The region of the volume, as fractions `[lo, hi]` of each axis' extent.
    pub fn region(self) -> [[f64; 2]; 3] {
        match self {
            System::Lorenz => [[0.0, 0.5], [0.0, 0.5], [0.0, 1.0]],
            System::Rossler => [[0.5, 1.0], [0.0, 0.5], [0.0, 1.0]],
            System::Thomas => [[0.0, 1.0], [0.5, 1.0], [0.0, 1.0]],
        }
    }

    /// The recorded trajectory in the system's own coordinates.
    pub fn trajectory(self, seed: u64) -> Vec<[f64; 3]> {
        let (mut s, dt, transient, steps) = self.schedule();
        let h = mix64(seed ^ mix64(self as u64 + 0x4154));
        for (a, v) in s.iter_mut().enumerate() {
            *v += (unit_f64(mix64(h ^ a as u64)) - 0.5) * 0.2;
        }
        let add =
            |a: [f64; 3], b: [f64; 3], f: f64| [a[0] + b[0] * f, a[1] + b[1] * f, a[2] + b[2] * f];
        let step = |s: [f64; 3]| {
            let k1 = self.deriv(s);
            let k2 = self.deriv(add(s, k1, dt / 2.0));
            let k3 = self.deriv(add(s, k2, dt / 2.0));
            let k4 = self.deriv(add(s, k3, dt));
            let mut out = s;
            for a in 0..3 {
                out[a] += dt / 6.0 * (k1[a] + 2.0 * k2[a] + 2.0 * k3[a] + k4[a]);
            }
            out
        };
        for _ in 0..transient {
            s = step(s);
        }
        let mut out = Vec::with_capacity(steps + 1);
        out.push(s);
        for _ in 0..steps {
            s = step(s);
            out.push(s);
        }
        out
    }
}

pub(crate) struct Attractor {
    sigma: f32,
    radius: f32,
    bin: f32,
    /// Sorted bin keys `(bz << 32) | by`, one per point.
    keys: Vec<u64>,
    /// Points `[x, y, z, weight]` in voxel space, in key order.
    points: Vec<[f32; 4]>,
}

impl Attractor {
    pub(crate) fn new(dims: [usize; 3], seed: u64) -> Self {
        let ext = dims.map(|d| (d - 1) as f64);
        let regions = System::ALL.map(|s| s.region());
        let smallest_side = regions
            .iter()
            .flat_map(|r| (0..3).map(move |a| (r[a][1] - r[a][0]) * ext[a]))
            .fold(f64::INFINITY, f64::min);
        let sigma = (smallest_side / SIGMA_DIVISOR).max(1.0);
        let radius = CUTOFF_SIGMAS as f64 * sigma;
        let spacing = sigma / 2.0;
        let norm = GAIN as f64 / ((2.0 * std::f64::consts::PI).sqrt() * sigma);
        let mut points: Vec<[f32; 4]> = Vec::new();
        for (system, region) in System::ALL.into_iter().zip(regions) {
            let traj = system.trajectory(seed);
            let mut lo = [f64::INFINITY; 3];
            let mut hi = [f64::NEG_INFINITY; 3];
            for p in &traj {
                for a in 0..3 {
                    lo[a] = lo[a].min(p[a]);
                    hi[a] = hi[a].max(p[a]);
                }
            }
            let box_lo = [0, 1, 2].map(|a| region[a][0] * ext[a]);
            let box_size = [0, 1, 2].map(|a| (region[a][1] - region[a][0]) * ext[a]);
            let fit = |margin: f64| {
                (0..3)
                    .map(|a| (box_size[a] - 2.0 * margin) / (hi[a] - lo[a]).max(1e-9))
                    .fold(f64::INFINITY, f64::min)
            };
            // Keep the kernel inside the region; tiny volumes just fit the curve.
            let mut scale = fit(radius + 1.0);
            if scale <= 0.0 {
                scale = 0.9 * fit(0.0);
            }
            let offset =
                [0, 1, 2].map(|a| box_lo[a] + 0.5 * box_size[a] - 0.5 * (lo[a] + hi[a]) * scale);
            let to_voxel = |p: &[f64; 3]| [0, 1, 2].map(|a| p[a] * scale + offset[a]);
            let mut prev = to_voxel(&traj[0]);
            for p in &traj[1..] {
                let next = to_voxel(p);
                let d = [next[0] - prev[0], next[1] - prev[1], next[2] - prev[2]];
                let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                let m = (len / spacing).ceil().max(1.0) as usize;
                let w = (len / m as f64 * norm) as f32;
                for q in 0..m {
                    let t = q as f64 / m as f64;
                    points.push([
                        (prev[0] + d[0] * t) as f32,
                        (prev[1] + d[1] * t) as f32,
                        (prev[2] + d[2] * t) as f32,
                        w,
                    ]);
                }
                prev = next;
            }
        }
        let bin = radius.ceil() as f32;
        let key = |p: &[f32; 4]| {
            let by = (p[1].max(0.0) / bin) as u64;
            let bz = (p[2].max(0.0) / bin) as u64;
            (bz << 32) | by
        };
        let mut order: Vec<(u64, u32)> = points
            .iter()
            .enumerate()
            .map(|(n, p)| (key(p), n as u32))
            .collect();
        order.sort_unstable();
        let keys = order.iter().map(|&(k, _)| k).collect();
        let points = order.iter().map(|&(_, n)| points[n as usize]).collect();
        Attractor {
            sigma: sigma as f32,
            radius: radius as f32,
            bin,
            keys,
            points,
        }
    }

    /// Number of splatted points.
    #[cfg(test)]
    pub(crate) fn point_count(&self) -> usize {
        self.points.len()
    }

    /// Kernel width in voxels.
    #[cfg(test)]
    pub(crate) fn sigma(&self) -> f32 {
        self.sigma
    }

    /// The bin range (inclusive) covering `[c − radius, c + radius]`.
    fn bins(&self, c: usize) -> (u64, u64) {
        let lo = ((c as f32 - self.radius).max(0.0) / self.bin) as u64;
        let hi = ((c as f32 + self.radius).max(0.0) / self.bin) as u64;
        (lo, hi)
    }
}

impl Field for Attractor {
    fn span(&self, i0: usize, j: usize, k: usize, out: &mut [f32]) {
        out.fill(0.0);
        let r2max = self.radius * self.radius;
        let inv2s2 = 1.0 / (2.0 * self.sigma * self.sigma);
        let floor = (-CUTOFF_SIGMAS * CUTOFF_SIGMAS / 2.0).exp();
        let (jf, kf) = (j as f32, k as f32);
        let last = (i0 + out.len() - 1) as f32;
        let (by0, by1) = self.bins(j);
        let (bz0, bz1) = self.bins(k);
        let mut any = false;
        for bz in bz0..=bz1 {
            let first = self.keys.partition_point(|&key| key < (bz << 32) | by0);
            let end = self.keys.partition_point(|&key| key <= (bz << 32) | by1);
            for p in &self.points[first..end] {
                let dy = jf - p[1];
                let dz = kf - p[2];
                let r2 = dy * dy + dz * dz;
                if r2 >= r2max {
                    continue;
                }
                let half = (r2max - r2).sqrt();
                let lo = (p[0] - half).ceil().max(i0 as f32);
                let hi = (p[0] + half).floor().min(last);
                if lo > hi {
                    continue;
                }
                any = true;
                for i in lo as usize..=hi as usize {
                    let dx = i as f32 - p[0];
                    let g = (-(dx * dx + r2) * inv2s2).exp() - floor;
                    out[i - i0] += p[3] * g.max(0.0);
                }
            }
        }
        if any {
            for o in out.iter_mut() {
                *o = 255.0 * (1.0 - (-*o).exp());
            }
        }
    }
}
