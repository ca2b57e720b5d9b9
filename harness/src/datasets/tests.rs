use super::*;
use structures::volume::nrrd::ATTACHED_HEADER_BYTES;

const NAMES: [&str; 6] = [
    "sphere",
    "marschner-lobb",
    "gyroid",
    "rm",
    "rm-plateau",
    "attractor",
];

/// Little-endian bytes of a volume's samples.
fn bytes_of(v: &AnyVolume) -> Vec<u8> {
    structures::with_volume!(v, vol => {
        let s = vol.data();
        let size = vol.byte_len() as usize / s.len();
        let mut out = vec![0u8; s.len() * size];
        for (x, o) in s.iter().zip(out.chunks_exact_mut(size)) {
            x.write_le(o);
        }
        out
    })
}

fn f32_data(v: &AnyVolume) -> &[f32] {
    match v {
        AnyVolume::F32(v) => v.data(),
        _ => panic!("expected an f32 volume"),
    }
}

fn u8_data(v: &AnyVolume) -> &[u8] {
    match v {
        AnyVolume::U8(v) => v.data(),
        _ => panic!("expected a u8 volume"),
    }
}

/// Data set `name` as an `n`³ u8 volume.
fn u8_cube(name: &str, n: usize, seed: u64) -> Volume<u8> {
    match generate(name, [n, n, n], seed, VoxelType::U8).unwrap() {
        AnyVolume::U8(v) => v,
        _ => panic!("expected a u8 volume"),
    }
}

#[test]
fn every_dataset_is_deterministic_and_the_noisy_ones_depend_on_seed() {
    let dims = [23, 19, 17];
    for name in NAMES {
        for voxel in VoxelType::ALL {
            let a = generate(name, dims, 5, voxel).unwrap();
            let b = generate(name, dims, 5, voxel).unwrap();
            assert_eq!(a.dims(), dims);
            assert_eq!(a.voxel_type(), voxel);
            assert_eq!(
                bytes_of(&a),
                bytes_of(&b),
                "{name} {voxel} differs between runs"
            );
        }
    }
    for name in ["rm", "rm-plateau", "attractor"] {
        let a = generate(name, [40, 40, 40], 1, VoxelType::U8).unwrap();
        let b = generate(name, [40, 40, 40], 2, VoxelType::U8).unwrap();
        assert_ne!(bytes_of(&a), bytes_of(&b), "{name}: the seed has no effect");
    }
}

#[test]
fn samples_do_not_depend_on_thread_count() {
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    // 48 × 45 × 41 samples: many spans, spans crossing row ends.
    let dims = [48, 45, 41];
    for name in NAMES {
        for voxel in [VoxelType::U8, VoxelType::F32] {
            let a = one.install(|| generate(name, dims, 11, voxel).unwrap());
            let b = two.install(|| generate(name, dims, 11, voxel).unwrap());
            assert_eq!(bytes_of(&a), bytes_of(&b), "{name} {voxel}: 1 vs 2 threads");
        }
    }
}

#[test]
fn slabs_are_whole_spans_at_most_an_eighth_and_at_most_slab_bytes() {
    // 37×29×23 = 24,679 samples: an eighth is under a span, so one span a slab.
    assert_eq!(slab_samples(37 * 29 * 23, 1), SPAN);
    // 2^20 samples: an eighth, 32 spans.
    assert_eq!(slab_samples(1 << 20, 4), 1 << 17);
    // 2048³ samples: the byte bound, for every voxel size.
    for size in [1, 2, 4] {
        assert_eq!(slab_samples(1 << 33, size) * size, SLAB_BYTES);
    }
    // Not a whole span: rounded down to one.
    assert_eq!(slab_samples(10 * SPAN + 7, 1), SPAN);
}

