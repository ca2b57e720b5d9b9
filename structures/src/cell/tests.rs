//! Unit tests of the cell solver and the normals.

use super::*;

fn ray(o: [f32; 3], d: [f32; 3]) -> Ray {
    Ray::infinite(Vec3::from(o), Vec3::from(d))
}

/// The in-memory fast path of the normal is `normal_at` bit for bit, on every cell (the
/// border cells take `normal_at` itself; the interior ones read the slice), at positions
/// inside, on the faces and outside (clamped) of the cell, for u8 and f32 volumes.
#[test]
fn volume_normals_equal_normal_at_bit_for_bit() {
    use crate::volume::Volume;
    let f = |i: usize, j: usize, k: usize| {
        ((i * 37 + j * 11 + k * 23) % 97) as f32 * 0.7 + (i * j) as f32 * 0.05 - k as f32
    };
    let v8 = Volume::<u8>::from_fn([9, 7, 6], |i, j, k| (f(i, j, k).abs() * 2.0) as u8).unwrap();
    let v32 = Volume::<f32>::from_fn([6, 8, 7], f).unwrap();
    let us = [0.0f32, 0.13, 0.5, 0.87, 1.0, -0.2, 1.3];
    let bits = |v: Vec3| v.to_array().map(f32::to_bits);
    let mut interior = 0;
    macro_rules! check {
        ($v:expr) => {
            let n = $v.dims();
            for k in 0..n[2] - 1 {
                for j in 0..n[1] - 1 {
                    for i in 0..n[0] - 1 {
                        let cell = [i as u32, j as u32, k as u32];
                        interior += (i > 0 && j > 0 && k > 0 && i + 3 <= n[0]) as u32;
                        for (a, &ux) in us.iter().enumerate() {
                            let (uy, uz) = (us[(a + 2) % us.len()], us[(a + 5) % us.len()]);
                            let p = Vec3::new(i as f32 + ux, j as f32 + uy, k as f32 + uz);
                            assert_eq!(
                                bits(volume_normal_at(&$v, cell, p)),
                                bits(normal_at(&$v, cell, p)),
                                "cell {cell:?} at {p:?}"
                            );
                        }
                    }
                }
            }
        };
    }
    check!(v8);
    check!(v32);
    assert!(interior > 20, "the fast path was taken ({interior} cells)");
}

/// Field x (corners 0 at x=0, 1 at x=1): the surface `x = iso` is a plane.
fn linear_x() -> CellCorners {
    [0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0]
}

#[test]
fn linear_field_is_exact() {
    let r = ray([-1.0, 0.5, 0.5], [1.0, 0.0, 0.0]);
    let t = intersect_cell(&r, [0, 0, 0], &linear_x(), 0.25).unwrap();
    assert_eq!(t, 1.25);
    // Oblique: x(t) = -1 + 2t crosses 0.5 at t = 0.75.
    let r = ray([-1.0, 0.1, 0.2], [2.0, 0.3, 0.2]);
    let t = intersect_cell(&r, [0, 0, 0], &linear_x(), 0.5).unwrap();
    assert!((t - 0.75).abs() < 1e-6, "{t}");
}

#[test]
fn two_crossings_first_reported() {
    // f = (x - 0.5)^2-like along x via bilinear saddle: f(x,y) = x*y + (1-x)*(1-y).
    // Along the diagonal y = x: f = x² + (1-x)² ≥ 0.5, min 0.5 at x = 0.5.
    let c: CellCorners = [1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0];
    let r = ray([0.0, 0.0, 0.5], [1.0, 1.0, 0.0]);
    let iso = 0.6;
    // x² + (1-x)² = 0.6 → 2x² - 2x + 0.4 = 0 → x = (1 ± sqrt(0.2))/2.
    let first = (1.0 - 0.2f64.sqrt()) / 2.0;
    let t = intersect_cell(&r, [0, 0, 0], &c, iso).unwrap() as f64;
    assert!((t - first).abs() < 1e-6, "{t} vs {first}");
    // Starting past the first crossing finds the second.
    let r2 = r.with_range(0.5, f32::INFINITY);
    let t2 = intersect_cell(&r2, [0, 0, 0], &c, iso).unwrap() as f64;
    assert!((t2 - (1.0 - first)).abs() < 1e-6, "{t2}");
}

