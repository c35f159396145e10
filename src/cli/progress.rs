//! Progress display: bars on a terminal, plain stage lines otherwise.

use std::io::IsTerminal;

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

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
