//! A volume of more than 2^32 samples and cells, made sparse (only its header and a small blob
//! near the far corner are written; the rest reads as zeros without using disk), opened through
//! the same mapping path the 2048³ runs use: sample addressing, the reference's traversal and
//! the kd-tree schedule past 32-bit indices.

use std::io::{Seek, SeekFrom, Write};
use std::sync::Arc;

use glam::Vec3;
use structures::accel::{Accelerator, NoStats, Outcome, Query};
use structures::volume::{self, AnyVolume};
use structures::{Ray, Reference};

/// 2049 × 2049 × 1025 samples: 4.3·10⁹ (> 2^32), and 2048 × 2048 × 1024 = 2^32 cells.
const DIMS: [usize; 3] = [2049, 2049, 1025];

#[test]
fn sparse_volume_past_four_billion_samples() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("big.nrrd");
    let header = format!(
        "NRRD0004\ntype: uint8\ndimension: 3\nsizes: {} {} {}\nencoding: raw\n\n",
        DIMS[0], DIMS[1], DIMS[2]
    );
    let n: u64 = DIMS.iter().map(|&d| d as u64).product();
    assert!(n > u32::MAX as u64);
    let mut f = std::fs::File::create(&path).unwrap();
    f.write_all(header.as_bytes()).unwrap();
    f.set_len(header.len() as u64 + n).unwrap();
    // A 4³ blob of 200 at the far corner's cells (2044..=2047, 2044..=2047, 1020..=1023).
    let at = |i: usize, j: usize, k: usize| {
        header.len() as u64 + ((k * DIMS[1] + j) * DIMS[0] + i) as u64
    };
    for k in 1020..1024 {
        for j in 2044..2048 {
            f.seek(SeekFrom::Start(at(2044, j, k))).unwrap();
            f.write_all(&[200u8; 4]).unwrap();
        }
    }
    drop(f);
    let v = match volume::open(&path).unwrap() {
        AnyVolume::U8(v) => v,
        other => panic!("opened as {:?}", other.voxel_type()),
    };
    assert!(v.is_mapped());
    assert_eq!(v.dims(), DIMS);
    assert_eq!(v.get(2047, 2047, 1023), 200);
    assert_eq!(v.get(2048, 2048, 1024), 0);
    assert_eq!(v.get(2043, 2047, 1023), 0);
    let last = v.index(2047, 2047, 1023);
    assert!(last as u64 > u32::MAX as u64);
    assert_eq!(v.data()[last], 200);

    // The reference walks the cells along a ray to the blob: the first crossing is in the
    // cell whose far corner first reaches the blob, past the 2^32nd sample.
    let mut r = Reference::new(Arc::new(v));
    r.prepare(&Query::single(100.0)).unwrap();
    let ray = Ray::new(
        Vec3::new(2045.5, 2045.5, 900.0),
        Vec3::new(0.0, 0.0, 1.0),
        0.0,
        f32::INFINITY,
    );
    match r.intersect(&ray, &mut NoStats) {
        Outcome::Hit(h) => {
            assert_eq!(h.cell, [2045, 2045, 1019], "{h:?}");
            assert!((h.t - 119.5).abs() < 1e-3, "{h:?}");
        }
        other => panic!("no hit: {other:?}"),
    }

    // The kd-tree schedule over 2^32 cells: leaves of 2³ cells, 2^29 leaves.
    let s = structures::kdtree::Schedule::new(v_cells(), 2).unwrap();
    assert_eq!(s.levels(), 29);
    assert_eq!(s.inner_nodes(), (1usize << 29) - 1);
}

fn v_cells() -> [usize; 3] {
    DIMS.map(|d| d - 1)
}
