//! The treelet unit tests: the loader against a brute-force prediction, LOD hits, record
//! offsets, query changes, budgets and bad files.

use glam::Vec3;

use super::build::lod_levels;
use super::*;
use crate::accel::NoStats;
use crate::cell::trilinear;
use crate::reference::Reference;
use proptest::prelude::*;

fn open_temp<T: Voxel>(v: &Volume<T>, height: u32, layout: Layout) -> Treelet<T> {
    open_with(v, height, layout, TreeletOptions::default())
}

fn open_with<T: Voxel>(
    v: &Volume<T>,
    height: u32,
    layout: Layout,
    options: TreeletOptions,
) -> Treelet<T> {
    let dir = tempfile::tempdir().unwrap();
    Treelet::build_and_open(
        v,
        TreeletParams { height, layout },
        &dir.path().join("t.treelet"),
        options,
    )
    .unwrap()
}

/// Prepare `t` for `q` and wait until all it needs is loaded.
fn load<T: Voxel>(t: &mut Treelet<T>, q: &Query) {
    t.prepare(q).unwrap();
    assert!(
        t.wait_complete(Duration::from_secs(30)),
        "the loads did not complete in 30 s"
    );
}

/// The dimensions (each in `3..side_end`) and seed of a [`test_volume`], and the height (in
/// `3..height_end`) and layout (either) of a treelet file of it.
fn treelet_case(
    side_end: usize,
    height_end: u32,
) -> impl Strategy<Value = ([usize; 3], u64, u32, Layout)> {
    let side = 3..side_end;
    let layout = prop_oneof![Just(Layout::Compact), Just(Layout::Paper)];
    (
        [side.clone(), side.clone(), side],
        any::<u64>(),
        3..height_end,
        layout,
    )
}

/// A volume with structure at several scales, so coarse levels differ from fine ones.
fn test_volume(dims: [usize; 3], seed: u64) -> Volume<u8> {
    let mut state = seed | 1;
    let mut noise = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state % 64) as f32
    };
    let n: Vec<f32> = (0..dims.iter().product::<usize>())
        .map(|_| noise())
        .collect();
    Volume::from_fn(dims, |i, j, k| {
        let smooth =
            100.0 + 80.0 * ((i as f32 * 0.4).sin() * (j as f32 * 0.3 + k as f32 * 0.2).cos());
        (smooth + n[i + dims[0] * (j + dims[1] * k)]).clamp(0.0, 255.0) as u8
    })
    .unwrap()
}

/// Rays through the volume from all sides.
fn rays(dims: [usize; 3], n: usize, seed: u64) -> Vec<Ray> {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut r = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f32 / (1u64 << 53) as f32
    };
    let size = Vec3::new(dims[0] as f32, dims[1] as f32, dims[2] as f32);
    (0..n)
        .map(|_| {
            let target = Vec3::new(r(), r(), r()) * (size - 1.0);
            let dir = Vec3::new(r() - 0.5, r() - 0.5, r() - 0.5).normalize_or(Vec3::Z);
            Ray::infinite(target - dir * size.length(), dir)
        })
        .collect()
}

