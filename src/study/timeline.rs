//! The grid's timeline and clock: `timeline.jsonl`, the running time of an
//! invocation with the time its process was stopped left out, and the ETA.

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use crate::eval::experiment::{RunSpec, RunStatus};

/// `s` seconds as `1h02m` or `3m04s`.
pub fn fmt_duration(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    if s >= 3600 { format!("{}h{:02}m", s / 3600, s % 3600 / 60) } else { format!("{}m{:02}s", s / 60, s % 60) }
}

/// The experiment's timeline (`timeline.jsonl` in its folder): one line per
/// event — an invocation's `start` (with `jobs` and the runs already
/// finished), each run it finished (`run`, with its seconds) or saw fail
/// (`failed`), a sign of life every minute (`alive`), and its `end` — so that
/// the wall time of a grid that was interrupted and resumed is the sum of
/// its invocations' spans. Each event
/// also has `running_s`, the invocation's seconds so far less the time it
/// was stopped (`stopped` events; see [`Running`]).
#[derive(Clone)]
pub struct Timeline {
    /// The file.
    pub path: PathBuf,
    /// When this invocation started.
    pub started: Running,
}

/// Milliseconds this process has spent stopped (`kill -STOP`, a shell's
/// Ctrl-Z, a paused container) since [`watch_for_stops`] began.
static STOPPED_MS: AtomicU64 = AtomicU64::new(0);

/// How often the stop watch looks at the clock.
const TICK: Duration = Duration::from_millis(250);

/// A tick this much later than due was a stop, not a busy machine.
const STOP_GAP: Duration = Duration::from_secs(2);

/// How often the stop watch notes that the grid is still running (`alive`),
/// so that an invocation killed mid-run still has its span to within this.
const ALIVE: Duration = Duration::from_secs(60);

/// A stopwatch of running time: wall time since it started, less the time
/// the process was stopped meanwhile. A grid paused for an hour (`kill
/// -STOP` of its process group, then `-CONT`) does not count that hour in
/// its runs' seconds, its ETA or its wall time.
#[derive(Clone, Copy)]
pub struct Running {
    since: Instant,
    stopped_ms: u64,
}

impl Running {
    /// A stopwatch started now.
    pub fn now() -> Self {
        Self { since: Instant::now(), stopped_ms: STOPPED_MS.load(Ordering::Relaxed) }
    }

    /// Seconds since it started, less [`Running::stopped_s`].
    pub fn seconds(&self) -> f64 {
        (self.since.elapsed().as_secs_f64() - self.stopped_s()).max(0.0)
    }

    /// Seconds the process was stopped since it started.
    pub fn stopped_s(&self) -> f64 {
        STOPPED_MS.load(Ordering::Relaxed).saturating_sub(self.stopped_ms) as f64 / 1e3
    }
}

/// The stop in a gap of `gap` between two looks at the clock due [`TICK`]
/// apart, if it was one.
fn stop_in(gap: Duration) -> Option<Duration> {
    (gap > TICK + STOP_GAP).then(|| gap.saturating_sub(TICK))
}

/// Watches for stops of this process until [`StopWatch::end`], adding them
/// to `STOPPED_MS` and noting each in `timeline`, and notes every
/// `ALIVE` (a minute) that the grid still runs.
pub fn watch_for_stops(timeline: Timeline) -> StopWatch {
    let (tx, rx) = mpsc::channel::<()>();
    let watch = move || {
        let (mut last, mut noted) = (Instant::now(), Instant::now());
        while let Err(mpsc::RecvTimeoutError::Timeout) = rx.recv_timeout(TICK) {
            let now = Instant::now();
            if let Some(stop) = stop_in(now.duration_since(last)) {
                STOPPED_MS.fetch_add(u64::try_from(stop.as_millis()).unwrap_or(u64::MAX), Ordering::Relaxed);
                timeline.note("stopped", serde_json::json!({ "seconds": stop.as_secs_f64() }));
            }
            if now.duration_since(noted) >= ALIVE {
                timeline.note("alive", serde_json::json!({}));
                noted = now;
            }
            last = now;
        }
    };
    let thread = std::thread::Builder::new()
        .name("stop-watch".into())
        .spawn(watch)
        .inspect_err(|e| tracing::warn!("no stop watch ({e}): a stopped grid's pause will count as running time"))
        .ok();
    StopWatch { tx, thread }
}