#[test]
fn streamed_file_matches_in_memory_volume() {
    let dir = tempfile::tempdir().unwrap();
    // One-span slabs (see the test above): ⌈24,679 / 4096⌉ = 7 slabs, the last of 103 samples.
    let dims = [37, 29, 23];
    for name in NAMES {
        for voxel in VoxelType::ALL {
            let path = dir.path().join(format!("{name}-{voxel}.nrrd"));
            // Slabs of one span (an eighth of the volume is less): seven slabs through the
            // writer thread, a short last one.
            let report = generate_to_file(name, dims, 3, voxel, &path, &Progress::none()).unwrap();
            let file = std::fs::read(&path).unwrap();
            let n = dims.iter().product::<usize>();
            assert_eq!(file.len(), ATTACHED_HEADER_BYTES + n * voxel.size());
            assert_eq!(report.bytes, file.len() as u64);
            assert!(report.seconds > 0.0 && report.mb_per_s > 0.0);
            let header = std::str::from_utf8(&file[..200]).unwrap();
            assert!(header.starts_with("NRRD0004\n"), "{header}");
            assert!(header.contains("sizes: 37 29 23\n"), "{header}");
            let want = generate(name, dims, 3, voxel).unwrap();
            assert!(
                file[ATTACHED_HEADER_BYTES..] == bytes_of(&want)[..],
                "{name} {voxel}: streamed samples differ from in-memory ones"
            );
            // No temporary file is left behind.
            assert!(!temp_name(&path).exists());
        }
    }
    // The default slab size and the detached-header layout.
    let path = dir.path().join("rm.nhdr");
    generate_to_file("rm", dims, 3, VoxelType::U16, &path, &Progress::none()).unwrap();
    let raw = std::fs::read(path.with_extension("raw")).unwrap();
    let want = generate("rm", dims, 3, VoxelType::U16).unwrap();
    assert_eq!(raw, bytes_of(&want));
    let header = std::fs::read_to_string(&path).unwrap();
    assert!(header.contains("data file: rm.raw"), "{header}");
}

#[test]
fn values_lie_in_range_and_types_map_consistently() {
    let dims = [41, 37, 33];
    for name in NAMES {
        let d = info(name).unwrap();
        let [lo, hi] = d.range;
        let f = generate(name, dims, 9, VoxelType::F32).unwrap();
        let u8v = generate(name, dims, 9, VoxelType::U8).unwrap();
        let u16v = generate(name, dims, 9, VoxelType::U16).unwrap();
        let (AnyVolume::U8(b), AnyVolume::U16(w)) = (&u8v, &u16v) else {
            panic!("wrong types");
        };
        let fv = f32_data(&f);
        let (fmin, fmax) = f.value_range_f32();
        assert!(
            fmin >= lo && fmax <= hi,
            "{name}: f32 values {fmin}..{fmax} outside {lo}..{hi}"
        );
        for (n, &v) in fv.iter().enumerate() {
            let t = (v - lo) * (1.0 / (hi - lo));
            assert_eq!(
                b.data()[n],
                (t * 255.0).round() as u8,
                "{name} u8 sample {n}"
            );
            assert_eq!(
                w.data()[n],
                (t * 65535.0).round() as u16,
                "{name} u16 sample {n}"
            );
        }
        // The default iso-value is crossed in every type, and mapped consistently.
        for (vol, voxel) in [
            (&f, VoxelType::F32),
            (&u8v, VoxelType::U8),
            (&u16v, VoxelType::U16),
        ] {
            let iso = default_iso(name, voxel);
            let (a, z) = vol.value_range_f32();
            assert!(
                a < iso && iso < z,
                "{name} {voxel}: iso {iso} outside {a}..{z}"
            );
        }
        assert_eq!(default_iso(name, d.default_type), d.default_iso, "{name}");
        assert_eq!(default_iso(name, VoxelType::F32), d.natural_iso, "{name}");
    }
    assert_eq!(default_iso("rm", VoxelType::U16), 16.0 * 257.0);
    assert_eq!(default_iso("sphere", VoxelType::U8), 102.0);
    // Known values of the analytic fields, at the centre of an odd-sized grid.
    let c = 16;
    let ml = generate("marschner-lobb", [33, 33, 33], 0, VoxelType::F32).unwrap();
    let AnyVolume::F32(ml) = ml else {
        unreachable!()
    };
    assert!(
        (ml.get(c, c, c) - 0.6).abs() < 1e-6,
        "ML(0,0,0) = {}",
        ml.get(c, c, c)
    );
    let g = generate("gyroid", [33, 33, 33], 0, VoxelType::F32).unwrap();
    let AnyVolume::F32(g) = g else { unreachable!() };
    assert_eq!(g.get(0, 0, 0), 0.0);
    // A quarter period along x, with y = z = 0: sin(π/2)·cos 0 = 1 (4 periods over 32 voxels).
    assert!((g.get(2, 0, 0) - 1.0).abs() < 1e-6, "{}", g.get(2, 0, 0));
}

