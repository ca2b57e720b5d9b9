use super::*;
use crate::accel::{LevelsOfDetail, NoStats};
use crate::reference::Reference;
use glam::Vec3;

#[path = "../../tests/common/rng.rs"]
mod rng;
use rng::Rng;

fn noise<T: Voxel>(dims: [usize; 3], seed: u64) -> Volume<T> {
    let mut r = Rng(seed | 1);
    Volume::from_fn(dims, |_, _, _| T::from_f32_saturating(r.unit() * 250.0)).unwrap()
}

/// Uniform outside a small ball, noise inside.
fn mostly_uniform<T: Voxel>(n: usize, seed: u64) -> Volume<T> {
    let mut r = Rng(seed | 1);
    let c = n as f32 * 0.5;
    Volume::from_fn([n, n, n], |i, j, k| {
        let d = Vec3::new(i as f32 - c, j as f32 - c, k as f32 - c).length();
        let v = if d < n as f32 * 0.2 {
            r.unit() * 200.0
        } else {
            7.0
        };
        T::from_f32_saturating(v)
    })
    .unwrap()
}

fn lossless<T: Voxel>(v: Volume<T>) {
    let dims = v.dims();
    let o = Octree::build(Arc::new(v.clone())).unwrap();
    let back = o.decompress();
    assert_eq!(back.dims(), dims);
    assert!(
        back.data() == v.data(),
        "{dims:?} {}: decompressed voxels differ",
        T::TYPE
    );
}

#[test]
fn decompression_gives_back_every_voxel() {
    for dims in [
        [2, 2, 2],
        [5, 3, 7],
        [3, 2, 2],
        [17, 9, 33],
        [16, 16, 16],
        [2, 31, 3],
    ] {
        for seed in 1..4 {
            lossless(noise::<u8>(dims, seed));
            lossless(noise::<u16>(dims, seed));
            lossless(noise::<f32>(dims, seed));
        }
        lossless(Volume::<u8>::from_fn(dims, |_, _, _| 3).unwrap());
        lossless(Volume::<u16>::from_fn(dims, |i, _, _| (i / 3) as u16).unwrap());
    }
    lossless(mostly_uniform::<u8>(37, 5));
    lossless(mostly_uniform::<f32>(20, 6));
}

#[test]
fn uniform_regions_compress_and_noise_stays_bounded() {
    // Noise: nothing is constant, so the tree is the bricks (b bytes per voxel) plus nodes of
    // 5 + 24 b bytes per 8 bricks, times 8/7 for the upper levels.
    for (b, bound) in [(1usize, 1.55f64), (2, 1.50), (4, 1.49)] {
        let v: AnyVolumeLike = match b {
            1 => AnyVolumeLike::U8(noise::<u8>([64, 64, 64], 9)),
            2 => AnyVolumeLike::U16(noise::<u16>([64, 64, 64], 9)),
            _ => AnyVolumeLike::F32(noise::<f32>([64, 64, 64], 9)),
        };
        let r = v.report();
        assert!(r.ratio() <= bound, "noise {b}-byte voxels: {r}");
        assert!(r.ratio() > 1.0, "noise cannot compress: {r}");
    }
    // Odd dims: partial bricks at the faces pad, still within 2× raw.
    let r = Octree::build(Arc::new(noise::<u8>([65, 33, 17], 3)))
        .unwrap()
        .report();
    assert!(r.ratio() < 2.0, "{r}");
    // Mostly uniform: the ball is 3.4 % of the volume.
    let r = Octree::build(Arc::new(mostly_uniform::<u8>(64, 2)))
        .unwrap()
        .report();
    assert!(r.ratio() < 0.12, "{r}");
    // A constant volume has no nodes at all.
    let c = Octree::build(Arc::new(
        Volume::<u16>::from_fn([40, 30, 20], |_, _, _| 9).unwrap(),
    ))
    .unwrap();
    assert_eq!((c.report().nodes, c.report().bricks), (0, 0));
}

enum AnyVolumeLike {
    U8(Volume<u8>),
    U16(Volume<u16>),
    F32(Volume<f32>),
}
impl AnyVolumeLike {
    fn report(self) -> OctreeReport {
        match self {
            AnyVolumeLike::U8(v) => Octree::build(Arc::new(v)).unwrap().report(),
            AnyVolumeLike::U16(v) => Octree::build(Arc::new(v)).unwrap().report(),
            AnyVolumeLike::F32(v) => Octree::build(Arc::new(v)).unwrap().report(),
        }
    }
}