/// The treelets the quantized merged ranges say a query needs, computed by brute force:
/// a node's range is every sample of every level of detail (and of the original data) at
/// or below it, over the node's box.
fn predicted(v: &Volume<u8>, g: &Geometry, q: &Query) -> Vec<Vec<u64>> {
    let s = &g.schedule;
    let (lo, hi) = v.value_range();
    let lods = lod_levels(v, g, (lo.to_f32(), hi.to_f32()), &Default::default());
    let quant = Quant::new(g.voxel, lo.to_f32(), hi.to_f32());
    let range_of = |t_from: usize, level: u32, index: u64| -> [f32; 2] {
        let (clo, chi) = s.node_cells(level as usize, index);
        let (mut mn, mut mx) = (f32::INFINITY, f32::NEG_INFINITY);
        if (0..3).any(|a| clo[a] >= chi[a]) {
            return [mn, mx];
        }
        for k in clo[2]..=chi[2] {
            for j in clo[1]..=chi[1] {
                for i in clo[0]..=chi[0] {
                    let x = v.get(i as usize, j as usize, k as usize).to_f32();
                    mn = mn.min(x);
                    mx = mx.max(x);
                }
            }
        }
        for lod in &lods[t_from.min(lods.len())..] {
            for (idx, &val) in lod.values.iter().enumerate() {
                let p = [
                    idx % lod.samples[0],
                    (idx / lod.samples[0]) % lod.samples[1],
                    idx / (lod.samples[0] * lod.samples[1]),
                ];
                let inside = (0..3).all(|a| (clo[a]..=chi[a]).contains(&lod.positions[a][p[a]]));
                if inside {
                    mn = mn.min(val.to_f32());
                    mx = mx.max(val.to_f32());
                }
            }
        }
        let mut b = [0u8; 1];
        quant.write(mn, mx, &mut b);
        quant.read(&b, 1)
    };
    let mut out = vec![vec![0u64]];
    for t in 0..g.levels.len() - 1 {
        let l = &g.levels[t];
        let mut next = Vec::new();
        for &id in &out[t] {
            for j in 0..(1u64 << (l.height - 1)) {
                let b = (id << (l.height - 1)) + j;
                let [mn, mx] = range_of(t, l.bottom(), b);
                if q.any_in(mn, mx) {
                    next.extend([2 * b, 2 * b + 1]);
                }
            }
        }
        out.push(next);
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    /// The loader loads exactly the treelets the quantized min/max predicts, and nothing
    /// else; with everything loaded the hits are the reference's.
    #[test]
    fn loads_exactly_the_predicted_treelets(
        (dims, seed, height, layout) in treelet_case(24, 6),
        iso in 20f32..230.0,
    ) {
        let v = test_volume(dims, seed);
        let mut t = open_temp(&v, height, layout);
        let q = Query::single(iso);
        load(&mut t, &q);
        let want = predicted(&v, t.geometry(), &q);
        prop_assert_eq!(&t.needed_treelets(), &want);
        let g = t.geometry().clone();
        let mut pages = std::collections::BTreeSet::new();
        for (lev, ids) in want.iter().enumerate() {
            for &id in ids {
                prop_assert!(t.is_loaded(lev, id), "level {} treelet {} not loaded", lev, id);
                let l = &g.levels[lev];
                let o = l.record_offset(id) as usize;
                pages.extend(o / PAGE..=(o + l.record as usize - 1) / PAGE);
            }
        }
        prop_assert_eq!(t.shared.cache.pages().count_present(), pages.len(), "pages beyond the needed ones");
        let mut r = Reference::new(Arc::new(v.clone()));
        r.prepare(&q).unwrap();
        for ray in rays(dims, 64, seed) {
            prop_assert_eq!(t.intersect(&ray, &mut NoStats), r.intersect(&ray, &mut NoStats));
        }
    }

    /// A hit at a coarser level of detail lies in its LOD cell, on that level's surface.
    #[test]
    fn lod_hits_lie_on_their_level(
        dims in [6usize..28, 6usize..28, 6usize..28],
        seed in any::<u64>(),
        height in 3u32..5,
        iso in 60f32..200.0,
    ) {
        let v = test_volume(dims, seed);
        let mut t = open_temp(&v, height, Layout::Paper);
        let q = Query::single(iso);
        load(&mut t, &q);
        let g = t.geometry().clone();
        let (lo, hi) = v.value_range();
        let lods = lod_levels(&v, &g, (lo.to_f32(), hi.to_f32()), &Default::default());
        let levels = t.levels();
        for cap in 1..levels {
            t.set_level_cap(Some(cap));
            t.frame_start();
            let lod = (levels - cap) as u8;
            for ray in rays(dims, 64, seed ^ cap as u64) {
                let Outcome::Hit(h) = t.intersect(&ray, &mut NoStats) else { continue };
                prop_assert_eq!(h.lod, lod);
                let l = &lods[cap as usize - 1];
                let p = h.cell.map(|x| x as usize);
                let box_lo: [f32; 3] = std::array::from_fn(|a| l.positions[a][p[a]] as f32);
                let box_hi: [f32; 3] = std::array::from_fn(|a| l.positions[a][p[a] + 1] as f32);
                let mut corners = [0f32; 8];
                for (c, x) in corners.iter_mut().enumerate() {
                    *x = l.get([(p[0] + (c & 1)) as u64, (p[1] + ((c >> 1) & 1)) as u64, (p[2] + ((c >> 2) & 1)) as u64]).to_f32();
                }
                let u: [f64; 3] = std::array::from_fn(|a| {
                    ((h.position[a] - box_lo[a]) / (box_hi[a] - box_lo[a])) as f64
                });
                prop_assert!(u.iter().all(|&x| (-1e-3..=1.0 + 1e-3).contains(&x)), "hit {:?} outside its cell {:?}..{:?}", h.position, box_lo, box_hi);
                let f = trilinear(&corners, u.map(|x| x.clamp(0.0, 1.0)));
                prop_assert!((f - iso as f64).abs() < 0.05, "field {} at a hit for iso {}", f, iso);
            }
        }
        // A coarse level may smooth the surface away, so hits are not required here; the
        // next test checks that they exist where they must.
    }

    /// The specialised walk finds what the generic walk finds, bit for bit, and visits the
    /// same nodes, leaves and cells with the same MMU requests, at every level of detail, for
    /// primary and shadow rays.
    #[test]
    fn specialised_walk_equals_the_generic_walk(
        (dims, seed, height, layout) in treelet_case(26, 7),
        isos in proptest::collection::vec(20f32..230.0, 1..3),
    ) {
        let v = test_volume(dims, seed);
        let mut t = open_temp(&v, height, layout);
        let q = Query::new(&isos).unwrap();
        load(&mut t, &q);
        let mut all = rays(dims, 48, seed);
        all.extend(lattice_rays(dims, seed));
        for cap in 1..=t.levels() {
            t.set_level_cap(Some(cap));
            t.frame_start();
            for (n, ray) in all.iter().enumerate() {
                let mut seen = Vec::new();
                for walk in [Walk::Generic, Walk::Specialised] {
                    t.set_walk(walk);
                    let mut hit = crate::accel::Totals::default();
                    let mut shadow = crate::accel::Totals::default();
                    let o = t.intersect(ray, &mut hit);
                    let vis = t.occluded(ray, &mut shadow);
                    seen.push((o, vis, hit, shadow));
                }
                prop_assert_eq!(seen[0], seen[1], "level cap {}, ray {}: {:?}", cap, n, ray);
            }
        }
    }
}

/// Rays that lie in split planes and cell faces and pass through edges and corners: axis
/// directions from integer origins, and diagonals through lattice points.
fn lattice_rays(dims: [usize; 3], seed: u64) -> Vec<Ray> {
    let mut s = seed | 1;
    let mut r = move |n: usize| {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s % n as u64) as f32
    };
    let size = Vec3::new(dims[0] as f32, dims[1] as f32, dims[2] as f32);
    let mut out = Vec::new();
    for a in 0..3 {
        for sign in [1.0f32, -1.0] {
            let mut o = Vec3::new(r(dims[0]), r(dims[1]), r(dims[2]));
            o[a] = if sign > 0.0 { -1.0 } else { size[a] };
            let mut d = Vec3::ZERO;
            d[a] = sign;
            out.push(Ray::infinite(o, d));
        }
    }
    for _ in 0..8 {
        let p = Vec3::new(r(dims[0]), r(dims[1]), r(dims[2]));
        let d = Vec3::new(1.0, 1.0 - 2.0 * r(2), 1.0 - 2.0 * r(2)).normalize();
        out.push(Ray::infinite(p - d * size.length(), d));
    }
    out
}

