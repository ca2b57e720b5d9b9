//! The cell solver against dense sampling plus bisection of the exact trilinear field.
//!
//! For random cells (u8 and f32 corner values) and random rays through them: the solver's first
//! root agrees with the first sign change found by sampling within 1e-4 of the cell size, and
//! no crossing is missed whose sign change spans more than 1e-3 of the ray's interval in the
//! cell (the sampling step is finer than that, so every such crossing is seen by the sampler).

use glam::Vec3;
use proptest::prelude::*;
use structures::cell::{intersect_cell, trilinear, CellCorners};
use structures::Ray;

const SAMPLES: usize = 4000;

fn field(c: &CellCorners, ray: &Ray, t: f64, iso: f64) -> f64 {
    let p = [
        ray.origin.x as f64 + t * ray.dir.x as f64,
        ray.origin.y as f64 + t * ray.dir.y as f64,
        ray.origin.z as f64 + t * ray.dir.z as f64,
    ];
    trilinear(c, p) - iso
}

/// First root by dense sampling and bisection, on `[t0, t1]`.
fn sampled_root(c: &CellCorners, ray: &Ray, t0: f64, t1: f64, iso: f64) -> Option<f64> {
    let f = |t: f64| field(c, ray, t, iso);
    let mut a = t0;
    let mut fa = f(a);
    if fa == 0.0 {
        return Some(a);
    }
    for n in 1..=SAMPLES {
        let b = t0 + (t1 - t0) * n as f64 / SAMPLES as f64;
        let fb = f(b);
        if fb == 0.0 || (fa < 0.0) != (fb < 0.0) {
            let (mut lo, mut hi, mut flo) = (a, b, fa);
            for _ in 0..100 {
                let m = 0.5 * (lo + hi);
                let fm = f(m);
                if fm == 0.0 {
                    return Some(m);
                }
                if (fm < 0.0) == (flo < 0.0) {
                    lo = m;
                    flo = fm;
                } else {
                    hi = m;
                }
            }
            return Some(0.5 * (lo + hi));
        }
        a = b;
        fa = fb;
    }
    None
}

fn check(
    corners: CellCorners,
    iso: f32,
    p: [f32; 3],
    d: [f32; 3],
    back: f32,
) -> Result<(), TestCaseError> {
    let dir = Vec3::from(d);
    prop_assume!(dir.length() > 1e-3);
    // A ray through the point p of the unit cell; it starts `back` units of t before p
    // (negative: the ray starts past p, possibly inside the cell).
    let ray = Ray::infinite(Vec3::from(p) - dir * back, dir);
    let (t0, t1) = ray.clip_box([0.0; 3], [1.0; 3]);
    prop_assume!(t0 < t1);
    let scale = corners.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1.0) as f64;
    let got = intersect_cell(&ray, [0, 0, 0], &corners, iso);
    let want = sampled_root(&corners, &ray, t0 as f64, t1 as f64, iso as f64);
    let len = dir.length() as f64;
    match (got, want) {
        (Some(t), Some(r)) => {
            let dist = (t as f64 - r) * len;
            if dist.abs() > 1e-4 {
                // An earlier root than the sampler's is allowed only if it is a real root
                // (a double crossing narrower than the sampling step).
                prop_assert!(
                    dist < 0.0 && field(&corners, &ray, t as f64, iso as f64).abs() <= 1e-4 * scale,
                    "solver t {t} vs sampled {r} (distance {dist})"
                );
            }
        }
        (None, Some(r)) => {
            prop_assert!(false, "solver missed the crossing at t {r} in [{t0}, {t1}]");
        }
        (Some(t), None) => {
            // Only a root the sampler stepped over: it must be a real one.
            prop_assert!(
                field(&corners, &ray, t as f64, iso as f64).abs() <= 1e-4 * scale,
                "solver reports t {t} where the field is {}",
                field(&corners, &ray, t as f64, iso as f64)
            );
        }
        (None, None) => {}
    }
    Ok(())
}

fn point() -> impl Strategy<Value = [f32; 3]> {
    [0.0f32..=1.0, 0.0f32..=1.0, 0.0f32..=1.0]
}
fn direction() -> impl Strategy<Value = [f32; 3]> {
    [-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn u8_cells(c in prop::array::uniform8(0u8..=255), iso_pick in 0.0f32..1.0, exact in any::<bool>(),
                corner in 0usize..8, p in point(), d in direction(), back in -0.5f32..3.0) {
        let corners: CellCorners = c.map(|v| v as f32);
        let (lo, hi) = corners.iter().fold((f32::MAX, f32::MIN), |(l, h), &v| (l.min(v), h.max(v)));
        let iso = if exact { corners[corner] } else { (lo + (hi - lo) * iso_pick).round() + 0.5 };
        check(corners, iso, p, d, back)?;
    }

    #[test]
    fn f32_cells(c in prop::array::uniform8(-1.0f32..1.0), iso in -1.0f32..1.0,
                 p in point(), d in direction(), back in -0.5f32..3.0) {
        check(c, iso, p, d, back)?;
    }
}

/// The sampler itself finds a known root (so the comparison above can fail).
#[test]
fn sampler_finds_known_root() {
    let c: CellCorners = [0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0];
    let ray = Ray::infinite(Vec3::new(0.0, 0.5, 0.5), Vec3::X);
    let r = sampled_root(&c, &ray, 0.0, 1.0, 0.3).unwrap();
    assert!((r - 0.3).abs() < 1e-12);
}
