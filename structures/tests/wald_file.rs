//! The `wald` file: layout round trip and clear errors for wrong, truncated and corrupted files.

use std::path::Path;

use structures::kdtree::{build_ranges, preorder_index, Schedule};
use structures::progress::Progress;
use structures::wald::{self, Wald, WaldOptions};
use structures::{StructureError, Volume};

mod common;

fn volume() -> Volume<u16> {
    common::weighted([23, 17, 9], [31, 17, 7], 1000)
}

fn built(dir: &Path) -> std::path::PathBuf {
    let p = dir.join("v.wald");
    wald::build(&volume(), 2, &p, &Progress::none()).unwrap();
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
        let r = wald::build(&volume(), leaf, &p, &Progress::none()).unwrap();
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

/// The pages holding `bytes` bytes from `offset` on.
fn pages_of(offset: usize, bytes: usize) -> std::ops::RangeInclusive<usize> {
    offset / wald::file::PAGE..=(offset + bytes - 1) / wald::file::PAGE
}

/// Where the one bright sample of [`every_page_a_cell_reads_is_loaded`] goes in a brick on two
/// pages.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Bright {
    /// On the brick's second page: every hit cell's corners read it.
    OnSecondPage,
    /// Its cells' corners all on the first page, but their normals reach the second.
    NormalsReachSecondPage,
}

