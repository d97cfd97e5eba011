//! The progress bar: frames, FPS, last training return, last evaluation, ETA.

use indicatif::{ProgressBar, ProgressStyle};

/// A progress bar over training frames (hidden when stderr is not a terminal, in which case
/// notes are printed as plain lines).
pub struct Progress {
    bar: ProgressBar,
    last_return: Option<f64>,
    last_eval: Option<f64>,
    fps: f64,
    update_ms: Option<f64>,
}

impl Progress {
    /// A bar from `start` to `total` frames.
    pub fn new(total: u64, start: u64, enabled: bool) -> Self {
        let bar = if enabled {
            ProgressBar::new(total)
        } else {
            ProgressBar::hidden()
        };
        let style = ProgressStyle::with_template(
            "{bar:30.cyan/blue} {pos}/{len} frames | {msg} | {elapsed_precise} ETA {eta_precise}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
        bar.set_style(style);
        bar.set_position(start);
        bar.reset_eta();
        Self {
            bar,
            last_return: None,
            last_eval: None,
            fps: 0.0,
            update_ms: None,
        }
    }

    fn refresh(&self) {
        let fmt = |v: Option<f64>| v.map(|x| format!("{x:.1}")).unwrap_or_else(|| "—".into());
        let update = self
            .update_ms
            .map(|ms| format!(" | update {ms:.0} ms"))
            .unwrap_or_default();
        self.bar.set_message(format!(
            "{:.0} fps{update} | return {} | eval {}",
            self.fps,
            fmt(self.last_return),
            fmt(self.last_eval)
        ));
    }

    /// Moves to `frame`.
    pub fn set_frame(&self, frame: u64) {
        self.bar.set_position(frame);
    }

    /// After a training episode (`update_ms`: the learner's mean update time over it).
    pub fn episode(&mut self, frame: u64, ret: f64, fps: f64, update_ms: Option<f64>) {
        self.last_return = Some(ret);
        self.fps = fps;
        self.update_ms = update_ms.or(self.update_ms);
        self.bar.set_position(frame);
        self.refresh();
    }

    /// After an evaluation.
    pub fn eval(&mut self, frame: u64, mean: f64, std: f64) {
        self.last_eval = Some(mean);
        self.refresh();
        self.note(&format!(
            "eval at frame {frame}: return {mean:.1} ± {std:.1}"
        ));
    }

    /// Prints a line above the bar (or plainly when it is hidden).
    pub fn note(&self, line: &str) {
        if self.bar.is_hidden() {
            eprintln!("{line}");
        } else {
            self.bar.println(line);
        }
    }

    /// [`Progress::note`] for another thread (the broker link reports its waits through it).
    pub fn notes(&self) -> crate::broker::link::Say {
        let bar = self.bar.clone();
        std::sync::Arc::new(move |line: &str| {
            if bar.is_hidden() {
                eprintln!("{line}");
            } else {
                bar.println(line);
            }
        })
    }

    /// Ends the bar.
    pub fn finish(&self) {
        self.bar.finish();
    }
}