fn rays(dims: [usize; 3], n: usize, seed: u64) -> Vec<Ray> {
    let mut r = Rng(seed | 1);
    let c = Vec3::new(dims[0] as f32, dims[1] as f32, dims[2] as f32) * 0.5;
    (0..n)
        .map(|_| {
            let o =
                c + Vec3::new(r.unit() - 0.5, r.unit() - 0.5, r.unit() - 0.5) * 3.0 * c.length();
            let aim = c + Vec3::new(r.unit() - 0.5, r.unit() - 0.5, r.unit() - 0.5) * c;
            Ray::infinite(o, aim - o)
        })
        .collect()
}

#[test]
fn full_resolution_hits_equal_reference_and_lod_hits_are_marked() {
    let v = Arc::new(
        Volume::<u8>::from_fn([37, 29, 41], |i, j, k| {
            let d = Vec3::new(i as f32 - 18.0, j as f32 - 14.0, k as f32 - 20.0).length();
            (d * 6.0).min(255.0) as u8
        })
        .unwrap(),
    );
    let q = Query::new(&[60.0, 90.0]).unwrap();
    let mut o = Octree::build(v.clone()).unwrap();
    o.prepare(&q).unwrap();
    let mut r = Reference::new(v.clone());
    r.prepare(&q).unwrap();
    let rs = rays(v.dims(), 400, 3);
    let mut hits = 0;
    for ray in &rs {
        let a = o.intersect(ray, &mut NoStats);
        let b = r.intersect(ray, &mut NoStats);
        assert_eq!(a, b, "{ray:?}");
        hits += a.hit().is_some() as u32;
    }
    assert!(hits > 50);
    for l in 1..=3u8 {
        o.set_lod(Lod::Level(l)).unwrap();
        let mut lod_hits = 0;
        for ray in &rs {
            if let Outcome::Hit(h) = o.intersect(ray, &mut NoStats) {
                assert_eq!(h.lod, l);
                // The spheres of radius 10 and 15 (iso 60, 90) at a coarser sampling.
                let d = (h.position - Vec3::new(18.0, 14.0, 20.0)).length();
                let want = [10.0, 15.0][h.iso_index as usize];
                assert!(
                    (d - want).abs() < 2.0 * (1 << l) as f32,
                    "lod {l}: {d} vs {want}"
                );
                assert!(h.normal.length() > 0.5);
                lod_hits += 1;
            }
        }
        assert!(
            lod_hits as f32 > hits as f32 * 0.7,
            "lod {l}: {lod_hits} of {hits}"
        );
    }
    o.set_lod(Lod::Footprint { angle: 0.01 }).unwrap();
    let mut mixed = [0u32; 8];
    for ray in &rs {
        if let Outcome::Hit(h) = o.intersect(
            &Ray::infinite(ray.origin, ray.dir.normalize()),
            &mut NoStats,
        ) {
            mixed[h.lod as usize] += 1;
        }
    }
    assert!(mixed.iter().sum::<u32>() > 0);
}

fn built_file(dir: &Path) -> (std::path::PathBuf, Volume<u16>) {
    let v = mostly_uniform::<u16>(21, 4);
    let path = dir.join("v.octree");
    Octree::write(&v, &path).unwrap();
    (path, v)
}

#[test]
fn file_round_trip_is_lossless_and_wrong_type_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (path, v) = built_file(dir.path());
    assert!(file::is_octree_file(&path));
    let o = Octree::<u16>::open(&path).unwrap();
    assert!(o.decompress().data() == v.data());
    let e = Octree::<u8>::open(&path).err().expect("wrong voxel type");
    assert!(e.to_string().contains("u16"), "{e}");
}