/// The running stop watch of [`watch_for_stops`].
pub struct StopWatch {
    tx: mpsc::Sender<()>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl StopWatch {
    /// Stops the watch and waits for it, so that it notes nothing after this.
    pub fn end(self) {
        drop(self.tx);
        if let Some(t) = self.thread {
            let _ = t.join();
        }
    }
}

fn unix_s() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

impl Timeline {
    /// Appends one event; a timeline that cannot be written is a warning
    /// (the runs themselves are what must not be lost).
    pub fn note(&self, event: &str, fields: serde_json::Value) {
        let mut line = serde_json::json!({ "event": event, "unix_s": unix_s(), "running_s": self.started.seconds() });
        if let (Some(l), serde_json::Value::Object(f)) = (line.as_object_mut(), fields) {
            l.extend(f);
        }
        let write = || -> std::io::Result<()> {
            use std::io::Write;
            let mut f = std::fs::OpenOptions::new().create(true).append(true).open(&self.path)?;
            // One write per line: the stop watch notes from its own thread.
            f.write_all(format!("{line}\n").as_bytes())
        };
        if let Err(e) = write() {
            tracing::warn!("{}: {e}", self.path.display());
        }
    }
}

/// The wall time of the grid over every invocation in a timeline's text:
/// each `start` to its `end`, or to its last event where it was cut off —
/// its last `running_s` (time stopped left out), or where its events have
/// none (older timelines) the span of their `unix_s`. Returns the seconds
/// and the number of invocations.
pub fn timeline_wall_s(text: &str) -> (f64, usize) {
    // The invocation so far: its first and last unix_s, its last running_s.
    let mut current: Option<(f64, f64, Option<f64>)> = None;
    let seconds = |c: Option<(f64, f64, Option<f64>)>| c.map_or(0.0, |(a, b, running)| running.unwrap_or(b - a));
    let (mut total, mut invocations) = (0.0, 0);
    for v in text.lines().filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok()) {
        let Some(t) = v["unix_s"].as_f64() else { continue };
        let running = v["running_s"].as_f64();
        if v["event"] == "start" {
            total += seconds(current);
            invocations += 1;
            current = Some((t, t, running));
        } else if let Some((a, _, before)) = current {
            current = Some((a, t, running.or(before)));
        }
    }
    (total + seconds(current), invocations)
}

/// What a run costs is set by its method and estimator (the two tasks cost
/// about the same), so the ETA groups runs by this.
pub fn run_kind(spec: &RunSpec) -> String {
    format!("{}-{}", spec.method, spec.uncertainty)
}

/// A run not finished yet, for the ETA.
#[derive(Debug, Clone)]
pub struct Left {
    /// Its [`run_kind`].
    pub kind: String,
    /// The share of its training still to do: 1 for a run from scratch,
    /// less for one continued from a checkpoint, 0 for one that only needs
    /// its evaluation.
    pub share: f64,
    /// Seconds it has run in this invocation.
    pub ran: f64,
}

impl Left {
    /// A run at `state` of a grid of `steps` steps a run.
    pub fn new(spec: &RunSpec, state: RunStatus, steps: u64) -> Self {
        let share = match state {
            RunStatus::Partial(at) => steps.saturating_sub(at) as f64 / steps.max(1) as f64,
            RunStatus::Trained | RunStatus::Done => 0.0,
            RunStatus::Missing | RunStatus::Broken => 1.0,
        };
        Self { kind: run_kind(spec), share, ran: 0.0 }
    }
}

/// Projected seconds until every run left is done. A whole run costs the
/// mean seconds of the finished runs of its kind, or of all finished runs
/// where none of its kind has finished yet; a run left, its share of that,
/// less the seconds it has run. `jobs` run at once, and the grid cannot end
/// before its longest run left. `finished` are `(kind, seconds of a whole
/// run at this budget)`; `None` before any run has finished.
pub fn eta_s(finished: &[(String, f64)], left: &[Left], jobs: usize) -> Option<f64> {
    let mean = |kind: Option<&str>| {
        let xs: Vec<f64> = finished.iter().filter(|(k, _)| kind.is_none_or(|want| k == want)).map(|(_, s)| *s).collect();
        (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64)
    };
    let overall = mean(None)?;
    let rest: Vec<f64> = left.iter().map(|l| (mean(Some(&l.kind)).unwrap_or(overall) * l.share - l.ran).max(0.0)).collect();
    let longest = rest.iter().copied().fold(0.0, f64::max);
    Some((rest.iter().sum::<f64>() / jobs.max(1) as f64).max(longest))
}

