//! The warning for iso-values outside a volume's value range: such an iso-value has no
//! surface, so an image of it is the background only and every ray misses. Not an error (a
//! sweep may pass the ends on purpose), but said on stderr, with the range and a value to try.

use std::collections::HashSet;
use std::sync::Mutex;

/// The iso-values of `isos` outside `[lo, hi]`.
pub fn outside(isos: &[f32], (lo, hi): (f32, f32)) -> Vec<f32> {
    isos.iter().copied().filter(|&v| v < lo || v > hi).collect()
}

/// The warning for `isos` against the value range of `what` (`None` when all are inside);
/// `suggest` is the value to try instead and where it comes from.
pub fn warning(what: &str, isos: &[f32], range: (f32, f32), suggest: &str) -> Option<String> {
    let out = outside(isos, range);
    if out.is_empty() {
        return None;
    }
    let list: Vec<String> = out.iter().map(|v| v.to_string()).collect();
    Some(format!(
        "isoaccel: warning: iso {} outside the value range {} .. {} of {what}: no surface there \
         (an image of it is the background only, every ray misses); try {suggest}",
        list.join(", "),
        range.0,
        range.1
    ))
}

/// The suggestion for a volume whose data set is not known: the middle of its range, and the
/// data sets' own iso-values (for a volume `isoaccel generate` wrote).
pub fn suggestion_for_file(range: (f32, f32)) -> String {
    let mid = range.0 + (range.1 - range.0) / 2.0;
    let own: Vec<String> = harness::datasets::datasets()
        .iter()
        .map(|d| format!("{} {}", d.name, d.default_iso))
        .collect();
    format!(
        "a value inside, e.g. {mid} (the middle); the generated data sets' default iso-values \
         are {}",
        own.join(", ")
    )
}

/// Print `warning` on stderr once per process (a command running several experiments checks
/// the same data set more than once).
pub fn warn_once(warning: Option<String>) {
    static SAID: Mutex<Option<HashSet<String>>> = Mutex::new(None);
    let Some(w) = warning else { return };
    let mut said = SAID.lock().unwrap_or_else(|e| e.into_inner());
    if said.get_or_insert_with(HashSet::new).insert(w.clone()) {
        eprintln!("{w}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_values_outside_the_range_are_reported() {
        assert!(outside(&[0.0, 16.0, 255.0], (0.0, 255.0)).is_empty());
        assert_eq!(
            outside(&[-0.5, 16.0, 300.0], (0.0, 255.0)),
            vec![-0.5, 300.0]
        );
        assert!(warning("v", &[16.0], (0.0, 255.0), "16").is_none());
        let w = warning("rm.nrrd", &[300.0], (0.0, 255.0), "16 (rm's own)").unwrap();
        assert!(
            w.contains("300")
                && w.contains("0 .. 255")
                && w.contains("rm.nrrd")
                && w.contains("16 (rm's own)"),
            "{w}"
        );
        let s = suggestion_for_file((-1.0, 1.0));
        assert!(s.contains("e.g. 0 ") && s.contains("rm 16"), "{s}");
    }
}
