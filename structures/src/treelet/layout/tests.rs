//! The layout's unit tests: the paper's figures at height 9, blocks and records in their
//! levels and pages, quantization, geometries past 2^32 cells.

use super::*;

#[test]
fn paper_figures_for_height_9() {
    // 8-bit data, height 9: finest treelets of 256 cells, 8×8×4, so 11×11×7 samples with
    // the outer layer (DESIGN.md §4): 32 + 255 + 847 bytes.
    let g = Geometry::new([1025, 1025, 1025], VoxelType::U8, 9, Layout::Paper).unwrap();
    let finest = g.levels.last().unwrap();
    assert_eq!(finest.stored_nodes, 255);
    let mut b = finest.block;
    b.sort();
    assert_eq!(b, [7, 11, 11]);
    assert_eq!(finest.record, 32 + 255 + 847);
    assert_eq!(finest.per_page, 3);
    // Treelet levels cover every kd level exactly once; only the top one is shorter.
    let total: u32 = g.levels.iter().map(|l| l.height).sum();
    assert_eq!(total as usize, g.schedule.levels() + 1);
    assert!(g.levels[1..].iter().all(|l| l.height == 9));
    for w in g.levels.windows(2) {
        assert_eq!(w[0].root + w[0].height, w[1].root);
        assert_eq!(w[0].offset + w[0].bytes, w[1].offset);
    }
}

#[test]
fn records_never_cross_a_page_in_the_paper_layout() {
    for h in HEIGHTS {
        let g = Geometry::new([37, 20, 9], VoxelType::U16, h, Layout::Paper).unwrap();
        for l in &g.levels {
            for id in 0..l.count {
                let o = l.record_offset(id);
                assert!(o >= l.offset && o + l.record <= l.offset + l.bytes);
                if l.record <= PAGE as u64 {
                    assert_eq!(o / PAGE as u64, (o + l.record - 1) / PAGE as u64);
                } else {
                    assert_eq!(o % PAGE as u64, 0);
                }
            }
        }
    }
}

#[test]
fn blocks_fit_their_level() {
    for layout in [Layout::Paper, Layout::Compact] {
        for h in [3, 4, 7] {
            let g = Geometry::new([13, 6, 9], VoxelType::U8, h, layout).unwrap();
            for (t, l) in g.levels.iter().enumerate() {
                for id in 0..l.count {
                    let b = g.block_of(t, id);
                    for a in 0..3 {
                        assert!(b.samples[a] <= l.block[a], "{layout} h{h} t{t} id{id}");
                        assert!(b.first[a] <= b.region_lo[a]);
                    }
                }
            }
        }
    }
}

#[test]
fn geometry_past_four_billion_cells() {
    // 2048³ (the scale run) and an uneven volume of more than 2^35 cells: the levels tile
    // the file without overlap, the last record ends inside its level, and the last
    // treelet's region ends at the last cell.
    for dims in [[2048u64; 3], [4097, 4096, 2049]] {
        for layout in [Layout::Paper, Layout::Compact] {
            let g = Geometry::new(dims, VoxelType::U8, 9, layout).unwrap();
            assert!(g.cells().iter().product::<u64>() > u32::MAX as u64);
            assert_eq!(g.levels[0].offset, g.data_offset);
            for w in g.levels.windows(2) {
                assert_eq!(w[0].offset + w[0].bytes, w[1].offset, "{dims:?} {layout}");
            }
            let last = g.levels.last().unwrap();
            assert!(last.count > u32::MAX as u64 / 4096, "{}", last.count);
            assert_eq!(last.offset + last.bytes, g.file_len);
            let o = last.record_offset(last.count - 1);
            assert!(o + last.record <= g.file_len, "{dims:?} {layout}");
            let b = g.block_of(g.levels.len() - 1, last.count - 1);
            assert_eq!(b.region_hi, g.cells(), "{dims:?} {layout}");
            assert!((0..3).all(|a| b.samples[a] <= last.block[a]));
            // The plan holds the coarse levels and the top of the tree, not the volume.
            assert!(plan_memory_of(&g) < dims.iter().product::<u64>() / 16);
        }
    }
}

fn plan_memory_of(g: &Geometry) -> u64 {
    crate::treelet::plan_memory(g)
}

#[test]
fn quantization_is_conservative() {
    let q = Quant::new(VoxelType::U8, 0.0, 255.0);
    for v in 0..=255u32 {
        let v = v as f32;
        assert!(q.lo(q.encode_min(v)) <= v && q.hi(q.encode_max(v)) >= v);
    }
    let mut out = [0u8; 1];
    q.write(17.0, 40.0, &mut out);
    assert_eq!(q.read(&out, 1), [16.0, 47.0]);
    q.write(1.0, 0.0, &mut out);
    let [a, b] = q.read(&out, 1);
    assert!(a > b, "an empty range stays empty");
    let q = Quant::new(VoxelType::F32, -3.25, 1e6);
    let mut out = [0u8; 4];
    for v in [-3.25f32, -3.0, 0.0, 0.1, 17.5, 999_999.9, 1e6] {
        q.write(v, v, &mut out);
        let [a, b] = q.read(&out, 4);
        assert!(a <= v && v <= b, "{v} in [{a}, {b}]");
    }
}
