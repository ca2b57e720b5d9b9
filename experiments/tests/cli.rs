//! Integration tests of the `isoaccel` command line: they run the built binary on small volumes
//! (16³–24³) and small images (32x24) in temporary folders.

use std::path::{Path, PathBuf};
use std::process::Command;
use structures::Tracing;

use tempfile::TempDir;

mod common;
use common::{args, folder_with, isoaccel, text};

const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'];

/// Run a command that must succeed (and leave no temporary file); returns its stdout.
fn ok(dir: &Path, args: &[&str]) -> String {
    let stdout = common::ok(dir, args);
    no_temp_files(dir);
    stdout
}

/// Run a command that must fail cleanly; returns its error line (or clap's whole message). The
/// exit code is 1 (our own errors) or 2 (clap's), never a panic's; the error is
/// `isoaccel: error: ...` on one line, or clap's message starting `error:`; no temporary file
/// is left behind.
fn fail(dir: &Path, args: &[&str]) -> String {
    let out = isoaccel(dir, args);
    let stderr = text(&out.stderr);
    let code = out.status.code();
    assert!(
        code == Some(1) || code == Some(2),
        "isoaccel {args:?} should fail with exit code 1 or 2, got {:?}:\n{stderr}",
        out.status
    );
    assert!(!stderr.contains("panicked"), "{args:?} panicked:\n{stderr}");
    no_temp_files(dir);
    if code == Some(1) {
        let lines: Vec<&str> = stderr.lines().collect();
        assert_eq!(
            lines.len(),
            1,
            "{args:?}: want one error line, got:\n{stderr}"
        );
        assert!(
            lines[0].starts_with("isoaccel: error: "),
            "{args:?}: unexpected error line: {stderr}"
        );
        lines[0].to_string()
    } else {
        // clap's message: `error: ...` with the details (e.g. the missing arguments) below.
        assert!(stderr.starts_with("error:"), "{args:?}: {stderr}");
        stderr
    }
}

/// Fail and name the problem: the error line contains every one of `words`.
fn fail_with(dir: &Path, args: &[&str], words: &[&str]) -> String {
    let line = fail(dir, args);
    for w in words {
        assert!(
            line.contains(w),
            "{args:?}: error `{line}` does not mention `{w}`"
        );
    }
    line
}

/// No `*.tmp-*` file anywhere under `dir`.
fn no_temp_files(dir: &Path) {
    fn walk(dir: &Path) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            assert!(
                !name.contains(".tmp-"),
                "temporary file left behind: {}",
                p.display()
            );
            if p.is_dir() {
                walk(&p);
            }
        }
    }
    walk(dir);
}

/// [`ok`] for a command line, split with [`args`].
fn ok_line(dir: &Path, line: &str) -> String {
    ok(dir, &args(line))
}

/// Run each command line of `cases` with [`fail_with`]: each must fail, naming its words.
fn fail_each(dir: &Path, cases: &[(&str, &[&str])]) {
    for (line, words) in cases {
        fail_with(dir, &args(line), words);
    }
}

fn tmp() -> TempDir {
    tempfile::tempdir().unwrap()
}

/// Generate data set `name` as `file` in `dir` with extra arguments.
fn generate(dir: &Path, name: &str, file: &str, extra: &[&str]) -> PathBuf {
    let mut args = vec!["generate", name, "--out", file];
    args.extend_from_slice(extra);
    ok(dir, &args);
    let path = dir.join(file);
    assert!(path.is_file(), "{} was not written", path.display());
    path
}

/// Check a PNG file: the signature, a plausible size, and that it decodes to `w`×`h`.
fn check_png(path: &Path, w: u32, h: u32) -> image::RgbImage {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        bytes.len() > 100,
        "{}: only {} bytes",
        path.display(),
        bytes.len()
    );
    assert_eq!(bytes[..8], PNG_SIGNATURE, "{}: not a PNG", path.display());
    let img = image::load_from_memory_with_format(&bytes, image::ImageFormat::Png)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgb8();
    assert_eq!(img.dimensions(), (w, h), "{}", path.display());
    img
}

// ---------------------------------------------------------------------------------------------
// generate and info

#[test]
fn generate_every_data_set_and_info_reads_it() {
    let d = tmp();
    let dir = d.path();
    for (name, voxel) in [
        ("sphere", "f32"),
        ("marschner-lobb", "f32"),
        ("gyroid", "f32"),
        ("rm", "u8"),
        ("attractor", "u8"),
    ] {
        let file = format!("{name}.nrrd");
        generate(dir, name, &file, &["--size", "16"]);
        let info = ok(dir, &["info", &file]);
        assert!(info.contains("dims:     16 × 16 × 16"), "{name}:\n{info}");
        assert!(
            info.contains(&format!("voxel:    {voxel} ")),
            "{name}:\n{info}"
        );
        assert!(info.contains("histogram"), "{name}:\n{info}");
    }
}

#[test]
fn generate_voxel_type_dims_and_detached_header() {
    let d = tmp();
    let dir = d.path();
    generate(
        dir,
        "sphere",
        "s.nrrd",
        &["--voxel", "u16", "--dims", "17,9,5"],
    );
    let info = ok(dir, &["info", "s.nrrd"]);
    assert!(info.contains("dims:     17 × 9 × 5"), "{info}");
    assert!(info.contains("voxel:    u16 "), "{info}");

    // .nhdr: a text header plus the samples in .raw, which info reads through either file.
    generate(dir, "rm", "r.nhdr", &["--dims", "17,9,5"]);
    let header = std::fs::read_to_string(dir.join("r.nhdr")).unwrap();
    assert!(header.starts_with("NRRD"), "{header}");
    let raw = dir.join("r.raw");
    assert_eq!(std::fs::metadata(&raw).unwrap().len(), 17 * 9 * 5);
    let info = ok(dir, &["info", "r.nhdr"]);
    assert!(info.contains("dims:     17 × 9 × 5"), "{info}");
    assert!(info.contains("voxel:    u8 "), "{info}");
    let raw_info = ok_line(dir, "info r.raw --dims 17,9,5 --voxel u8");
    let range = |s: &str| {
        s.lines()
            .find(|l| l.starts_with("range:"))
            .map(str::to_owned)
    };
    assert_eq!(range(&info), range(&raw_info));
}

#[test]
fn generate_errors() {
    let d = tmp();
    let dir = d.path();
    let line = fail_with(
        dir,
        &args("generate nope --size 16 --out x.nrrd"),
        &["nope"],
    );
    // Every data set (the harness's own tests pin the list) is named.
    for known in harness::datasets::datasets().iter().map(|d| d.name) {
        assert!(line.contains(known), "{line}");
    }
    fail_each(
        dir,
        &[
            ("generate sphere --size 1 --out x.nrrd", &["dimension"]),
            ("generate sphere --dims 4,4 --out x.nrrd", &["--dims"]),
        ],
    );
    // Generate writes NRRD: a .raw or .png name would hold something else than it says.
    fail_each(
        dir,
        &[
            ("generate sphere --size 16 --out x.raw", &["x.raw", ".nrrd"]),
            (
                "generate sphere --size 16 --voxel u32 --out x.nrrd",
                &["u32"],
            ),
        ],
    );
    std::fs::create_dir(dir.join("folder.nrrd")).unwrap();
    let line = fail_with(
        dir,
        &args("generate sphere --size 16 --out folder.nrrd"),
        &["folder.nrrd"],
    );
    // The cause is said once, not once per layer of the error.
    let cause = line.rsplit(": ").next().unwrap();
    assert_eq!(line.matches(cause).count(), 1, "{line}");
    assert!(!dir.join("x.nrrd").exists() && !dir.join("x.raw").exists());
}

