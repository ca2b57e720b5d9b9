//! `isoaccel view` headless: scripted sessions on a 24³ volume (frame counts, iso changes that
//! change the hits, structure switches, the frames' errors), the final frame byte for byte
//! `isoaccel render`'s PNG of the same view, and bad input as one clear error line. The real
//! window is `view_window.rs`.

use std::path::Path;

use tempfile::TempDir;

mod common;
use common::{isoaccel, ok, text};

/// A 24³ `rm` volume in a new folder (its value range is about 0–255; iso 16 is its own).
fn volume() -> TempDir {
    let dir = tempfile::tempdir().unwrap();
    ok(
        dir.path(),
        &[
            "generate", "rm", "--size", "24", "--seed", "3", "--out", "v.nrrd",
        ],
    );
    dir
}

fn write(dir: &Path, name: &str, text: &str) {
    std::fs::write(dir.join(name), text).unwrap();
}

/// The rows of a CSV file as maps from column to value.
fn rows(path: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let head: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    r.records()
        .map(|rec| {
            let rec = rec.unwrap();
            head.iter()
                .cloned()
                .zip(rec.iter().map(String::from))
                .collect()
        })
        .collect()
}

fn num(row: &std::collections::HashMap<String, String>, col: &str) -> f64 {
    row[col]
        .parse()
        .unwrap_or_else(|_| panic!("{col} = `{}`", row[col]))
}

/// Run `view` headless; stderr on failure.
fn view(dir: &Path, args: &[&str]) -> String {
    let mut all = vec!["view", "--volume", "v.nrrd", "--headless"];
    all.extend_from_slice(args);
    ok(dir, &all)
}

/// The session's `final.png` is byte for byte `render`'s image of `[structure, iso, camera,
/// image]` (with `extra` flags).
fn assert_final_is_render(dir: &Path, [structure, iso, camera, image]: &[&str; 4], extra: &[&str]) {
    let mut args = vec![
        "render",
        "--volume",
        "v.nrrd",
        "--structure",
        structure,
        "--iso",
        iso,
        "--camera",
        camera,
        "--image",
        image,
        "--out",
        "r.png",
    ];
    args.extend_from_slice(extra);
    ok(dir, &args);
    assert!(
        std::fs::read(dir.join("final.png")).unwrap() == std::fs::read(dir.join("r.png")).unwrap(),
        "the session's final frame is not render's image of {structure} {iso} {camera} {image} {extra:?}"
    );
}

#[test]
fn a_scripted_session_counts_its_frames_and_its_iso_change_takes_effect() {
    let d = volume();
    // Step clock: frames at t = 0, 0.25, ..., 1.75 (8), the iso change before the frame at 1.
    write(
        d.path(),
        "s.json",
        r#"{"image": [48, 36], "clock": {"step": 0.25}, "iso": 16, "end": 2,
            "camera": [{"t": 0, "view": "overview"}],
            "events": [{"t": 1, "iso": 60}, {"t": 1.5, "key": "W"}],
            "final": {"save": "final.png"}}"#,
    );
    view(d.path(), &["--script", "s.json", "--csv", "f.csv"]);
    let r = rows(&d.path().join("f.csv"));
    assert_eq!(r.len(), 8, "frames at 0, 0.25, ..., 1.75");
    for (k, row) in r.iter().enumerate() {
        assert_eq!(num(row, "time_s"), k as f64 * 0.25);
        assert_eq!(num(row, "iso"), if k < 4 { 16.0 } else { 60.0 });
        // A volume without --structure opens as kdtree.
        assert_eq!(row["structure"], "kdtree");
        assert_eq!(num(row, "missing_pixels"), 0.0);
    }
    // The same view before and after the iso change: other hits. (The camera holds on its
    // one keyframe: the W key is overridden by the script's camera.)
    assert_ne!(num(&r[3], "hits"), num(&r[4], "hits"));
    assert_eq!(num(&r[4], "hits"), num(&r[7], "hits"));
    // A complete in-core frame at rest is its view's final image: no error. The first frame
    // is one too (nothing moves).
    for row in &r {
        assert_eq!(num(row, "rmse"), 0.0, "{row:?}");
    }
    // The final frame is `render`'s image of the same view, byte for byte.
    assert_final_is_render(d.path(), &["kdtree", "60", "overview", "48x36"], &[]);
}

