//! Plain-text progress lines for long work: a run whose standard error is not a terminal (a
//! file, a pipe, a batch job's output, where a progress bar cannot be drawn) and a sweep, whose
//! runs go on side by side. The CLI prints them at most every so many seconds of wall time
//! ([`Throttle`]); the text is built here, from figures passed in, so that it can be tested
//! without a clock.
use crate::run::Progress;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// A wall-clock duration as people read it: "42 s", "7 min 05 s", "2 h 03 min".
pub fn human_duration(s: f64) -> String {
    if !s.is_finite() || s < 0.0 {
        return "?".to_string();
    }
    let t = s.round() as u64;
    match t {
        0..=59 => format!("{t} s"),
        60..=3599 => format!("{} min {:02} s", t / 60, t % 60),
        _ => format!("{} h {:02} min", t / 3600, (t % 3600) / 60),
    }
}

/// Wall time still to go (s) if the rest goes at the average pace so far: `elapsed_s` for the
/// `fraction` (0–1) done. `None` before any progress.
pub fn time_left_s(elapsed_s: f64, fraction: f64) -> Option<f64> {
    if fraction > 0.0 && elapsed_s.is_finite() && elapsed_s >= 0.0 {
        Some(elapsed_s * (1.0 - fraction.min(1.0)) / fraction)
    } else {
        None
    }
}

