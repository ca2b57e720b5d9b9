//! The `wald` file: layout round trip and clear errors for wrong, truncated and corrupted files.

use std::path::Path;

use structures::kdtree::{build_ranges, preorder_index, Schedule};
use structures::wald::{self, Wald, WaldOptions};
use structures::{StructureError, Volume};

mod common;

fn volume() -> Volume<u16> {
    common::weighted([23, 17, 9], [31, 17, 7], 1000)
}

fn built(dir: &Path) -> std::path::PathBuf {
    let p = dir.join("v.wald");
    wald::build(&volume(), 2, &p).unwrap();
    p
}

fn open_err(p: &Path) -> String {
    common::open_err(p, Wald::<u16>::open(p, WaldOptions::default()))
}

#[test]
fn nodes_are_stored_in_depth_first_order_and_bricks_hold_the_samples() {
    let dir = tempfile::tempdir().unwrap();
    let p = built(dir.path());
    let bytes = std::fs::read(&p).unwrap();
    let (h, bricks, _) = wald::file::read_meta(&p).unwrap();
    let v = volume();
    let s = Schedule::new(v.cell_dims(), 2).unwrap();
    let ranges = build_ranges(&v, &s);
    for l in 0..h.levels {
        for i in 0..(1u64 << l) {
            let pre = preorder_index(h.levels, l, i) as usize;
            let at = h.nodes_offset as usize + pre * 4;
            let rec = [
                u16::from_le_bytes([bytes[at], bytes[at + 1]]),
                u16::from_le_bytes([bytes[at + 2], bytes[at + 3]]),
            ];
            assert_eq!(
                rec,
                ranges[(1usize << l) - 1 + i as usize],
                "node ({l}, {i})"
            );
        }
    }
    let mut covered = 0;
    for b in bricks.iter().filter(|b| b.size[0] > 0) {
        for z in 0..b.size[2] as usize {
            for y in 0..b.size[1] as usize {
                for x in 0..b.size[0] as usize {
                    let idx = x + b.size[0] as usize * (y + b.size[1] as usize * z);
                    let at = b.offset as usize + 2 * idx;
                    let got = u16::from_le_bytes([bytes[at], bytes[at + 1]]);
                    let want = v.get(
                        b.lo[0] as usize + x,
                        b.lo[1] as usize + y,
                        b.lo[2] as usize + z,
                    );
                    assert_eq!(got, want);
                }
            }
        }
        covered += 1;
    }
    assert!(covered > 1, "the test volume should need several bricks");
}

#[test]
fn wrong_files_are_rejected_with_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let p = built(dir.path());
    let good = std::fs::read(&p).unwrap();
    let bad = dir.path().join("bad.wald");

    // Not a wald file at all.
    std::fs::write(&bad, b"NRRD0004\ntype: uint8\n").unwrap();
    assert!(open_err(&bad).contains("shorter than"));
    std::fs::write(&bad, vec![7u8; 8192]).unwrap();
    assert!(open_err(&bad).contains("wrong magic"));

    // Truncated: inside the header, and after it.
    common::cuts_are_refused(&good, &bad, &[100, 4096, 5000, good.len() - 1], open_err);

    // A flipped byte in the header (dims) breaks the checksum.
    let mut c = good.clone();
    c[20] ^= 0x10;
    std::fs::write(&bad, &c).unwrap();
    assert!(open_err(&bad).contains("checksum"));

    // A corrupted brick-table entry.
    let (h, _, _) = wald::file::read_meta(&p).unwrap();
    let mut c = good.clone();
    c[h.table_offset as usize + 32 + 9] ^= 0xFF;
    std::fs::write(&bad, &c).unwrap();
    assert!(open_err(&bad).contains("brick"));

    // The wrong voxel type.
    match Wald::<u8>::open(&p, WaldOptions::default()) {
        Err(StructureError::Format { why, .. }) => assert!(why.contains("u16"), "{why}"),
        other => panic!("opened a u16 file as u8: {:?}", other.map(|_| ())),
    }

    // A missing file.
    assert!(open_err(&dir.path().join("none.wald")).contains("No such file"));
    assert!(wald::is_wald_file(&p) && !wald::is_wald_file(&bad.with_extension("none")));
}

#[test]
fn a_build_leaves_no_temporary_file() {
    let dir = tempfile::tempdir().unwrap();
    let _ = built(dir.path());
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, vec!["v.wald".to_string()]);
}

#[test]
fn the_plan_is_the_built_file() {
    let dir = tempfile::tempdir().unwrap();
    for leaf in [1, 2] {
        let p = dir.path().join(format!("v{leaf}.wald"));
        let r = wald::build(&volume(), leaf, &p).unwrap();
        let plan = wald::file::plan([23, 17, 9], structures::VoxelType::U16, leaf).unwrap();
        assert_eq!(plan.file_len, r.header.file_len);
        assert_eq!(plan.file_len, std::fs::metadata(&p).unwrap().len());
        // At least every inner node's range is held.
        assert!(plan.memory >= r.header.nodes_bytes);
    }
}

#[test]
fn plans_past_four_billion_cells_do_not_overflow() {
    // 2048³ (2^33 samples, over 2^32 cells) with 2³-cell leaves: 2^30 inner nodes of two bytes,
    // bricks of at most a page holding every sample once or more.
    let p = wald::file::plan([2048; 3], structures::VoxelType::U8, 2).unwrap();
    let raw = 2048u64.pow(3);
    assert!(p.memory >= 2 << 30 && p.memory < 3 << 30, "{}", p.memory);
    assert!(p.file_len > raw + (2 << 30), "{}", p.file_len);
    assert!(p.file_len < 2 * raw, "{}", p.file_len);
    // Uneven and larger than 2^35 cells: still planned, larger than the raw volume.
    let p = wald::file::plan([4097, 4096, 2049], structures::VoxelType::U8, 2).unwrap();
    assert!(p.file_len > 4097 * 4096 * 2049, "{}", p.file_len);
}
