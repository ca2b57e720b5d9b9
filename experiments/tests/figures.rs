//! The figures of a real, small experiment run (32³, 64×48 images, `--quick`) in a temporary
//! folder: every expected file is written and not empty, every PNG decodes at its size; a
//! results folder without some experiments still gives the others' figures and names what
//! is missing. (Here, beside the `isoaccel` binary that runs the experiments; the
//! `paper-figures` binary's own errors are tested in its package.)

use std::path::{Path, PathBuf};
use std::process::Command;

mod common;

use paper_figures::{generate, FigureArgs};

fn isoaccel() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_isoaccel"))
}

/// Run `isoaccel experiment NAME --quick --size 32 --image 64x48 --out-dir DIR`.
fn experiment(dir: &Path, name: &str) {
    let out = Command::new(isoaccel())
        .args([
            "experiment",
            name,
            "--quick",
            "--size",
            "32",
            "--image",
            "64x48",
        ])
        .arg("--out-dir")
        .arg(dir)
        .output()
        .expect("isoaccel runs");
    assert!(
        out.status.success(),
        "isoaccel experiment {name} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The files every figure writes for the default data sets (rm; overall: rm and attractor).
const EXPECTED: &[&str] = &[
    "traversal-rays.png",
    "traversal-rays.svg",
    "traversal-cost.png",
    "traversal-cost.svg",
    "heatmaps-rm-overview.png",
    "heatmaps-rm-zoom.png",
    "loading-bytes-rm.png",
    "loading-bytes-rm.svg",
    "loading-error-rm.png",
    "loading-error-rm.svg",
    "lod-sequence-rm.png",
    "wald-missing-rm.png",
    "memory-working-set-rm.png",
    "memory-working-set-rm.svg",
    "memory-footprint-rm.png",
    "memory-footprint-rm.svg",
    "treelet-height-rm.png",
    "treelet-height-rm.svg",
    "treelet-height.md",
    "overall.png",
    "overall.svg",
    "overall.md",
    "figure4-hq.png",
    "scale.png",
    "scale.svg",
    "scale.md",
    "interactive-llnl-flythrough.png",
    "interactive-llnl-flythrough.svg",
    "interactive-attractor-zoom.png",
    "interactive-attractor-zoom.svg",
];

fn check_file(path: &Path, size: Option<(u32, u32)>) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(!bytes.is_empty(), "{} is empty", path.display());
    match path.extension().and_then(|e| e.to_str()) {
        Some("png") => {
            let img = image::load_from_memory(&bytes)
                .unwrap_or_else(|e| panic!("{} does not decode: {e}", path.display()));
            let want = size.expect("a PNG is reported with its size");
            assert_eq!((img.width(), img.height()), want, "{}", path.display());
            // Not a blank canvas.
            let rgb = img.to_rgb8();
            let first = *rgb.get_pixel(0, 0);
            assert!(
                rgb.pixels().any(|p| *p != first),
                "{} is one colour",
                path.display()
            );
        }
        Some("svg") => {
            let text = String::from_utf8_lossy(&bytes);
            assert!(text.contains("<svg"), "{} is not SVG", path.display());
            assert!(text.contains("<text"), "{} has no text", path.display());
        }
        _ => {}
    }
}

#[test]
fn every_figure_of_a_small_run_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    let results = tmp.path().join("results");
    experiment(&results, "all");
    // `scale` and `interactive` are not part of `all`; at 32³ they take a few seconds.
    experiment(&results, "scale");
    experiment(&results, "interactive");
    let out = tmp.path().join("figures");
    let report = generate(&FigureArgs {
        results: results.clone(),
        out: out.clone(),
    })
    .unwrap();
    assert!(report.skipped.is_empty(), "skipped: {:?}", report.skipped);
    assert!(report.failed.is_empty(), "failed: {:?}", report.failed);
    for w in &report.written {
        check_file(&w.path, w.size);
    }
    let written: Vec<String> = report
        .written
        .iter()
        .map(|w| w.path.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    for f in EXPECTED {
        assert!(written.iter().any(|w| w == f), "{f} not in {written:?}");
        assert!(out.join(f).is_file(), "{f} not written");
    }
    // Plots have their fixed sizes.
    let size = |f: &str| {
        let img = image::open(out.join(f)).unwrap();
        (img.width(), img.height())
    };
    assert_eq!(size("traversal-rays.png"), (1300, 620));
    assert_eq!(size("loading-bytes-rm.png"), (1500, 900));
    // Our tables stand beside the paper's numbers.
    let t1 = std::fs::read_to_string(out.join("treelet-height.md")).unwrap();
    assert!(t1.contains("| 9 | 1 | 33 | 6.1 | 5 | 2.5 |"), "{t1}");
    assert!(t1.contains("## Ours: rm 32³"), "{t1}");
    let t2 = std::fs::read_to_string(out.join("overall.md")).unwrap();
    assert!(t2.contains("LLNL zoom") && t2.contains("treelet"), "{t2}");
    // No temporary file is left behind.
    for e in std::fs::read_dir(&out).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!name.contains(".tmp-"), "{name} left behind");
    }

    // `isoaccel figures` is the same code.
    let again = tmp.path().join("again");
    let o = common::figures(&results, &again);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("14 of 14 figures drawn"), "{stdout}");
    for f in EXPECTED {
        assert!(again.join(f).is_file(), "isoaccel figures: {f} not written");
    }
}

#[test]
fn a_missing_experiment_is_named_and_the_others_are_drawn() {
    let tmp = tempfile::tempdir().unwrap();
    let results = tmp.path().join("results");
    experiment(&results, "traversal");
    let out = tmp.path().join("figures");
    let o = common::figures(&results, &out);
    let stderr = String::from_utf8_lossy(&o.stderr);
    let stdout = String::from_utf8_lossy(&o.stdout);
    // Something was drawn: success, with the skipped figures named.
    assert!(o.status.success(), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    for f in [
        "traversal-rays.png",
        "traversal-cost.svg",
        "heatmaps-rm-zoom.png",
    ] {
        check_file(
            &out.join(f),
            image::image_dimensions(out.join(f))
                .ok()
                .map(|d| (d.0, d.1)),
        );
    }
    for (figure, file, experiment) in [
        ("loading-bytes", "timeline.csv", "loading"),
        ("memory-footprint", "memory.csv", "memory"),
        ("treelet-height", "treelet_height.csv", "treelet-height"),
        ("overall", "overall.csv", "overall"),
    ] {
        let line = stderr
            .lines()
            .find(|l| l.starts_with(&format!("skipped {figure}:")))
            .unwrap_or_else(|| panic!("{figure} not reported as skipped: {stderr}"));
        assert!(line.contains(file), "{line}");
        assert!(
            line.contains(&format!("isoaccel experiment {experiment}")),
            "{line}"
        );
        assert!(!out.join(format!("{figure}.png")).exists());
    }
    assert!(stdout.contains("3 of 14 figures drawn"), "{stdout}");

    // A JSON file that is not an experiment's: that figure is skipped, naming the file.
    std::fs::write(results.join("traversal/traversal.json"), "[1, 2").unwrap();
    let report = generate(&FigureArgs {
        results: results.clone(),
        out: out.clone(),
    })
    .unwrap();
    let s = report
        .skipped
        .iter()
        .find(|s| s.figure == "traversal-rays")
        .expect("traversal-rays skipped");
    assert!(
        s.reason.contains("traversal.json") && s.reason.contains("not JSON"),
        "{}",
        s.reason
    );
}
