//! The `grid` file: clear errors for wrong, truncated and corrupted files; the hierarchy's size.

use std::path::Path;

use structures::grid::{self, Grid, GridOptions, GridParams};
use structures::progress::Progress;
use structures::{Accelerator, Volume};

mod common;

fn volume() -> Volume<u8> {
    common::weighted([35, 19, 21], [7, 5, 3], 251)
}

fn open_err(p: &Path) -> String {
    common::open_err(p, Grid::<u8>::open(p, GridOptions::default()))
}

#[test]
fn wrong_files_are_rejected_with_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("v.grid");
    grid::build(&volume(), GridParams::default(), &p, &Progress::none()).unwrap();
    let good = std::fs::read(&p).unwrap();
    let bad = dir.path().join("bad.grid");
    std::fs::write(&bad, vec![1u8; 5000]).unwrap();
    assert!(open_err(&bad).contains("wrong magic"));
    common::cuts_are_refused(
        &good,
        &bad,
        &[10, 4095, 4096, 6000, good.len() - 1],
        open_err,
    );
    let mut c = good.clone();
    c[17] ^= 1; // a dimension
    std::fs::write(&bad, &c).unwrap();
    assert!(open_err(&bad).contains("checksum"));
    match Grid::<f32>::open(&p, GridOptions::default()) {
        Err(e) => assert!(e.to_string().contains("u8"), "{e}"),
        Ok(_) => panic!("opened a u8 grid as f32"),
    }
    assert!(grid::is_grid_file(&p) && !grid::is_grid_file(&bad.with_extension("x")));
    assert!(Grid::<u8>::open(&dir.path().join("none.grid"), GridOptions::default()).is_err());
}

#[test]
fn the_hierarchy_is_small_and_stays_in_core() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("v.grid");
    let v = volume();
    let r = grid::build(&v, GridParams::default(), &p, &Progress::none()).unwrap();
    let g = Grid::<u8>::open(&p, GridOptions::default()).unwrap();
    assert_eq!(g.macrocell_bytes(), r.macro_bytes);
    // 34×18×20 cells, r = 4, 3, 3: levels of 3×2×3 and 9×6×7 macrocells, 2 bytes each.
    assert_eq!(r.macro_bytes, 2 * (3 * 2 * 3 + 9 * 6 * 7));
    assert!(
        g.memory().voxel_bytes == 0,
        "no brick is loaded before a ray asks"
    );
}