// ---------------------------------------------------------------------------------------------
// render

#[test]
fn render_lq_and_hq_with_heatmaps() {
    let d = folder_with("rm", "rm.nrrd", "24");
    let dir = d.path();
    let common = [
        "render", "--volume", "rm.nrrd", "--iso", "16", "--image", "32x24",
    ];
    let mut lq = common.to_vec();
    lq.extend([
        "--quality",
        "lq",
        "--out",
        "lq.png",
        "--heatmaps",
        "maps/lq",
    ]);
    let out = ok(dir, &lq);
    // Beside the maps, their means: a surface is in view, so nodes were visited and cells
    // solved, and a pixel's crossings are at most the cells handed to the solver.
    let line = out
        .lines()
        .find(|l| l.trim_start().starts_with("per pixel:"))
        .unwrap_or_else(|| panic!("no counter means in {out}"));
    let numbers: Vec<f64> = line
        .split(|c: char| !(c.is_ascii_digit() || c == '.'))
        .filter_map(|w| w.parse().ok())
        .collect();
    let [nodes, _leaves, cells, crossings, ..] = numbers[..] else {
        panic!("{line}");
    };
    assert!(
        nodes > 0.0 && cells > 0.0 && crossings > 0.0 && crossings <= cells,
        "{line}"
    );
    let mut hq = common.to_vec();
    hq.extend(["--quality", "hq", "--frames", "2", "--camera", "zoom"]);
    hq.extend(["--out", "out/hq.png", "--heatmaps", "hq"]);
    ok(dir, &hq);
    for png in [
        "lq.png",
        "maps/lq-nodes.png",
        "maps/lq-cells.png",
        "out/hq.png",
        "hq-nodes.png",
        "hq-cells.png",
    ] {
        check_png(&dir.join(png), 32, 24);
    }
    // The LQ image shows a surface: not every pixel is the same.
    let img = check_png(&dir.join("lq.png"), 32, 24);
    let first = img.get_pixel(0, 0);
    assert!(
        img.pixels().any(|p| p != first),
        "the LQ image of rm at iso 16 is uniform"
    );
}

#[test]
fn render_errors_leave_existing_output_unchanged() {
    let d = folder_with("rm", "rm.nrrd", "16");
    let dir = d.path();
    let before = b"the user's own file";
    std::fs::write(dir.join("keep.png"), before).unwrap();
    std::fs::write(dir.join("keep-nodes.png"), before).unwrap();
    std::fs::write(dir.join("a-file"), before).unwrap();
    std::fs::create_dir(dir.join("folder.png")).unwrap();
    // `extra`: the arguments after `render --volume rm.nrrd`, as one line.
    let render = |extra: &str, words: &[&str]| {
        let extra = args(extra);
        let mut args = vec!["render", "--volume", "rm.nrrd"];
        args.extend_from_slice(&extra);
        if !extra.contains(&"--size") {
            args.extend(["--image", "32x24"]);
        }
        if !extra.contains(&"--out") {
            args.extend(["--out", "keep.png"]);
        }
        fail_with(dir, &args, words);
        for f in ["keep.png", "keep-nodes.png", "a-file"] {
            assert_eq!(
                std::fs::read(dir.join(f)).unwrap(),
                before,
                "{f} changed by failing {args:?}"
            );
        }
    };
    render("--iso nan", &["--iso"]);
    render("--iso inf", &["--iso"]);
    render("--iso 16 --camera sideways", &["--camera", "sideways"]);
    render("--iso 16 --quality ultra", &["--quality", "ultra"]);
    render(
        "--iso 16 --structure kdtree --lod 2",
        &["--lod", "has no levels of detail"],
    );
    render("--iso 16 --fov 0", &["--fov"]);
    render("--iso 16 --image 0x10", &["--image", "0x10"]);
    render("--iso 16 --image 32", &["--image"]);
    // The old spelling still parses its value, and is checked the same way.
    render("--iso 16 --size 32", &["--size"]);
    render("--iso 16 --eye 1,1,1 --target 1,1,1", &["--eye"]);
    // Failures after rendering: a heat map that cannot be written (its folder would be a file),
    // an output that is a folder.
    render("--iso 16 --heatmaps a-file/maps", &["a-file"]);
    std::fs::create_dir(dir.join("maps-cells.png")).unwrap();
    render("--iso 16 --heatmaps maps", &["maps-cells.png"]);
    assert!(!dir.join("maps-nodes.png").exists());
    render("--iso 16 --heatmaps keep --out folder.png", &["folder.png"]);
    assert!(!dir.join("keep-cells.png").exists());
}

// ---------------------------------------------------------------------------------------------
// hits

#[test]
fn hits_through_a_sphere() {
    let d = folder_with("sphere", "sphere.nrrd", "16");
    let dir = d.path();
    let c = 7.5f32; // the volume's centre in voxel coordinates
    let mut rays = String::from("ox,oy,oz,dx,dy,dz\n");
    let mut expect_hit = Vec::new();
    // Through the centre from outside, along the axes, a diagonal and an unnormalised direction.
    for (o, dir) in [
        ([-5.0, c, c], [1.0, 0.0, 0.0]),
        ([20.0, c, c], [-1.0, 0.0, 0.0]),
        ([c, -5.0, c], [0.0, 1.0, 0.0]),
        ([c, c, 30.0], [0.0, 0.0, -1.0]),
        ([-3.0, -3.0, -3.0], [1.0, 1.0, 1.0]),
        ([c, c, -10.0], [0.0, 0.0, 2.5]),
    ] {
        rays.push_str(&format!(
            "{},{},{},{},{},{}\n",
            o[0], o[1], o[2], dir[0], dir[1], dir[2]
        ));
        expect_hit.push(true);
    }
    // Misses: pointing away, passing far beside the volume.
    for line in ["-5,7.5,7.5,-1,0,0", "-5,100,7.5,1,0,0", "7.5,7.5,40,0,1,0"] {
        rays.push_str(line);
        rays.push('\n');
        expect_hit.push(false);
    }
    std::fs::write(dir.join("rays.csv"), &rays).unwrap();
    let rows: Vec<Vec<f32>> = rays
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    ok_line(
        dir,
        "hits --volume sphere.nrrd --iso 0.8 --rays rays.csv --out out/hits.csv",
    );
    let out = std::fs::read_to_string(dir.join("out/hits.csv")).unwrap();
    let mut lines = out.lines();
    // The old columns in their order, then the iso-value's index and the normal.
    assert_eq!(
        lines.next(),
        Some("ray,hit,t,x,y,z,ci,cj,ck,lod,iso,nx,ny,nz")
    );
    let lines: Vec<&str> = lines.collect();
    assert_eq!(lines.len(), expect_hit.len(), "{out}");
    let mut ts = Vec::new();
    for (n, (line, &hit)) in lines.iter().zip(&expect_hit).enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), 14, "{line}");
        assert_eq!(f[0], n.to_string(), "{line}");
        if !hit {
            assert_eq!(*line, format!("{n},0,,,,,,,,,,,,"), "ray {n} should miss");
            continue;
        }
        assert_eq!(f[10], "0", "the only iso-value: `{line}`");
        assert_eq!(f[1], "1", "ray {n} should hit: {line}");
        let t: f32 = f[2].parse().unwrap_or_else(|_| panic!("t of `{line}`"));
        assert!(t.is_finite() && t > 0.0, "{line}");
        // t prints so that it reads back to the same f32.
        assert_eq!(t.to_string(), f[2], "{line}");
        let p: Vec<f32> = f[3..6].iter().map(|v| v.parse().unwrap()).collect();
        let cell: Vec<u32> = f[6..9].iter().map(|v| v.parse().unwrap()).collect();
        assert_eq!(f[9], "0", "lod of `{line}`");
        let r = &rows[n];
        for a in 0..3 {
            let along = r[a] + t * r[3 + a];
            assert!(
                (along - p[a]).abs() < 1e-3,
                "ray {n}: o + t d != hit point: {line}"
            );
            let ci = cell[a] as f32;
            assert!(
                p[a] >= ci - 1e-3 && p[a] <= ci + 1.0 + 1e-3 && cell[a] < 15,
                "ray {n}: hit point outside its cell: {line}"
            );
        }
        // The surface at iso 0.8 is a sphere around the centre.
        let dist = ((p[0] - c).powi(2) + (p[1] - c).powi(2) + (p[2] - c).powi(2)).sqrt();
        assert!(dist > 1.0 && dist < 7.5, "ray {n}: {line}");
        // The normal: unit length, pointing away from the centre (the field grows outwards).
        let nrm: Vec<f32> = f[11..14].iter().map(|v| v.parse().unwrap()).collect();
        let len = (nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2]).sqrt();
        assert!((len - 1.0).abs() < 1e-3, "ray {n}: normal of `{line}`");
        let outward = (0..3).map(|a| nrm[a] * (p[a] - c) / dist).sum::<f32>();
        assert!(outward > 0.95, "ray {n}: normal not radial: `{line}`");
        ts.push(t);
    }
    // The direction of ray 5 is 2.5 long: t counts in units of the given direction. Ray 0 goes
    // 5 + ts[0] from x = -5 to the surface; ray 5 goes as far from z = -10 (by symmetry).
    assert!((ts[5] * 2.5 - (ts[0] + 5.0)).abs() < 0.01, "{ts:?}");
    // Opposite rays through the centre meet the same sphere at the same distance.
    assert!((ts[0] - ts[1]).abs() < 0.01, "{ts:?}");
}