/// Every level of detail of a large sphere shows the sphere, but the coarsest: there the
/// Gaussian (σ = 10 voxels) has flattened the peak below the iso-value.
#[test]
fn every_level_of_detail_renders_the_sphere() {
    let dims = [41, 37, 45];
    let c = Vec3::new(20.0, 18.0, 22.0);
    let v = Volume::<u8>::from_fn(dims, |i, j, k| {
        let d = (Vec3::new(i as f32, j as f32, k as f32) - c).length();
        (255.0 - 8.0 * d).clamp(0.0, 255.0) as u8
    })
    .unwrap();
    let mut t = open_temp(&v, 4, Layout::Paper);
    load(&mut t, &Query::single(128.0));
    let levels = t.levels();
    assert!(levels >= 3, "{levels} levels");
    for cap in 1..=levels {
        t.set_level_cap(Some(cap));
        t.frame_start();
        let mut hits = 0;
        for ray in rays(dims, 100, 4) {
            let ray = Ray::infinite(ray.origin, (c - ray.origin).normalize());
            if let Outcome::Hit(h) = t.intersect(&ray, &mut NoStats) {
                assert_eq!(h.lod as u32, levels - cap);
                // The sphere of radius 15.9 (coarser levels blur it a little).
                let r = (h.position - c).length();
                assert!((r - 15.9).abs() < 4.0, "level cap {cap}: radius {r}");
                hits += 1;
            }
        }
        if cap == 1 {
            assert_eq!(hits, 0, "the top level's samples are all below 128");
        } else {
            assert!(
                hits >= 95,
                "level cap {cap}: {hits} of 100 rays at the centre hit"
            );
        }
    }
}