/// Every page a traced cell reads was loaded through the MMU: after rendering a cold `wald`
/// file until nothing is missing, every page holding a corner of a hit cell, or a sample of
/// its normal, is present and was read by the loader (so it is in the I/O trace, under the
/// budget and checked against its CRC). The surface is one bright sample in a dark volume,
/// inside a brick that straddles two pages and far enough from its faces that no other brick
/// is read: the brick's second page is needed only through the cells' corners or normals.
fn every_page_a_cell_reads_is_loaded<T: structures::Voxel>(place: Bright, dims: [usize; 3]) {
    use glam::Vec3;
    use structures::{Accelerator, NoStats, Outcome, Query, Ray, Tracing, Visibility};
    const PAGE: usize = wald::file::PAGE;
    let vs = T::TYPE.size();
    let dir = tempfile::tempdir().unwrap();
    let dark = Volume::<T>::from_fn(dims, |_, _, _| T::from_f32_saturating(0.0)).unwrap();
    let probe = dir.path().join("probe.wald");
    wald::build(&dark, 2, &probe, &Progress::none()).unwrap();
    let (_, bricks, _) = wald::file::read_meta(&probe).unwrap();
    // The byte of sample `s` in brick `b`.
    let byte_in = |b: &wald::file::Brick, s: [usize; 3]| {
        let l = std::array::from_fn::<usize, 3, _>(|a| s[a] - b.lo[a] as usize);
        b.offset as usize + (l[0] + b.size[0] as usize * (l[1] + b.size[1] as usize * l[2])) * vs
    };
    // A brick on two pages and a sample in it, two samples from each face (so its cells'
    // normals read only this brick), placed as asked. For the normals, the sample is the
    // middle one of a leaf of 2³ cells: a ray then visits only that leaf's cells, whose
    // corners stop one sample short of where the normals reach.
    let schedule = Schedule::new(dims.map(|d| d - 1), 2).unwrap();
    let leaves = schedule.levels();
    let candidates: Vec<[usize; 3]> = match place {
        Bright::OnSecondPage => (0..dims[2])
            .flat_map(|z| (0..dims[1]).flat_map(move |y| (0..dims[0]).map(move |x| [x, y, z])))
            .collect(),
        Bright::NormalsReachSecondPage => (0..1u64 << leaves)
            .map(|i| schedule.node_cells(leaves, i))
            .filter(|(lo, hi)| (0..3).all(|a| hi[a] == lo[a] + 2))
            .map(|(lo, _)| lo.map(|v| v as usize + 1))
            .collect(),
    };
    let (brick, bright) = candidates
        .iter()
        .find_map(|&s| {
            let b = bricks.iter().find(|b| {
                (0..3).all(|a| {
                    b.size[a] >= 6
                        && s[a] >= b.lo[a] as usize + 2
                        && s[a] + 3 <= (b.lo[a] + b.size[a]) as usize
                })
            })?;
            let second = (b.offset as usize / PAGE + 1) * PAGE;
            let at = |d: usize| byte_in(b, s.map(|v| v + d));
            let fits = match place {
                Bright::OnSecondPage => at(0) >= second,
                Bright::NormalsReachSecondPage => at(1) < second && at(2) >= second,
            };
            fits.then_some((*b, s))
        })
        .unwrap_or_else(|| panic!("{place:?}, {}: no brick of {dims:?} fits", T::TYPE));
    let second_page = brick.offset as usize / PAGE + 1;
    let v = Volume::<T>::from_fn(dims, |i, j, k| {
        T::from_f32_saturating(if [i, j, k] == bright { 100.0 } else { 0.0 })
    })
    .unwrap();
    let p = dir.path().join("v.wald");
    wald::build(&v, 2, &p, &Progress::none()).unwrap();
    let (_, bricks, _) = wald::file::read_meta(&p).unwrap();
    // Paused between rounds, so what is present does not change while rays are traced.
    let options = WaldOptions {
        start_paused: true,
        ..WaldOptions::default()
    };
    let mut w = Wald::<T>::open(&p, options).unwrap();
    w.loader().file().drop_from_page_cache().unwrap();
    w.prepare(&Query::single(50.0)).unwrap();
    // Rays at the bright sample from every side and from the corners.
    let target = Vec3::new(bright[0] as f32, bright[1] as f32, bright[2] as f32);
    let mut rays = Vec::new();
    for dx in [-1.0f32, 0.0, 1.0] {
        for dy in [-1.0f32, 0.0, 1.0] {
            for dz in [-1.0f32, 0.0, 1.0] {
                if (dx, dy, dz) == (0.0, 0.0, 0.0) {
                    continue;
                }
                for jitter in [-0.1f32, 0.0, 0.13] {
                    let d = Vec3::new(dx + 0.01, dy + 0.02, dz - 0.015).normalize();
                    let aim = target + Vec3::splat(jitter);
                    rays.push(Ray::new(aim - 100.0 * d, d, 0.0, f32::INFINITY));
                }
            }
        }
    }
    // The bricks that hold cell `cell` (one), or sample `s`'s cell clamped to the volume.
    let holding = |cell: [usize; 3]| {
        bricks.iter().copied().filter(move |b| {
            (0..3).all(|a| {
                b.size[a] > 0
                    && (b.lo[a] as usize) <= cell[a]
                    && cell[a] < (b.lo[a] + b.size[a] - 1) as usize
            })
        })
    };
    let present = |page: usize| w.loader().is_present(page);
    let (mut corner_on_second, mut normal_on_second) = (false, false);
    // What a ray answered in a round was read then: each page of a hit cell's corners and of
    // its normal's samples is present. Every cell with a crossing has the bright sample as a
    // corner, so a shadow ray found occluded read its page.
    let mut check = |h: &structures::Hit| {
        let cell = h.cell.map(|c| c as usize);
        let b = holding(cell).next().expect("a brick holds every cell");
        for corner in 0..8 {
            let s = std::array::from_fn(|a| cell[a] + (corner >> a & 1));
            let byte = byte_in(&b, s);
            corner_on_second |= b == brick && byte / PAGE == second_page;
            for page in pages_of(byte, vs) {
                assert!(
                    present(page),
                    "{place:?}, {}: {h:?}: corner {s:?} on page {page}, not loaded",
                    T::TYPE
                );
            }
        }
        // The normal's samples, one layer around the cell: each on a present page of a
        // brick that holds it.
        for z in 0..4 {
            for y in 0..4 {
                for x in 0..4 {
                    let s = [cell[0] + x, cell[1] + y, cell[2] + z];
                    if (0..3).any(|a| s[a] < 1 || s[a] > dims[a]) {
                        continue;
                    }
                    let s = s.map(|c| c - 1);
                    let c = std::array::from_fn(|a| s[a].min(dims[a] - 2));
                    let pages: Vec<usize> = holding(c)
                        .flat_map(|b| pages_of(byte_in(&b, s), vs))
                        .collect();
                    normal_on_second |= holding(c).all(|b| b == brick) && pages == [second_page];
                    assert!(
                        pages.iter().any(|&p| present(p)),
                        "{place:?}, {}: {h:?}: normal sample {s:?} on pages {pages:?}, not loaded",
                        T::TYPE
                    );
                }
            }
        }
    };
    let bright_page = byte_in(&brick, bright) / PAGE;
    let mut outcomes = Vec::new();
    for _ in 0..100 {
        outcomes = rays.iter().map(|r| w.intersect(r, &mut NoStats)).collect();
        for h in outcomes.iter().filter_map(|o| o.hit()) {
            check(h);
        }
        for r in &rays {
            if w.occluded(r, &mut NoStats) == Visibility::Occluded {
                assert!(
                    present(bright_page),
                    "{place:?}, {}: occluded, but the bright sample's page {bright_page} is not loaded",
                    T::TYPE
                );
            }
        }
        if !outcomes.iter().any(|o| matches!(o, Outcome::Missing)) {
            break;
        }
        w.loader().resume();
        assert!(w.wait_complete(std::time::Duration::from_secs(30)));
        w.loader().pause();
    }
    assert!(w.load_error().is_none(), "{:?}", w.load_error());
    assert!(
        !outcomes.iter().any(|o| matches!(o, Outcome::Missing)),
        "still missing"
    );
    let hits = outcomes.iter().filter(|o| o.hit().is_some()).count();
    assert!(hits > rays.len() / 2, "{hits} of {} rays hit", rays.len());
    match place {
        Bright::OnSecondPage => assert!(corner_on_second, "no corner on the second page"),
        Bright::NormalsReachSecondPage => {
            assert!(!corner_on_second, "a corner on the second page");
            assert!(normal_on_second, "no normal sample on the second page");
        }
    }
    // Every page present was read by the loader: it is in the I/O trace.
    let trace = w.loader().trace().events();
    for page in (0..w.loader().file().page_count()).filter(|&p| present(p)) {
        let (lo, hi) = ((page * PAGE) as u64, ((page + 1) * PAGE) as u64);
        assert!(
            trace
                .iter()
                .any(|e| e.offset <= lo && hi <= e.offset + e.len),
            "page {page} present but not in the trace"
        );
    }
}

