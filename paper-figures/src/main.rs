//! `paper-figures`: reads results/ and draws the comparison plots and images.
//!
//! The plots themselves come with the experiments (issue 10). Until then this binary lists the
//! result files it finds, so that the pipeline's shape (results/ in, figures out) is in place.

use std::path::Path;

use anyhow::{Context, Result};

fn main() -> Result<()> {
    let results = Path::new("results");
    if !results.exists() {
        eprintln!("paper-figures: no results/ folder; run `isoaccel compare` first");
        return Ok(());
    }
    let mut found = Vec::new();
    for entry in std::fs::read_dir(results).context("reading results/")? {
        let entry = entry?;
        if entry.file_type()?.is_dir() {
            for f in std::fs::read_dir(entry.path())? {
                let f = f?.path();
                if f.extension().is_some_and(|e| e == "csv" || e == "json") {
                    found.push(f);
                }
            }
        }
    }
    found.sort();
    println!(
        "paper-figures: {} result files (plots are not implemented yet):",
        found.len()
    );
    for f in found {
        println!("  {}", f.display());
    }
    Ok(())
}
