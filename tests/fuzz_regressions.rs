//! The fuzz targets' entry points on stable Rust (CI runs no fuzzer): the committed seed
//! corpora (`fuzz/corpus/<target>/`, valid files) open and trace, and every input a fuzzer
//! found crashing (`fuzz/regressions/<target>/`) is now refused with an error.

#[path = "../fuzz/src/lib.rs"]
#[allow(dead_code)]
mod fuzz;

use std::path::{Path, PathBuf};

const TARGETS: [&str; 10] = [
    "nrrd",
    "nifti",
    "raw",
    "metaimage",
    "vtk",
    "vti",
    "treelet",
    "wald",
    "grid",
    "octree",
];

fn files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = match std::fs::read_dir(dir) {
        Ok(r) => r.map(|e| e.expect("entry").path()).collect(),
        Err(_) => Vec::new(),
    };
    v.sort();
    v
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz")
}

#[test]
fn every_seed_is_read_and_traced() {
    for target in TARGETS {
        let seeds = files(&root().join("corpus").join(target));
        assert!(seeds.len() >= 2, "{target}: no seed corpus");
        for seed in seeds {
            let bytes = std::fs::read(&seed).unwrap();
            match fuzz::run_target(target, &bytes).expect("a target") {
                Ok(summary) => assert!(!summary.is_empty()),
                Err(e) => panic!("{}: a valid seed is refused: {e}", seed.display()),
            }
        }
    }
}

#[test]
fn every_seed_hits_the_surface() {
    for kind in fuzz::Kind::ALL {
        for seed in files(&root().join("corpus").join(kind.name())) {
            let bytes = std::fs::read(&seed).unwrap();
            let outcomes = fuzz::structure(kind, &bytes).unwrap();
            let hits = outcomes.iter().filter(|o| o.hit().is_some()).count();
            assert!(
                hits >= 5,
                "{}: {hits} of {} rays hit",
                seed.display(),
                outcomes.len()
            );
        }
    }
}

#[test]
fn every_found_crash_is_now_an_error() {
    for target in TARGETS {
        for input in files(&root().join("regressions").join(target)) {
            let bytes = std::fs::read(&input).unwrap();
            match fuzz::run_target(target, &bytes).expect("a target") {
                Err(e) => {
                    assert!(!e.is_empty(), "{}", input.display());
                    println!("{}: {e}", input.display());
                }
                Ok(s) => panic!("{}: accepted ({s})", input.display()),
            }
        }
    }
}