#[cfg(test)]
mod tests {
    use super::{Left, eta_s, timeline_wall_s};

    #[test]
    fn the_eta_prices_each_run_left_by_the_finished_runs_of_its_kind() {
        let f = |k: &str, s: f64| (k.to_owned(), s);
        let l = |k: &str, share: f64, ran: f64| Left { kind: k.to_owned(), share, ran };
        let finished = [f("sac", 100.0), f("sac", 200.0), f("hil", 500.0)];
        // A sac run queued (150), a hil run 100 s in (400 more), a kind not seen yet (the mean, 800/3).
        let left = [l("sac", 1.0, 0.0), l("hil", 1.0, 100.0), l("ens", 1.0, 0.0)];
        let eta = eta_s(&finished, &left, 2).unwrap();
        assert!((eta - (150.0 + 400.0 + 800.0 / 3.0) / 2.0).abs() < 1e-9, "{eta}");
        // One long run left: the grid waits for it, whatever the jobs.
        assert_eq!(eta_s(&finished, &[l("hil", 1.0, 0.0)], 2), Some(500.0));
        // A run past its kind's mean has nothing left, not a negative time.
        assert_eq!(eta_s(&finished, &[l("sac", 1.0, 900.0)], 1), Some(0.0));
        assert_eq!(eta_s(&[], &left, 2), None);
        // A run continued from halfway costs half a run; one to evaluate only, nothing.
        assert_eq!(eta_s(&finished, &[l("hil", 0.5, 0.0), l("sac", 0.0, 0.0)], 1), Some(250.0));
    }

    #[test]
    fn the_grid_s_wall_time_adds_the_spans_of_its_invocations() {
        // Cut off after its last run at 150, resumed at 1000, finished at 1100.
        let text = [
            r#"{"event":"start","unix_s":100.0,"jobs":2}"#,
            r#"{"event":"run","unix_s":130.0,"id":"a","seconds":30.0}"#,
            r#"{"event":"run","unix_s":150.0,"id":"b","seconds":50.0}"#,
            "not json (a line cut by the kill)",
            r#"{"event":"start","unix_s":1000.0,"jobs":2}"#,
            r#"{"event":"failed","unix_s":1040.0,"id":"c"}"#,
            r#"{"event":"end","unix_s":1100.0,"wall_s":100.0}"#,
            r#"{"event":"start","unix_s":2000.0,"jobs":1}"#,
        ]
        .join("\n");
        assert_eq!(timeline_wall_s(&text), (50.0 + 100.0, 3));
        assert_eq!(timeline_wall_s(""), (0.0, 0));
    }

    #[test]
    fn the_grid_s_wall_time_leaves_out_the_time_it_was_stopped() {
        // An older invocation without running_s (a span of 50 s), then one
        // stopped for 60 s of its 100 (the stop watch's event, then its
        // end), then one cut off (its last running_s counts).
        let text = [
            r#"{"event":"start","unix_s":100.0}"#,
            r#"{"event":"end","unix_s":150.0}"#,
            r#"{"event":"start","unix_s":1000.0,"running_s":0.0}"#,
            r#"{"event":"stopped","unix_s":1070.0,"running_s":10.0,"seconds":60.0}"#,
            r#"{"event":"run","unix_s":1090.0,"running_s":30.0,"id":"a","seconds":30.0}"#,
            r#"{"event":"end","unix_s":1100.0,"running_s":40.0}"#,
            r#"{"event":"start","unix_s":2000.0,"running_s":0.0}"#,
            r#"{"event":"run","unix_s":2030.0,"running_s":25.0,"id":"b","seconds":25.0}"#,
            r#"{"event":"start-of-a-line-cut-by-a-kill","unix_s":2040.0}"#,
        ]
        .join("\n");
        assert_eq!(timeline_wall_s(&text), (50.0 + 40.0 + 25.0, 3));
    }

    #[test]
    fn a_tick_late_by_more_than_the_gap_is_a_stop() {
        use super::{STOP_GAP, TICK, stop_in};
        use std::time::Duration;
        assert_eq!(stop_in(TICK), None);
        assert_eq!(stop_in(TICK + STOP_GAP), None, "a busy machine's late tick");
        assert_eq!(stop_in(Duration::from_secs(10) + TICK), Some(Duration::from_secs(10)));
    }
}
