//! Progress on stderr while a long phase runs (a run's samples, a simulation's, the host's floor,
//! a plan's cases): drawn only when stderr is a terminal, so CI logs stay quiet.

/// A progress bar of `len` `units` on stderr (drawn only when stderr is a terminal).
pub fn bar(len: u64, units: &str) -> indicatif::ProgressBar {
    let progress = indicatif::ProgressBar::new(len);
    progress.set_style(
        indicatif::ProgressStyle::with_template(&format!("{{msg}} [{{bar:40}}] {{pos}}/{{len}} {units}, {{elapsed}}"))
            .expect("a valid template")
            .progress_chars("=> "),
    );
    progress
}
