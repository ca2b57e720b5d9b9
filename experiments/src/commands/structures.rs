//! `isoaccel structures`: the catalog.

use anyhow::Result;

/// `isoaccel structures`: the catalog.
pub fn structures() -> Result<()> {
    for d in structures::catalog::DESCRIPTORS {
        let file = match d.file {
            Some(f) => format!("file .{}", f.extension),
            None => "built in memory".to_string(),
        };
        let ooc = if d.out_of_core { ", out of core" } else { "" };
        println!("{:<12} {} ({file}{ooc})", d.name, d.summary);
        for p in d.params {
            println!(
                "{:<12}   --param {}=… (default {}): {}",
                "", p.key, p.default, p.help
            );
        }
    }
    Ok(())
}
