//! The conformance suite: every structure returns exactly the hits of `reference` (same cell,
//! same t bits, same normal), `reference` returns exactly the contract's first hit as found by
//! testing every cell with the same solver, and, within a tolerance, the first crossing found
//! by sampling the field of every cell (module `reference`).
//!
//! Every structure of the catalog (`structures::catalog::DESCRIPTORS`) is checked, with its
//! default settings and each variant its descriptor lists: a new structure is in the suite as
//! soon as it is in the catalog. Cases per property: `PROPTEST_CASES` (default 256); failures
//! are shrunk and kept in `tests/conformance.proptest-regressions`.

use std::sync::Arc;

use glam::Vec3;
use harness::conformance::{
    agrees_with_sampling, brute_force, catalog_subjects, check_subject, compare_structures,
    reference_outcomes, same_outcome, test_query, test_rays, test_volume, Rng, VolumeKind,
};
use proptest::prelude::*;
use structures::accel::{Accelerator, NoStats, Outcome, Query};
use structures::{
    AnyVolume, Grid, GridOptions, GridParams, KdParams, KdTree, Octree, Ray, Reference, Volume,
    Voxel, Wald, WaldOptions, WaldParams,
};

/// Build a `wald` file in a temporary folder and open it. The folder (and file) is removed at
/// once: the open mapping and descriptor keep the data readable (Unix semantics).
fn wald_in_temp<T: Voxel>(volume: &Volume<T>, leaf_cells: u32, budget: Option<u64>) -> Wald<T> {
    let dir = tempfile::tempdir().unwrap();
    Wald::build_and_open(
        volume,
        WaldParams { leaf_cells },
        &dir.path().join("v.wald"),
        WaldOptions {
            budget_bytes: budget,
            ..WaldOptions::default()
        },
    )
    .unwrap()
}

fn grid_in_temp<T: Voxel>(volume: &Volume<T>, depth: u32, budget: Option<u64>) -> Grid<T> {
    let dir = tempfile::tempdir().unwrap();
    Grid::build_and_open(
        volume,
        GridParams {
            depth,
            ..GridParams::default()
        },
        &dir.path().join("v.grid"),
        GridOptions {
            budget_bytes: budget,
        },
    )
    .unwrap()
}

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: harness::conformance::proptest_cases(256),
        ..ProptestConfig::default()
    }
}

fn kind_strategy() -> impl Strategy<Value = VolumeKind> {
    prop::sample::select(VolumeKind::ALL.to_vec())
}

/// Non-power-of-two and tiny dims, 2 to 13 samples per axis.
fn dims_strategy() -> impl Strategy<Value = [usize; 3]> {
    [2usize..14, 2usize..14, 2usize..14]
}

/// One case: a volume, a query, rays; every structure of the catalog, with its defaults and
/// each of its variants, must agree with `reference` on every ray.
fn check_catalog<T: Voxel>(
    dims: [usize; 3],
    kind: VolumeKind,
    seed: u64,
) -> Result<(), TestCaseError> {
    let volume = test_volume::<T>(dims, kind, seed);
    let mut rng = Rng::new(seed ^ 0xA5A5);
    let query = test_query(&volume, &mut rng);
    let rays = test_rays(dims, 8, &mut rng);
    let volume = AnyVolume::from(volume);
    let want = reference_outcomes(&volume, &query, &rays).map_err(TestCaseError::fail)?;
    for subject in catalog_subjects() {
        check_subject(&subject, &volume, &query, &rays, &want).map_err(TestCaseError::fail)?;
    }
    Ok(())
}

/// `reference` on a random volume of `dims` and `kind` (from `seed`), a random query and random
/// rays (from `seed ^ salt`): `oracle(volume, query, ray, outcome)` must accept every ray's
/// outcome.
fn check_reference<T: Voxel>(
    dims: [usize; 3],
    kind: VolumeKind,
    seed: u64,
    salt: u64,
    oracle: impl Fn(&Volume<T>, &Query, &Ray, &Outcome) -> Result<(), String>,
) -> Result<(), TestCaseError> {
    let volume = Arc::new(test_volume::<T>(dims, kind, seed));
    let mut rng = Rng::new(seed ^ salt);
    let query = test_query(&volume, &mut rng);
    let mut reference = Reference::new(volume.clone());
    reference.prepare(&query).unwrap();
    for (n, ray) in test_rays(dims, 8, &mut rng).iter().enumerate() {
        let got = reference.intersect(ray, &mut NoStats);
        oracle(&volume, &query, ray, &got)
            .map_err(|e| TestCaseError::fail(format!("ray {n} {ray:?} query {query:?}: {e}")))?;
    }
    Ok(())
}

