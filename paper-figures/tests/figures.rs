//! The `paper-figures` binary on results it cannot draw from: no folder, an empty folder. (The
//! figures of a real experiment run are tested in `experiments/tests/figures.rs`, beside the
//! `isoaccel` binary that makes the results.)

use std::path::Path;
use std::process::Command;

#[test]
fn no_results_is_an_error() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |results: &Path| {
        Command::new(env!("CARGO_BIN_EXE_paper-figures"))
            .arg("--results")
            .arg(results)
            .arg("--out")
            .arg(tmp.path().join("out"))
            .output()
            .unwrap()
    };
    let o = run(&tmp.path().join("nothing-here"));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("nothing-here") && stderr.contains("isoaccel compare"),
        "{stderr}"
    );
    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let o = run(&empty);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("nothing could be drawn"), "{stderr}");
    assert!(
        stderr.contains("traversal.csv: missing (written by `isoaccel experiment traversal`)"),
        "{stderr}"
    );
}
