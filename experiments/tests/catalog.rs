//! A new structure is its module plus one line in the catalog.
//!
//! The toy `every-cell` (`structures/src/every_cell.rs`, compiled with the `every-cell`
//! feature that the workspace's tests turn on) has nothing but its module and its line in
//! `structures::catalog`. These tests show that it then appears in the command line's help and
//! its `structures` listing, that it can be built, rendered and compared, that the conformance
//! suite checks it, and that the figures draw it.

mod common;
use common::ok;

const TOY: &str = "every-cell";

#[test]
fn the_toy_is_in_the_catalog_and_the_help() {
    assert!(structures::catalog::names().contains(&TOY));
    let dir = tempfile::tempdir().unwrap();
    let help = ok(dir.path(), &["render", "--help"]);
    assert!(
        help.contains(TOY),
        "render --help does not list {TOY}:\n{help}"
    );
    let help = ok(dir.path(), &["compare", "--help"]);
    assert!(
        help.contains(TOY),
        "compare --help does not list {TOY}:\n{help}"
    );
    let list = ok(dir.path(), &["structures"]);
    let line = list
        .lines()
        .find(|l| l.starts_with(TOY))
        .unwrap_or_else(|| panic!("`isoaccel structures` does not list {TOY}:\n{list}"));
    assert!(line.contains("every cell"), "{line}");
    // Every structure of the catalog is listed, one line each.
    for name in structures::catalog::names() {
        assert!(
            list.lines()
                .any(|l| l.split_whitespace().next() == Some(name)),
            "{name} missing from:\n{list}"
        );
    }
}

#[test]
fn the_toy_is_checked_by_the_conformance_suite() {
    use harness::conformance::{
        catalog_subjects, check_subject, reference_outcomes, test_query, test_rays, test_volume,
        Rng, VolumeKind,
    };
    let subjects = catalog_subjects();
    let toy = subjects
        .iter()
        .find(|s| s.name == TOY)
        .expect("the suite's subjects come from the catalog");
    let dims = [9, 7, 6];
    let volume = test_volume::<u8>(dims, VolumeKind::Noise, 3);
    let mut rng = Rng::new(3);
    let query = test_query(&volume, &mut rng);
    let rays = test_rays(dims, 8, &mut rng);
    let volume = structures::AnyVolume::from(volume);
    let want = reference_outcomes(&volume, &query, &rays).unwrap();
    assert!(want.iter().any(|o| o.hit().is_some()), "no ray hits");
    check_subject(toy, &volume, &query, &rays, &want).unwrap();
    // The comparison can fail: against outcomes that are all misses, the toy's hits differ.
    let misses = vec![structures::Outcome::Miss; rays.len()];
    assert!(check_subject(toy, &volume, &query, &rays, &misses).is_err());
}

#[test]
fn the_toy_renders_is_compared_and_is_drawn() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(
        d,
        &["generate", "sphere", "--size", "20", "--out", "s.nrrd"],
    );
    let out = ok(
        d,
        &[
            "render",
            "--volume",
            "s.nrrd",
            "--structure",
            TOY,
            "--iso",
            "0.5",
            "--image",
            "32x24",
            "--out",
            "toy.png",
        ],
    );
    assert!(d.join("toy.png").is_file(), "{out}");
    let list = format!("reference,{TOY}");
    ok(
        d,
        &[
            "compare",
            "--size",
            "16",
            "--image",
            "32x24",
            "--structures",
            &list,
            "--out-dir",
            "res",
        ],
    );
    let summary = std::fs::read_to_string(d.join("res/summary.csv")).unwrap();
    let mut rows = summary.lines();
    let header: Vec<&str> = rows.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let toy: Vec<&str> = rows
        .map(|r| r.split(',').collect::<Vec<_>>())
        .find(|r| r[col("structure")] == TOY)
        .unwrap_or_else(|| panic!("no {TOY} row in:\n{summary}"));
    assert_eq!(toy[col("identical_hits_passed")], "true", "{summary}");
    // The figures draw it (a colour of its own, no error).
    ok(d, &["figures", "--results", "res", "--out", "figs"]);
    let rays = d.join("figs/traversal-rays.png");
    assert!(rays.is_file(), "traversal-rays.png not drawn");
}
