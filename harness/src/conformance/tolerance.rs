//! The tolerance comparison, for structures whose hits only approximate `reference`'s
//! (a descriptor with `exact: false`: `mesh`, whose triangles stand in for the trilinear
//! surface). Over a set of rays: how often both hit or both miss (hit/miss agreement), and the
//! distribution of `|Δt|` in voxels (`|t_got − t_want| · |dir|`) over the rays both hit.
//!
//! # The rule, and why it holds
//!
//! [`SMOOTH`]: at least 99 % of the rays agree on hit or miss, and `|Δt|` is below 1 voxel on
//! at least 99 % of the rays both hit. A triangle of the marching-tetrahedra mesh has its
//! vertices on the trilinear surface's edge crossings within its cell (on cell edges exactly,
//! on face and body diagonals up to the linear/trilinear difference), so the mesh lies within
//! the cell of the surface it approximates: a ray that meets both meets them within about one
//! cell, except where it meets them at a grazing angle (`Δt` is the normal distance divided by
//! the cosine of the angle of incidence), which is a small fraction of the pixels. Hit/miss
//! disagreements come from rays that graze the silhouette, or pass through a thin feature that
//! one of the two surfaces has and the other has not (a saddle resolved the other way). On
//! smooth data both are rare.
//!
//! Measured (test `tests/mesh_tolerance.rs`, 160×120 overview and zoom rays, `mesh` with both
//! builders): see that file's table; the same numbers are printed by `isoaccel compare` for
//! its data set.

use structures::accel::Outcome;
use structures::Ray;

/// What `got` finds along rays against what `want` (the oracle) finds.
#[derive(Clone, Debug, Default)]
pub struct Agreement {
    /// Rays compared.
    pub rays: usize,
    pub both_hit: usize,
    pub both_miss: usize,
    /// Hit by `got` only, and by `want` only.
    pub got_only: usize,
    pub want_only: usize,
    /// `|Δt|` in voxels of every ray both hit, sorted.
    pub dt: Vec<f32>,
}

/// A tolerance rule.
#[derive(Clone, Copy, Debug)]
pub struct Rule {
    /// Least fraction of rays on which both hit or both miss.
    pub min_agreement: f64,
    /// Least fraction of the rays both hit whose `|Δt|` is below `max_dt`.
    pub dt_fraction: f64,
    /// Voxels.
    pub max_dt: f32,
}

/// The rule for smooth data (see the module docs).
pub const SMOOTH: Rule = Rule {
    min_agreement: 0.99,
    dt_fraction: 0.99,
    max_dt: 1.0,
};

impl Agreement {
    /// Compare `got[i]` with `want[i]` along `rays[i]`. A `Missing` outcome counts as a miss.
    pub fn of(rays: &[Ray], got: &[Outcome], want: &[Outcome]) -> Agreement {
        let mut a = Agreement::default();
        for ((ray, g), w) in rays.iter().zip(got).zip(want) {
            a.rays += 1;
            match (g.hit(), w.hit()) {
                (Some(g), Some(w)) => {
                    a.both_hit += 1;
                    a.dt.push((g.t - w.t).abs() * ray.dir.length());
                }
                (None, None) => a.both_miss += 1,
                (Some(_), None) => a.got_only += 1,
                (None, Some(_)) => a.want_only += 1,
            }
        }
        a.dt.sort_by(f32::total_cmp);
        a
    }

    /// Fraction of rays on which both hit or both miss (1 for no rays).
    pub fn agreement(&self) -> f64 {
        if self.rays == 0 {
            return 1.0;
        }
        (self.both_hit + self.both_miss) as f64 / self.rays as f64
    }

