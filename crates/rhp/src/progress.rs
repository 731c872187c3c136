//! A small progress bar on stderr: redrawn in place on a terminal, one line per ~5 % otherwise
//! (logs of CI and cluster jobs stay readable).

use std::io::{IsTerminal, Write};
use std::sync::Mutex;
use std::time::Instant;

pub struct Progress {
    label: String,
    total: usize,
    inner: Mutex<(usize, usize)>, // done, last printed percentage bucket
    start: Instant,
    tty: bool,
    quiet: bool,
}

impl Progress {
    pub fn new(label: &str, total: usize, quiet: bool) -> Self {
        Progress {
            label: label.to_string(),
            total,
            inner: Mutex::new((0, usize::MAX)),
            start: Instant::now(),
            tty: std::io::stderr().is_terminal(),
            quiet,
        }
    }

    /// One more item done; `note` is shown after the counts.
    pub fn inc(&self, note: &str) {
        let mut g = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        g.0 += 1;
        let done = g.0;
        if self.quiet {
            return;
        }
        let frac = done as f64 / self.total.max(1) as f64;
        let bucket = (frac * 20.0) as usize;
        if !self.tty && bucket == g.1 && done != self.total {
            return;
        }
        g.1 = bucket;
        let el = self.start.elapsed().as_secs_f64();
        let eta = if done > 0 {
            el / done as f64 * (self.total - done) as f64
        } else {
            0.0
        };
        let w = 30;
        let filled = ((frac * w as f64) as usize).min(w);
        let bar: String = "#".repeat(filled) + &"-".repeat(w - filled);
        let line = format!(
            "{} [{bar}] {done}/{} {:.0} s elapsed, ~{:.0} s left  {note}",
            self.label, self.total, el, eta
        );
        let mut e = std::io::stderr().lock();
        if self.tty {
            let _ = write!(e, "\r\x1b[2K{line}");
            if done == self.total {
                let _ = writeln!(e);
            }
        } else {
            let _ = writeln!(e, "{line}");
        }
        let _ = e.flush();
    }
}