#[test]
fn record_offsets_without_division_match_the_layout() {
    let v = test_volume([40, 33, 29], 1);
    for (h, layout) in [
        (3, Layout::Paper),
        (5, Layout::Paper),
        (9, Layout::Paper),
        (4, Layout::Compact),
    ] {
        let t = open_temp(&v, h, layout);
        for rt in &t.shared.rt {
            let l = &rt.layout;
            let ids = (0..l.count.min(5000)).chain([l.count - 1, (1 << 40) + 12345, (1 << 40) - 1]);
            for id in ids {
                assert_eq!(
                    rt.record_offset(id),
                    l.record_offset(id),
                    "id {id} of {l:?}"
                );
            }
        }
    }
}

#[test]
fn changing_the_query_keeps_what_is_loaded_and_loads_the_union() {
    let dims = [30, 22, 17];
    let v = test_volume(dims, 5);
    let mut t = open_temp(&v, 4, Layout::Paper);
    let mut r = Reference::new(Arc::new(v.clone()));
    let a = Query::single(90.0);
    load(&mut t, &a);
    let after_a = t.shared.cache.pages().count_present();
    let both = Query::new(&[90.0, 170.0]).unwrap();
    load(&mut t, &both);
    let after_both = t.shared.cache.pages().count_present();
    assert!(after_both >= after_a);
    assert_eq!(t.needed_treelets(), predicted(&v, t.geometry(), &both));
    r.prepare(&both).unwrap();
    for ray in rays(dims, 200, 9) {
        assert_eq!(
            t.intersect(&ray, &mut NoStats),
            r.intersect(&ray, &mut NoStats)
        );
    }
    // Back to the first query: nothing more to read.
    let reads = t.io_stats().reads;
    load(&mut t, &a);
    assert_eq!(t.io_stats().reads, reads);
}

