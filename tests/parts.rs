//! Data-parallel rendering in one process: every structure with a file, built over the parts
//! of a volume (`structures::part`), gives — each part traced on its own, the answers combined
//! with the reduction operators — exactly the whole volume's hits, for single rays, packets and
//! shadow rays; rays in and on the slab faces included. `render --distributed data` and
//! `hits --distributed data` rely on this (tests/distributed.rs runs them under `mpirun`).
//! Cases: `PROPTEST_CASES` (default 24; each builds every file structure once per part).

use harness::conformance::{
    catalog_subjects, check_parts, face_rays, reference_outcomes, test_query, test_rays,
    test_volume, Rng, VolumeKind,
};
use proptest::prelude::*;
use structures::part::PartOf;
use structures::{catalog, AnyVolume, Voxel};

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: harness::conformance::proptest_cases(24),
        ..ProptestConfig::default()
    }
}

fn check<T: Voxel>(
    dims: [usize; 3],
    kind: VolumeKind,
    seed: u64,
    count: u32,
) -> Result<(), TestCaseError> {
    let count = count.min(dims[2] as u32 - 1);
    let volume = test_volume::<T>(dims, kind, seed);
    let mut rng = Rng::new(seed ^ 0x5A5A);
    let query = test_query(&volume, &mut rng);
    // The face rays first: they start with whole packets.
    let mut rays = face_rays(dims, count, &mut rng);
    rays.extend(test_rays(dims, 4, &mut rng));
    let volume = AnyVolume::from(volume);
    let want = reference_outcomes(&volume, &query, &rays).map_err(TestCaseError::fail)?;
    let with_files = catalog_subjects()
        .into_iter()
        .filter(|s| catalog::find(s.name).is_ok_and(|d| d.file.is_some()));
    for subject in with_files {
        check_parts(&subject, &volume, count, &query, &rays, &want).map_err(TestCaseError::fail)?;
    }
    Ok(())
}

/// The property of [`check`], one test per voxel type (`name: type`).
macro_rules! parts_give_the_whole_volumes_hits {
    ($($name:ident: $t:ty),* $(,)?) => {
        proptest! {
            #![proptest_config(config())]
            $(
                #[test]
                fn $name(
                    dims in [2usize..12, 2usize..12, 3usize..14],
                    kind in prop::sample::select(VolumeKind::ALL.to_vec()),
                    seed in any::<u64>(),
                    count in 2u32..5,
                ) {
                    check::<$t>(dims, kind, seed, count)?;
                }
            )*
        }
    };
}

parts_give_the_whole_volumes_hits!(
    parts_give_the_whole_volumes_hits_u8: u8,
    parts_give_the_whole_volumes_hits_u16: u16,
    parts_give_the_whole_volumes_hits_f32: f32,
);

/// Slabs cover the cells once, hold one more sample layer on each inner side, and the
/// decompositions that cannot be made are refused with the reason.
#[test]
fn slabs_cover_every_cell_layer_once() {
    for nz in 2..40usize {
        for count in 1..=(nz as u32 - 1).min(9) {
            let mut next = 0;
            for index in 0..count {
                let p = PartOf::new(index, count, [5, 6, nz]).unwrap();
                let (c0, c1) = p.owned_layers();
                assert_eq!(c0, next, "{index}/{count} of {nz}");
                assert!(c1 > c0, "{index}/{count} of {nz} owns no layer");
                next = c1;
                let (first, end) = p.sample_layers();
                assert_eq!(first, c0.saturating_sub(1));
                assert_eq!(end, (c1 + 2).min(nz as u32));
                assert_eq!(p.part_dims(), [5, 6, (end - first) as usize]);
            }
            assert_eq!(next, nz as u32 - 1);
        }
    }
    for (index, count, dims, why) in [
        (2, 2, [4, 4, 4], "below the number of parts"),
        (0, 0, [4, 4, 4], "below the number of parts"),
        (0, 4, [4, 4, 4], "at most 3 parts"),
        (0, 2, [4, 1, 4], "2 to 2^24"),
    ] {
        let e = PartOf::new(index, count, dims).unwrap_err().to_string();
        assert!(e.contains(why), "{e}");
    }
}
