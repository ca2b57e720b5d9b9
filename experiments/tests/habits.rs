//! The command line as a new user types it: what other tools accept works here too, and what
//! used to be a trap (a blank image, a typo, a flag meaning two things, a file `info` could not
//! read) is a clear answer. One test per trap.

use std::path::Path;

mod common;
use common::{assert_has, folder_with, isoaccel, ok, text};

/// Run a command; (success, stdout, stderr).
fn run(dir: &Path, args: &[&str]) -> (bool, String, String) {
    let out = isoaccel(dir, args);
    (out.status.success(), text(&out.stdout), text(&out.stderr))
}

/// A command clap refuses (exit code 2) with all of `words` in its message.
fn refused(dir: &Path, args: &[&str], words: &[&str]) -> String {
    let out = isoaccel(dir, args);
    let stderr = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}:\n{stderr}");
    for w in words {
        assert!(stderr.contains(w), "{args:?}: `{w}` not in:\n{stderr}");
    }
    stderr
}

/// `base` followed by `extra`.
fn with<'a>(base: &[&'a str], extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = base.to_vec();
    a.extend_from_slice(extra);
    a
}

fn folder_with_rm() -> tempfile::TempDir {
    folder_with("rm", "rm.nrrd", "16")
}

#[test]
fn negative_values_parse_as_values_in_experiments_too() {
    let d = tempfile::tempdir().unwrap();
    // `--iso -0.5` is the value, not a flag: the command gets to its own argument check (the
    // size of 1 is refused by the command, not by clap).
    let (ok_, _, err) = run(
        d.path(),
        &["experiment", "traversal", "--iso", "-0.5", "--size", "1"],
    );
    assert!(
        !ok_ && err.contains("--size") && !err.contains("unexpected argument"),
        "{err}"
    );
    let (ok_, _, err) = run(
        d.path(),
        &["compare", "--iso", "-0.5", "--size", "1", "--out-dir", "r"],
    );
    assert!(
        !ok_ && err.contains("--size") && !err.contains("unexpected argument"),
        "{err}"
    );
}

#[test]
fn an_iso_value_outside_the_range_warns_with_the_range_and_a_value_to_try() {
    let d = folder_with_rm();
    let dir = d.path();
    let render = |iso: &str| {
        run(
            dir,
            &[
                "render", "--volume", "rm.nrrd", "--iso", iso, "--image", "16x12", "--out", "x.png",
            ],
        )
    };
    let (ok_, _, err) = render("300");
    // Still an image (a sweep may pass the ends on purpose), but said.
    assert!(ok_, "{err}");
    assert!(err.contains("warning") && err.contains("300"), "{err}");
    // The range is the volume's own (rm at 16³ spans a little less than 0 .. 255).
    assert!(
        err.contains("value range ") && err.contains(" .. ") && err.contains("rm.nrrd"),
        "{err}"
    );
    assert!(err.contains("rm 16"), "the data set's default iso: {err}");
    let (ok_, _, err) = render("16");
    assert!(ok_ && !err.contains("warning"), "{err}");
    // hits and extract say it too.
    std::fs::write(dir.join("r.csv"), "ox,oy,oz,dx,dy,dz\n-5,7.5,7.5,1,0,0\n").unwrap();
    let (ok_, _, err) = run(
        dir,
        &[
            "hits", "--volume", "rm.nrrd", "--iso", "-3", "--rays", "r.csv", "--out", "h.csv",
        ],
    );
    assert!(
        ok_ && err.contains("warning") && err.contains("-3"),
        "{err}"
    );
    let (ok_, _, err) = run(
        dir,
        &[
            "extract", "--volume", "rm.nrrd", "--iso", "999", "--out", "m.ply",
        ],
    );
    assert!(ok_ && err.contains("warning"), "{err}");
}