#[test]
fn every_page_a_cell_reads_is_loaded_through_the_mmu() {
    for place in [Bright::OnSecondPage, Bright::NormalsReachSecondPage] {
        every_page_a_cell_reads_is_loaded::<u8>(place, [40, 37, 33]);
        every_page_a_cell_reads_is_loaded::<u16>(place, [72, 64, 56]);
    }
}

/// A new query drops the requests the old one queued: with the loader paused, rays of one
/// query leave requests queued (the loader is busy); preparing another query empties the queue,
/// so the loader is idle again without having read anything; preparing the same query again
/// keeps what is queued.
#[test]
fn a_new_query_cancels_the_old_ones_requests() {
    use glam::Vec3;
    use structures::{Accelerator, NoStats, Outcome, Query, Ray, Tracing};
    let dir = tempfile::tempdir().unwrap();
    let v = Volume::<u8>::from_fn([20, 18, 17], |i, j, k| (i * 7 + j * 5 + k * 3) as u8).unwrap();
    let p = dir.path().join("v.wald");
    wald::build(&v, 2, &p, &Progress::none()).unwrap();
    let options = WaldOptions {
        start_paused: true,
        ..WaldOptions::default()
    };
    let mut w = Wald::<u8>::open(&p, options).unwrap();
    w.prepare(&Query::single(100.0)).unwrap();
    let ray = Ray::new(
        Vec3::new(-5.0, 8.3, 7.1),
        Vec3::new(1.0, 0.05, 0.02),
        0.0,
        f32::INFINITY,
    );
    assert_eq!(w.intersect(&ray, &mut NoStats), Outcome::Missing);
    assert!(
        !w.loader().is_idle(),
        "the paused loader holds the ray's requests"
    );
    w.prepare(&Query::single(100.0)).unwrap();
    assert!(!w.loader().is_idle(), "the same query keeps its requests");
    w.prepare(&Query::single(40.0)).unwrap();
    assert!(
        w.loader().is_idle(),
        "a new query drops the old one's requests"
    );
    assert_eq!(w.io_trace().map_or(0, |t| t.reads()), 0, "nothing was read");
    // The new query's rays ask again and complete once the loader runs.
    assert_eq!(w.intersect(&ray, &mut NoStats), Outcome::Missing);
    w.loader().resume();
    let out = trace_until_loaded(&w, &ray);
    assert_ne!(out, Outcome::Missing);
}

/// Trace `ray` until it is not missing (the loader running).
fn trace_until_loaded(w: &Wald<u8>, ray: &structures::Ray) -> structures::Outcome {
    use structures::{Accelerator, NoStats, Outcome, Tracing};
    for _ in 0..1000 {
        let o = w.intersect(ray, &mut NoStats);
        if o != Outcome::Missing {
            return o;
        }
        w.wait_complete(std::time::Duration::from_secs(10));
    }
    panic!("ray still missing after 1000 rounds");
}
