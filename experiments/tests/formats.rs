//! Real users' data through the command line: signed and wide voxel types with iso-values in
//! the file's units, world placement for `--eye`/`--target`, raw files under other names and
//! with a header, files that are not what their name says, and the MetaImage and VTK formats.

use std::path::Path;

mod common;
use common::{assert_has, isoaccel, ok, text};

const N: usize = 24;
const C: f64 = 11.5;

/// A CT-like field in HU: -500 HU on the sphere of radius 9 around the centre, 400 - 100 r
/// inside (313 at the samples nearest the centre), -1000 HU (air) far out.
fn hu(i: usize, j: usize, k: usize) -> i16 {
    let r = ((i as f64 - C).powi(2) + (j as f64 - C).powi(2) + (k as f64 - C).powi(2)).sqrt();
    (400.0 - 100.0 * r).max(-1000.0).round() as i16
}

fn hu_samples() -> Vec<i16> {
    let mut v = Vec::new();
    for k in 0..N {
        for j in 0..N {
            for i in 0..N {
                v.push(hu(i, j, k));
            }
        }
    }
    v
}

/// An attached NRRD of signed 16-bit samples, with extra header lines.
fn write_ct_nrrd(path: &Path, extra: &str) {
    let mut h = format!(
        "NRRD0004\ntype: short\ndimension: 3\nsizes: {N} {N} {N}\nendian: little\nencoding: raw\n"
    );
    if !extra.is_empty() {
        h.push_str(extra);
        h.push('\n');
    }
    let mut b = (h + "\n").into_bytes();
    b.extend(hu_samples().iter().flat_map(|v| v.to_le_bytes()));
    std::fs::write(path, b).unwrap();
}

/// A new temporary folder holding the CT as `ct.nrrd`, with extra header lines.
fn folder_with_ct(extra: &str) -> tempfile::TempDir {
    let d = tempfile::tempdir().unwrap();
    write_ct_nrrd(&d.path().join("ct.nrrd"), extra);
    d
}

/// The hit count `render` prints (`..., N hits, ...`).
fn hit_count(render_out: &str) -> usize {
    render_out
        .split(", ")
        .find_map(|p| p.strip_suffix(" hits").and_then(|n| n.parse().ok()))
        .expect("a hit count")
}