#[test]
fn sphere_centre_and_corner() {
    let dims = [33, 33, 33];
    let f = generate("sphere", dims, 0, VoxelType::F32).unwrap();
    let AnyVolume::F32(f) = f else { unreachable!() };
    assert_eq!(f.get(16, 16, 16), 0.0);
    assert!((f.get(0, 0, 0) - 3f32.sqrt()).abs() < 1e-6);
    assert!((f.get(32, 0, 16) - 2f32.sqrt()).abs() < 1e-6);
    // A face centre is at distance 1 (radius 16 voxels).
    assert!((f.get(16, 16, 0) - 1.0).abs() < 1e-6);
    let iso = default_iso("sphere", VoxelType::F32);
    assert!(f.get(16, 16, 16) < iso && iso < f.get(0, 0, 0));
    let b = generate("sphere", dims, 0, VoxelType::U8).unwrap();
    let AnyVolume::U8(b) = b else { unreachable!() };
    assert_eq!(b.get(16, 16, 16), 0);
    assert_eq!(b.get(32, 32, 32), (3f32.sqrt() / 2.0 * 255.0).round() as u8);
    // Along an axis the iso crossing is at radius 0.8 × 16 = 12.8 voxels.
    let iso8 = default_iso("sphere", VoxelType::U8);
    assert!((b.get(16 + 12, 16, 16) as f32) < iso8 && (b.get(16 + 13, 16, 16) as f32) > iso8);
    // The seed does not matter for analytic fields.
    let b2 = generate("sphere", dims, 99, VoxelType::U8).unwrap();
    assert_eq!(bytes_of(&AnyVolume::U8(b)), bytes_of(&b2));
}