/// The all-cells oracle: the DDA visits every cell the contract says.
fn all_cells<T: Voxel>(v: &Volume<T>, q: &Query, ray: &Ray, got: &Outcome) -> Result<(), String> {
    same_outcome(got, &brute_force(v, q, ray))
}

/// Proptests over random volumes, one a voxel type: test `name` runs
/// `check::<type>(dims, kind, seed, args...)` (`args` in parentheses, maybe none).
macro_rules! voxel_type_tests {
    ($check:ident $args:tt: $($name:ident: $t:ty),+ $(,)?) => {
        proptest! {
            #![proptest_config(config())]
            $(
                #[test]
                fn $name(dims in dims_strategy(), kind in kind_strategy(), seed in any::<u64>()) {
                    voxel_type_tests!(@call $check::<$t>, (dims, kind, seed), $args)?;
                }
            )+
        }
    };
    (@call $f:path, ($($a:expr),*), ($($b:expr),*)) => {
        $f($($a),* $(, $b)*)
    };
}

voxel_type_tests!(check_catalog(): catalog_u8: u8, catalog_u16: u16, catalog_f32: f32);

/// `reference` against an oracle that shares none of its code: every cell of the volume, f64
/// cell intervals, and dense sampling plus bisection instead of the solver
/// ([`harness::conformance::agrees_with_sampling`]). The two root finders differ, so the check
/// has a tolerance: the same hit or miss except for crossings within the tolerance of a cell
/// boundary, of the ray's t-range or of another crossing (near-tangent), and a t within 1e-4 of
/// the cell's t-interval (plus 8 ulps) of a sampled crossing of the same cell and iso-value.
/// (`reference` against itself, as the other structures are checked, could not fail.)
mod reference {
    use super::*;
    voxel_type_tests!(
        check_reference(0x3C3C, agrees_with_sampling): u8_volumes: u8,
        u16_volumes: u16,
        f32_volumes: f32,
    );
}

// `reference` against the all-cells oracle.
voxel_type_tests!(
    check_reference(0x5A5A, all_cells): reference_is_exact_u8: u8,
    reference_is_exact_u16: u16,
    reference_is_exact_f32: f32,
);

/// An analytic check: the distance field of a sphere, traced with `reference`, gives the
/// sphere within the trilinear approximation's error, and misses it where it should.
#[test]
fn reference_finds_the_analytic_sphere() {
    let n = 33;
    let c = Vec3::splat(16.0);
    let r = 10.0;
    let volume = Arc::new(
        Volume::<f32>::from_fn([n, n, n], |i, j, k| {
            (Vec3::new(i as f32, j as f32, k as f32) - c).length()
        })
        .unwrap(),
    );
    let mut reference = Reference::new(volume);
    reference.prepare(&Query::single(r)).unwrap();
    let mut rng = Rng::new(7);
    let mut hits = 0;
    for _ in 0..500 {
        let o = c + rng.direction().normalize() * 30.0;
        let aim = c + rng.direction() * 14.0;
        let d = (aim - o).normalize();
        // Distance of the line from the centre.
        let along = (c - o).dot(d);
        let miss_dist = ((c - o) - d * along).length();
        match reference.intersect(&Ray::infinite(o, d), &mut NoStats) {
            Outcome::Hit(h) => {
                assert!(
                    miss_dist < r + 0.5,
                    "hit a ray passing {miss_dist} from the centre"
                );
                let expect = along - (r * r - miss_dist * miss_dist).max(0.0).sqrt();
                if miss_dist < r - 1.0 {
                    assert!((h.t - expect).abs() < 0.1, "t {} vs {expect}", h.t);
                    let radial = (h.position - c).normalize();
                    assert!(
                        h.normal.dot(radial) > 0.99,
                        "normal {:?} vs {radial:?}",
                        h.normal
                    );
                }
                hits += 1;
            }
            Outcome::Miss => assert!(miss_dist > r - 0.5, "missed a ray passing {miss_dist}"),
            Outcome::Missing => panic!("an in-core structure reported missing data"),
        }
    }
    assert!(hits > 100, "only {hits} of 500 rays hit the sphere");
}