/// A long session of iso-values under a budget that holds any one of their working sets but
/// not their union: the pages of iso-values no longer queried are evicted (least recently
/// queried first), so the pages present never exceed the budget and the mapping's resident
/// bytes stay within it; every query still completes with the reference's hits, also when it
/// comes back after its pages were evicted.
#[test]
fn a_long_session_evicts_earlier_iso_values_within_the_budget() {
    let dims = [40, 40, 40];
    let v = test_volume(dims, 3);
    let isos = [60.0, 90.0, 120.0, 150.0, 180.0, 210.0];
    let mut free = open_temp(&v, 3, Layout::Paper);
    let mut most = 0;
    for &iso in &isos {
        free.prepare(&Query::single(iso)).unwrap();
        assert!(free.wait_complete(Duration::from_secs(30)));
        most = most.max(free.load_report().pages as usize);
    }
    let union = free.shared.cache.pages().count_present();
    assert!(
        union > most,
        "the union ({union}) exceeds one working set ({most})"
    );
    let budget = (most * PAGE) as u64;
    let mut t = open_with(
        &v,
        3,
        Layout::Paper,
        TreeletOptions {
            budget_bytes: Some(budget),
        },
    );
    let mut r = Reference::new(Arc::new(v.clone()));
    for round in 0..2 {
        for &iso in &isos {
            let q = Query::single(iso);
            t.prepare(&q).unwrap();
            assert!(
                t.wait_complete(Duration::from_secs(30)),
                "iso {iso}, round {round}: {:?}",
                t.load_report().error
            );
            let present = t.shared.cache.pages().count_present();
            assert!(present <= most, "{present} pages present, budget {most}");
            // Resident bytes of the mapping: the pages present (4 KiB each), and the
            // operating system's page of the file's short last page at most.
            let rss = t.mapping_resident_bytes().expect("smaps");
            assert!(
                rss <= budget + PAGE as u64,
                "{rss} bytes resident, budget {budget}"
            );
            t.frame_start();
            r.prepare(&q).unwrap();
            for ray in rays(dims, 100, 7) {
                assert_eq!(
                    t.intersect(&ray, &mut NoStats),
                    r.intersect(&ray, &mut NoStats),
                    "iso {iso}, round {round}"
                );
            }
        }
    }
    let s = t.io_stats();
    assert!(s.pages_evicted > 0, "{s:?}");
    assert!(
        s.pages_loaded > union as u64,
        "evicted iso-values were loaded again: {s:?}"
    );
}

#[test]
fn a_budget_below_the_working_set_stops_loading_with_an_error() {
    let dims = [40, 40, 40];
    let v = test_volume(dims, 3);
    let mut t = open_with(
        &v,
        3,
        Layout::Paper,
        TreeletOptions {
            budget_bytes: Some(2 * PAGE as u64),
        },
    );
    t.prepare(&Query::single(120.0)).unwrap();
    assert!(!t.wait_complete(Duration::from_secs(30)));
    let e = t.load_report().error.expect("an error");
    assert!(e.contains("budget"), "{e}");
    assert!(!t.residency().complete);
    // Rendering goes on at the levels loaded.
    t.frame_start();
    for ray in rays(dims, 50, 1) {
        if let Outcome::Hit(h) = t.intersect(&ray, &mut NoStats) {
            assert!(h.lod > 0);
        }
    }
}

fn build_file(dir: &Path) -> std::path::PathBuf {
    let v = test_volume([19, 14, 11], 2);
    let path = dir.join("x.treelet");
    build(
        &v,
        TreeletParams {
            height: 3,
            layout: Layout::Paper,
        },
        &path,
        BuildOptions::default(),
    )
    .unwrap();
    path
}

