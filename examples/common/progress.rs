//! The progress bar of the examples' parallel loops: a count of finished items.
use indicatif::{ProgressBar, ProgressStyle};

/// A bar of `len` items named `unit`, prefixed `prefix`, with the elapsed time, an estimate
/// of the rest and a message (drawn on a terminal only).
pub fn counter(len: usize, prefix: &'static str, unit: &str) -> ProgressBar {
    let bar = ProgressBar::new(len as u64);
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{{prefix}} [{{bar:40}}] {{pos}}/{{len}} {unit}, {{elapsed}} (eta {{eta}}) {{msg}}"
        ))
        .expect("a valid template")
        .progress_chars("=> "),
    );
    bar.set_prefix(prefix);
    bar
}