#[test]
fn rm_plateau_iso16_surface_spans_volume_and_is_not_flat() {
    let n = 64;
    let v = u8_cube("rm-plateau", n, 1);
    let at = |i: usize, j: usize, k: usize| v.get(i, j, k);
    let (mut both, mut heights) = (0, Vec::new());
    for j in 0..n {
        for i in 0..n {
            let below = (0..n).any(|k| at(i, j, k) < 16);
            let above = (0..n).any(|k| at(i, j, k) >= 16);
            if below && above {
                both += 1;
            }
            // Lowest sample at or above the iso-value: where the column first enters heavy fluid.
            if let Some(k) = (0..n).find(|&k| at(i, j, k) >= 16) {
                heights.push(k as f64);
            }
        }
    }
    assert!(
        both * 10 >= n * n * 9,
        "only {both} of {} columns cross iso 16",
        n * n
    );
    let mean = heights.iter().sum::<f64>() / heights.len() as f64;
    let sd =
        (heights.iter().map(|h| (h - mean).powi(2)).sum::<f64>() / heights.len() as f64).sqrt();
    let (hmin, hmax) = heights
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &h| (a.min(h), b.max(h)));
    assert!(sd >= 2.0, "crossing height sd {sd:.2}: nearly flat");
    assert!(
        hmax - hmin >= 8.0,
        "crossing heights {hmin}..{hmax}: nearly flat"
    );
    // Pure fluid at top and bottom, interface in between.
    assert!((0..n)
        .all(|i| at(i, 5, 0) == rm_plateau::LIGHT as u8
            && at(i, 5, n - 1) == rm_plateau::HEAVY as u8));
    // A detailed surface: far more cells straddle iso 16 than the n² of a flat plane.
    let mut cells = 0;
    for k in 0..n - 1 {
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let c = [
                    at(i, j, k),
                    at(i + 1, j, k),
                    at(i, j + 1, k),
                    at(i + 1, j + 1, k),
                    at(i, j, k + 1),
                    at(i + 1, j, k + 1),
                    at(i, j + 1, k + 1),
                    at(i + 1, j + 1, k + 1),
                ];
                if c.iter().any(|&x| x < 16) && c.iter().any(|&x| x >= 16) {
                    cells += 1;
                }
            }
        }
    }
    assert!(
        cells >= 3 * (n - 1) * (n - 1),
        "only {cells} cells on the surface"
    );
}

#[test]
fn rm_plateau_uses_octaves_down_to_two_voxels() {
    // Six base periods over 1023 voxels: 170.5, 85.3, …, 2.66 → 7 octaves.
    assert_eq!(
        rm_plateau::RmPlateau::new([1024, 1024, 1024], 0).octave_count(),
        7
    );
    assert_eq!(
        rm_plateau::RmPlateau::new([64, 64, 64], 0).octave_count(),
        3
    );
    for n in [32, 64, 100, 256, 1024, 2048, 4096] {
        let w = rm_plateau::RmPlateau::new([n, n, n], 0).finest_wavelength();
        assert!((1.9..3.8).contains(&w), "{n}: finest wavelength {w}");
    }
}

#[test]
fn attractor_regions_all_hold_tubes() {
    let n = 64;
    let v = generate("attractor", [n, n, n], 1, VoxelType::U8).unwrap();
    let d = u8_data(&v);
    let ext = (n - 1) as f64;
    for system in attractor::System::ALL {
        let r = system.region();
        let range = |a: usize| {
            let lo = (r[a][0] * ext).ceil() as usize;
            let hi = ((r[a][1] * ext).floor() as usize).min(n - 1);
            lo..=hi
        };
        let mut above = 0;
        for k in range(2) {
            for j in range(1) {
                for i in range(0) {
                    if d[i + n * (j + n * k)] > 25 {
                        above += 1;
                    }
                }
            }
        }
        assert!(above > 500, "{system:?}: only {above} voxels above 25");
    }
    // Most of the volume is empty space around the tubes.
    let empty = d.iter().filter(|&&x| x == 0).count();
    assert!(empty * 2 > d.len(), "{empty} of {} voxels empty", d.len());
}

#[test]
fn attractor_point_count_is_bounded_for_any_size() {
    let small = attractor::Attractor::new([64, 64, 64], 0);
    let mid = attractor::Attractor::new([512, 512, 512], 0);
    let big = attractor::Attractor::new([2048, 2048, 2048], 0);
    let huge = attractor::Attractor::new([8192, 8192, 8192], 0);
    assert!(small.point_count() < mid.point_count());
    assert!(big.sigma() > 1.0 && huge.sigma() > big.sigma());
    for a in [&small, &mid, &big, &huge] {
        eprintln!(
            "attractor points: {} (sigma {})",
            a.point_count(),
            a.sigma()
        );
        assert!(a.point_count() <= 1_000_000, "{} points", a.point_count());
    }
}