/// `wald` under a budget of a few pages (evicting all the time) still converges, round by
/// round, to exactly the image `kdtree` renders in core; red pixels appear on the way. With 24
/// pages it converges in a few dozen rounds; with 8 or 12 pages some rays of this 40³ volume
/// need more pages than fit and never complete, and with 16 the rays of one round evict each
/// other's pages for hundreds of rounds (measured) — `render_until_complete` reports both as a
/// stall.
#[test]
fn wald_under_a_tiny_budget_converges_to_the_in_core_image() {
    use harness::render::{render_frame, render_until_complete, Camera, Quality, Settings};
    let v = match harness::datasets::generate("rm", [40; 3], 3, structures::VoxelType::U8).unwrap()
    {
        structures::AnyVolume::U8(v) => Arc::new(v),
        _ => unreachable!(),
    };
    let q = Query::single(16.0);
    let mut kd = KdTree::build(v.clone(), KdParams::default()).unwrap();
    kd.prepare(&q).unwrap();
    for budget in [None, Some(24 * 4096)] {
        let mut w = wald_in_temp(&v, 2, budget);
        w.prepare(&q).unwrap();
        let s = Settings {
            width: 48,
            height: 36,
            camera: Camera::overview(v.dims(), v.spacing()),
            quality: Quality::Lq,
            spacing: v.spacing(),
            counters: false,
            packets: true,
        };
        let want = render_frame(&kd, &s, 0);
        let mut first_missing = 0;
        let (got, rounds) = render_until_complete(
            &w,
            &s,
            100_000,
            std::time::Duration::from_millis(5),
            |r, f| {
                if r == 0 {
                    first_missing = f.missing;
                }
            },
        );
        assert_eq!(
            got.missing, 0,
            "budget {budget:?}: not complete after {rounds} rounds"
        );
        assert!(
            first_missing > 0 && rounds > 1,
            "a cold wald frame has red pixels"
        );
        assert_eq!(
            got.rgb, want.rgb,
            "budget {budget:?}: image differs from kdtree's"
        );
        assert_eq!(got.state, want.state);
        if budget.is_some() {
            let io = w.io_stats();
            assert!(io.pages_evicted > 0, "the budget never evicted: {io:?}");
        }
    }
}

/// Volumes larger than one 16³ brick per axis (the proptests stay below 14 samples), so that
/// `grid`'s bricked addressing, its DataServer under a one-brick budget, and the deeper
/// hierarchies of `kdtree` and `wald` are checked across brick and page boundaries.
#[test]
fn larger_volumes_across_brick_boundaries() {
    for (n, dims) in [[37usize, 20, 18], [17, 33, 16], [40, 41, 39]]
        .into_iter()
        .enumerate()
    {
        for kind in VolumeKind::ALL {
            let seed = 1000 + n as u64;
            let v = Arc::new(test_volume::<u16>(dims, kind, seed));
            let mut rng = Rng::new(seed);
            let q = test_query(&v, &mut rng);
            let rays = test_rays(dims, 12, &mut rng);
            let mut oracle = Reference::new(v.clone());
            oracle.prepare(&q).unwrap();
            let brick = (structures::grid::BRICK_SAMPLES * 2) as u64;
            let mut g = grid_in_temp(&v, 3, Some(brick));
            g.prepare(&q).unwrap();
            compare_structures(&g, &oracle, &rays).unwrap();
            let mut w = wald_in_temp(&v, 1, None);
            w.prepare(&q).unwrap();
            compare_structures(&w, &oracle, &rays).unwrap();
            let mut k = KdTree::build(v.clone(), KdParams::default()).unwrap();
            k.prepare(&q).unwrap();
            compare_structures(&k, &oracle, &rays).unwrap();
            let mut o = Octree::build(v.clone()).unwrap();
            o.prepare(&q).unwrap();
            compare_structures(&o, &oracle, &rays).unwrap();
            if kind == VolumeKind::Noise {
                assert!(
                    g.io_stats().pages_evicted > 0,
                    "{dims:?}: no brick was evicted"
                );
            }
        }
    }
}