fn open_error(path: &Path) -> String {
    match Treelet::<u8>::open(path, TreeletOptions::default()) {
        Ok(_) => panic!("{} opened", path.display()),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_files_give_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let path = build_file(dir.path());
    let good = std::fs::read(&path).unwrap();
    let g = layout::read_header(&path).unwrap().geometry;
    let bad = dir.path().join("bad.treelet");
    // Truncated at every section boundary and inside sections.
    let mut cuts = vec![0, 7, 100, PAGE - 1, PAGE, g.data_offset as usize];
    cuts.extend(g.levels.iter().map(|l| l.offset as usize + 1));
    cuts.push(good.len() - 1);
    for cut in cuts {
        std::fs::write(&bad, &good[..cut]).unwrap();
        let e = open_error(&bad);
        assert!(
            e.contains("shorter") || e.contains("truncated"),
            "cut at {cut}: {e}"
        );
    }
    // A flipped header byte fails the header checksum; with the checksum made to match,
    // each field is still checked against the layout the dims and height imply.
    for (at, why) in [
        (0, "magic"),
        (8, "version"),
        (20, "checksum"),
        (110, "checksum"),
    ] {
        let mut b = good.clone();
        b[at] ^= 0x5A;
        std::fs::write(&bad, &b).unwrap();
        let e = open_error(&bad);
        assert!(e.contains(why), "byte {at}: {e}");
    }
    let crc_at = PAGE - 4;
    for (at, why) in [
        (12, "voxel type"),
        (13, "layout"),
        (15, "height"),
        (20, "dims"),
        (72, "layout does not match"),
        (96 + 16, "level 0"),
        (96 + 64 + 32, "level 1"),
    ] {
        let mut b = good.clone();
        b[at] ^= 0x5A;
        let crc = crc32fast::hash(&b[..crc_at]);
        b[crc_at..PAGE].copy_from_slice(&crc.to_le_bytes());
        std::fs::write(&bad, &b).unwrap();
        let e = open_error(&bad);
        assert!(e.contains(why), "byte {at}: {e}");
    }
    // The checksum table.
    let mut b = good.clone();
    b[PAGE + 3] ^= 1;
    std::fs::write(&bad, &b).unwrap();
    assert!(open_error(&bad).contains("checksum table"));
    // Wrong voxel type.
    let e = match Treelet::<u16>::open(&path, TreeletOptions::default()) {
        Ok(_) => panic!("opened as u16"),
        Err(e) => e.to_string(),
    };
    assert!(e.contains("u8"), "{e}");
    // A flipped byte in every data page: the page is refused when it is loaded, never
    // used (the top treelet's page fails `prepare`, any other stops the loader).
    let pages = (g.data_offset as usize..good.len()).step_by(PAGE);
    let (mut refused, mut total) = (0, 0);
    for (n, page) in pages.enumerate() {
        total += 1;
        let mut b = good.clone();
        b[page + (n * 37) % PAGE] ^= 0x10;
        std::fs::write(&bad, &b).unwrap();
        let mut t = Treelet::<u8>::open(&bad, TreeletOptions::default()).unwrap();
        // An iso-value range that needs every treelet.
        let q = Query::new(&[1.0, 60.0, 120.0, 180.0, 240.0]).unwrap();
        match t.prepare(&q) {
            Err(e) => {
                assert!(e.to_string().contains("checksum"), "{e}");
                refused += 1;
            }
            Ok(_) => {
                let done = t.wait_complete(Duration::from_secs(30));
                let report = t.load_report();
                let needed_page = t.needed_treelets().iter().enumerate().any(|(lev, ids)| {
                    let l = &g.levels[lev];
                    ids.iter().any(|&id| {
                        let o = l.record_offset(id) as usize;
                        (o..o + l.record as usize).contains(&(page + (n * 37) % PAGE))
                    })
                });
                if needed_page {
                    assert!(!done, "page {n} corrupted but loading completed");
                    assert!(report.error.unwrap().contains("checksum"));
                    refused += 1;
                }
            }
        }
    }
    assert!(
        refused > total / 2,
        "only {refused} of {total} corrupted pages were refused"
    );
    // Not a treelet file.
    std::fs::write(&bad, vec![7u8; 3 * PAGE]).unwrap();
    assert!(open_error(&bad).contains("not a treelet file"));
}
