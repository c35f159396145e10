//! Progress display: bars on a terminal, plain stage lines otherwise; [`Bars`] shows the
//! library's stages ([`ssw::progress::Progress`]) through them.

use std::io::IsTerminal;

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use ssw::progress::Progress as StageProgress;

/// A set of progress bars that stays quiet (no bars, just stage lines on stderr) when
/// standard error is not a terminal.
pub struct Progress {
    multi: MultiProgress,
    interactive: bool,
}

impl Progress {
    /// Bars when stderr is a terminal.
    pub fn new() -> Self {
        let interactive = std::io::stderr().is_terminal();
        let target = if interactive {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        };
        Progress {
            multi: MultiProgress::with_draw_target(target),
            interactive,
        }
    }

    /// Prints a stage line (always shown).
    pub fn stage(&self, text: &str) {
        if self.interactive {
            let _ = self.multi.println(text);
        } else {
            eprintln!("{text}");
        }
    }

    /// A bar of `len` units with a message.
    pub fn bar(&self, len: u64, message: &str) -> ProgressBar {
        let bar = self.multi.add(ProgressBar::new(len));
        bar.set_style(
            ProgressStyle::with_template(
                "{msg:<28} [{bar:30}] {pos}/{len} ({elapsed}, eta {eta}) {prefix}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        bar.set_message(message.to_string());
        bar
    }
}

/// Stage lines plus a bar per stage.
pub struct Bars<'a> {
    progress: &'a Progress,
    bar: std::sync::Mutex<Option<ProgressBar>>,
    label: String,
}

impl<'a> Bars<'a> {
    /// Bars drawn through `progress`.
    pub fn new(progress: &'a Progress) -> Self {
        Self::labelled(progress, "")
    }

    /// Bars whose stage lines and messages start with `label` (runs side by side).
    pub fn labelled(progress: &'a Progress, label: &str) -> Self {
        Bars {
            progress,
            bar: std::sync::Mutex::new(None),
            label: label.to_string(),
        }
    }

    /// Finishes the current stage's bar.
    pub fn finish(&self) {
        if let Some(b) = self.bar.lock().unwrap_or_else(|e| e.into_inner()).take() {
            b.finish();
        }
    }
}

impl StageProgress for Bars<'_> {
    fn stage(&self, name: &str, total: usize) {
        let mut bar = self.bar.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(b) = bar.take() {
            b.finish();
        }
        let name = format!("{}{name}", self.label);
        self.progress.stage(&format!("stage: {name} ({total})"));
        *bar = Some(self.progress.bar(total as u64, &name));
    }
    fn advance(&self) {
        if let Some(b) = self.bar.lock().unwrap_or_else(|e| e.into_inner()).as_ref() {
            b.inc(1);
        }
    }
}
