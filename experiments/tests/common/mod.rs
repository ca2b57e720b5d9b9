//! What the integration tests of the `isoaccel` binary share: running it in a folder and
//! reading what it printed.

// Each test crate uses some of these, not all.
#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Output};

/// The experiments `experiment all` runs, in its order (written out here, so that the tests
/// notice one going missing).
pub const EXPERIMENTS: [&str; 6] = [
    "traversal",
    "loading",
    "memory",
    "treelet-height",
    "overall",
    "iso-sweep",
];

/// Run the built `isoaccel` binary with `args` in `dir`.
pub fn isoaccel(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_isoaccel"))
        .current_dir(dir)
        .args(args)
        .output()
        .expect("the isoaccel binary runs")
}

/// Run the built `isoaccel figures --results RESULTS --out OUT` (in the tests' folder).
pub fn figures(results: &Path, out: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_isoaccel"))
        .arg("figures")
        .arg("--results")
        .arg(results)
        .arg("--out")
        .arg(out)
        .output()
        .expect("the isoaccel binary runs")
}

/// Asserts that `text` holds every one of `words`; `what` names the text in a failure.
pub fn assert_has(text: &str, words: &[&str], what: &str) {
    for w in words {
        assert!(text.contains(w), "{what}: `{w}` not in:\n{text}");
    }
}

/// Bytes printed, as text.
pub fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// A new temporary folder holding data set `name`, `size` voxels a side, as `file` (written by
/// `isoaccel generate`).
pub fn folder_with(name: &str, file: &str, size: &str) -> tempfile::TempDir {
    let d = tempfile::tempdir().unwrap();
    ok(d.path(), &["generate", name, "--size", size, "--out", file]);
    assert!(d.path().join(file).is_file(), "{file} was not written");
    d
}

/// A command line's arguments, split at white space (for lines whose arguments hold none).
pub fn args(line: &str) -> Vec<&str> {
    line.split_whitespace().collect()
}

/// Run a command that must succeed; returns its stdout.
pub fn ok(dir: &Path, args: &[&str]) -> String {
    let out = isoaccel(dir, args);
    assert!(
        out.status.success(),
        "isoaccel {args:?} failed with {}:\n{}",
        out.status,
        text(&out.stderr)
    );
    text(&out.stdout)
}

/// Every field of a results file's provenance is there; `what` names the file.
pub fn check_provenance(prov: &serde_json::Value, what: &str) {
    for field in [
        "command_line",
        "git_revision",
        "date",
        "cpu",
        "cores",
        "memory_bytes",
        "threads",
        "rustc_version",
        "build_profile",
    ] {
        assert!(
            !prov[field].is_null(),
            "{what}: provenance lacks {field}: {prov}"
        );
    }
}