#[test]
fn hits_rejects_bad_rays() {
    let d = folder_with("sphere", "sphere.nrrd", "16");
    let dir = d.path();
    std::fs::write(dir.join("old.csv"), "the user's own file").unwrap();
    let check = |csv: &str, words: &[&str]| {
        std::fs::write(dir.join("rays.csv"), csv).unwrap();
        fail_with(
            dir,
            &args("hits --volume sphere.nrrd --iso 0.8 --rays rays.csv --out old.csv"),
            words,
        );
        assert_eq!(
            std::fs::read_to_string(dir.join("old.csv")).unwrap(),
            "the user's own file"
        );
    };
    check(
        "x,y,z,dx,dy,dz\n1,2,3,4,5,6\n",
        &["header", "ox,oy,oz,dx,dy,dz", "x,y,z"],
    );
    check("ox,oy,oz,dx,dy\n1,2,3,4,5\n", &["header"]);
    check("", &["header"]);
    check(
        "ox,oy,oz,dx,dy,dz\n1,2,3,4,5,6\n1,2,abc,4,5,6\n",
        &["line 3", "oz", "abc"],
    );
    check(
        "ox,oy,oz,dx,dy,dz\n1,2,3,inf,5,6\n",
        &["line 2", "dx", "inf", "finite"],
    );
    check("ox,oy,oz,dx,dy,dz\nNaN,2,3,1,0,0\n", &["ox", "NaN"]);
    check("ox,oy,oz,dx,dy,dz\n1,2,3,4,5\n", &["line 2", "fields"]);
    check(
        "ox,oy,oz,dx,dy,dz\n1,2,3,0,0,0\n",
        &["line 2", "direction", "zero"],
    );
    // Subnormal components are zero (the ray contract), so this direction is zero too.
    check(
        "ox,oy,oz,dx,dy,dz\n1,2,3,0,1e-45,-3e-41\n",
        &["line 2", "direction", "zero"],
    );
    // Other failures: missing rays file, an output that is a folder.
    fail_with(
        dir,
        &args("hits --volume sphere.nrrd --iso 0.8 --rays none.csv --out h.csv"),
        &["none.csv"],
    );
    std::fs::write(
        dir.join("rays.csv"),
        "ox,oy,oz,dx,dy,dz\n-5,7.5,7.5,1,0,0\n",
    )
    .unwrap();
    std::fs::create_dir(dir.join("folder.csv")).unwrap();
    fail_with(
        dir,
        &args("hits --volume sphere.nrrd --iso 0.8 --rays rays.csv --out folder.csv"),
        &["folder.csv"],
    );
}

// ---------------------------------------------------------------------------------------------
// compare

#[test]
fn compare_writes_summary_with_provenance() {
    let d = tmp();
    let dir = d.path();
    let stdout = ok_line(dir, "compare --size 24 --image 32x24 --out-dir results");
    assert!(
        stdout
            .lines()
            .any(|l| l.starts_with("structure") && l.contains("rays/s")),
        "no table header:\n{stdout}"
    );
    assert!(
        stdout.lines().any(|l| l.starts_with("reference ")),
        "{stdout}"
    );
    let res = dir.join("results");
    let csv = std::fs::read_to_string(res.join("summary.csv")).unwrap();
    assert!(csv.starts_with("structure,"), "{csv}");
    assert!(csv.lines().any(|l| l.starts_with("reference,")), "{csv}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(res.join("summary.json")).unwrap()).unwrap();
    let prov = &json["provenance"];
    common::check_provenance(prov, "summary.json");
    assert!(prov["command_line"].is_array());
    assert!(prov["cores"].as_u64().unwrap() >= 1);
    let rows = json["rows"].as_array().expect("rows");
    assert!(!rows.is_empty());
    assert_eq!(rows[0]["structure"], "reference");
    assert_eq!(json["dims"], serde_json::json!([24, 24, 24]));
    for png in [
        "rm-reference-overview.png",
        "rm-reference-overview-nodes.png",
        "rm-reference-overview-cells.png",
    ] {
        check_png(&res.join("traversal").join(png), 32, 24);
    }
}

#[test]
fn compare_errors_make_nothing() {
    let d = tmp();
    let dir = d.path();
    let args = |extra: &[&'static str]| {
        let mut a = vec!["compare", "--out-dir", "results"];
        a.extend_from_slice(extra);
        if !extra.contains(&"--image") {
            a.extend(["--image", "32x24"]);
        }
        a
    };
    fail_with(dir, &args(&["--size", "24", "--iso", "nan"]), &["--iso"]);
    fail_with(dir, &args(&["--size", "1"]), &["--size"]);
    fail_with(dir, &args(&["--size", "24", "--image", "0x10"]), &["0x10"]);
    assert!(!dir.join("results").exists());
}

// ---------------------------------------------------------------------------------------------
// errors common to the commands

#[test]
fn structure_names() {
    let d = folder_with("rm", "rm.nrrd", "16");
    let dir = d.path();
    let render = |s: &'static str| {
        vec![
            "render",
            "--volume",
            "rm.nrrd",
            "--iso",
            "16",
            "--image",
            "32x24",
            "--structure",
            s,
            "--out",
            "x.png",
        ]
    };
    fail_with(
        dir,
        &render("magic"),
        &["invalid value 'magic'", "reference", "kdtree"],
    );
    fail_each(
        dir,
        &[
            (
                "build magic --volume rm.nrrd --out k.bin",
                &["invalid value 'magic'", "treelet"],
            ),
            // Only the structures with a file of their own are built by `build`.
            (
                "build reference --volume rm.nrrd --out k.bin",
                &["invalid value 'reference'", "treelet", "wald"],
            ),
        ],
    );
    assert!(!dir.join("x.png").exists() && !dir.join("k.bin").exists());
}