    /// The `q`-quantile of `|Δt|` (voxels; 0 when no ray hit both), `q` in `[0, 1]`.
    pub fn dt_quantile(&self, q: f64) -> f32 {
        if self.dt.is_empty() {
            return 0.0;
        }
        let i = ((self.dt.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize;
        self.dt[i]
    }

    /// Fraction of the rays both hit whose `|Δt|` is below `max_dt` (1 for none).
    pub fn dt_within(&self, max_dt: f32) -> f64 {
        if self.dt.is_empty() {
            return 1.0;
        }
        self.dt.partition_point(|&d| d < max_dt) as f64 / self.dt.len() as f64
    }

    /// One line: agreement and the `|Δt|` distribution.
    pub fn summary(&self) -> String {
        format!(
            "{} rays: {:.2} % hit/miss agree ({} hit only here, {} only in reference); \
             |Δt| voxels median {:.3}, p99 {:.3}, max {:.3}",
            self.rays,
            100.0 * self.agreement(),
            self.got_only,
            self.want_only,
            self.dt_quantile(0.5),
            self.dt_quantile(0.99),
            self.dt.last().copied().unwrap_or(0.0)
        )
    }

    /// `Ok(summary)` when the rule holds, else what fails.
    pub fn check(&self, rule: &Rule) -> Result<String, String> {
        let mut bad = Vec::new();
        if self.agreement() < rule.min_agreement {
            bad.push(format!(
                "hit/miss agreement {:.2} % < {:.2} %",
                100.0 * self.agreement(),
                100.0 * rule.min_agreement
            ));
        }
        let within = self.dt_within(rule.max_dt);
        if within < rule.dt_fraction {
            bad.push(format!(
                "|Δt| < {} voxel on {:.2} % of hits < {:.2} %",
                rule.max_dt,
                100.0 * within,
                100.0 * rule.dt_fraction
            ));
        }
        if bad.is_empty() {
            Ok(self.summary())
        } else {
            Err(format!("{} ({})", bad.join("; "), self.summary()))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;
    use structures::accel::Hit;

    fn hit(t: f32) -> Outcome {
        Outcome::Hit(Hit {
            t,
            cell: [0; 3],
            lod: 0,
            iso_index: 0,
            position: Vec3::ZERO,
            normal: Vec3::Z,
        })
    }

    #[test]
    fn counts_quantiles_and_the_rule() {
        let ray = Ray::infinite(Vec3::ZERO, Vec3::new(0.0, 2.0, 0.0));
        let rays = vec![ray; 200];
        let want: Vec<Outcome> = (0..200)
            .map(|n| if n < 100 { hit(10.0) } else { Outcome::Miss })
            .collect();
        // 99 rays off by 0.1 in t (0.2 voxel at |dir| = 2), one by 1.0 (2 voxels).
        let mut got: Vec<Outcome> = (0..99).map(|_| hit(10.1)).collect();
        got.push(hit(11.0));
        got.extend((0..100).map(|_| Outcome::Miss));
        let a = Agreement::of(&rays, &got, &want);
        assert_eq!(
            (a.both_hit, a.both_miss, a.got_only, a.want_only),
            (100, 100, 0, 0)
        );
        assert_eq!(a.agreement(), 1.0);
        assert!((a.dt_quantile(0.5) - 0.2).abs() < 1e-3);
        assert!((a.dt_quantile(1.0) - 2.0).abs() < 1e-3);
        assert_eq!(a.dt_within(1.0), 0.99);
        assert!(a.check(&SMOOTH).is_ok());
        // Two rays beyond a voxel: the |Δt| rule fails.
        got[0] = hit(11.0);
        let a = Agreement::of(&rays, &got, &want);
        let e = a.check(&SMOOTH).unwrap_err();
        assert!(e.contains("|Δt|"), "{e}");
        // Three hit/miss disagreements out of 200: the agreement rule fails.
        got[0] = hit(10.1);
        for g in &mut got[100..103] {
            *g = hit(5.0);
        }
        let a = Agreement::of(&rays, &got, &want);
        assert_eq!(a.got_only, 3);
        let e = a.check(&SMOOTH).unwrap_err();
        assert!(e.contains("agreement"), "{e}");
    }
}