#[test]
fn unknown_name_lists_known_names() {
    let err = generate("nope", [8, 8, 8], 0, VoxelType::U8).unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, DatasetError::UnknownName { .. }));
    for name in NAMES {
        assert!(msg.contains(name), "{msg}");
    }
    assert!(info("nope").is_err());
    let names: Vec<_> = datasets().iter().map(|d| d.name).collect();
    assert_eq!(names, NAMES);
}

#[test]
fn bad_dims_are_an_error() {
    let err = generate("gyroid", [1, 8, 8], 0, VoxelType::U8).unwrap_err();
    assert!(matches!(err, DatasetError::BadDims { .. }), "{err}");
    assert!(err.to_string().contains("gyroid"), "{err}");
    let dir = tempfile::tempdir().unwrap();
    let err = generate_to_file(
        "rm",
        [8, 0, 8],
        0,
        VoxelType::U8,
        &dir.path().join("x.nrrd"),
        &Progress::none(),
    )
    .unwrap_err();
    assert!(matches!(err, DatasetError::BadDims { .. }), "{err}");
}

/// FNV-1a of a volume's little-endian sample bytes.
fn fnv(v: &AnyVolume) -> u64 {
    bytes_of(v).iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

#[test]
fn rm_plateau_is_the_earlier_rm_sample_for_sample() {
    // Hashes of the field called `rm` before the turbulent one took the name (commit d9f1f02).
    for (dims, seed, voxel, want) in [
        ([48, 45, 41], 7, VoxelType::U8, 0xd2ae_7153_fb24_abd2u64),
        ([48, 45, 41], 7, VoxelType::F32, 0x09bf_6189_3a32_7a04),
        ([64, 64, 64], 1, VoxelType::U8, 0x060f_5bdb_752c_8409),
        ([64, 64, 64], 1, VoxelType::F32, 0x09a3_ec4f_0dd4_85fb),
    ] {
        let v = generate("rm-plateau", dims, seed, voxel).unwrap();
        assert_eq!(fnv(&v), want, "rm-plateau {dims:?} seed {seed} {voxel}");
    }
    // The new field is another one.
    let a = generate("rm", [48, 45, 41], 7, VoxelType::U8).unwrap();
    assert_ne!(fnv(&a), 0xd2ae_7153_fb24_abd2);
}

#[test]
fn rm_has_no_constant_8_cubed_block() {
    let n = 64;
    for seed in [1, 2] {
        let v = u8_cube("rm", n, seed);
        let at = |i: usize, j: usize, k: usize| v.get(i, j, k);
        // The blocks of the 8³ lattice (an 8³ window off the lattice far from the layer may
        // be constant: see the module docs of `rm`).
        let mut blocks = 0;
        for bk in (0..n).step_by(8) {
            for bj in (0..n).step_by(8) {
                for bi in (0..n).step_by(8) {
                    let first = at(bi, bj, bk);
                    let constant = (bk..bk + 8)
                        .all(|k| (bj..bj + 8).all(|j| (bi..bi + 8).all(|i| at(i, j, k) == first)));
                    assert!(
                        !constant,
                        "seed {seed}: 8³ block at {:?} is all {first}",
                        [bi, bj, bk]
                    );
                    blocks += 1;
                }
            }
        }
        assert_eq!(blocks, 512);
        // The floor never reaches the default iso-value in the light fluid: the bottom layer is
        // light (below 16) but where a spike reaches it, the top layer heavy, and neither is
        // one value.
        let bottom: Vec<u8> = (0..n * n).map(|c| at(c % n, c / n, 0)).collect();
        let top: Vec<u8> = (0..n * n).map(|c| at(c % n, c / n, n - 1)).collect();
        let light = bottom.iter().filter(|&&x| x < 16).count();
        assert!(
            light * 20 >= n * n * 19,
            "seed {seed}: {light} light at the bottom"
        );
        assert!(top.iter().all(|&x| x > 200), "seed {seed}: top not heavy");
        for layer in [&bottom, &top] {
            let (lo, hi) = (layer.iter().min().unwrap(), layer.iter().max().unwrap());
            assert!(hi - lo >= 2, "seed {seed}: floor range {lo}..{hi}");
        }
    }
}

#[test]
fn rm_iso16_surface_covers_the_mixing_layer() {
    let n = 64;
    let v = u8_cube("rm", n, 1);
    let at = |i: usize, j: usize, k: usize| v.get(i, j, k);
    let iso = default_iso("rm", VoxelType::U8);
    assert_eq!(iso, 16.0);
    let (mut crossings, mut crossing_columns) = (0usize, 0usize);
    let (mut kmin, mut kmax) = (n, 0);
    for j in 0..n {
        for i in 0..n {
            let mut c = 0;
            for k in 1..n {
                let (a, b) = (at(i, j, k - 1) as f32 >= iso, at(i, j, k) as f32 >= iso);
                if a != b {
                    c += 1;
                    kmin = kmin.min(k);
                    kmax = kmax.max(k);
                }
            }
            crossings += c;
            crossing_columns += (c > 0) as usize;
        }
    }
    let per_column = crossings as f64 / (n * n) as f64;
    assert_eq!(crossing_columns, n * n, "every column crosses iso 16");
    assert!(
        per_column > 1.5,
        "{per_column:.2} crossings per column: a height field, not a mixing layer"
    );
    // The surface spans a thick layer, not a sheet.
    assert!(kmax - kmin >= n / 3, "crossings only in z {kmin}..{kmax}");
    // Far more cells straddle iso 16 than the n² of a flat plane.
    let mut cells = 0;
    for k in 0..n - 1 {
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let mut below = false;
                let mut above = false;
                for c in 0..8 {
                    let x = at(i + (c & 1), j + ((c >> 1) & 1), k + (c >> 2)) as f32;
                    below |= x < iso;
                    above |= x >= iso;
                }
                cells += (below && above) as usize;
            }
        }
    }
    assert!(
        cells >= 4 * (n - 1) * (n - 1),
        "only {cells} cells on the surface"
    );
    // Between the fluids: values between the two plateaus exist (diffuse mixing), and the
    // mixed region holds fine structure (many distinct values).
    let mut seen = [false; 256];
    for &x in v.data() {
        seen[x as usize] = true;
    }
    let distinct = seen.iter().filter(|&&s| s).count();
    assert!(distinct > 150, "only {distinct} distinct values");
}