#[test]
fn names_are_checked_by_clap_listed_in_help_and_typos_get_suggestions() {
    let d = folder_with_rm();
    let dir = d.path();
    let render = [
        "render", "--volume", "rm.nrrd", "--iso", "16", "--out", "x.png",
    ];
    refused(
        dir,
        &with(&render, &["--structure", "kdtre"]),
        &["kdtre", "kdtree"],
    );
    refused(dir, &with(&render, &["--quality", "hgh"]), &["hgh", "hq"]);
    refused(dir, &with(&render, &["--camera", "zom"]), &["zom", "zoom"]);
    refused(
        dir,
        &["generate", "rn", "--size", "8", "--out", "x.nrrd"],
        &["rn", "rm"],
    );
    refused(
        dir,
        &["generate", "rm", "--voxel", "u9", "--out", "x.nrrd"],
        &["u9", "u8", "u16", "f32"],
    );
    // build NAME: only the structures with a file (kdtree has none).
    let e = refused(
        dir,
        &["build", "kdtree", "--volume", "rm.nrrd", "--out", "x"],
        &["kdtree", "treelet", "wald", "grid", "octree"],
    );
    let values = e.split("possible values:").nth(1).unwrap_or("");
    assert!(!values.contains("kdtree"), "{e}");
    refused(dir, &["experiment", "travesal"], &["travesal", "traversal"]);
    // --help lists every structure of the catalog with its summary, and the other names.
    let help = ok(dir, &["render", "--help"]);
    for s in structures::catalog::DESCRIPTORS {
        assert!(
            help.contains(s.name),
            "render --help lacks {}:\n{help}",
            s.name
        );
    }
    for w in ["overview", "zoom", "lq", "hq"] {
        assert!(help.contains(w), "render --help lacks {w}");
    }
    let help = ok(dir, &["generate", "--help"]);
    for n in [
        "sphere",
        "marschner-lobb",
        "gyroid",
        "rm",
        "attractor",
        "u8",
        "u16",
        "f32",
    ] {
        assert!(help.contains(n), "generate --help lacks {n}");
    }
}

#[test]
fn render_takes_image_as_every_command_and_size_only_as_a_deprecated_alias() {
    let d = folder_with_rm();
    let dir = d.path();
    let base = ["render", "--volume", "rm.nrrd", "--iso", "16"];
    let (ok_, _, err) = run(dir, &with(&base, &["--image", "20x10", "--out", "a.png"]));
    assert!(ok_ && !err.contains("deprecated"), "{err}");
    let (ok_, _, err) = run(dir, &with(&base, &["--size", "20x10", "--out", "b.png"]));
    assert!(
        ok_ && err.contains("deprecated") && err.contains("--image"),
        "{err}"
    );
    assert_eq!(
        std::fs::read(dir.join("a.png")).unwrap(),
        std::fs::read(dir.join("b.png")).unwrap(),
        "--size WxH is --image WxH"
    );
    refused(
        dir,
        &with(
            &base,
            &["--size", "20x10", "--image", "20x10", "--out", "c.png"],
        ),
        &["--image"],
    );
    // The alias is not advertised.
    let help = ok(dir, &["render", "--help"]);
    assert!(
        help.contains("--image") && !help.contains("--size"),
        "{help}"
    );
}