#[test]
fn volume_input_errors() {
    let d = tmp();
    let dir = d.path();
    let rm = generate(dir, "rm", "rm.nrrd", &["--size", "24"]);
    let render = |v: &'static str, extra: &[&'static str]| {
        let mut a = vec!["render", "--volume", v, "--iso", "16", "--image", "32x24"];
        a.extend_from_slice(extra);
        a.extend(["--out", "x.png"]);
        a
    };
    fail_with(
        dir,
        &render("none.nrrd", &[]),
        &["none.nrrd", "no such file"],
    );
    fail_with(dir, &["info", "none.nrrd"], &["none.nrrd", "no such file"]);

    std::fs::write(dir.join("v.raw"), vec![0u8; 8]).unwrap();
    fail_with(dir, &render("v.raw", &[]), &["v.raw", "--dims", "--voxel"]);
    fail_with(dir, &render("v.raw", &["--dims", "2,2,2"]), &["--voxel"]);
    fail_with(dir, &["info", "v.raw", "--voxel", "u8"], &["--dims"]);
    fail_with(
        dir,
        &args("info v.raw --dims 2,2,2 --voxel u16"),
        &["v.raw", "16"],
    );
    ok_line(dir, "info v.raw --dims 2,2,2 --voxel u8");

    // A truncated NRRD: half of a generated one.
    let bytes = std::fs::read(&rm).unwrap();
    std::fs::write(dir.join("cut.nrrd"), &bytes[..bytes.len() / 2]).unwrap();
    let line = fail(dir, &["info", "cut.nrrd"]);
    assert!(line.contains("cut.nrrd"), "{line}");
    assert!(
        line.contains("needs") || line.contains("truncated"),
        "{line}"
    );
    fail_with(dir, &render("cut.nrrd", &[]), &["cut.nrrd"]);
    std::fs::write(dir.join("junk.nrrd"), "not a volume\n").unwrap();
    fail_with(dir, &["info", "junk.nrrd"], &["junk.nrrd", "NRRD"]);
    std::fs::write(dir.join("v.png"), "not a volume\n").unwrap();
    fail_with(dir, &["info", "v.png"], &["v.png", "unsupported"]);
    std::fs::create_dir(dir.join("folder.nrrd")).unwrap();
    fail_with(dir, &["info", "folder.nrrd"], &["folder.nrrd"]);
    assert!(!dir.join("x.png").exists());
}

/// Every command names what is missing or wrong: each required argument left out, an output
/// path in a folder that does not exist, layout flags that a header makes meaningless, an
/// image name that would hold something else than it says.
#[test]
fn every_command_names_the_problem() {
    let d = folder_with("rm", "rm.nrrd", "16");
    let dir = d.path();
    // Left-out required arguments: clap names each one.
    let missing: &[(&[&str], &str)] = &[
        (&["generate"], "<NAME>"),
        (&["generate", "rm"], "--out"),
        (&["info"], "<FILE|--volume <VOLUME>>"),
        (&["render", "--iso", "16", "--out", "x.png"], "--volume"),
        (
            &["render", "--volume", "rm.nrrd", "--out", "x.png"],
            "--iso",
        ),
        (&["render", "--volume", "rm.nrrd", "--iso", "16"], "--out"),
        (
            &args("hits --volume rm.nrrd --iso 16 --out h.csv"),
            "--rays",
        ),
        (&["build", "wald", "--volume", "rm.nrrd"], "--out"),
        (&["build", "wald", "--out", "x.wald"], "--volume"),
        (&["load", "--iso", "16"], "--volume"),
    ];
    for (args, name) in missing {
        fail_with(dir, args, &[name]);
    }
    // Bad values.
    fail_each(
        dir,
        &[
            (
                "render --volume rm.nrrd --iso x --out x.png",
                &["--iso", "x"],
            ),
            (
                "render --volume rm.nrrd --iso 16 --image 0x0 --out x.png",
                &["--image"],
            ),
            (
                "render --volume rm.nrrd --iso 16 --out x.txt",
                &["x.txt", ".png"],
            ),
        ],
    );
    fail_with(
        dir,
        &["info", "rm.nrrd", "--dims", "4,4,4"],
        &["rm.nrrd", "--dims", ".raw", "header"],
    );
    fail_with(
        dir,
        &["info", "rm.nrrd", "--voxel", "u16"],
        &["rm.nrrd", "--voxel", "drop"],
    );
    // Paths: outputs create their folders, but not inside a file.
    fail_each(
        dir,
        &[
            (
                "build wald --volume rm.nrrd --out rm.nrrd/x.wald",
                &["rm.nrrd/x.wald"],
            ),
            (
                "render --volume rm.nrrd --iso 16 --image 32x24 --out rm.nrrd/x.png",
                &["rm.nrrd/x.png"],
            ),
        ],
    );
    fail_with(
        dir,
        &["load", "--volume", "rm.nrrd", "--iso", "16"],
        &["rm.nrrd", "not a treelet file", "isoaccel build treelet"],
    );
    for f in ["x.png", "x.txt", "x.wald", "h.csv"] {
        assert!(
            !dir.join(f).exists(),
            "{f} was written by a failing command"
        );
    }
}

#[test]
fn help_and_no_arguments() {
    let d = tmp();
    let dir = d.path();
    for cmd in ["generate", "info", "render", "hits", "compare", "build"] {
        let out = ok(dir, &[cmd, "--help"]);
        assert!(out.contains("Usage"), "{cmd} --help:\n{out}");
    }
    fail(dir, &["render"]);
    fail(dir, &["frobnicate"]);
}

