use std::sync::Arc;

use structures::Reference;

use super::*;
use structures::Hit;

/// Rays with subnormal, `-0.0` and tiny normal direction components (and crossings at very
/// large t) get the reference's hits from every structure. Before subnormal components were
/// flushed to zero, 1/d was infinite for them and plane crossings NaN, and `kdtree`, `wald`,
/// `treelet`, `octree` and `bvh` disagreed with `reference` on many of these rays.
#[test]
fn subnormal_and_tiny_directions_agree_with_reference() {
    let mut failures = Vec::new();
    for (n, (dims, kind)) in [
        ([9usize, 7, 11], VolumeKind::Noise),
        ([12, 12, 12], VolumeKind::Smooth),
        ([6, 13, 5], VolumeKind::Steep),
        ([10, 8, 9], VolumeKind::Flat),
    ]
    .into_iter()
    .enumerate()
    {
        let seed = 77 + n as u64;
        let v = test_volume::<u16>(dims, kind, seed);
        let mut rng = Rng::new(seed);
        let q = test_query(&v, &mut rng);
        let v = AnyVolume::from(v);
        for ray_kind in [RayKind::Subnormal, RayKind::Tiny] {
            let rays: Vec<Ray> = (0..200)
                .map(|_| test_ray(dims, ray_kind, &mut rng))
                .collect();
            let want = reference_outcomes(&v, &q, &rays).unwrap();
            // Every structure of the catalog, with each of its variants.
            for subject in catalog_subjects() {
                if let Err(e) = check_subject(&subject, &v, &q, &rays, &want) {
                    failures.push(format!("{dims:?} {kind:?}, {ray_kind:?} rays: {e}"));
                }
            }
        }
    }
    assert!(
        failures.is_empty(),
        "disagreeing rays:\n{}",
        failures.join("\n")
    );
}

/// The sampling check accepts the solver's hit and rejects a miss, a t off by 1e-3, a
/// crossing of the wrong cell or iso-value (so a structure wrong in any of these fails it).
#[test]
fn the_sampling_check_rejects_wrong_outcomes() {
    // Value x² + y + z over a 6×5×4 volume: a curved surface.
    let v = Volume::<f32>::from_fn([6, 5, 4], |i, j, k| {
        (i * i) as f32 * 0.1 + j as f32 * 0.2 + k as f32 * 0.3
    })
    .unwrap();
    let q = Query::new(&[1.3, 1.9]).unwrap();
    let ray = Ray::infinite(Vec3::new(-1.0, 1.3, 0.7), Vec3::new(1.0, 0.11, 0.07));
    let mut r = Reference::new(Arc::new(v.clone()));
    r.prepare(&q).unwrap();
    let got = r.intersect(&ray, &mut NoStats);
    agrees_with_sampling(&v, &q, &ray, &got).unwrap();
    let h = *got.hit().expect("the ray crosses the surface");
    let bad = [
        Outcome::Miss,
        Outcome::Hit(Hit { t: h.t + 1e-3, ..h }),
        Outcome::Hit(Hit { t: h.t - 1e-3, ..h }),
        Outcome::Hit(Hit {
            cell: [h.cell[0] + 1, h.cell[1], h.cell[2]],
            ..h
        }),
        Outcome::Hit(Hit {
            iso_index: 1 - h.iso_index,
            ..h
        }),
    ];
    for b in bad {
        assert!(
            agrees_with_sampling(&v, &q, &ray, &b).is_err(),
            "{b:?} passed"
        );
    }
}