#[test]
fn tangent_and_grazing() {
    let c: CellCorners = [1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0];
    let r = ray([0.0, 0.0, 0.5], [1.0, 1.0, 0.0]);
    // Minimum along the diagonal is exactly 0.5 at t = 0.5: a tangent touch.
    let t = intersect_cell(&r, [0, 0, 0], &c, 0.5).unwrap();
    assert!((t - 0.5).abs() < 1e-6, "{t}");
    // Just below the minimum: grazing, no crossing.
    assert_eq!(intersect_cell(&r, [0, 0, 0], &c, 0.49), None);
}

#[test]
fn iso_equal_to_corner_values() {
    let c = linear_x();
    // iso = 0: the face x = 0 is on the surface; a ray entering there hits at entry.
    let r = ray([-1.0, 0.5, 0.5], [1.0, 0.0, 0.0]);
    assert_eq!(intersect_cell(&r, [0, 0, 0], &c, 0.0), Some(1.0));
    // iso = 1: the far face; reached at exit.
    assert_eq!(intersect_cell(&r, [0, 0, 0], &c, 1.0), Some(2.0));
    // A constant cell equal to iso: hit at entry.
    let flat = [3.0; 8];
    assert_eq!(intersect_cell(&r, [0, 0, 0], &flat, 3.0), Some(1.0));
    assert_eq!(intersect_cell(&r, [0, 0, 0], &flat, 3.5), None);
}

#[test]
fn ray_starting_inside() {
    let c = linear_x();
    let r = ray([0.5, 0.5, 0.5], [-1.0, 0.0, 0.0]);
    // Moving towards x = 0, crossing 0.25 at t = 0.25 (decreasing field).
    let t = intersect_cell(&r, [0, 0, 0], &c, 0.25).unwrap();
    assert!((t - 0.25).abs() < 1e-7);
    // Behind the origin does not count.
    assert_eq!(intersect_cell(&r, [0, 0, 0], &c, 0.75), None);
}

#[test]
fn edge_touching_ray_reports_nothing() {
    // The ray meets cell (0,0,0) only along its edge at x = 1, y = 1 (single point in t).
    let r = ray([2.0, 0.0, 0.5], [-1.0, 1.0, 0.0]);
    assert_eq!(intersect_cell(&r, [0, 0, 0], &[0.0; 8], 0.0), None);
    // It does pass through cell (1, 0, 0) and (0, 1, 0).
    assert!(intersect_cell(&r, [1, 0, 0], &[0.0; 8], 0.0).is_some());
}

#[test]
fn multiple_isos_first_wins() {
    let c = linear_x();
    let r = ray([-1.0, 0.5, 0.5], [1.0, 0.0, 0.0]);
    let q = Query::new(&[0.75, 0.25]).unwrap();
    assert_eq!(intersect_cell_query(&r, [0, 0, 0], &c, &q), Some((1.25, 1)));
}

#[test]
fn normal_block_gives_the_volume_normal_bit_for_bit() {
    let v = crate::volume::Volume::<u8>::from_fn([5, 4, 6], |i, j, k| {
        (i * i * 7 + j * 13 + k * k * 3) as u8
    })
    .unwrap();
    // Every cell: border ones (`NormalBlock::normal` takes `normal_at`) and interior ones
    // (fixed offsets into the block), at points inside, on the faces and outside (clamped).
    let bits = |n: Vec3| n.to_array().map(f32::to_bits);
    let n = v.dims();
    let mut interior = 0;
    for k in 0..n[2] - 1 {
        for j in 0..n[1] - 1 {
            for i in 0..n[0] - 1 {
                let cell = [i as u32, j as u32, k as u32];
                interior += interior_cell(n, cell) as u32;
                let b = NormalBlock::gather(cell, n, |i, j, k| Some(v.sample(i, j, k))).unwrap();
                for u in [[0.3, 0.7, 0.1], [0.0, 1.0, 0.5], [1.2, -0.1, 0.9]] {
                    let p = Vec3::new(i as f32, j as f32, k as f32) + Vec3::from(u);
                    let want = bits(normal_at(&v, cell, p));
                    assert_eq!(bits(normal_at(&b, cell, p)), want, "cell {cell:?} at {p:?}");
                    assert_eq!(bits(b.normal(cell, p)), want, "cell {cell:?} at {p:?}");
                }
            }
        }
    }
    assert!(interior > 0, "the volume has interior cells");
    assert!(NormalBlock::gather([1, 1, 1], v.dims(), |_, _, _| None).is_none());
}