#[test]
fn info_takes_the_file_either_way_and_reads_structure_file_headers() {
    let d = folder_with_rm();
    let dir = d.path();
    let positional = ok(dir, &["info", "rm.nrrd"]);
    assert_eq!(ok(dir, &["info", "--volume", "rm.nrrd"]), positional);
    refused(dir, &["info"], &["required"]);
    refused(
        dir,
        &["info", "rm.nrrd", "--volume", "rm.nrrd"],
        &["cannot be used"],
    );
    for (s, words) in [
        ("treelet", &["height:", "layout:", "treelet levels:"][..]),
        ("wald", &["kd levels:", "bricks:"][..]),
        ("grid", &["depth:", "bricks:"][..]),
        ("octree", &["levels:", "nodes:"][..]),
    ] {
        let file = format!("rm.{s}");
        ok(dir, &["build", s, "--volume", "rm.nrrd", "--out", &file]);
        let out = ok(dir, &["info", &file]);
        let what = format!("info {file}");
        let every = [
            "file format version",
            "16 × 16 × 16",
            "voxel:      u8",
            "file bytes:",
        ];
        assert_has(&out, &every, &what);
        assert_has(&out, words, &what);
        assert!(out.contains("checksums:  OK"), "{out}");
        let len = std::fs::metadata(dir.join(&file)).unwrap().len();
        assert!(out.contains(&format!("file bytes: {len} ")), "{out}");
        assert_eq!(ok(dir, &["info", "--volume", &file]), out);
    }
    // A byte flipped in the last data page of a treelet file: info says which page fails.
    let mut bytes = std::fs::read(dir.join("rm.treelet")).unwrap();
    let at = bytes.len() - 100;
    bytes[at] ^= 0xff;
    std::fs::write(dir.join("bad.treelet"), &bytes).unwrap();
    let (ok_, out, err) = run(dir, &["info", "bad.treelet"]);
    assert!(!ok_ && !out.contains("checksums:  OK"), "{out}");
    assert!(
        err.contains("bad.treelet") && err.contains("fails its checksum"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn threads_rustc_and_profile_are_in_the_provenance() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let (ok_, table, err) = run(
        dir,
        &[
            "experiment",
            "memory",
            "--size",
            "16",
            "--quick",
            "--structures",
            "reference,wald,octree",
            "--threads",
            "1",
            "--out-dir",
            "res",
        ],
    );
    assert!(ok_, "{err}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("res/memory/memory.json")).unwrap())
            .unwrap();
    let p = &json["provenance"];
    assert_eq!(p["threads"], 1, "{p}");
    assert!(
        p["rustc_version"].as_str().unwrap().starts_with("rustc 1."),
        "{p}"
    );
    assert!(
        ["debug", "release"].contains(&p["build_profile"].as_str().unwrap()),
        "{p}"
    );
    // The memory table: `-` where a structure has no file, never NaN.
    assert!(!table.contains("NaN"), "{table}");
    let line = table
        .lines()
        .find(|l| l.split_whitespace().nth(1) == Some("reference"))
        .unwrap_or_else(|| panic!("no reference row:\n{table}"));
    assert_eq!(line.split_whitespace().nth(3), Some("-"), "{line}");
    // The build's own memory: the sampled anonymous peak above what was there before.
    let rows = json["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    for r in rows {
        let (peak, before, growth) = (
            r["build_peak_anon_bytes"].as_u64(),
            r["anon_before_build_bytes"].as_u64(),
            r["build_anon_growth_bytes"].as_u64(),
        );
        if let (Some(p), Some(b)) = (peak, before) {
            assert_eq!(growth, Some(p.saturating_sub(b)), "{r}");
        } else {
            assert_eq!(growth, None, "{r}");
        }
    }
    // --threads is checked.
    refused(
        dir,
        &[
            "render",
            "--volume",
            "x",
            "--iso",
            "1",
            "--out",
            "x.png",
            "--threads",
            "0",
        ],
        &["--threads"],
    );
}

#[test]
fn hits_with_several_iso_values_says_which_and_the_normal() {
    let d = folder_with("sphere", "s.nrrd", "16");
    let dir = d.path();
    // From outside towards the centre: the sphere of 0.8 comes before the one of 0.5.
    std::fs::write(
        dir.join("r.csv"),
        "ox,oy,oz,dx,dy,dz\n-5,7.5,7.5,1,0,0\n7.5,7.5,7.5,1,0,0\n",
    )
    .unwrap();
    ok(
        dir,
        &[
            "hits", "--volume", "s.nrrd", "--iso", "0.5,0.8", "--rays", "r.csv", "--out", "h.csv",
        ],
    );
    let csv = std::fs::read_to_string(dir.join("h.csv")).unwrap();
    let lines: Vec<Vec<&str>> = csv.lines().map(|l| l.split(',').collect()).collect();
    assert_eq!(
        lines[0].join(","),
        "ray,hit,t,x,y,z,ci,cj,ck,lod,iso,nx,ny,nz"
    );
    // Ray 0 from outside: 0.8 first (index 1), the normal towards -x (values grow outwards).
    assert_eq!(lines[1][10], "1", "{csv}");
    let nx: f32 = lines[1][11].parse().unwrap();
    assert!(nx < -0.9, "{csv}");
    // Ray 1 from the centre outwards: 0.5 first (index 0), the normal towards +x.
    assert_eq!(lines[2][10], "0", "{csv}");
    let nx: f32 = lines[2][11].parse().unwrap();
    assert!(nx > 0.9, "{csv}");
}

#[test]
fn top_level_help_describes_the_testbed_and_lists_each_command_on_one_line() {
    let d = tempfile::tempdir().unwrap();
    let help = ok(d.path(), &["--help"]);
    assert!(!help.contains("The isoaccel command line"), "{help}");
    assert!(help.contains("volumes too large for memory"), "{help}");
    assert!(help.contains("Friedrich"), "{help}");
    let commands: Vec<&str> = help
        .split("Commands:")
        .nth(1)
        .unwrap_or_else(|| panic!("no command list:\n{help}"))
        .split("Options:")
        .next()
        .unwrap()
        .lines()
        .filter(|l| !l.trim().is_empty())
        .collect();
    for c in [
        "generate",
        "info",
        "render",
        "hits",
        "extract",
        "compare",
        "experiment",
        "build",
        "figures",
        "structures",
        "load",
    ] {
        let line = commands
            .iter()
            .find(|l| l.split_whitespace().next() == Some(c))
            .unwrap_or_else(|| panic!("{c} not listed:\n{help}"));
        // A name and a description on the same line.
        assert!(line.split_whitespace().count() > 2, "{line}");
    }
    // One line each: no line of the list is a continuation.
    assert!(
        commands
            .iter()
            .all(|l| l.starts_with("  ") && !l.starts_with("        ")),
        "{commands:#?}"
    );
}

#[test]
fn no_progress_bar_is_drawn_when_stderr_is_not_a_terminal() {
    let d = folder_with_rm();
    let out = isoaccel(
        d.path(),
        &[
            "build",
            "treelet",
            "--volume",
            "rm.nrrd",
            "--out",
            "rm.treelet",
        ],
    );
    assert!(out.status.success());
    let err = text(&out.stderr);
    assert!(
        !err.contains('\r') && !err.contains("[=") && !err.contains("levels of detail"),
        "{err}"
    );
}