/// Every structure gives byte-identical `hits` output; a `wald` file built with `build` is
/// recognised by its header (no --structure needed), also from a cold cache with a budget.
#[test]
fn hits_are_identical_across_structures_and_wald_files() {
    let d = folder_with("rm", "rm.nrrd", "20");
    let dir = d.path();
    let mut rays = String::from("ox,oy,oz,dx,dy,dz\n");
    for n in 0..60 {
        let f = n as f32;
        rays += &format!(
            "{},{},{},{},{},{}\n",
            -5.0 + (f * 0.37) % 3.0,
            f * 0.31 % 19.0,
            f * 0.29 % 19.0,
            1.0,
            (f * 0.13).sin() * 0.5,
            (f * 0.07).cos() * 0.5
        );
    }
    std::fs::write(dir.join("rays.csv"), rays).unwrap();
    let hits = |extra: &[&str], out: &str| -> String {
        let mut args = vec!["hits", "--iso", "16", "--rays", "rays.csv", "--out", out];
        args.extend_from_slice(extra);
        ok(dir, &args);
        std::fs::read_to_string(dir.join(out)).unwrap()
    };
    let reference = hits(
        &["--volume", "rm.nrrd", "--structure", "reference"],
        "h-ref.csv",
    );
    assert!(
        reference.lines().filter(|l| l.contains(",1,")).count() > 5,
        "{reference}"
    );
    for s in ["kdtree", "wald", "treelet", "grid", "bvh", "octree"] {
        let got = hits(
            &["--volume", "rm.nrrd", "--structure", s],
            &format!("h-{s}.csv"),
        );
        assert_eq!(got, reference, "{s} differs from reference");
    }
    let built = ok_line(dir, "build wald --volume rm.nrrd --out rm.wald");
    assert!(built.contains("wald file"), "{built}");
    let from_file = hits(
        &["--volume", "rm.wald", "--cold", "--memory", "64K"],
        "h-file.csv",
    );
    assert_eq!(from_file, reference, "the wald file differs from reference");
    // A corrupted node page (the root's ranges) is refused when it is loaded, by name.
    let mut bytes = std::fs::read(dir.join("rm.wald")).unwrap();
    bytes[4096] ^= 0x40;
    std::fs::write(dir.join("bad.wald"), &bytes).unwrap();
    for cmd in ["hits", "render"] {
        let mut args = vec![cmd, "--volume", "bad.wald", "--iso", "16", "--out"];
        args.push(if cmd == "hits" { "x.csv" } else { "x.png" });
        if cmd == "hits" {
            args.extend(["--rays", "rays.csv"]);
        }
        fail_with(dir, &args, &["bad.wald", "page 1 fails its checksum"]);
    }
    fail_each(
        dir,
        &[
            (
                "hits --volume rm.wald --structure kdtree --iso 16 --rays rays.csv --out x.csv",
                &["wald", "--structure wald"],
            ),
            (
                "hits --volume rm.nrrd --memory 12Q --iso 16 --rays rays.csv --out x.csv",
                &["12Q"],
            ),
        ],
    );
    let rendered = ok_line(
        dir,
        "render --volume rm.wald --iso 16 --image 32x24 --sequence seq --trace io.csv --out w.png",
    );
    assert!(rendered.contains("wald"), "{rendered}");
    let trace = std::fs::read_to_string(dir.join("io.csv")).unwrap();
    assert!(
        trace.starts_with("t,offset,len,tag\n") && trace.lines().count() > 1,
        "{trace}"
    );
    check_png(&dir.join("w.png"), 32, 24);
    assert!(dir.join("seq/round-0000.png").exists());
}

