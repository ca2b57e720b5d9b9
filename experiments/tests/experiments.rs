//! `isoaccel experiment NAME` and `isoaccel compare` at tiny sizes (24³, 32×24 images) in
//! temporary folders: the files each writes exist, parse, have their columns and a row per
//! structure (and view, height, ...), carry provenance, and the identical-hits check passes.

use std::collections::BTreeSet;
use std::path::Path;
use std::process::Command;

mod common;
use common::{args, isoaccel, ok};

/// Every structure of the catalog (the seven of the paper's comparison and, in tests, the
/// catalog test's toy): each experiment must have a row for each.
fn structures() -> Vec<&'static str> {
    structures::catalog::names()
}

/// The out-of-core structures of the catalog.
fn out_of_core() -> Vec<&'static str> {
    structures::catalog::DESCRIPTORS
        .iter()
        .filter(|d| d.out_of_core)
        .map(|d| d.name)
        .collect()
}

/// Whether `name`'s hits are bit-exact (the descriptor's `exact`).
fn exact(name: &str) -> bool {
    structures::catalog::find(name).unwrap().exact
}

fn fails_with(dir: &Path, args: &[&str], words: &[&str]) {
    let out = isoaccel(dir, args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        matches!(out.status.code(), Some(1 | 2)),
        "{args:?} should fail: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "{args:?} panicked: {stderr}");
    for w in words {
        assert!(stderr.contains(w), "{args:?}: `{w}` not in {stderr}");
    }
}

/// The rows of CSV file `file` in `dir` as (header, records); checks that every column named
/// in `columns` (separated by white space) is there.
fn read_csv(dir: &Path, file: &str, columns: &str) -> (Vec<String>, Vec<csv::StringRecord>) {
    let path = &dir.join(file);
    let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    for c in columns.split_whitespace() {
        assert!(
            header.iter().any(|h| h == c),
            "{}: no column {c} in {header:?}",
            path.display()
        );
    }
    let rows: Vec<csv::StringRecord> = r.records().map(|r| r.unwrap()).collect();
    assert!(!rows.is_empty(), "{}: no rows", path.display());
    (header, rows)
}

/// The values of `column` in `rows`.
fn column(header: &[String], rows: &[csv::StringRecord], column: &str) -> Vec<String> {
    let i = header.iter().position(|h| h == column).unwrap();
    rows.iter().map(|r| r[i].to_string()).collect()
}

fn number(header: &[String], row: &csv::StringRecord, col: &str) -> f64 {
    let i = header.iter().position(|h| h == col).unwrap();
    row[i]
        .parse()
        .unwrap_or_else(|_| panic!("{col} = `{}` is not a number", &row[i]))
}

/// The JSON file of an experiment, with its provenance and parameters checked.
fn read_json(path: &Path, experiment: &str, size: u64) -> serde_json::Value {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    assert_eq!(v["experiment"], experiment);
    common::check_provenance(&v["provenance"], &path.display().to_string());
    assert_eq!(v["parameters"]["size"], size);
    assert!(v["rows"].as_array().is_some_and(|r| !r.is_empty()));
    v
}

/// The distinct values of `column` in `rows`.
fn values(header: &[String], rows: &[csv::StringRecord], column: &str) -> BTreeSet<String> {
    set(&self::column(header, rows, column))
}

/// The disk models the loading experiment replays its traces on.
const DISK_MODELS: [&str; 4] = ["hdd-2007", "hdd-today", "sata-ssd", "nvme"];

fn set(v: &[String]) -> BTreeSet<String> {
    v.iter().cloned().collect()
}

fn names(v: &[&str]) -> BTreeSet<String> {
    v.iter().map(|s| s.to_string()).collect()
}

const QUICK: &str = "--size 24 --quick --image 32x24 --out-dir res";

fn experiment(dir: &Path, name: &str, extra: &[&str]) -> std::path::PathBuf {
    let mut args = vec!["experiment", name];
    args.extend(common::args(QUICK));
    args.extend(extra);
    ok(dir, &args);
    let out = dir.join("res").join(name);
    assert!(!out.join("work").exists(), "the work folder is left behind");
    out
}

#[test]
fn traversal_writes_a_row_per_structure_and_view_and_cost_images() {
    let d = tempfile::tempdir().unwrap();
    let out = experiment(d.path(), "traversal", &[]);
    let (h, rows) = read_csv(
        &out,
        "traversal.csv",
        "data structure view lq_rays_per_second hq_rays_per_second ratio_to_treelet \
         nodes_per_ray leaves_per_ray cells_per_ray mmu_requests_per_ray identical_hits",
    );
    assert_eq!(rows.len(), structures().len() * 2);
    assert_eq!(values(&h, &rows, "structure"), names(&structures()));
    assert_eq!(values(&h, &rows, "view"), names(&["overview", "zoom"]));
    for r in &rows {
        assert!(number(&h, r, "lq_rays_per_second") > 0.0);
        assert!(number(&h, r, "hq_rays_per_second") > 0.0);
        assert!(number(&h, r, "nodes_per_ray") > 0.0);
    }
    for (s, v) in column(&h, &rows, "structure")
        .iter()
        .zip(column(&h, &rows, "identical_hits"))
    {
        if exact(s) {
            assert!(v.starts_with("yes") || v.starts_with("oracle"), "{s}: {v}");
        } else {
            assert!(v.contains("tolerance"), "{s}: {v}");
        }
    }
    // wald asks its MMU at every node; treelet's ratio to itself is 1.
    let i = h.iter().position(|c| c == "structure").unwrap();
    for r in &rows {
        match &r[i] {
            "wald" => assert!(number(&h, r, "mmu_requests_per_ray") > 0.0),
            "treelet" => assert_eq!(number(&h, r, "ratio_to_treelet"), 1.0),
            _ => {}
        }
    }
    // treelet is measured with both walks; both find the reference's hits.
    let w = h.iter().position(|c| c == "walk").unwrap();
    let g = h
        .iter()
        .position(|c| c == "generic_walk_identical_hits")
        .unwrap();
    for r in rows.iter().filter(|r| &r[i] == "treelet") {
        assert_eq!(&r[w], "specialised");
        assert!(number(&h, r, "generic_walk_lq_rays_per_second") > 0.0);
        assert!(number(&h, r, "generic_walk_lq_packet_rays_per_second") > 0.0);
        assert!(r[g].starts_with("yes"), "{}", &r[g]);
    }
    read_json(&out.join("traversal.json"), "traversal", 24);
    for s in structures() {
        for v in ["overview", "zoom"] {
            for suffix in ["", "-nodes", "-cells"] {
                let p = out.join(format!("rm-{s}-{v}{suffix}.png"));
                assert!(p.is_file(), "{} missing", p.display());
            }
        }
    }
}

#[test]
fn loading_writes_times_traces_disk_models_and_frame_errors() {
    let d = tempfile::tempdir().unwrap();
    let out = experiment(d.path(), "loading", &[]);
    let (h, rows) = read_csv(
        &out,
        "loading.csv",
        "structure first_image_seconds complete_seconds reads bytes_read \
         predicted_hdd_2007_seconds predicted_nvme_seconds llnl_hdd_2007_minutes_volume_scaling",
    );
    assert_eq!(values(&h, &rows, "structure"), names(&out_of_core()));
    for r in &rows {
        assert!(number(&h, r, "reads") > 0.0);
        assert!(number(&h, r, "bytes_read") > 0.0);
        // A cold start reads something, so the 2007 disk is slower than NVMe.
        assert!(
            number(&h, r, "predicted_hdd_2007_seconds") > number(&h, r, "predicted_nvme_seconds")
        );
        assert!(number(&h, r, "complete_seconds") >= number(&h, r, "first_image_seconds"));
    }
    let (h, rows) = read_csv(
        &out,
        "disk_models.csv",
        "structure model seeks bytes seconds",
    );
    assert_eq!(rows.len(), out_of_core().len() * 4);
    assert_eq!(values(&h, &rows, "model"), names(&DISK_MODELS));
    // The last frame of each structure is the final one: no error.
    let (h, rows) = read_csv(
        &out,
        "frames.csv",
        "structure round seconds rmse wrong_fraction",
    );
    let si = h.iter().position(|c| c == "structure").unwrap();
    for s in out_of_core() {
        let last = rows.iter().rfind(|r| &r[si] == s).expect("frames");
        assert_eq!(number(&h, last, "rmse"), 0.0, "{s}");
        assert_eq!(number(&h, last, "wrong_fraction"), 0.0, "{s}");
    }
    // treelet has levels of detail, each later than the one before.
    let (h, rows) = read_csv(&out, "levels.csv", "structure levels_loaded seconds");
    let t: Vec<f64> = rows
        .iter()
        .filter(|r| &r[si] == "treelet")
        .map(|r| number(&h, r, "seconds"))
        .collect();
    assert!(!t.is_empty() && t.windows(2).all(|w| w[0] <= w[1]), "{t:?}");
    read_csv(&out, "timeline.csv", "data structure seconds bytes_loaded");
    // Bytes read against the predicted time on each disk model, for the figures.
    let (h, rows) = read_csv(
        &out,
        "disk_curves.csv",
        "data structure model reads seconds bytes_read",
    );
    assert_eq!(values(&h, &rows, "model"), names(&DISK_MODELS));
    // Some frames were written as images (treelet: one per level; wald: the red filling in).
    let (h, rows) = read_csv(
        &out,
        "frames.csv",
        "data image hdd_2007_seconds nvme_seconds",
    );
    let ii = h.iter().position(|c| c == "image").unwrap();
    let si = h.iter().position(|c| c == "structure").unwrap();
    for s in ["treelet", "wald"] {
        let images: Vec<&str> = rows
            .iter()
            .filter(|r| &r[si] == s && !r[ii].is_empty())
            .map(|r| &r[ii])
            .collect();
        assert!(!images.is_empty(), "no frame images of {s}");
        for i in images {
            assert!(
                out.join(i).is_file(),
                "{i} named in frames.csv, not written"
            );
        }
    }
    for s in out_of_core() {
        read_csv(&out, &format!("trace-rm-{s}.csv"), "t offset len tag");
    }
    read_json(&out.join("loading.json"), "loading", 24);
}

#[test]
fn memory_treelet_height_and_overall_write_their_tables() {
    let d = tempfile::tempdir().unwrap();
    let out = experiment(d.path(), "memory", &[]);
    let (h, rows) = read_csv(
        &out,
        "memory.csv",
        "structure in_core_bytes disk_bytes build_seconds build_peak_rss_bytes \
         working_set_max_bytes",
    );
    assert_eq!(values(&h, &rows, "structure"), names(&structures()));
    let si = h.iter().position(|c| c == "structure").unwrap();
    for r in &rows {
        let has_disk = !r[h.iter().position(|c| c == "disk_bytes").unwrap()].is_empty();
        assert_eq!(
            has_disk,
            out_of_core().iter().any(|s| **s == r[si]),
            "{r:?}"
        );
        assert!(number(&h, r, "in_core_bytes") > 0.0);
    }
    let (h, rows) = read_csv(&out, "working_set.csv", "structure iso working_set_bytes");
    // Three iso-values (quick) per structure.
    assert_eq!(
        rows.len(),
        structures().len() * 3,
        "{:?}",
        column(&h, &rows, "iso")
    );
    read_json(&out.join("memory.json"), "memory", 24);

    let out = experiment(d.path(), "treelet-height", &[]);
    let (h, rows) = read_csv(
        &out,
        "treelet_height.csv",
        "height preprocess_seconds disk_bytes working_set_bytes loading_seconds rays_per_second",
    );
    assert_eq!(column(&h, &rows, "height"), ["3", "6", "9", "12"]);
    // Taller treelets: fewer levels of records, a smaller file (Table 1's trend).
    let disk: Vec<f64> = rows.iter().map(|r| number(&h, r, "disk_bytes")).collect();
    assert!(disk[0] > disk[2], "{disk:?}");
    let v = read_json(&out.join("treelet-height.json"), "treelet-height", 24);
    assert!(v["paper_table_1"]["rows"].is_array());

    let out = experiment(d.path(), "overall", &["--structures", "kdtree,treelet"]);
    let (h, rows) = read_csv(
        &out,
        "overall.csv",
        "data view structure loading_seconds working_set_bytes fps_lq fps_hq",
    );
    assert_eq!(
        rows.len(),
        2 * 2 * 2,
        "rm and attractor × zoom and overview × 2 structures"
    );
    assert_eq!(values(&h, &rows, "data"), names(&["rm", "attractor"]));
    for r in &rows {
        assert!(number(&h, r, "fps_lq") > 0.0 && number(&h, r, "fps_hq") > 0.0);
    }
    read_json(&out.join("overall.json"), "overall", 24);
    // Paper Figure 4's images, of treelet: LQ and HQ for every scene.
    for scene in ["rm-treelet-zoom", "attractor-treelet-overview"] {
        for kind in ["", "-hq"] {
            assert!(
                out.join(format!("{scene}{kind}.png")).is_file(),
                "{scene}{kind}"
            );
        }
    }
    assert!(!out.join("rm-kdtree-zoom-hq.png").exists());
}

#[test]
fn compare_prints_the_summary_and_hits_are_identical() {
    let d = tempfile::tempdir().unwrap();
    let stdout = ok(
        d.path(),
        &args("compare --size 24 --image 32x24 --out-dir res"),
    );
    let header = stdout
        .lines()
        .find(|l| l.starts_with("structure") && l.contains("÷treelet"))
        .unwrap_or_else(|| panic!("no summary table:\n{stdout}"));
    for w in ["rays/s", "memory MB", "disk MB", "load s", "identical hits"] {
        assert!(header.contains(w), "{header}");
    }
    let res = d.path().join("res");
    let (h, rows) = read_csv(
        &res,
        "summary.csv",
        "structure rays_per_second ratio_to_treelet in_core_bytes disk_bytes loading_seconds \
         identical_hits identical_hits_passed",
    );
    assert_eq!(column(&h, &rows, "structure"), structures());
    // Exact structures find reference's hits; approximate ones (mesh) are compared within a
    // tolerance for smooth data, which rm is not (tests/mesh_tolerance.rs): reported, either way.
    for ((s, passed), text) in column(&h, &rows, "structure")
        .iter()
        .zip(column(&h, &rows, "identical_hits_passed"))
        .zip(column(&h, &rows, "identical_hits"))
    {
        if exact(s) {
            assert_eq!(passed, "true", "{s}: {text}");
        } else {
            assert!(text.contains("tolerance"), "{s}: {text}");
        }
    }
    for s in structures() {
        assert!(
            stdout.lines().any(|l| l.starts_with(s)),
            "{s} not in:\n{stdout}"
        );
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(res.join("summary.json")).unwrap()).unwrap();
    assert!(json["provenance"]["git_revision"].is_string());
    for e in common::EXPERIMENTS {
        assert!(res.join(e).join(format!("{e}.json")).is_file(), "{e}");
    }
}

/// 8 iso-values in a row, per structure (cold, and warm again for the out-of-core ones): a row
/// per structure, pass and iso-value, the mesh's extraction and build times, and a summary per
/// structure and pass.
#[test]
fn iso_sweep_times_every_iso_change_of_every_structure() {
    let d = tempfile::tempdir().unwrap();
    let out = experiment(d.path(), "iso-sweep", &[]);
    let (h, rows) = read_csv(
        &out,
        "iso_sweep.csv",
        "structure pass iso prepare_seconds triangles extraction_seconds bvh_build_seconds \
         first_image_seconds frame_seconds",
    );
    let isos = values(&h, &rows, "iso").len();
    assert!((7..=8).contains(&isos), "{isos} iso-values");
    let passes = structures().len() + out_of_core().len();
    assert_eq!(rows.len(), passes * isos);
    let s = h.iter().position(|c| c == "structure").unwrap();
    for r in &rows {
        assert!(number(&h, r, "first_image_seconds") > 0.0);
        assert!(number(&h, r, "first_image_seconds") >= number(&h, r, "prepare_seconds"));
        if &r[s] == "mesh" {
            assert!(number(&h, r, "extraction_seconds") >= 0.0);
            assert!(number(&h, r, "bvh_build_seconds") >= 0.0);
            assert!(number(&h, r, "triangles") >= 0.0);
        } else {
            assert!(number(&h, r, "extraction_seconds").is_nan());
        }
    }
    assert!(rows
        .iter()
        .any(|r| &r[s] == "mesh" && number(&h, r, "triangles") > 0.0));
    let (h, sweeps) = read_csv(
        &out,
        "sweep.csv",
        "structure pass mean_first_image_seconds total_seconds latency_ratio_to_treelet \
         break_even_frames",
    );
    assert_eq!(sweeps.len(), passes);
    assert_eq!(values(&h, &sweeps, "pass"), names(&["cold", "warm"]));
    for r in &sweeps {
        assert!(number(&h, r, "total_seconds") >= number(&h, r, "mean_first_image_seconds"));
    }
    read_json(&out.join("iso-sweep.json"), "iso-sweep", 24);
}

#[test]
fn mri_is_skipped_with_a_message_when_absent() {
    let d = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_isoaccel"))
        .current_dir(d.path())
        .env("ISOACCEL_MRI", d.path().join("absent.nii.gz"))
        .args([
            "experiment",
            "traversal",
            "--data",
            "mri,rm",
            "--structures",
            "kdtree",
        ])
        .args(args(QUICK))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("skipping the MRI volume"), "{stderr}");
    let (h, rows) = read_csv(d.path(), "res/traversal/traversal.csv", "data structure");
    assert_eq!(values(&h, &rows, "data"), names(&["rm"]));
}

