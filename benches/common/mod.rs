//! What the benches share.

use criterion::Criterion;

/// Criterion with its HTML report: plotters draws text through ab_glyph in this workspace
/// (paper-figures' feature), which needs the sans-serif font registered before any plot.
pub fn config() -> Criterion {
    paper_figures::draw::register_fonts().expect("the embedded DejaVu Sans font registers");
    Criterion::default()
}

/// The bench's `main`: criterion under [`config`] running `$target`.
macro_rules! bench_main {
    ($target:path) => {
        criterion::criterion_group! {
            name = benches;
            config = $crate::common::config();
            targets = $target
        }
        criterion::criterion_main!(benches);
    };
}
pub(crate) use bench_main;
