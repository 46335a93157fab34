//! Fixed-capacity latency recorder: the last N samples of a stage, and their percentiles.
//!
//! Recording never allocates, so the control thread can record every step.

/// Samples kept per stage.
pub const WINDOW: usize = 2048;

/// The last [`WINDOW`] samples of one stage, in microseconds.
#[derive(Debug)]
pub struct LatencyWindow {
    samples: Box<[f64; WINDOW]>,
    len: usize,
    next: usize,
    max_ever_us: f64,
}

/// Percentiles of a window.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Percentiles {
    /// Median.
    pub p50_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// Largest sample in the window.
    pub max_us: f64,
    /// Number of samples in the window.
    pub count: usize,
}

impl Clone for LatencyWindow {
    fn clone(&self) -> Self {
        Self {
            samples: self.samples.clone(),
            len: self.len,
            next: self.next,
            max_ever_us: self.max_ever_us,
        }
    }

    /// Copies into the existing buffer: the control thread hands its windows to a recycled
    /// telemetry frame this way without allocating (the derived `clone_from` would allocate a
    /// new 16 KiB box every time).
    fn clone_from(&mut self, source: &Self) {
        self.samples.copy_from_slice(source.samples.as_slice());
        self.len = source.len;
        self.next = source.next;
        self.max_ever_us = source.max_ever_us;
    }
}

impl Default for LatencyWindow {
    fn default() -> Self {
        Self::new()
    }
}

impl LatencyWindow {
    /// An empty window.
    pub fn new() -> Self {
        Self {
            samples: Box::new([0.0; WINDOW]),
            len: 0,
            next: 0,
            max_ever_us: 0.0,
        }
    }

    /// Records one sample; non-finite or negative samples are ignored.
    pub fn record(&mut self, value_us: f64) {
        if !value_us.is_finite() || value_us < 0.0 {
            return;
        }
        self.samples[self.next] = value_us;
        self.next = (self.next + 1) % WINDOW;
        self.len = (self.len + 1).min(WINDOW);
        self.max_ever_us = self.max_ever_us.max(value_us);
    }

    /// Largest sample ever recorded.
    pub fn max_ever_us(&self) -> f64 {
        self.max_ever_us
    }

    /// Percentiles of the window, sorting into `scratch` (reused to avoid allocation).
    pub fn percentiles(&self, scratch: &mut Vec<f64>) -> Percentiles {
        scratch.clear();
        scratch.extend_from_slice(&self.samples[..self.len]);
        if scratch.is_empty() {
            return Percentiles::default();
        }
        scratch.sort_by(f64::total_cmp);
        Percentiles {
            p50_us: percentile(scratch, 0.5),
            p99_us: percentile(scratch, 0.99),
            max_us: percentile(scratch, 1.0),
            count: scratch.len(),
        }
    }
}

/// The `fraction` quantile of ascending `sorted` values (nearest rank); NaN when empty.
pub fn percentile(sorted: &[f64], fraction: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let index = ((sorted.len() - 1) as f64 * fraction).round() as usize;
    sorted[index.min(sorted.len() - 1)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_a_ramp() {
        let mut window = LatencyWindow::new();
        for value in 1..=100 {
            window.record(f64::from(value));
        }
        window.record(f64::NAN);
        let p = window.percentiles(&mut Vec::new());
        assert_eq!(
            (p.p50_us, p.p99_us, p.max_us, p.count),
            (51.0, 99.0, 100.0, 100)
        );
    }

    #[test]
    fn window_keeps_only_the_latest_samples() {
        let mut window = LatencyWindow::new();
        for _ in 0..WINDOW {
            window.record(1000.0);
        }
        for _ in 0..WINDOW {
            window.record(1.0);
        }
        assert_eq!(window.percentiles(&mut Vec::new()).max_us, 1.0);
        assert_eq!(window.max_ever_us(), 1000.0);
    }

    #[test]
    fn clone_from_copies_samples_and_counters() {
        let mut source = LatencyWindow::new();
        for value in 1..=10 {
            source.record(f64::from(value));
        }
        let mut copy = LatencyWindow::new();
        copy.record(500.0);
        copy.clone_from(&source);
        assert_eq!(
            copy.percentiles(&mut Vec::new()),
            source.percentiles(&mut Vec::new())
        );
        assert_eq!(copy.max_ever_us(), 10.0);
    }
}