#[test]
fn rm_perturbation_has_long_and_short_parts() {
    let big = rm::Rm::new([2048, 2048, 1920], 0);
    // λ₀ = 2047/4 ≈ 512 down to 2 voxels: 9 octaves; the short band 2047/48..2047/12 voxels.
    assert_eq!(big.octave_count(), 9);
    let short = big.short_wavelengths();
    assert!(!short.is_empty(), "no short-wavelength octave");
    for w in &short {
        assert!((2047.0 / 48.0..=2047.0 / 12.0).contains(w), "{w}");
    }
    // The transition widens with the volume, at least MIN_TRANSITION voxels.
    assert_eq!(
        rm::Rm::new([64, 64, 64], 0).transition(),
        rm::MIN_TRANSITION
    );
    assert!((big.transition() - rm::TRANSITION * 1919.0).abs() < 1e-3);
    assert!((big.centre() - rm::CENTRE * 1919.0).abs() < 1e-3);
    // The fluctuations cannot carry a value outside the two fluids' (see the module docs).
    // (Checked at compile time: the constants cannot drift past the bounds the docs state.)
    const {
        assert!(rm::FLUCTUATION <= (rm::HEAVY - rm::LIGHT) / 4.0);
        assert!(rm::LIGHT + rm::FLOOR_NEAR + rm::SPECKLE < 12.0);
        assert!(rm::HEAVY + rm::FLOOR_NEAR + rm::SPECKLE <= 255.0);
    }
}
