use super::*;

#[test]
fn refinement_per_level_covers_the_cells() {
    for (n, depth, r) in [
        (2047u64, 3u32, 13u64),
        (511, 3, 8),
        (1, 3, 1),
        (12, 2, 4),
        (9, 2, 3),
    ] {
        let s = Shape::new([n, n, n], depth).unwrap();
        assert_eq!(s.r[0], r, "n {n} depth {depth}");
        assert!(s.r[0].pow(depth) >= n);
        assert_eq!(s.extent[depth as usize - 1], [1, 1, 1]);
    }
    assert!(Shape::new([5, 5, 5], 1).is_err());
}

#[test]
fn index_tables_past_four_billion_samples() {
    // 2049³ samples (more than 2^33): the last sample's index is past u32 and inside the
    // bricks, and the brick of a far sample is computed from its coordinates.
    let dims = [2049usize; 3];
    let t = Tables::new(dims, 4, 4);
    let total = t.brick_count() * t.brick_samples() as u64;
    let last = t.index(2048, 2048, 2048);
    assert!(last > u32::MAX as u64 && last < total, "{last} of {total}");
    let e = t.edge;
    let b = last / t.brick_samples() as u64;
    let want = (2048 / e) as u64 * (1 + t.bricks[0] + t.bricks[0] * t.bricks[1]);
    assert_eq!(b, want);
    // The plan of a 2048³ file: every brick, the macrocells, the checksums.
    let p = plan([2048; 3], VoxelType::U8, GridParams::default()).unwrap();
    assert_eq!(t.brick_samples(), 4096);
    let bricks = 128u64.pow(3);
    assert!(p.file_len >= bricks * 4096 + 4 * bricks, "{}", p.file_len);
    assert!(p.file_len < bricks * 4096 + (64 << 20), "{}", p.file_len);
    assert!(p.memory < 64 << 20, "{}", p.memory);
}

#[test]
fn plans_are_the_built_files() {
    for dims in [[9usize, 7, 5], [33, 17, 20], [2, 2, 2]] {
        let v = Volume::from_fn(dims, |i, j, k| ((i * 37 + j * 11 + k * 5) % 251) as u8).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("v.grid");
        for params in [
            GridParams::default(),
            GridParams {
                depth: 2,
                l1: 2,
                l2: 2,
            },
        ] {
            let r = build(&v, params, &path, &Progress::none()).unwrap();
            let p = plan(dims.map(|d| d as u64), VoxelType::U8, params).unwrap();
            assert_eq!(p.file_len, r.header.file_len, "{dims:?} {params:?}");
            assert_eq!(p.file_len, std::fs::metadata(&path).unwrap().len());
        }
    }
}

#[test]
fn index_tables_address_every_sample_once() {
    let dims = [21usize, 17, 5];
    let t = Tables::new(dims, 4, 4);
    let mut seen = std::collections::HashSet::new();
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let idx = t.index(i, j, k);
                assert!(idx < t.brick_count() * t.brick_samples() as u64);
                assert!(seen.insert(idx), "({i},{j},{k}) collides");
                // The brick of a sample is the brick of its coordinates.
                let b = idx / t.brick_samples() as u64;
                let e = t.edge;
                let want =
                    (i / e) as u64 + t.bricks[0] * ((j / e) as u64 + t.bricks[1] * (k / e) as u64);
                assert_eq!(b, want);
            }
        }
    }
}