fn hits_of(csv: &str) -> Vec<Vec<String>> {
    csv.lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

#[test]
fn a_signed_16_bit_ct_is_traced_at_a_negative_iso_in_hu() {
    let d = folder_with_ct("");
    // A ray along +x through the centre meets -500 HU at x = 11.5 - 9 = 2.5: t = 7.5.
    std::fs::write(
        d.path().join("rays.csv"),
        format!("ox,oy,oz,dx,dy,dz\n-5,{C},{C},1,0,0\n-5,-5,-5,-1,0,0\n"),
    )
    .unwrap();
    let out = isoaccel(
        d.path(),
        &[
            "hits", "--volume", "ct.nrrd", "--iso", "-500", "--rays", "rays.csv", "--out", "h.csv",
        ],
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    // -500 HU is inside the file's range: no out-of-range warning.
    assert!(
        !text(&out.stderr).contains("outside"),
        "{}",
        text(&out.stderr)
    );
    let csv = std::fs::read_to_string(d.path().join("h.csv")).unwrap();
    let rows = hits_of(&csv);
    assert_eq!(rows[0][1], "1", "{csv}");
    let t: f64 = rows[0][2].parse().unwrap();
    assert!((t - 7.5).abs() < 0.05, "t = {t}\n{csv}");
    assert_eq!(rows[1][1], "0", "{csv}");
    // The image: most of the sphere's silhouette hit.
    let out = ok(
        d.path(),
        &[
            "render", "--volume", "ct.nrrd", "--iso", "-500", "--image", "48x32", "--out", "ct.png",
        ],
    );
    assert!(out.contains("iso [-500.0]"), "{out}");
    assert!(hit_count(&out) > 50, "{out}");
    assert!(d.path().join("ct.png").exists());
    // An iso-value above the data (in HU) is warned about, in HU.
    let out = isoaccel(
        d.path(),
        &[
            "render", "--volume", "ct.nrrd", "--iso", "1000", "--image", "8x8", "--out", "x.png",
        ],
    );
    assert!(text(&out.stderr).contains("-1000"), "{}", text(&out.stderr));
}

#[test]
fn info_reports_the_file_type_range_in_file_units_and_placement() {
    let d = folder_with_ct(
        "space: left-posterior-superior\nspace origin: (-100,50.5,20)\nspace directions: (0.5,0,0) (0,0.5,0) (0,0,2)",
    );
    let out = ok(d.path(), &["info", "ct.nrrd"]);
    for w in [
        "voxel:    u16",
        "file type: i16 (stored as u16 = value + 32768 (exact))",
        "range:    -1000 .. 313 (in the file's units; stored 31768 .. 33081)",
        "origin:   -100 50.5 20",
        "axis k:   0 0 2",
        "axis-aligned",
        "spacing:  0.5 0.5 2",
    ] {
        assert!(out.contains(w), "`{w}` not in:\n{out}");
    }
    // A rotated placement is reported as such.
    write_ct_nrrd(
        &d.path().join("rot.nrrd"),
        "space origin: (0,0,0)\nspace directions: (0,1,0) (-1,0,0) (0,0,1)",
    );
    let out = ok(d.path(), &["info", "rot.nrrd"]);
    assert_has(&out, &["rotated", "voxel space"], "info rot.nrrd");
}

#[test]
fn eye_and_target_are_world_coordinates_of_a_placed_volume() {
    let d = tempfile::tempdir().unwrap();
    write_ct_nrrd(&d.path().join("plain.nrrd"), "");
    write_ct_nrrd(
        &d.path().join("placed.nrrd"),
        "space origin: (100,200,300)\nspace directions: (1,0,0) (0,1,0) (0,0,1)",
    );
    let render = |file: &str, eye: &str, target: &str, png: &str| {
        ok(
            d.path(),
            &[
                "render", "--volume", file, "--iso", "-500", "--image", "40x30", "--eye", eye,
                "--target", target, "--out", png,
            ],
        )
    };
    render("plain.nrrd", "11.5,11.5,-40", "11.5,11.5,11.5", "a.png");
    render(
        "placed.nrrd",
        "111.5,211.5,260",
        "111.5,211.5,311.5",
        "b.png",
    );
    let a = std::fs::read(d.path().join("a.png")).unwrap();
    let b = std::fs::read(d.path().join("b.png")).unwrap();
    assert!(
        a == b,
        "the same view in world coordinates gives another image"
    );
    // The plain volume's coordinates on the placed one look past it: another image.
    render("placed.nrrd", "11.5,11.5,-40", "11.5,11.5,11.5", "c.png");
    assert!(std::fs::read(d.path().join("c.png")).unwrap() != a);
}

#[test]
fn a_structure_file_keeps_its_volumes_file_type_and_placement() {
    // Built from a placed i16 CT, every structure file is traced at the same HU iso-value and
    // world eye as the volume itself: the same image, byte for byte, and `info` says so.
    let d = folder_with_ct(
        "space origin: (100,200,300)\nspace directions: (0.5,0,0) (0,0.5,0) (0,0,2)",
    );
    // A structure file is traced with its own structure; the volume with `kdtree`.
    let render = |input: &str, png: &str, structure: &[&str]| {
        let mut args = vec![
            "render",
            "--volume",
            input,
            "--iso",
            "-500",
            "--image",
            "40x30",
            "--eye",
            "80,205.75,323",
            "--target",
            "105.75,205.75,323",
            "--out",
            png,
        ];
        args.extend_from_slice(structure);
        hit_count(&ok(d.path(), &args))
    };
    let want_hits = render("ct.nrrd", "v.png", &["--structure", "kdtree"]);
    let want = std::fs::read(d.path().join("v.png")).unwrap();
    assert!(want_hits > 50, "{want_hits} hits");
    for name in structures::catalog::with_files() {
        let file = format!("ct.{name}");
        ok(
            d.path(),
            &["build", name, "--volume", "ct.nrrd", "--out", &file],
        );
        let info = ok(d.path(), &["info", &file]);
        assert_has(
            &info,
            &[
                "file type:  i16 (stored as u16 = value + 32768 (exact))",
                "origin:     100 200 300",
                "axis k:     0 0 2",
            ],
            name,
        );
        let png = format!("{name}.png");
        assert_eq!(render(&file, &png, &[]), want_hits, "{name}");
        if structures::catalog::find(name).unwrap().exact {
            let got = std::fs::read(d.path().join(&png)).unwrap();
            assert!(
                got == want,
                "{name}: its file renders another image than the volume"
            );
        }
    }
}

#[test]
fn a_text_file_named_nii_is_not_a_nifti_file() {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(
        d.path().join("notes.nii"),
        "these are my notes, not an image\n",
    )
    .unwrap();
    std::fs::write(d.path().join("notes.nii.gz"), "plain text again\n").unwrap();
    for f in ["notes.nii", "notes.nii.gz"] {
        let out = isoaccel(d.path(), &["info", f]);
        assert_eq!(out.status.code(), Some(1));
        let e = text(&out.stderr);
        assert!(e.contains("not a NIfTI file") && e.contains(f), "{e}");
        assert!(!e.contains("truncated"), "{e}");
    }
    std::fs::write(d.path().join("notes.mha"), "\u{0}\u{1}binary").unwrap();
    let e = text(&isoaccel(d.path(), &["info", "notes.mha"]).stderr);
    assert!(e.contains("not a MetaImage file"), "{e}");
    std::fs::write(d.path().join("notes.vtk"), "hello\n").unwrap();
    let e = text(&isoaccel(d.path(), &["info", "notes.vtk"]).stderr);
    assert!(e.contains("not a VTK file"), "{e}");
}

#[test]
fn bin_and_dat_raw_files_take_dims_voxel_header_skip_and_spacing() {
    let d = tempfile::tempdir().unwrap();
    let mut b = b"SOME VENDOR HEADER OF 32 BYTES..".to_vec();
    assert_eq!(b.len(), 32);
    b.extend(hu_samples().iter().flat_map(|v| v.to_be_bytes()));
    std::fs::write(d.path().join("ct.bin"), &b).unwrap();
    std::fs::write(d.path().join("ct.dat"), &b).unwrap();
    // The layout of both files: big-endian i16 samples after a 32-byte header.
    const LAYOUT: [&str; 7] = [
        "--dims",
        "24,24,24",
        "--voxel",
        "i16",
        "--big-endian",
        "--header-skip",
        "32",
    ];
    for f in ["ct.bin", "ct.dat"] {
        let out = ok(
            d.path(),
            &[&["info", f][..], &LAYOUT, &["--spacing", "0.5,0.5,1.25"]].concat(),
        );
        assert!(out.contains("range:    -1000 .. 313"), "{out}");
        assert!(out.contains("spacing:  0.5 0.5 1.25"), "{out}");
    }
    // Rendered at a negative iso-value from the raw file too.
    let render = [
        "render", "--volume", "ct.bin", "--iso", "-500", "--image", "16x16",
    ];
    let out = ok(
        d.path(),
        &[&render[..], &LAYOUT, &["--out", "r.png"]].concat(),
    );
    assert!(!out.contains(" 0 hits"), "{out}");
    // Without the skip the sizes do not match; without --dims it says what it needs.
    let e = text(
        &isoaccel(
            d.path(),
            &["info", "ct.bin", "--dims", "24,24,24", "--voxel", "i16"],
        )
        .stderr,
    );
    assert!(e.contains("ct.bin") && e.contains("needs"), "{e}");
    let e = text(&isoaccel(d.path(), &["info", "ct.dat"]).stderr);
    assert!(e.contains("--dims") && e.contains(".bin"), "{e}");
    // A header-skip on a file with a header of its own is refused.
    write_ct_nrrd(&d.path().join("ct.nrrd"), "");
    let e = text(&isoaccel(d.path(), &["info", "ct.nrrd", "--header-skip", "4"]).stderr);
    assert_has(&e, &["--header-skip", "raw files"], "info --header-skip");
}

#[test]
fn metaimage_is_generated_read_and_rendered() {
    let d = tempfile::tempdir().unwrap();
    ok(
        d.path(),
        &[
            "generate", "rm", "--size", "16", "--voxel", "u16", "--out", "rm.mha",
        ],
    );
    ok(
        d.path(),
        &[
            "generate", "rm", "--size", "16", "--voxel", "u16", "--out", "rm.nrrd",
        ],
    );
    ok(
        d.path(),
        &[
            "generate", "rm", "--size", "16", "--voxel", "u16", "--out", "rm.mhd",
        ],
    );
    assert!(d.path().join("rm.raw").exists());
    let mha = ok(d.path(), &["info", "rm.mha"]);
    let nrrd = ok(d.path(), &["info", "rm.nrrd"]);
    let mhd = ok(d.path(), &["info", "rm.mhd"]);
    assert_has(&mha, &["16 × 16 × 16", "voxel:    u16"], "info rm.mha");
    // The same samples: the same range and histogram.
    let tail = |s: &str| {
        s.lines()
            .skip_while(|l| !l.starts_with("range"))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(tail(&mha), tail(&nrrd));
    assert_eq!(tail(&mhd), tail(&nrrd));
    ok(
        d.path(),
        &[
            "render", "--volume", "rm.mha", "--iso", "4000", "--image", "16x16", "--out", "m.png",
        ],
    );
}

#[test]
fn vtk_legacy_and_xml_image_data_are_read() {
    let d = tempfile::tempdir().unwrap();
    let samples = hu_samples();
    let mut legacy = format!(
        "# vtk DataFile Version 3.0\nct\nBINARY\nDATASET STRUCTURED_POINTS\nDIMENSIONS {N} {N} {N}\n\
         SPACING 1 1 1\nORIGIN 5 6 7\nPOINT_DATA {}\nSCALARS hu short 1\nLOOKUP_TABLE default\n",
        N * N * N
    )
    .into_bytes();
    legacy.extend(samples.iter().flat_map(|v| v.to_be_bytes()));
    legacy.push(b'\n');
    std::fs::write(d.path().join("ct.vtk"), legacy).unwrap();
    let mut xml = format!(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n\
         <ImageData WholeExtent=\"0 {m} 0 {m} 0 {m}\" Origin=\"5 6 7\" Spacing=\"1 1 1\">\n<Piece Extent=\"0 {m} 0 {m} 0 {m}\">\n\
         <PointData Scalars=\"hu\">\n<DataArray type=\"Int16\" Name=\"hu\" format=\"appended\" offset=\"0\"/>\n\
         </PointData>\n</Piece>\n</ImageData>\n<AppendedData encoding=\"raw\">\n_",
        m = N - 1
    )
    .into_bytes();
    xml.extend_from_slice(&((samples.len() * 2) as u64).to_le_bytes());
    xml.extend(samples.iter().flat_map(|v| v.to_le_bytes()));
    xml.extend_from_slice(b"\n</AppendedData>\n</VTKFile>\n");
    std::fs::write(d.path().join("ct.vti"), xml).unwrap();
    for f in ["ct.vtk", "ct.vti"] {
        let out = ok(d.path(), &["info", f]);
        let words = [
            "24 × 24 × 24",
            "file type: i16",
            "range:    -1000 .. 313",
            "origin:   5 6 7",
        ];
        assert_has(&out, &words, f);
    }
    let out = ok(
        d.path(),
        &[
            "render", "--volume", "ct.vti", "--iso", "-500", "--image", "16x16", "--out", "v.png",
        ],
    );
    assert!(!out.contains(" 0 hits"), "{out}");
}