/// The fraction (0–1) of a run's planned simulated time that is done.
pub fn fraction_done(p: &Progress) -> f64 {
    if p.total_s > 0.0 {
        (p.time_s / p.total_s).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// The line of one run after `elapsed_s` of wall time, e.g. "progress: 60.0 of 601.3 s
/// simulated (10.0 %), 11.6× real time, 5.2 s elapsed, about 47 s left". The total counts the
/// settling's longest allowed time, so a run whose apples settle earlier ends before 100 %.
pub fn run_line(p: &Progress, elapsed_s: f64) -> String {
    let f = fraction_done(p);
    let rate = if elapsed_s > 0.0 {
        format!("{:.1}× real time", p.time_s / elapsed_s)
    } else {
        "–× real time".to_string()
    };
    format!(
        "progress: {:.1} of {:.1} s simulated{} ({:.1} %), {rate}, {} elapsed, about {} left",
        p.time_s,
        p.total_s,
        if p.settling { ", settling" } else { "" },
        100.0 * f,
        human_duration(elapsed_s),
        time_left_s(elapsed_s, f).map_or_else(|| "?".to_string(), human_duration),
    )
}

/// The line of a sweep of `total` runs of which `done` have ended, while the runs in progress
/// are at the fractions `running` (0–1 each), after `elapsed_s` of wall time, e.g. "sweep: 2 of
/// 8 runs done, 2 running (41 %, 63 %); 30.5 % of all runs' simulated time, 8 min 12 s
/// elapsed, about 18 min 40 s left". Every run counts the same in the share done (the runs of
/// a sweep usually last alike), so with runs of very different lengths the time left is rough.
pub fn sweep_line(total: usize, done: usize, running: &[f64], elapsed_s: f64) -> String {
    let share = if total > 0 {
        (done as f64 + running.iter().map(|f| f.clamp(0.0, 1.0)).sum::<f64>()) / total as f64
    } else {
        1.0
    };
    let each: Vec<String> = running
        .iter()
        .map(|f| format!("{:.0} %", 100.0 * f.clamp(0.0, 1.0)))
        .collect();
    format!(
        "sweep: {done} of {total} runs done, {} running{}; {:.1} % of all runs' simulated time, \
         {} elapsed, about {} left",
        running.len(),
        if each.is_empty() {
            String::new()
        } else {
            format!(" ({})", each.join(", "))
        },
        100.0 * share,
        human_duration(elapsed_s),
        time_left_s(elapsed_s, share).map_or_else(|| "?".to_string(), human_duration),
    )
}

/// A size in bytes as people read it, in decimal units: "950 B", "12.3 kB", "462.7 MB",
/// "17.76 GB".
pub fn human_bytes(b: u64) -> String {
    let x = b as f64;
    match b {
        0..=999 => format!("{b} B"),
        1_000..=999_999 => format!("{:.1} kB", x / 1e3),
        1_000_000..=999_999_999 => format!("{:.1} MB", x / 1e6),
        _ => format!("{:.2} GB", x / 1e9),
    }
}

/// Simulated shaking time (s) after which [`LogForecast`] forecasts the log's size **(ours)**:
/// long enough for the drive's ramp-up (signal3's is 1 s) and a few shaking periods.
pub const FORECAST_AFTER_S: f64 = 5.0;

/// The size a log will have at the end of its run, forecast from its growth since the shaking
/// started (settling writes at another rate), and a warning when the disk it is on has less
/// room than the rest of it needs. The log's bytes grow about in proportion to the simulated
/// time of shaking (one message per contact event, and states at a fixed rate).
#[derive(Debug, Default)]
pub struct LogForecast {
    /// Simulated time (s) and log size (B) at the first report of the shaking.
    start: Option<(f64, u64)>,
    /// Whether the disk warning was given (it is given once).
    warned: bool,
}

impl LogForecast {
    /// A forecast before any report.
    pub fn new() -> Self {
        Self::default()
    }

    /// Take the report `p` with the log at `written` bytes. Returns the forecast size at the
    /// end (B) once the shaking has gone on for [`FORECAST_AFTER_S`] of simulated time: the
    /// bytes so far plus the rate since the shaking started times the simulated time left.
    pub fn update(&mut self, p: &Progress, written: u64) -> Option<u64> {
        if p.settling {
            return None;
        }
        let &mut (t0, b0) = self.start.get_or_insert((p.time_s, written));
        let shaken = p.time_s - t0;
        if shaken < FORECAST_AFTER_S {
            return None;
        }
        let rate = written.saturating_sub(b0) as f64 / shaken;
        let left = (p.total_s - p.time_s).max(0.0);
        Some(written.saturating_add((rate * left).round() as u64))
    }

    /// The warning, given once, when the forecast `expected` size needs more than the `free`
    /// bytes left on the log's disk beyond the `written` ones.
    pub fn disk_warning(&mut self, expected: u64, written: u64, free: u64) -> Option<String> {
        let more = shortfall(expected, written, free).filter(|_| !self.warned)?;
        self.warned = true;
        Some(format!(
            "at its rate so far the log will be about {} at the end, {} more than now, but its \
             disk has {} free: the run will stop with an error when the disk is full (the log \
             stays readable up to there). Free some space, or stop the run and write a smaller \
             log (--log-format v2 --zstd-level 1, --no-viewer) or to another disk (--out)",
            human_bytes(expected),
            human_bytes(more),
            human_bytes(free)
        ))
    }
}

/// The bytes still to come when a log (or a sweep's logs) forecast at `expected` bytes, now at
/// `written`, needs more than the `free` bytes of its disk; `None` when the rest fits.
fn shortfall(expected: u64, written: u64, free: u64) -> Option<u64> {
    let more = expected.saturating_sub(written);
    (more > free).then_some(more)
}

/// The warning for a sweep whose logs are forecast at `expected` bytes in all, when that
/// needs more than the `free` bytes left on their disk beyond the `written` ones (the caller
/// gives it once).
pub fn sweep_disk_warning(expected: u64, written: u64, free: u64) -> Option<String> {
    shortfall(expected, written, free).map(|more| {
        format!(
            "at their rate so far the sweep's logs will be about {} in all, {} more than now, \
             but their disk has {} free: the runs will fail one after the other when the disk \
             is full (each log stays readable up to its last complete chunk). Free some space, \
             or stop the sweep and write smaller logs (--log-format v2 --zstd-level 1, \
             --no-viewer) or to another disk (--out-dir)",
            human_bytes(expected),
            human_bytes(more),
            human_bytes(free)
        )
    })
}

/// The log's part of a progress line: "log 1.20 GB, about 17.76 GB at the end" (without a
/// forecast: "log 1.20 GB").
pub fn log_part(written: u64, expected: Option<u64>) -> String {
    size_part("log", written, expected)
}

/// A sweep line's part for its logs: "logs 1.20 GB, about 17.76 GB at the end".
pub fn logs_part(written: u64, expected: Option<u64>) -> String {
    size_part("logs", written, expected)
}

fn size_part(noun: &str, written: u64, expected: Option<u64>) -> String {
    match expected {
        Some(e) => format!(
            "{noun} {}, about {} at the end",
            human_bytes(written),
            human_bytes(e)
        ),
        None => format!("{noun} {}", human_bytes(written)),
    }
}

/// Where one run of a sweep is, for [`sweep_log_forecast`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RunState {
    /// Not started.
    NotStarted,
    /// Running, at this fraction (0–1) of its planned simulated time.
    Running(f64),
    /// Ended, with or without success.
    Ended,
}

/// Share of its planned simulated time a running run must have done before its log's size is
/// extrapolated for [`sweep_log_forecast`] **(ours)**.
pub const SWEEP_FORECAST_FROM: f64 = 0.05;
/// Size a running run's log must have reached before it is extrapolated for
/// [`sweep_log_forecast`] **(ours)**: the file grows a chunk at a time (chunks of 1 MiB before
/// compression, `log::WriterOptions::chunk_size_bytes`), so a smaller one says little.
pub const SWEEP_FORECAST_MIN_BYTES: u64 = 1_000_000;

/// The total size of a sweep's logs at its end, forecast from each run's state and log size so
/// far (B): an ended run's log as it is; a running run's size over its fraction done, once
/// that is at least [`SWEEP_FORECAST_FROM`] and its log at least [`SWEEP_FORECAST_MIN_BYTES`];
/// any other run at the mean of those. `None` until some run has ended or gone far enough.
/// Rough when the runs differ much, and early in a run (its fraction counts the settling,
/// whose log grows at another rate).
pub fn sweep_log_forecast(runs: &[(RunState, u64)]) -> Option<u64> {
    let known: Vec<f64> = runs
        .iter()
        .filter_map(|&(state, bytes)| match state {
            RunState::Ended => Some(bytes as f64),
            RunState::Running(f)
                if f >= SWEEP_FORECAST_FROM && bytes >= SWEEP_FORECAST_MIN_BYTES =>
            {
                Some(bytes as f64 / f.min(1.0))
            }
            _ => None,
        })
        .collect();
    if known.is_empty() {
        return None;
    }
    let mean = known.iter().sum::<f64>() / known.len() as f64;
    let unknown = runs.len() - known.len();
    Some((known.iter().sum::<f64>() + mean * unknown as f64).round() as u64)
}

/// Lets a line through at most once per interval of wall time (the first one after the first
/// interval); an interval of zero lets every line through.
#[derive(Debug)]
pub struct Throttle {
    every: Duration,
    last: Mutex<Instant>,
}

impl Throttle {
    /// A throttle whose first interval starts now.
    pub fn new(every: Duration) -> Self {
        Throttle {
            every,
            last: Mutex::new(Instant::now()),
        }
    }

    /// Whether a line may go out now (and if so, the next interval starts).
    pub fn ready(&self) -> bool {
        let mut last = self.last.lock().unwrap_or_else(|e| e.into_inner());
        let now = Instant::now();
        if now.duration_since(*last) >= self.every {
            *last = now;
            true
        } else {
            false
        }
    }
}

/// Where the runs of a sweep are, shared by its worker threads: per run, not started, the
/// fraction done, or ended. Runs are named by their index in the sweep's plan.
#[derive(Debug)]
pub struct SweepProgress {
    /// The plan indices of the runs, ascending.
    indices: Vec<usize>,
    /// Per run (same order): `f64` bits of the fraction done, or [`NOT_STARTED`] / [`ENDED`].
    runs: Vec<AtomicU64>,
    ended: AtomicUsize,
}

/// [`SweepProgress`] slot of a run that has not started (not a valid `f64` fraction).
const NOT_STARTED: u64 = u64::MAX;
/// [`SweepProgress`] slot of a run that has ended (not a valid `f64` fraction).
const ENDED: u64 = u64::MAX - 1;

impl SweepProgress {
    /// The runs with these plan indices, none started.
    pub fn new(indices: &[usize]) -> Self {
        let mut indices = indices.to_vec();
        indices.sort_unstable();
        indices.dedup();
        SweepProgress {
            runs: indices
                .iter()
                .map(|_| AtomicU64::new(NOT_STARTED))
                .collect(),
            indices,
            ended: AtomicUsize::new(0),
        }
    }

    fn slot(&self, index: usize) -> Option<&AtomicU64> {
        let k = self.indices.binary_search(&index).ok()?;
        self.runs.get(k)
    }

    /// Run `index` (of the plan) is at `p` (ignored once the run has ended).
    pub fn update(&self, index: usize, p: &Progress) {
        if let Some(r) = self.slot(index) {
            let f = fraction_done(p).to_bits();
            let _ = r.fetch_update(Ordering::Relaxed, Ordering::Relaxed, |b| {
                (b != ENDED).then_some(f)
            });
        }
    }

    /// Run `index` (of the plan) has ended, with or without success.
    pub fn end(&self, index: usize) {
        if let Some(r) = self.slot(index) {
            if r.swap(ENDED, Ordering::Relaxed) != ENDED {
                self.ended.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Each run's plan index and state, in plan order.
    pub fn states(&self) -> Vec<(usize, RunState)> {
        self.indices
            .iter()
            .zip(&self.runs)
            .map(|(&i, r)| {
                let state = match r.load(Ordering::Relaxed) {
                    NOT_STARTED => RunState::NotStarted,
                    ENDED => RunState::Ended,
                    b => RunState::Running(f64::from_bits(b)),
                };
                (i, state)
            })
            .collect()
    }

    /// [`sweep_line`] of the present state after `elapsed_s` of wall time (the runs in
    /// progress in plan order).
    pub fn line(&self, elapsed_s: f64) -> String {
        let running: Vec<f64> = self
            .runs
            .iter()
            .map(|r| r.load(Ordering::Relaxed))
            .filter(|&b| b != NOT_STARTED && b != ENDED)
            .map(f64::from_bits)
            .collect();
        sweep_line(
            self.runs.len(),
            self.ended.load(Ordering::Relaxed),
            &running,
            elapsed_s,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(time_s: f64, total_s: f64, settling: bool) -> Progress {
        Progress {
            time_s,
            total_s,
            settling,
        }
    }

    #[test]
    fn durations_read_as_seconds_minutes_and_hours() {
        assert_eq!(human_duration(0.4), "0 s");
        assert_eq!(human_duration(59.4), "59 s");
        assert_eq!(human_duration(59.6), "1 min 00 s");
        assert_eq!(human_duration(425.0), "7 min 05 s");
        assert_eq!(human_duration(3599.0), "59 min 59 s");
        assert_eq!(human_duration(7380.0), "2 h 03 min");
        assert_eq!(human_duration(f64::NAN), "?");
        assert_eq!(human_duration(-1.0), "?");
    }

    #[test]
    fn sizes_read_in_decimal_units() {
        assert_eq!(human_bytes(0), "0 B");
        assert_eq!(human_bytes(999), "999 B");
        assert_eq!(human_bytes(1_000), "1.0 kB");
        assert_eq!(human_bytes(47_443_914), "47.4 MB");
        assert_eq!(human_bytes(999_949_999), "999.9 MB");
        assert_eq!(human_bytes(17_764_967_557), "17.76 GB");
    }

    /// A log that grows by 2 MB per simulated second of shaking, after 30 MB of settling, is
    /// forecast at 30 MB + 2 MB/s × 600 s = 1,230 MB for 600 s of shaking, from 5 s of shaking
    /// on, whatever it wrote while settling; the disk warning comes once, when the rest does
    /// not fit.
    #[test]
    fn the_log_forecast_follows_the_rate_of_the_shaking() {
        let mut f = LogForecast::new();
        let mb = 1_000_000u64;
        assert_eq!(f.update(&at(1.0, 612.0, true), 20 * mb), None);
        // Settling ends at 12 s with 30 MB; the shaking goes on to 612 s.
        let size = |t: f64| 30 * mb + ((t - 12.0) * 2e6) as u64;
        assert_eq!(f.update(&at(12.0, 612.0, false), size(12.0)), None);
        assert_eq!(f.update(&at(16.0, 612.0, false), size(16.0)), None);
        for t in [17.0, 100.0, 611.0, 612.0] {
            assert_eq!(
                f.update(&at(t, 612.0, false), size(t)),
                Some(1_230 * mb),
                "t = {t}"
            );
        }
        // Past the planned end (an interrupted or longer run), nothing more is expected.
        assert_eq!(f.update(&at(700.0, 612.0, false), 5 * mb), Some(5 * mb));
        assert_eq!(f.disk_warning(1_230 * mb, 230 * mb, 1_000 * mb), None);
        let w = f
            .disk_warning(1_230 * mb, 230 * mb, 999 * mb)
            .expect("1,000 MB in 999 MB");
        assert!(w.starts_with("at its rate so far the log will be about 1.23 GB at the end, 1.00 GB more than now, but its disk has 999.0 MB free"), "{w}");
        assert!(w.contains("--log-format v2"), "{w}");
        assert_eq!(f.disk_warning(1_230 * mb, 230 * mb, 0), None, "once only");
    }

    #[test]
    fn the_log_part_of_a_line_gives_the_size_and_the_forecast() {
        assert_eq!(log_part(1_200_000_000, None), "log 1.20 GB");
        assert_eq!(
            log_part(1_200_000_000, Some(17_764_967_557)),
            "log 1.20 GB, about 17.76 GB at the end"
        );
    }

    #[test]
    fn time_left_is_the_average_pace_applied_to_the_rest() {
        // A quarter done in 60 s: three quarters to go at 240 s per whole.
        assert_eq!(time_left_s(60.0, 0.25), Some(180.0));
        assert_eq!(time_left_s(60.0, 1.0), Some(0.0));
        assert_eq!(time_left_s(60.0, 0.0), None);
        assert_eq!(time_left_s(f64::INFINITY, 0.5), None);
    }

    #[test]
    fn a_run_line_gives_the_share_the_speed_and_the_time_left() {
        // 60 of 600 s simulated in 5 s of wall time: 12× real time, 45 s left.
        let l = run_line(&at(60.0, 600.0, false), 5.0);
        assert_eq!(
            l,
            "progress: 60.0 of 600.0 s simulated (10.0 %), 12.0× real time, 5 s elapsed, \
             about 45 s left"
        );
        let s = run_line(&at(0.5, 602.0, true), 0.25);
        assert!(s.contains("simulated, settling (0.1 %)"), "{s}");
        // Nothing done yet: no estimate.
        let z = run_line(&at(0.0, 600.0, true), 0.0);
        assert!(z.ends_with("about ? left"), "{z}");
        // A settling shorter than its maximum can stop a run short of 100 %, never above it.
        assert!(run_line(&at(700.0, 600.0, false), 10.0).contains("(100.0 %)"));
    }

    #[test]
    fn a_sweep_line_counts_runs_done_and_in_progress() {
        // 8 runs: 2 done, two at 50 % and 25 %: (2 + 0.75) / 8 = 34.375 % in 110 s,
        // so 110 × (1 − 0.34375) / 0.34375 = 210 s left.
        let l = sweep_line(8, 2, &[0.5, 0.25], 110.0);
        assert_eq!(
            l,
            "sweep: 2 of 8 runs done, 2 running (50 %, 25 %); 34.4 % of all runs' simulated \
             time, 1 min 50 s elapsed, about 3 min 30 s left"
        );
        assert!(sweep_line(3, 0, &[], 1.0).ends_with("about ? left"));
        assert!(sweep_line(3, 3, &[], 9.0).contains("100.0 %"));
    }

    #[test]
    fn sweep_progress_follows_its_runs() {
        // Plan indices 3, 5, 7, 9 (e.g. a selection of a larger plan).
        let s = SweepProgress::new(&[9, 3, 7, 5]);
        assert!(s
            .line(1.0)
            .starts_with("sweep: 0 of 4 runs done, 0 running;"));
        s.update(3, &at(30.0, 120.0, false));
        s.update(4, &at(30.0, 120.0, false)); // not in the sweep: ignored
        s.update(7, &at(66.0, 120.0, false));
        assert!(
            s.line(1.0)
                .starts_with("sweep: 0 of 4 runs done, 2 running (25 %, 55 %); 20.0 %"),
            "{}",
            s.line(1.0)
        );
        s.end(3);
        s.end(3); // a second end of the same run counts once
        s.update(3, &at(60.0, 120.0, false)); // a late report of an ended run: ignored
        s.update(5, &at(18.0, 120.0, true));
        assert!(
            s.line(1.0)
                .starts_with("sweep: 1 of 4 runs done, 2 running (15 %, 55 %); 42.5 %"),
            "{}",
            s.line(1.0)
        );
    }

    /// Four runs: one ended at 300 MB, one at 40 % with 120 MB (300 MB at the end), one at
    /// 2 % (too early to count) and one not started: 300 + 300 + 2 × 300 = 1,200 MB.
    #[test]
    fn a_sweep_log_forecast_extrapolates_the_runs_far_enough_and_averages_the_rest() {
        use RunState::*;
        let mb = 1_000_000u64;
        let runs = [
            (Ended, 300 * mb),
            (Running(0.4), 120 * mb),
            (Running(0.02), 9 * mb),
            (NotStarted, 0),
        ];
        assert_eq!(sweep_log_forecast(&runs), Some(1_200 * mb));
        // With a second ended run of 500 MB instead of the early one: mean 366.7 MB for the
        // one not started.
        let runs = [
            (Ended, 300 * mb),
            (Running(0.4), 120 * mb),
            (Ended, 500 * mb),
            (NotStarted, 0),
        ];
        assert_eq!(sweep_log_forecast(&runs), Some(1_466_666_667));
        assert_eq!(
            sweep_log_forecast(&[(Running(0.01), mb), (NotStarted, 0)]),
            None
        );
        assert_eq!(sweep_log_forecast(&[]), None);
        // A log below one chunk says nothing yet: it counts at the mean of the others.
        let small = [(Ended, 300 * mb), (Running(0.5), 999_999)];
        assert_eq!(sweep_log_forecast(&small), Some(600 * mb));
        assert_eq!(
            logs_part(2 * mb, Some(1_200 * mb)),
            "logs 2.0 MB, about 1.20 GB at the end"
        );
        assert_eq!(sweep_disk_warning(1_200 * mb, 200 * mb, 1_000 * mb), None);
        let w = sweep_disk_warning(1_200 * mb, 200 * mb, 999 * mb).expect("1 GB in 999 MB");
        assert!(w.starts_with("at their rate so far the sweep's logs will be about 1.20 GB in all, 1.00 GB more than now, but their disk has 999.0 MB free"), "{w}");
        let s = SweepProgress::new(&[4, 2]);
        s.update(4, &at(30.0, 120.0, false));
        assert_eq!(s.states(), vec![(2, NotStarted), (4, Running(0.25))]);
        s.end(2);
        assert_eq!(s.states(), vec![(2, Ended), (4, Running(0.25))]);
    }

    #[test]
    fn the_throttle_waits_its_interval_and_zero_lets_all_through() {
        let t = Throttle::new(Duration::from_secs(3600));
        assert!(!t.ready());
        let z = Throttle::new(Duration::ZERO);
        assert!(z.ready());
        assert!(z.ready());
    }
}