#[test]
fn treelet_files_build_render_load_and_refuse_bad_arguments() {
    let d = folder_with("rm", "rm.nrrd", "24");
    let dir = d.path();
    let built = ok_line(
        dir,
        "build treelet --volume rm.nrrd --height 3 --out rm.treelet",
    );
    assert!(
        built.contains("treelet file") && built.contains("height 3"),
        "{built}"
    );
    let compact = ok_line(
        dir,
        "build treelet --volume rm.nrrd --height 4 --compact --out c.treelet",
    );
    assert!(compact.contains("compact layout"), "{compact}");
    // Rendering while loading: one image per round, the last at full detail.
    let rendered = ok_line(dir, "render --volume rm.treelet --iso 16 --image 32x24 --cold --sequence seq --trace io.csv --lod-images lod --out t.png");
    for k in 0..3 {
        check_png(&dir.join(format!("lod/lod-{k}.png")), 32, 24);
    }
    assert!(rendered.contains("treelet"), "{rendered}");
    // The final image is at full detail, whenever loading finished (before the first frame
    // or during the rounds): the same image as level of detail 0 alone.
    assert_eq!(
        check_png(&dir.join("t.png"), 32, 24),
        check_png(&dir.join("lod/lod-0.png"), 32, 24),
        "{rendered}"
    );
    assert!(dir.join("seq/round-0000.png").exists());
    let trace = std::fs::read_to_string(dir.join("io.csv")).unwrap();
    assert!(trace.lines().count() > 1, "{trace}");
    let loaded = ok_line(dir, "load --volume rm.treelet --iso 16,40 --out load.json");
    assert!(
        loaded.contains("working set") && loaded.contains("sequential"),
        "{loaded}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("load.json")).unwrap()).unwrap();
    assert!(json["working_set_bytes"].as_u64().unwrap() > 0);
    assert!(json["provenance"].is_object());
    // Bad arguments.
    fail_each(
        dir,
        &[
            (
                "build treelet --volume rm.nrrd --height 2 --out x.treelet",
                &["height 2", "3 to 12"],
            ),
            (
                "build treelet --volume rm.nrrd --memory 4K --out x.treelet",
                &["budget", "--memory"],
            ),
        ],
    );
    fail_with(
        dir,
        &["load", "--volume", "rm.nrrd", "--iso", "16"],
        &["not a treelet file", "build treelet"],
    );
    fail_with(
        dir,
        &["load", "--volume", "none.treelet", "--iso", "16"],
        &["none.treelet", "no such file"],
    );
    // A truncated file is refused by name, whichever command opens it.
    let bytes = std::fs::read(dir.join("rm.treelet")).unwrap();
    std::fs::write(dir.join("cut.treelet"), &bytes[..bytes.len() - 100]).unwrap();
    fail_with(
        dir,
        &["load", "--volume", "cut.treelet", "--iso", "16"],
        &["cut.treelet", "truncated"],
    );
    fail_with(
        dir,
        &args("render --volume cut.treelet --iso 16 --image 32x24 --out x.png"),
        &["cut.treelet", "truncated"],
    );
    assert!(!dir.join("x.treelet").exists() && !dir.join("x.png").exists());
}

/// `octree`: `build octree` writes a file recognised by its header; its hits equal the
/// reference's; `render` works at full and reduced LOD (fixed level and footprint rule), and
/// the LOD flags are refused for other structures.
#[test]
fn octree_file_hits_and_lod_renders() {
    let d = folder_with("rm", "rm.nrrd", "24");
    let dir = d.path();
    let built = ok_line(dir, "build octree --volume rm.nrrd --out rm.octree");
    assert!(
        built.contains("octree file") && built.contains("B/voxel"),
        "{built}"
    );
    no_temp_files(dir);
    let mut rays = String::from("ox,oy,oz,dx,dy,dz\n");
    for n in 0..40 {
        let f = n as f32;
        rays += &format!(
            "-4,{},{},1,0.1,{}\n",
            f * 0.53 % 23.0,
            f * 0.41 % 23.0,
            (f * 0.2).sin() * 0.3
        );
    }
    std::fs::write(dir.join("rays.csv"), rays).unwrap();
    let hits = |volume: &str, s: &str, out: &str| -> String {
        let mut args = vec![
            "hits", "--volume", volume, "--iso", "16", "--rays", "rays.csv", "--out", out,
        ];
        if !s.is_empty() {
            args.extend_from_slice(&["--structure", s]);
        }
        ok(dir, &args);
        std::fs::read_to_string(dir.join(out)).unwrap()
    };
    let want = hits("rm.nrrd", "reference", "r.csv");
    assert_eq!(hits("rm.octree", "", "o.csv"), want);
    let render = |extra: &[&str], out: &str| -> String {
        let mut args = vec![
            "render",
            "--volume",
            "rm.octree",
            "--iso",
            "16",
            "--image",
            "32x24",
            "--out",
            out,
        ];
        args.extend_from_slice(extra);
        ok(dir, &args)
    };
    assert!(render(&[], "full.png").contains("octree"));
    render(&["--lod", "2"], "lod2.png");
    render(&["--footprint", "1"], "fp.png");
    // One image per level of detail (Accelerator::limit_levels): 24³ has a root of 2^5 voxels.
    let per_level = render(&["--lod-images", "lods"], "all.png");
    for k in 0..5 {
        check_png(&dir.join(format!("lods/lod-{k}.png")), 32, 24);
    }
    assert!(per_level.contains("level of detail 4"), "{per_level}");
    assert_eq!(
        std::fs::read(dir.join("lods/lod-0.png")).unwrap(),
        std::fs::read(dir.join("full.png")).unwrap(),
        "LOD 0 is the full-resolution image"
    );
    let full = check_png(&dir.join("full.png"), 32, 24);
    let lod2 = check_png(&dir.join("lod2.png"), 32, 24);
    check_png(&dir.join("fp.png"), 32, 24);
    assert_ne!(
        full, lod2,
        "LOD 2 renders the same image as full resolution"
    );
    fail_each(
        dir,
        &[
            (
                "render --volume rm.nrrd --structure kdtree --iso 16 --lod 1 --out x.png",
                &["--lod", "has no levels of detail"],
            ),
            (
                "render --volume rm.octree --iso 16 --lod 1 --footprint 2 --out x.png",
                &["exclude"],
            ),
        ],
    );
    std::fs::write(
        dir.join("bad.octree"),
        &std::fs::read(dir.join("rm.octree")).unwrap()[..5000],
    )
    .unwrap();
    fail_with(
        dir,
        &args("render --volume bad.octree --iso 16 --out x.png"),
        &["bad.octree", "truncated"],
    );
    assert!(!dir.join("x.png").exists());
}

// ---------------------------------------------------------------------------------------------
// faults

/// Whether the structure file at `path` opens (and, for the loaders, loads a view) as valid.
fn opens_as_valid(name: &str, path: &Path) -> bool {
    use structures::accel::{Accelerator, Query};
    let q = Query::single(16.0);
    let wait = std::time::Duration::from_secs(30);
    match name {
        "wald" => structures::Wald::<u8>::open(path, Default::default()).is_ok(),
        "treelet" => structures::Treelet::<u8>::open(path, Default::default())
            .is_ok_and(|mut t| t.prepare(&q).is_ok() && t.wait_complete(wait)),
        "grid" => structures::Grid::<u8>::open(path, Default::default()).is_ok(),
        "octree" => structures::Octree::<u8>::open(path).is_ok(),
        _ => unreachable!(),
    }
}

/// A build that cannot finish — killed part way (SIGKILL at several moments), or stopped by a
/// full disk (a file-size limit, `ulimit -f`, with SIGXFSZ ignored so that the write fails
/// with EFBIG the way a full disk fails with ENOSPC) — leaves the file that was there before
/// byte for byte, and no partial file that opens as valid. A failed build removes its
/// temporary file; a killed one cannot, and its `NAME.tmp-PID` opens as valid only when it is
/// whole (killed between the last write and the rename).
#[test]
fn killed_and_failing_builds_keep_the_old_file() {
    let d = folder_with("rm", "v.nrrd", "96");
    let dir = d.path();
    let bin = env!("CARGO_BIN_EXE_isoaccel");
    let mut leftovers = Vec::new();
    for name in ["wald", "treelet", "grid", "octree"] {
        let out = format!("x.{name}");
        let args = ["build", name, "--volume", "v.nrrd", "--out", out.as_str()];
        let start = std::time::Instant::now();
        ok(dir, &args);
        let full = start.elapsed();
        let old = std::fs::read(dir.join(&out)).unwrap();

        // Full disk: the limit is a tenth of the file.
        let limit_blocks = (old.len() / 10 / 512).max(1);
        let script = format!(
            "trap '' XFSZ; ulimit -f {limit_blocks}; exec '{bin}' {}",
            args.join(" ")
        );
        let r = Command::new("sh")
            .arg("-c")
            .arg(&script)
            .current_dir(dir)
            .output()
            .unwrap();
        let stderr = text(&r.stderr);
        assert_eq!(r.status.code(), Some(1), "{name}: {stderr}");
        assert!(
            stderr.starts_with("isoaccel: error: ")
                && stderr.contains(&out)
                && stderr.contains("File too large")
                && stderr.lines().count() == 1,
            "{name}: {stderr}"
        );
        assert!(
            std::fs::read(dir.join(&out)).unwrap() == old,
            "{name}: old file changed"
        );
        no_temp_files(dir);

        // Killed at a few moments of the build, and once as soon as its temporary file
        // exists (so that some kill lands during a write however fast or slow the machine is).
        for fraction in [0.05, 0.2, 0.5, 0.8, f64::NAN] {
            let mut child = Command::new(bin)
                .args(args)
                .current_dir(dir)
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::null())
                .spawn()
                .unwrap();
            if fraction.is_nan() {
                let writing = || {
                    std::fs::read_dir(dir).unwrap().any(|e| {
                        let name = e.unwrap().file_name();
                        name.to_string_lossy().starts_with(&format!("{out}.tmp-"))
                    })
                };
                while !writing() && child.try_wait().unwrap().is_none() {
                    std::thread::sleep(std::time::Duration::from_micros(200));
                }
            } else {
                std::thread::sleep(full.mul_f64(fraction));
            }
            let _ = child.kill();
            child.wait().unwrap();
            assert!(
                std::fs::read(dir.join(&out)).unwrap() == old,
                "{name}: killed at {fraction} of the build, the file changed"
            );
            for e in std::fs::read_dir(dir).unwrap() {
                let p = e.unwrap().path();
                if p.to_string_lossy().contains(".tmp-") {
                    // Killed after the last byte and before the rename, the file is whole:
                    // then (the build is deterministic) it is the old file's bytes.
                    assert!(
                        !opens_as_valid(name, &p) || std::fs::read(&p).unwrap() == old,
                        "{name}: the partial file of a build killed at {fraction} opens as valid"
                    );
                    std::fs::remove_file(&p).unwrap();
                    leftovers.push((name, fraction));
                }
            }
        }
        assert!(
            opens_as_valid(name, &dir.join(&out)),
            "{name}: the old file"
        );
    }
    // Some kill must have landed while a temporary file was being written, or the check of
    // leftovers above checked nothing.
    eprintln!("temporary files left by killed builds: {leftovers:?}");
    assert!(!leftovers.is_empty(), "no kill landed during a write");

    // The next build removes what a killed one left (a process that is gone), and says so;
    // the temporary file of a live process (this test's) stays.
    let dead = dir.join("x.wald.tmp-4999999");
    let alive = dir.join(format!("x.wald.tmp-{}", std::process::id()));
    std::fs::write(&dead, b"partial").unwrap();
    std::fs::write(&alive, b"partial").unwrap();
    let r = isoaccel(dir, &args("build wald --volume v.nrrd --out x.wald"));
    assert!(r.status.success());
    let stderr = text(&r.stderr);
    assert!(
        stderr.contains("removed") && stderr.contains("x.wald.tmp-4999999"),
        "{stderr}"
    );
    assert!(!dead.exists() && alive.exists());
    std::fs::remove_file(&alive).unwrap();
}

