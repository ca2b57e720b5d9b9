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

/// Panic when `ISOACCEL_FAULT` is `name`.
pub fn point(name: &str) {
    if std::env::var_os("ISOACCEL_FAULT").is_some_and(|v| v == name) {
        panic!("fault injected at {name} (ISOACCEL_FAULT={name})");
    }
}
