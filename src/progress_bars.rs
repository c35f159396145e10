//! Progress as the command line shows it (feature `bars`): bars on a terminal, plain stage
//! lines on standard error otherwise, each stage's end with its wall time, CPU time and
//! peak memory; [`Bars`] shows the library's stages ([`crate::progress::Progress`])
//! through them. The CLI and the Python package both show progress this way.

use std::io::IsTerminal;

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::progress::Progress as StageProgress;

/// A set of progress bars that stays quiet (no bars, just stage lines on stderr) when
/// standard error is not a terminal.
pub struct Terminal {
    multi: MultiProgress,
    interactive: bool,
}

impl Default for Terminal {
    fn default() -> Self {
        Self::new()
    }
}

impl Terminal {
    /// Bars when stderr is a terminal.
    pub fn new() -> Self {
        let interactive = std::io::stderr().is_terminal();
        let target = if interactive {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        };
        Terminal {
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

/// What the process had used when a stage started: wall clock, CPU seconds.
#[derive(Clone, Copy)]
struct Mark {
    wall: std::time::Instant,
    cpu: Option<f64>,
}

impl Mark {
    fn now() -> Self {
        Mark {
            wall: std::time::Instant::now(),
            cpu: cpu_seconds(),
        }
    }
}

/// The process's user + system CPU seconds so far (Linux `/proc/self/stat`).
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // The fields after the command name (which may hold spaces) in parentheses.
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // utime and stime are fields 14 and 15 of the whole line: 12 and 13 after ')'.
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    // Linux reports them in clock ticks of 1/100 s on every architecture it runs on.
    Some(ticks / 100.0)
}

/// The process's peak resident memory so far, MiB (Linux `VmHWM`).
fn peak_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// Stage lines plus a bar per stage; each stage's end is reported with its wall time,
/// the CPU time the process spent in it and the peak memory so far.
pub struct Bars<'a> {
    progress: &'a Terminal,
    bar: std::sync::Mutex<Option<(ProgressBar, String, Mark)>>,
    label: String,
}

impl<'a> Bars<'a> {
    /// Bars drawn through `progress`.
    pub fn new(progress: &'a Terminal) -> Self {
        Self::labelled(progress, "")
    }

    /// Bars whose stage lines and messages start with `label` (runs side by side).
    pub fn labelled(progress: &'a Terminal, label: &str) -> Self {
        Bars {
            progress,
            bar: std::sync::Mutex::new(None),
            label: label.to_string(),
        }
    }

    /// Finishes the current stage's bar.
    pub fn finish(&self) {
        if let Some(stage) = self.bar.lock().unwrap_or_else(|e| e.into_inner()).take() {
            self.end(stage);
        }
    }

    /// Ends a stage: its bar, and a line with what it took.
    fn end(&self, (bar, name, start): (ProgressBar, String, Mark)) {
        bar.finish();
        let wall = start.wall.elapsed().as_secs_f64();
        let cpu = match (start.cpu, cpu_seconds()) {
            (Some(a), Some(b)) => format!(", {:.1} s process CPU", b - a),
            _ => String::new(),
        };
        let peak = peak_mib().map_or(String::new(), |m| format!(", peak {m:.0} MiB"));
        self.progress
            .stage(&format!("done: {name}: {wall:.1} s wall{cpu}{peak}"));
    }
}

impl StageProgress for Bars<'_> {
    fn stage(&self, name: &str, total: usize) {
        let mut bar = self.bar.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(stage) = bar.take() {
            self.end(stage);
        }
        let name = format!("{}{name}", self.label);
        self.progress.stage(&format!("stage: {name} ({total})"));
        let new = self.progress.bar(total as u64, &name);
        *bar = Some((new, name, Mark::now()));
    }
    fn advance(&self) {
        if let Some((b, _, _)) = self.bar.lock().unwrap_or_else(|e| e.into_inner()).as_ref() {
            b.inc(1);
        }
    }
}