/// Run isoaccel `args` in `dir` while another thread rewrites `volume` (the same bytes, a new
/// modification time) once a file whose name starts with `trigger` is in `dir`, after `delay`.
/// The rewrite must come before the command ended (else the test fails with `ended_early`),
/// and the command must fail with exit code 1; returns its stderr.
fn fails_while_rewriting(
    dir: &Path,
    volume: &Path,
    trigger: &'static str,
    delay: Option<std::time::Duration>,
    args: &[&str],
    ended_early: &str,
) -> String {
    use std::sync::atomic::{AtomicBool, Ordering};
    let bytes = std::fs::read(volume).unwrap();
    let finished = std::sync::Arc::new(AtomicBool::new(false));
    let rewrite = {
        let (v, dir, finished) = (volume.to_path_buf(), dir.to_path_buf(), finished.clone());
        move || -> bool {
            let seen = || {
                std::fs::read_dir(&dir).unwrap().any(|e| {
                    let name = e.unwrap().file_name();
                    name.to_string_lossy().starts_with(trigger)
                })
            };
            while !seen() {
                if finished.load(Ordering::Acquire) {
                    return false;
                }
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
            if let Some(d) = delay {
                std::thread::sleep(d);
            }
            let tmp = v.with_extension("new");
            std::fs::write(&tmp, &bytes).unwrap();
            std::fs::rename(&tmp, &v).unwrap();
            true
        }
    };
    let t = std::thread::spawn(rewrite);
    let out = Command::new(env!("CARGO_BIN_EXE_isoaccel"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap();
    finished.store(true, Ordering::Release);
    let rewritten = t.join().unwrap();
    let stderr = text(&out.stderr);
    assert!(rewritten, "{ended_early}: {stderr}");
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    stderr
}

/// A volume rewritten while a command reads it is reported, not trusted; a build from it
/// keeps no output.
#[test]
fn a_volume_changed_during_a_command_is_reported() {
    let d = tmp();
    let dir = d.path();
    let v = generate(dir, "rm", "v.nrrd", &["--size", "160"]);
    // The same bytes written again (a new modification time, as an editor or a copy gives)
    // once the build is writing its output: its temporary file exists only after the volume
    // was stamped and opened, and until the build ends. (A fixed delay instead raced with
    // both: the rewrite could come before the stamp on a loaded machine, or after the build
    // on a fast one.)
    let stderr = fails_while_rewriting(
        dir,
        &v,
        "x.treelet.tmp-",
        None,
        &args("build treelet --volume v.nrrd --out x.treelet"),
        "the build ended before its output file was seen",
    );
    assert!(
        stderr.contains("v.nrrd: the file changed") && stderr.contains("x.treelet was not kept"),
        "{stderr}"
    );
    assert!(!dir.join("x.treelet").exists());
}

/// A panic on a loader thread (injected: `ISOACCEL_FAULT`, feature `fault-injection`, see
/// `structures::fault`) is an error at once: `hits` and `render` exit with code 1 and say the
/// loader thread panicked, instead of waiting (up to a day) for a thread that is gone. A run
/// still going after two minutes is killed and is this test's failure.
#[test]
fn a_panicking_loader_thread_is_an_error_not_a_wait() {
    let d = folder_with("rm", "v.nrrd", "24");
    let dir = d.path();
    ok_line(
        dir,
        "build treelet --volume v.nrrd --param height=3 --out v.treelet",
    );
    ok_line(dir, "build wald --volume v.nrrd --out v.wald");
    std::fs::write(
        dir.join("rays.csv"),
        "ox,oy,oz,dx,dy,dz\n-5,11.5,12.5,1,0.01,0.02\n-5,3.5,20.5,1,0.2,-0.3\n",
    )
    .unwrap();
    let run = |fault: &str, line: &str| -> (Option<i32>, String) {
        let mut child = Command::new(env!("CARGO_BIN_EXE_isoaccel"))
            .args(args(line))
            .env("ISOACCEL_FAULT", fault)
            .current_dir(dir)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
        while child.try_wait().unwrap().is_none() {
            if std::time::Instant::now() > deadline {
                let _ = child.kill();
                let _ = child.wait();
                panic!("`{line}` with ISOACCEL_FAULT={fault} still waits after two minutes");
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        let out = child.wait_with_output().unwrap();
        (out.status.code(), text(&out.stderr))
    };
    for (fault, volume) in [("treelet-loader", "v.treelet"), ("wald-loader", "v.wald")] {
        for line in [
            format!("hits --volume {volume} --iso 16 --rays rays.csv --out hits.csv"),
            format!("render --volume {volume} --iso 16 --image 32x24 --out x.png"),
        ] {
            let (code, stderr) = run(fault, &line);
            assert_eq!(code, Some(1), "`{line}`: {stderr}");
            let last = stderr.lines().last().unwrap_or_default();
            assert!(
                last.starts_with("isoaccel: error: ")
                    && last.contains("loader thread panicked")
                    && last.contains(&format!("fault injected at {fault}")),
                "`{line}`: {stderr}"
            );
        }
        assert!(!dir.join("hits.csv").exists() && !dir.join("x.png").exists());
    }
    // Without the fault the same commands succeed.
    ok_line(
        dir,
        "hits --volume v.treelet --iso 16 --rays rays.csv --out hits.csv",
    );
    ok_line(
        dir,
        "render --volume v.wald --iso 16 --image 32x24 --out x.png",
    );
}

/// A binary little-endian PLY file as `extract` writes it, read back: the header's lines,
/// then the vertices (x, y, z, nx, ny, nz as f32) and faces (a u8 count, u32 indices).
struct Ply {
    header: Vec<String>,
    vertices: Vec<[f32; 6]>,
    faces: Vec<Vec<u32>>,
}

fn read_ply(path: &Path) -> Ply {
    let bytes = std::fs::read(path).unwrap();
    let end = b"end_header\n";
    let at = bytes
        .windows(end.len())
        .position(|w| w == end)
        .expect("a header ending in end_header");
    let body = &bytes[at + end.len()..];
    let header: Vec<String> = std::str::from_utf8(&bytes[..at + end.len()])
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    assert_eq!(header[0], "ply");
    assert_eq!(header[1], "format binary_little_endian 1.0");
    let count = |element: &str| -> usize {
        header
            .iter()
            .find_map(|l| l.strip_prefix(&format!("element {element} ")))
            .unwrap_or_else(|| panic!("no element {element} in {header:?}"))
            .parse()
            .unwrap()
    };
    let (nv, nf) = (count("vertex"), count("face"));
    let props: Vec<&str> = header
        .iter()
        .filter_map(|l| l.strip_prefix("property "))
        .collect();
    assert_eq!(
        props,
        [
            "float x",
            "float y",
            "float z",
            "float nx",
            "float ny",
            "float nz",
            "list uchar uint vertex_indices"
        ]
    );
    let f32_at = |o: usize| f32::from_le_bytes(body[o..o + 4].try_into().unwrap());
    let u32_at = |o: usize| u32::from_le_bytes(body[o..o + 4].try_into().unwrap());
    let vertices: Vec<[f32; 6]> = (0..nv)
        .map(|v| std::array::from_fn(|c| f32_at(24 * v + 4 * c)))
        .collect();
    let mut o = 24 * nv;
    let mut faces = Vec::new();
    for _ in 0..nf {
        let n = body[o] as usize;
        faces.push((0..n).map(|i| u32_at(o + 1 + 4 * i)).collect());
        o += 1 + 4 * n;
    }
    assert_eq!(o, body.len(), "bytes after the last face");
    Ply {
        header,
        vertices,
        faces,
    }
}

/// `extract` writes the mesh `mesh` traces: a sphere's triangles lie on the sphere, normals
/// point outwards (towards increasing values), every index is in range; errors name their
/// input and leave nothing behind.
#[test]
fn extract_writes_a_ply_mesh_that_reads_back() {
    let d = folder_with("sphere", "s.nrrd", "24");
    let dir = d.path();
    let out = ok_line(dir, "extract --volume s.nrrd --iso 0.8 --out s.ply --bvh");
    let triangles: usize = out
        .split_whitespace()
        .nth(1)
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no triangle count in {out}"));
    assert!(out.contains("BVH build"), "{out}");
    let ply = read_ply(&dir.join("s.ply"));
    assert!(ply.header.iter().any(|l| l.contains("iso 0.8")));
    assert_eq!(ply.faces.len(), triangles);
    assert_eq!(ply.vertices.len(), 3 * triangles);
    assert!(triangles > 500, "{triangles}");
    // The sphere: centre (dims - 1) / 2, radius 0.8 of half the extent.
    let c = 11.5f32;
    let r = 0.8 * 11.5;
    for v in &ply.vertices {
        let p = [v[0] - c, v[1] - c, v[2] - c];
        let dist = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        assert!((dist - r).abs() < 0.1, "vertex {v:?} at {dist}, radius {r}");
        let n = [v[3], v[4], v[5]];
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        assert!((len - 1.0).abs() < 1e-4, "normal {n:?}");
        let outwards = (p[0] * n[0] + p[1] * n[1] + p[2] * n[2]) / dist;
        assert!(outwards > 0.99, "normal {n:?} at {p:?}");
    }
    for f in &ply.faces {
        assert_eq!(f.len(), 3);
        assert!(f.iter().all(|&i| (i as usize) < ply.vertices.len()));
    }
    // Several iso-values at once: both surfaces.
    ok_line(dir, "extract --volume s.nrrd --iso 0.5,0.8 --out two.ply");
    assert!(read_ply(&dir.join("two.ply")).faces.len() > triangles);
    // An iso-value with no surface: a valid empty mesh.
    ok_line(dir, "extract --volume s.nrrd --iso 9 --out none.ply");
    assert!(read_ply(&dir.join("none.ply")).faces.is_empty());
    fail_each(
        dir,
        &[
            (
                "extract --volume missing.nrrd --iso 1 --out x.ply",
                &["missing.nrrd"],
            ),
            ("extract --volume s.nrrd --iso NaN --out x.ply", &["--iso"]),
            (
                "extract --volume s.nrrd --iso 1 --out no/such/x.ply",
                &["x.ply"],
            ),
        ],
    );
    assert!(!dir.join("x.ply").exists());
}

/// A structure file truncated while `render` reads it (injected: `ISOACCEL_FAULT=
/// truncate-after-read` truncates the file to 4 KiB right after the first page was read, see
/// `structures::fault`) is an error naming the file: exit code 1, not a signal (the pages are
/// read into memory of the process, not mapped from the file, so the truncation is a short
/// read), and no image is left behind.
#[test]
fn a_structure_file_truncated_while_rendering_is_an_error_not_a_signal() {
    use std::os::unix::process::ExitStatusExt;
    let d = folder_with("rm", "v.nrrd", "24");
    let dir = d.path();
    for (name, build) in [
        ("v.wald", "build wald --volume v.nrrd --out v.wald"),
        ("v.grid", "build grid --volume v.nrrd --out v.grid"),
        (
            "v.treelet",
            "build treelet --volume v.nrrd --param height=3 --out v.treelet",
        ),
    ] {
        ok(dir, &args(build));
        let line = format!("render --volume {name} --iso 16 --image 32x24 --out x.png");
        let out = Command::new(env!("CARGO_BIN_EXE_isoaccel"))
            .args(args(&line))
            .env("ISOACCEL_FAULT", "truncate-after-read")
            .current_dir(dir)
            .output()
            .unwrap();
        let stderr = text(&out.stderr);
        assert_eq!(
            (out.status.code(), out.status.signal()),
            (Some(1), None),
            "`{line}`: {stderr}"
        );
        assert_eq!(
            std::fs::metadata(dir.join(name)).unwrap().len(),
            4096,
            "the fault truncated {name}"
        );
        let last = stderr.lines().last().unwrap_or_default();
        assert!(
            last.starts_with("isoaccel: error: ")
                && last.contains(name)
                && last.contains("truncated"),
            "`{line}`: {stderr}"
        );
        assert!(!dir.join("x.png").exists(), "`{line}` left an image");
        no_temp_files(dir);
    }
}

/// An input rewritten while `render` runs (here: after its image was rendered, while warm
/// repeats run) is reported and leaves no image: the PNG is written under a temporary name
/// and put in place only once the input is known unchanged.
#[test]
fn an_input_changed_during_render_leaves_no_image() {
    let d = folder_with("rm", "v.nrrd", "24");
    let dir = d.path();
    let v = dir.join("v.nrrd");
    // Rewrite the volume once the image exists, under its own name or a temporary one: the
    // warm repeats after it keep `render` busy.
    let stderr = fails_while_rewriting(
        dir,
        &v,
        "x.png",
        // A modification time distinct from the stamp's on any file system clock.
        Some(std::time::Duration::from_millis(20)),
        &args("render --volume v.nrrd --iso 16 --image 64x48 --repeat 300 --out x.png"),
        "render ended before its image was seen",
    );
    assert!(stderr.contains("v.nrrd: the file changed"), "{stderr}");
    assert!(!dir.join("x.png").exists(), "an untrusted image was left");
    no_temp_files(dir);
}
/// Without the `mpi` feature, `--distributed` says how to get it, and a path with `{rank}`
/// outside a distributed run is refused with what `{rank}` means.
#[cfg(not(feature = "mpi"))]
#[test]
fn distributed_without_mpi_says_how_to_build_it() {
    let d = folder_with("sphere", "v.nrrd", "12");
    let cases: [(&str, &[&str]); 2] = [
        (
            "render --distributed data --volume v.nrrd --iso 3 --out x.png",
            &["without MPI", "--features mpi"],
        ),
        (
            "render --volume p.{rank}.wald --iso 3 --out x.png",
            &["`{rank}`", "--distributed"],
        ),
    ];
    for (line, words) in cases {
        let out = isoaccel(d.path(), &args(line));
        assert!(!out.status.success(), "`{line}` succeeded");
        common::assert_has(&text(&out.stderr), words, line);
    }
}

/// `build --part R/N` writes part R of N (`{rank}` in --out is R), `info` names it, and a
/// decomposition that cannot be made is refused with the reason.
#[test]
fn build_part_writes_a_named_part() {
    let tmp = folder_with("sphere", "v.nrrd", "12");
    let d = tmp.path();
    let said = ok_line(
        d,
        "build wald --volume v.nrrd --part 1/3 --out p.{rank}.wald",
    );
    common::assert_has(
        &said,
        &["part 1/3: cell layers 3..7 along z of 11"],
        "build --part",
    );
    let info = ok(d, &["info", "p.1.wald"]);
    common::assert_has(
        &info,
        &[
            "part:       1/3 of a volume of 12 × 12 × 12 samples",
            "dims:       12 × 12 × 7",
        ],
        "info",
    );
    for (part, why) in [
        ("3/3", "R must be below N"),
        ("0/12", "at most 11 parts"),
        ("x/2", "bad part number"),
    ] {
        let line = format!("build wald --volume v.nrrd --part {part} --out q.wald");
        let out = isoaccel(d, &args(&line));
        assert!(!out.status.success(), "{part}");
        common::assert_has(&text(&out.stderr), &[why], part);
    }
    assert!(!d.join("q.wald").exists());
}
