//! Progress bars: one style for every long step (builds, generation, HQ frames, experiments),
//! drawn on stderr only when it is a terminal. The libraries report progress through
//! [`structures::progress::Progress`]; this is the sink that draws it.

use std::io::IsTerminal;
use std::sync::{Arc, Mutex};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use structures::progress::{Progress, ProgressSink};

/// The one template of every bar.
const TEMPLATE: &str = "{prefix:>28} [{bar:30}] {pos}/{len} {msg} ({elapsed} / eta {eta})";

/// Whether bars are drawn: stderr is a terminal.
pub fn drawn() -> bool {
    std::io::stderr().is_terminal()
}

/// A bar of `len` steps labelled `what`; hidden when stderr is not a terminal.
pub fn bar(len: u64, what: &str) -> ProgressBar {
    if !drawn() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr());
    if let Ok(style) = ProgressStyle::with_template(TEMPLATE) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_prefix(what.to_string());
    bar
}

/// Draws each step a library reports as a bar of its own.
struct Bars(Mutex<Option<ProgressBar>>);

impl ProgressSink for Bars {
    fn begin(&self, what: &str, total: u64) {
        let mut b = self.0.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(old) = b.take() {
            old.finish_and_clear();
        }
        *b = Some(bar(total, what));
    }
    fn advance(&self, n: u64) {
        if let Some(b) = &*self.0.lock().unwrap_or_else(|e| e.into_inner()) {
            b.inc(n);
        }
    }
    fn end(&self) {
        if let Some(b) = self.0.lock().unwrap_or_else(|e| e.into_inner()).take() {
            b.finish_and_clear();
        }
    }
}

/// What a library's builds report to: bars on a terminal, nothing otherwise.
pub fn reported() -> Progress {
    if drawn() {
        Progress::to(Arc::new(Bars(Mutex::new(None))))
    } else {
        Progress::none()
    }
}