#[test]
fn a_session_switches_structures_and_ends_on_renders_hq_image() {
    let d = volume();
    // Treelet built on the fly, then wald, moving to the zoom view; HQ final image.
    write(
        d.path(),
        "s.json",
        r#"{"image": [40, 30], "clock": {"step": 0.5}, "structure": "treelet", "end": 3,
            "camera": [{"t": 0, "view": "overview"}, {"t": 2, "view": "zoom"}],
            "events": [{"t": 1, "structure": "wald"}, {"t": 2.5, "iso": 40},
                       {"t": 2.5, "save": "mid.png"}],
            "final": {"quality": "hq", "frames": 3, "save": "final.png"}}"#,
    );
    view(
        d.path(),
        &["--script", "s.json", "--iso", "20", "--csv", "f.csv"],
    );
    let r = rows(&d.path().join("f.csv"));
    assert_eq!(r.len(), 6, "frames at 0, 0.5, ..., 2.5");
    let names: Vec<&str> = r.iter().map(|row| row["structure"].as_str()).collect();
    assert_eq!(
        names,
        ["treelet", "treelet", "wald", "wald", "wald", "wald"]
    );
    // Treelet's levels are counted, wald's frames may miss pixels but end complete.
    assert!(num(&r[0], "levels_total") > 1.0, "{:?}", r[0]);
    assert!(r.iter().all(|row| num(row, "rmse") >= 0.0));
    assert!(d.path().join("mid.png").is_file());
    assert_final_is_render(
        d.path(),
        &["wald", "40", "zoom", "40x30"],
        &["--quality", "hq", "--frames", "3"],
    );
}

/// `view` fails with exit code 1 and one line naming the problem.
fn fails(dir: &Path, args: &[&str], env_clear: bool, words: &[&str]) {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_isoaccel"));
    c.current_dir(dir)
        .arg("view")
        .arg("--volume")
        .arg("v.nrrd")
        .args(args);
    if env_clear {
        c.env_remove("DISPLAY").env_remove("WAYLAND_DISPLAY");
    }
    let out = c.output().unwrap();
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "{args:?}: one error line, got:\n{err}");
    assert!(lines[0].starts_with("isoaccel: error: "), "{err}");
    for w in words {
        assert!(lines[0].contains(w), "{args:?}: `{}` lacks `{w}`", lines[0]);
    }
}

#[test]
fn bad_scripts_isos_and_no_display_are_one_clear_error() {
    let d = volume();
    let p = d.path();
    write(p, "broken.json", r#"{"events": [{"t": 1, "iso": }]}"#);
    fails(
        p,
        &["--headless", "--script", "broken.json"],
        false,
        &["broken.json", "not a session script"],
    );
    write(p, "key.json", r#"{"events": [{"t": 1, "key": "Z"}]}"#);
    fails(
        p,
        &["--headless", "--script", "key.json"],
        false,
        &["events[0]", "unknown key `Z`"],
    );
    write(
        p,
        "name.json",
        r#"{"events": [{"t": 1, "structure": "kd-treelet"}]}"#,
    );
    fails(
        p,
        &["--headless", "--script", "name.json"],
        false,
        &["kd-treelet"],
    );
    write(p, "iso.json", r#"{"events": [{"t": 1, "iso": 9000}]}"#);
    fails(
        p,
        &["--headless", "--script", "iso.json"],
        false,
        &["9000", "outside the volume's range"],
    );
    fails(
        p,
        &["--headless", "--script", "missing.json"],
        false,
        &["missing.json"],
    );
    fails(
        p,
        &["--iso", "-5000"],
        true,
        &["--iso", "outside the volume's range"],
    );
    // No display: one line, exit 1.
    fails(p, &["--iso", "16"], true, &["view: cannot open a window"]);
    // --headless needs a script (clap's error, exit 2).
    let out = isoaccel(p, &["view", "--volume", "v.nrrd", "--headless"]);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert!(text(&out.stderr).contains("--script"));
}