#[test]
fn normal_of_linear_field() {
    let v = crate::volume::Volume::<f32>::from_fn([4, 3, 3], |i, _, _| i as f32).unwrap();
    let n = normal_at(&v, [1, 0, 0], Vec3::new(1.5, 0.5, 0.5));
    assert!((n - Vec3::X).length() < 1e-6, "{n}");
}

/// Roots next to a flat stretch of the field (the cubic's extrema at the cell's far end,
/// corners at or just past the iso-value): Newton from the flat side leaves the bracket,
/// and linear interpolation, one end kept, crept towards the root for all 16 steps and
/// reported a t where the field was still far from the iso-value. Found by the
/// independent sampling check of `reference` (`tests/conformance.rs`); the roots here are
/// that check's bisection's.
#[test]
fn root_next_to_a_flat_stretch() {
    let c = [
        -0.6218243, -0.6218243, -0.6218243, -0.6218243, 0.6171069, -0.6218243, -0.6218243,
        -0.6218243,
    ];
    let r = Ray::infinite(
        Vec3::new(-5.1231055, -6.1231055, 8.123106),
        Vec3::new(1.0, 1.0, -1.0),
    );
    let t = intersect_cell(&r, [2, 1, 0], &c, -0.61924666).unwrap();
    assert!((t as f64 - 7.995444281).abs() < 1e-4, "{t}");
    let c = [
        0.38861537,
        -0.14584148,
        -0.14584148,
        -0.14584148,
        0.38861537,
        -0.694769,
        -0.14584148,
        -0.14584148,
    ];
    let r = ray([-2.0, 1.0, 4.0], [1.0, 1.0, -1.0]);
    let t = intersect_cell(&r, [0, 3, 1], &c, -0.14584148).unwrap();
    assert!((t as f64 - 2.973638240).abs() < 1e-4, "{t}");
}

/// A ray of tiny direction far from a cell whose exit t overflows f32 (found by the sampling
/// conformance check: the solver reported t = inf, its position NaN): the crossing before the
/// largest finite f32 is found with a finite t inside the cell, and none is reported beyond it.
#[test]
fn a_cell_whose_exit_t_overflows_gives_a_finite_crossing() {
    let d = 1.955_405_7e-36_f32;
    let r = ray([0.5, 0.5, -661.7402], [0.0, 0.0, d]);
    let cell = [0, 0, 3];
    // The interval of the cell (z from 3 to 4) starts below f32::MAX and ends beyond it.
    let (t0, t1) = r.clip_box([0.0, 0.0, 3.0], [1.0, 1.0, 4.0]);
    assert!(t0.is_finite() && t1 == f32::INFINITY, "{t0} {t1}");
    // The field is z - 3 along the cell: iso 0.5 is met at z = 3.5, below f32::MAX in t.
    let corners: CellCorners = std::array::from_fn(|n| (n >> 2) as f32);
    let want = (3.5f64 + 661.7402f32 as f64) / d as f64;
    assert!(want < f32::MAX as f64);
    let t = intersect_cell(&r, cell, &corners, 0.5).expect("the crossing at z = 3.5");
    assert!(t.is_finite());
    assert!(
        ((t as f64 - want) / want).abs() < 1e-5,
        "{t} against {want}"
    );
    let z = r.origin.z as f64 + t as f64 * d as f64;
    assert!((3.0..=4.0).contains(&z), "z {z}");
    // Iso 0.99 is met at z = 3.99, beyond f32::MAX in t: not reported.
    assert!((3.99f64 + 661.7402f32 as f64) / d as f64 > f32::MAX as f64);
    assert_eq!(intersect_cell(&r, cell, &corners, 0.99), None);
}