#[test]
fn experiment_errors_are_clear() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    fails_with(
        dir,
        &["experiment", "nonsense"],
        &["invalid value 'nonsense'", "traversal", "scale"],
    );
    fails_with(
        dir,
        &["experiment", "traversal", "--size", "1"],
        &["--size"],
    );
    fails_with(
        dir,
        &["experiment", "memory", "--data", "moon"],
        &["--data", "moon"],
    );
    fails_with(
        dir,
        &["experiment", "traversal", "--structures", "nope"],
        &["--structures", "nope"],
    );
    fails_with(
        dir,
        &args("experiment loading --size 16 --structures kdtree"),
        &["kdtree", "out of core"],
    );
    fails_with(dir, &["experiment", "overall", "--iso", "nan"], &["--iso"]);
    assert!(
        !dir.join("results").exists(),
        "a failed experiment made its folder"
    );
}

#[test]
fn scale_builds_and_measures_every_structure_under_the_budget() {
    let d = tempfile::tempdir().unwrap();
    let out = experiment(d.path(), "scale", &["--memory", "64M"]);
    let (h, builds) = read_csv(
        &out,
        "builds.csv",
        "data structure planned_bytes peak_anon_bytes within_budget disk_bytes error",
    );
    assert_eq!(builds.len(), 6, "rm and attractor × treelet, wald, grid");
    assert_eq!(values(&h, &builds, "error"), names(&[""]));
    assert_eq!(values(&h, &builds, "within_budget"), names(&["true"]));
    for b in &builds {
        assert!(number(&h, b, "disk_bytes") > 0.0);
        assert!(number(&h, b, "planned_bytes") <= (64 << 20) as f64);
    }
    let (h, rows) = read_csv(
        &out,
        "scale.csv",
        "first_image_seconds loading_seconds working_set_bytes working_set_seconds \
         sequential_read_seconds loading_over_sequential fps_lq fps_hq",
    );
    assert_eq!(rows.len(), 12, "2 data sets × 2 views × 3 structures");
    assert_eq!(values(&h, &rows, "error"), names(&[""]));
    for r in &rows {
        assert!(number(&h, r, "working_set_bytes") > 0.0);
        assert!(number(&h, r, "fps_lq") > 0.0 && number(&h, r, "fps_hq") > 0.0);
        assert!(number(&h, r, "first_image_seconds") <= number(&h, r, "loading_seconds"));
        assert!(number(&h, r, "working_set_seconds") <= number(&h, r, "loading_seconds"));
    }
    let (h, levels) = read_csv(&out, "levels.csv", "levels_loaded seconds");
    let treelet: Vec<_> = levels
        .iter()
        .filter(|r| &r[h.iter().position(|c| c == "structure").unwrap()] == "treelet")
        .collect();
    assert!(treelet.len() >= 4, "treelet's levels arrive one by one");
    let v = read_json(&out.join("scale.json"), "scale", 24);
    assert_eq!(v["memory_budget_bytes"], 64u64 << 20);
    assert_eq!(v["treelet"]["height"], 9);
    assert_eq!(v["paper_table_2"]["rows"].as_array().unwrap().len(), 4);
    let md = std::fs::read_to_string(out.join("scale.md")).unwrap();
    for w in [
        "LLNL zoom",
        "Attractor overview",
        "treelet",
        "wald",
        "grid",
        "(2.7)",
    ] {
        assert!(md.contains(w), "scale.md has no `{w}`:\n{md}");
    }
    // The volumes are small enough to stay in memory; nothing else is left behind.
    assert!(!out.join("work").exists());
}

