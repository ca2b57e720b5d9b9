//! Faults injected on purpose, so that tests can show a failure surfaces as an error rather
//! than a hang (feature `fault-injection`: the workspace's tests turn it on, so the
//! `isoaccel` binary they run has it; `cargo build` of the command line does not).
//!
//! `ISOACCEL_FAULT=POINT` makes [`point`]`(POINT)` panic, as a bug there would:
//!
//! | point | where |
//! |---|---|
//! | `treelet-loader` | the treelet loader thread, at the start of each level of its sweep |
//! | `wald-loader` | wald's MMU loader thread ([`crate::ooc::Loader`]), before each read |
//!
//! and `ISOACCEL_FAULT=truncate-after-read` makes the first page read of any out-of-core
//! structure file truncate that file to 4 KiB right after the read, as another process
//! truncating it while it is in use would ([`truncate_point`]). With the feature,
//! `Treelet::hold_loading` also pauses treelet's sweep (a held loader, for tests that need
//! frames before the finer levels arrive).

/// Panic when `ISOACCEL_FAULT` is `name`.
pub fn point(name: &str) {
    if std::env::var_os("ISOACCEL_FAULT").is_some_and(|v| v == name) {
        panic!("fault injected at {name} (ISOACCEL_FAULT={name})");
    }
}

/// When `ISOACCEL_FAULT` is `name`, truncate `path` to `len` bytes, once per process.
pub fn truncate_point(name: &str, path: &std::path::Path, len: u64) {
    use std::sync::atomic::{AtomicBool, Ordering};
    static DONE: AtomicBool = AtomicBool::new(false);
    if std::env::var_os("ISOACCEL_FAULT").is_some_and(|v| v == name)
        && !DONE.swap(true, Ordering::Relaxed)
    {
        let truncated = std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .and_then(|f| f.set_len(len));
        if let Err(e) = truncated {
            panic!("fault {name}: truncating {}: {e}", path.display());
        }
    }
}