#[test]
fn corrupted_and_truncated_files_give_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let (path, _) = built_file(dir.path());
    let good = std::fs::read(&path).unwrap();
    let layout = file::read_header(&path).unwrap();
    let body = file::HEADER_BYTES as u64;
    let bricks = body + layout.bricks_offset();
    let end = good.len() as u64;
    let bad = dir.path().join("bad.octree");
    let check = |bytes: &[u8], what: &str| {
        std::fs::write(&bad, bytes).unwrap();
        match Octree::<u16>::open(&bad) {
            Err(StructureError::Format { why, .. }) => {
                assert!(!why.is_empty(), "{what}");
                why
            }
            Err(e) => panic!("{what}: not a format error: {e}"),
            Ok(_) => panic!("{what}: opened"),
        }
    };
    // A flipped byte in every region: magic, version, fields, header CRC, nodes, bricks.
    for at in [
        0u64,
        8,
        12,
        20,
        60,
        92,
        116,
        144,
        body,
        body + 5,
        body + 30,
        bricks,
        end - 1,
    ] {
        let mut b = good.clone();
        b[at as usize] ^= 0x5a;
        let why = check(&b, &format!("byte {at}"));
        if at >= body {
            assert!(why.contains("checksum"), "byte {at}: {why}");
        }
    }
    // Truncated at every section boundary and inside.
    for len in [0u64, 7, 100, body - 1, body, body + 3, bricks, end - 1] {
        let why = check(&good[..len as usize], &format!("length {len}"));
        assert!(why.contains("bytes"), "length {len}: {why}");
    }
    // A body whose CRC was fixed up but whose child index is wrong: the validating pass.
    let mut b = good.clone();
    let o = body as usize;
    b[o] ^= 1; // `first` of the root
    let crc = crc32fast::hash(&b[file::HEADER_BYTES..]);
    b[116..120].copy_from_slice(&crc.to_le_bytes());
    let hcrc = crc32fast::hash(&b[..144]);
    b[144..148].copy_from_slice(&hcrc.to_le_bytes());
    let why = check(&b, "child index");
    assert!(why.contains("child index"), "{why}");
}

/// A LOD `L` hit is the hit of the volume subsampled with stride `2^L` (traced with the ray
/// scaled by `2^-L`): check against `reference` on that volume. Rays whose coarse cell sits
/// exactly on a node boundary may be ordered differently by rounding, so a few may differ.
#[test]
fn lod_hits_are_the_subsampled_volume_hits() {
    let v = Arc::new(
        Volume::<u16>::from_fn([45, 38, 51], |i, j, k| {
            let p = Vec3::new(i as f32, j as f32, k as f32);
            let a = (p - Vec3::new(20.0, 18.0, 25.0)).length();
            let b = (p * 0.3).sin().dot(Vec3::ONE);
            (a * 40.0 + b * 200.0).max(0.0) as u16
        })
        .unwrap(),
    );
    let q = Query::new(&[700.0, 1000.0]).unwrap();
    let mut o = Octree::build(v.clone()).unwrap();
    o.prepare(&q).unwrap();
    let rs = rays(v.dims(), 500, 11);
    for l in 1..=3u32 {
        let s = 1usize << l;
        let d = v.dims().map(|n| n.div_ceil(s));
        if d.iter().any(|&n| n < 2) {
            continue;
        }
        let sub =
            Arc::new(Volume::<u16>::from_fn(d, |i, j, k| v.get(i * s, j * s, k * s)).unwrap());
        let mut r = Reference::new(sub);
        r.prepare(&q).unwrap();
        o.set_lod(Lod::Level(l as u8)).unwrap();
        let (mut same, mut hits) = (0, 0);
        for ray in &rs {
            let sf = s as f32;
            let coarse = Ray::new(ray.origin / sf, ray.dir / sf, ray.t_min, ray.t_max);
            let want = r.intersect(&coarse, &mut NoStats);
            let got = o.intersect(ray, &mut NoStats);
            hits += want.hit().is_some() as u32;
            let ok = match (got, want) {
                (Outcome::Hit(a), Outcome::Hit(b)) => {
                    a.lod == l as u8
                        && a.t == b.t
                        && a.cell == b.cell
                        && a.iso_index == b.iso_index
                        && (a.normal - b.normal).length() < 1e-6
                }
                (Outcome::Miss, Outcome::Miss) => true,
                _ => false,
            };
            same += ok as u32;
        }
        assert!(hits > 100, "lod {l}: {hits} hits");
        assert!(
            same as usize >= rs.len() * 99 / 100,
            "lod {l}: {same} of {} rays agree",
            rs.len()
        );
    }
}