#[test]
fn scale_refuses_builds_over_the_budget_and_says_why() {
    let d = tempfile::tempdir().unwrap();
    let out = experiment(
        d.path(),
        "scale",
        &["--memory", "4K", "--data", "rm", "--views", "overview"],
    );
    let (h, builds) = read_csv(&out, "builds.csv", "error");
    assert_eq!(builds.len(), 3);
    for e in column(&h, &builds, "error") {
        assert!(e.contains("more than the") && e.contains("budget"), "{e}");
    }
    fails_with(
        d.path(),
        &args("experiment scale --size 16 --structures kdtree"),
        &["--structures", "kdtree", "scale measures"],
    );
}

/// The shipped `view` sessions, headless on a step clock (`--quick`), per structure from a
/// cold cache: 20 frames of the fly-through and 16 of the zoom (a frame per half second of
/// script time), every frame with its error against the final image of its view.
#[test]
fn interactive_runs_the_shipped_sessions_for_each_structure() {
    let d = tempfile::tempdir().unwrap();
    let out = experiment(d.path(), "interactive", &[]);
    let (h, rows) = read_csv(
        &out,
        "frames.csv",
        "session structure time_s fps rays_per_s levels_loaded bytes_in_core missing_pixels \
         rmse",
    );
    let want = names(&["treelet", "wald", "grid", "octree", "mesh"]);
    assert_eq!(values(&h, &rows, "structure"), want);
    for (session, frames) in [("llnl-flythrough", 20), ("attractor-zoom", 16)] {
        for s in &want {
            let n = rows
                .iter()
                .filter(|r| r[0] == *session && r[2] == **s)
                .count();
            assert_eq!(n, frames, "{session} {s}");
        }
    }
    // The fly-through's two iso changes are in its frames.
    let isos: Vec<f64> = rows.iter().map(|r| number(&h, r, "iso")).collect();
    for want in [16.0, 40.0, 100.0] {
        assert!(isos.contains(&want), "no frame at iso {want}: {isos:?}");
    }
    for r in &rows {
        let e = number(&h, r, "rmse");
        assert!(e >= 0.0 && e.is_finite(), "{r:?}");
    }
    let (sh, summary) = read_csv(
        &out,
        "interactive.csv",
        "session structure frames median_fps mean_rmse",
    );
    assert_eq!(summary.len(), 10);
    assert!(summary.iter().all(|r| number(&sh, r, "median_fps") > 0.0));
    read_json(&out.join("interactive.json"), "interactive", 24);
}
