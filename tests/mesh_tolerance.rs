//! The structures whose hits only approximate `reference`'s (descriptor `exact: false`, today
//! `mesh`) against `reference` within the tolerance rule for smooth data
//! (`harness::conformance::tolerance::SMOOTH`: ≥ 99 % hit/miss agreement, |Δt| < 1 voxel on
//! ≥ 99 % of the rays both hit), on the primary rays of the overview and zoom views of smooth
//! data sets; and the comparison fails where it should.
//!
//! Measured with this test's rays (96×72 per view; `cargo test --test mesh_tolerance --
//! --nocapture` prints the lines):
//!
//! | data | structure | agreement | |Δt| median | p99 | max |
//! |---|---|---|---|---|---|
//! | sphere 40³ f32, iso 0.8 | mesh, mesh cwbvh | 99.99 % | 0.003 | 0.022 | 0.23 |
//! | gyroid 96³ f32, iso 0 | mesh, mesh cwbvh | 100 % | 0.014 | 0.151 | 71 |
//!
//! The gyroid at 48³ (a period of 12 voxels) fails the rule: 99.96 % agreement but |Δt| > 1
//! voxel on 1.5 % of hits (max 33): near its saddles the tetrahedra connect the surface
//! differently from the trilinear field and rays pass through a channel one of the two has;
//! at 96³ such rays are below 1 %.
//!
//! (Not smooth: `rm-plateau`, the field called `rm` when this was measured, at iso 16 lies in
//! the tail of a 3-voxel smoothstep between 5 and 230, where the trilinear surface curves within
//! a cell; there `isoaccel compare` reported, at 128³, 99.5 % agreement but |Δt| median 0.22 and
//! p99 5 voxels, and the rule fails; the turbulent `rm` was not measured here.)

use harness::conformance::tolerance::SMOOTH;
use harness::conformance::{approximate_subjects, check_tolerance, reference_outcomes};
use harness::render::{view_rays, Camera};
use structures::accel::Query;
use structures::{Ray, VoxelType};

fn rays(dims: [usize; 3]) -> Vec<Ray> {
    let mut rays = Vec::new();
    for cam in [
        Camera::overview(dims, [1.0; 3]),
        Camera::zoom(dims, [1.0; 3]),
    ] {
        rays.extend(view_rays(&cam, [1.0; 3], 96, 72));
    }
    rays
}

#[test]
fn approximate_structures_agree_with_reference_on_smooth_data() {
    let subjects = approximate_subjects();
    assert!(
        subjects.iter().any(|s| s.name == "mesh"),
        "mesh is compared within a tolerance"
    );
    for (name, size) in [("sphere", 40), ("gyroid", 96)] {
        let dims = [size; 3];
        let volume = harness::datasets::generate(name, dims, 1, VoxelType::F32).unwrap();
        let iso = harness::datasets::default_iso(name, VoxelType::F32);
        let query = Query::single(iso);
        let rays = rays(dims);
        let want = reference_outcomes(&volume, &query, &rays).unwrap();
        assert!(want.iter().filter(|o| o.hit().is_some()).count() > rays.len() / 5);
        for s in &subjects {
            let a = check_tolerance(s, &volume, &query, &rays, &want, &SMOOTH)
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            println!("{name} {size}³ {}: {}", s.label, a.summary());
        }
    }
}

/// Against `reference` at another iso-value (a sphere 1.5 voxels larger), the |Δt| rule fails;
/// against `reference` at an iso-value with no surface, the agreement rule fails.
#[test]
fn the_tolerance_check_fails_against_another_surface() {
    let dims = [40; 3];
    let volume = harness::datasets::generate("sphere", dims, 1, VoxelType::F32).unwrap();
    let rays = rays(dims);
    let query = Query::single(0.8);
    for (other, word) in [(0.8 + 1.5 / 19.5, "|Δt|"), (5.0, "agreement")] {
        let want = reference_outcomes(&volume, &Query::single(other), &rays).unwrap();
        for s in approximate_subjects() {
            let e = check_tolerance(&s, &volume, &query, &rays, &want, &SMOOTH).unwrap_err();
            assert!(e.contains(word), "{e}");
        }
    }
}
