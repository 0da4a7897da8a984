//! `una experiment`: the paper's grid of runs from one file. Each run is its
//! own `una train` and `una eval` process; `--jobs` of them at once. Finished
//! runs are skipped, half-trained ones resume from their checkpoint, broken
//! ones start over, so an interrupted experiment picks up where it stopped.
//! `--emit slurm` writes a job-array script instead; `--collect DIR` builds
//! the figures and the report from run folders wherever they ran.
//!
//! Ctrl-C (or SIGTERM) stops the grid without losing work: no new run
//! starts, each run in training writes a checkpoint at its step and ends
//! (the request is passed on to it), and the experiment ends with an error
//! that says to run the same command again. A second signal ends it at once.

use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use clap::Args;

use crate::config::Assets;
use crate::eval::experiment::{DemosMarker, DoneMarker, ExperimentConfig, Layout, RunSettings, RunSpec, RunStatus, status};
use crate::eval::figures::{self, Fig4, Fig5, Fig6, Fig7, Fig8, Fig9, RunData};
use crate::eval::report::{self, ReportInputs};

/// Arguments of `una experiment`.
#[derive(Debug, Clone, Args)]
pub struct ExperimentArgs {
    /// The experiment file [default: assets/experiments/paper.toml].
    #[arg(long, value_name = "TOML")]
    config: Option<PathBuf>,
    /// The CI-sized version of the same grid (the file's [quick] settings).
    #[arg(long)]
    quick: bool,
    /// Runs at once on this machine.
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// The experiment folder [default: results/<file stem>, -quick with --quick].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Write a scheduler script for the grid instead of running it: `slurm`.
    #[arg(long, value_name = "SCHEDULER", value_parser = ["slurm"])]
    emit: Option<String>,
    /// Build the figures and the report from the finished run folders under DIR.
    #[arg(long, value_name = "DIR", conflicts_with = "emit")]
    collect: Option<PathBuf>,
    /// Run only the run with this index of the grid (a Slurm array task).
    #[arg(long, value_name = "K", conflicts_with_all = ["emit", "collect"])]
    run_index: Option<usize>,
    /// Only record the demonstrations and fit the human models.
    #[arg(long, conflicts_with_all = ["emit", "collect", "run_index"])]
    prepare_only: bool,
    /// A dataset of demonstrations (drivers' own recordings from `una drive`)
    /// to fit the human models on instead of recording the scripted drivers;
    /// only read. Overrides the file's `demos`.
    #[arg(long, value_name = "DIR", conflicts_with = "collect")]
    demos: Option<PathBuf>,
}

struct Setup {
    cfg: ExperimentConfig,
    config_path: PathBuf,
    layout: Layout,
    exe: PathBuf,
    assets: PathBuf,
    /// Set by Ctrl-C or SIGTERM ([`super::interrupt::Interrupt::arm_on`]).
    stop: Arc<AtomicBool>,
}

impl Setup {
    /// The demonstrations of a task: the dataset given, or the scripted
    /// drivers' recording in the experiment folder.
    fn demos(&self, task: &str) -> PathBuf {
        self.cfg.demos.clone().unwrap_or_else(|| self.layout.demos(task))
    }

    /// Whether Ctrl-C or SIGTERM has asked the experiment to stop.
    fn stopping(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }

    /// A `una` child process with the experiment's assets, tied to this
    /// process ([`PARENT_ENV`]).
    fn una(&self) -> Command {
        let mut c = Command::new(&self.exe);
        c.arg("--assets").arg(&self.assets).env(PARENT_ENV, std::process::id().to_string());
        c
    }
}

pub use super::interrupt::PARENT_ENV;

/// Ties this process to the experiment named by [`PARENT_ENV`], if any: on
/// Linux the kernel kills it when that process ends (the parent-death
/// signal), and a process whose experiment has already ended does not start.
///
/// # Errors
/// A [`PARENT_ENV`] that is not a process id, or names a process that is
/// not this one's parent (the experiment ended before the child started).
pub fn die_with_experiment() -> anyhow::Result<()> {
    let Some(value) = std::env::var_os(PARENT_ENV) else { return Ok(()) };
    let pid: i32 = value
        .to_str()
        .and_then(|v| v.trim().parse().ok())
        .filter(|p| *p > 0)
        .with_context(|| format!("{PARENT_ENV}={value:?} is not a process id"))?;
    #[cfg(target_os = "linux")]
    {
        rustix::process::set_parent_process_death_signal(Some(rustix::process::Signal::Kill))
            .with_context(|| format!("{PARENT_ENV}: cannot ask to end with the experiment (process {pid})"))?;
        // After the signal is set, so that an experiment ending in between is seen.
        let parent = rustix::process::getppid().map(|p| p.as_raw_nonzero().get());
        if parent != Some(pid) {
            bail!("the experiment that started this process (process {pid}, {PARENT_ENV}) has ended: not starting");
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = pid;
    Ok(())
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// A step of the experiment that Ctrl-C or SIGTERM stopped, or kept from
/// starting: not a failure (a re-run of the experiment continues it).
#[derive(Debug, thiserror::Error)]
#[error("{what}: stopped by the interrupt{}", if last.is_empty() { String::new() } else { format!(" ({last})") })]
struct Stopped {
    what: String,
    /// The child's last line (a run in training names its checkpoint), if it ran.
    last: String,
}

/// How often a waiting experiment looks whether it was asked to stop.
const POLL: Duration = Duration::from_millis(50);

/// The last line of a child's log that is not blank.
fn last_line(log: &Path) -> String {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    text.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("").trim().to_owned()
}

/// Asks a child to stop as the experiment was asked to: SIGTERM, which a
/// run in training answers with a checkpoint. A child that has ended
/// meanwhile is no error.
fn pass_on_stop(child: &std::process::Child) {
    #[cfg(target_os = "linux")]
    if let Some(pid) = i32::try_from(child.id()).ok().and_then(rustix::process::Pid::from_raw) {
        let _ = rustix::process::kill_process(pid, rustix::process::Signal::Term);
    }
    #[cfg(not(target_os = "linux"))]
    let _ = child;
}

/// Runs a child to completion with its output appended to `log`. When the
/// experiment is asked to stop, the child is asked too, and its end is
/// [`Stopped`]; once asked, no child starts.
fn run_child(st: &Setup, mut cmd: Command, log: &Path, what: &str) -> anyhow::Result<()> {
    if st.stopping() {
        return Err(Stopped { what: what.to_owned(), last: String::new() }.into());
    }
    if let Some(dir) = log.parent() {
        std::fs::create_dir_all(dir).with_context(|| dir.display().to_string())?;
    }
    let file = std::fs::OpenOptions::new().create(true).append(true).open(log).with_context(|| log.display().to_string())?;
    let err = file.try_clone().with_context(|| log.display().to_string())?;
    let mut child = cmd.stdin(Stdio::null()).stdout(file).stderr(err).spawn().with_context(|| format!("starting {what}"))?;
    let mut passed_on = false;
    let status = loop {
        if let Some(status) = child.try_wait().with_context(|| format!("waiting for {what}"))? {
            break status;
        }
        // Once only: a second signal to a run would end it before its
        // checkpoint. (Ctrl-C in a terminal reaches the runs directly too;
        // they take the repeat as the same request.)
        if !passed_on && st.stopping() {
            pass_on_stop(&child);
            passed_on = true;
        }
        std::thread::sleep(POLL);
    };
    if !status.success() {
        let last = last_line(log);
        if st.stopping() {
            // A run's own advice (`--resume`) is the experiment's to follow.
            let said = last.strip_prefix("error: ").unwrap_or(&last);
            let advice = format!("; {}", super::interrupt::RESUME_ADVICE);
            let last = said.split_once(advice.as_str()).map_or(said, |(what, _)| what).to_owned();
            return Err(Stopped { what: what.to_owned(), last }.into());
        }
        bail!("{what} failed ({status}): {last} (log: {})", log.display());
    }
    Ok(())
}

/// Records the demonstrations and fits the human model of every task.
fn prepare(st: &Setup) -> anyhow::Result<()> {
    for task in &st.cfg.scenarios {
        let demos = st.layout.demos(task);
        let recorded = st.layout.demos_marker(task);
        let log = st.layout.root.join("prep").join(task).join("log.txt");
        let human = st.layout.human(task);
        let want = st.cfg.demos_marker();
        // An empty marker is an older version's (it held no count, and the
        // scripted drivers were recorded): taken to match a recording.
        let have = std::fs::read_to_string(&recorded).ok().map(|text| {
            (text.trim().is_empty() && st.cfg.demos.is_none()) || serde_json::from_str::<DemosMarker>(&text).is_ok_and(|m| m == want)
        });
        if have != Some(true) {
            if have == Some(false) {
                // Other demonstrations (another count, a dataset given or
                // another one) make another human model, and the runs with a
                // human start over (their training settings name them).
                // What was there is kept aside.
                for old in [&demos, &human] {
                    if old.exists() {
                        let to = set_aside(st, old)?;
                        eprintln!("{task}: other demonstrations asked for: {} kept in {}", old.display(), to.display());
                    }
                }
            } else if demos.exists() {
                // A recording cut off before its end.
                std::fs::remove_dir_all(&demos).with_context(|| demos.display().to_string())?;
            }
            if let Some(given) = &st.cfg.demos {
                eprintln!("{task}: demonstrations from {} (given: read, not recorded)", given.display());
            } else {
                eprintln!("{task}: recording {} demonstrations per scripted driver", st.cfg.demos_per_driver);
                let mut c = st.una();
                c.args(["record", "--headless", "--driver", "all", "--scenario", task, "--episodes"]);
                c.arg(st.cfg.demos_per_driver.to_string()).args(["--seed", "1", "--out"]).arg(&demos);
                run_child(st, c, &log, &format!("recording the {task} demonstrations"))?;
            }
            if let Some(parent) = recorded.parent() {
                std::fs::create_dir_all(parent).with_context(|| parent.display().to_string())?;
            }
            crate::dataset::store::write_atomic(&recorded, serde_json::to_string(&want)?.as_bytes())?;
        }
        if !human.join("meta.json").is_file() {
            eprintln!("{task}: fitting the human model");
            let mut c = st.una();
            c.args(["fit-human", "--demos"]).arg(st.demos(task)).args(["--seed", "1", "--out"]).arg(&human);
            run_child(st, c, &log, &format!("fitting the {task} human model"))?;
        }
    }
    Ok(())
}

/// Writes the run's `training.json` where it has none: what it trains with,
/// for the next invocation to compare. A folder of an older version has none
/// and was taken to match, so it is pinned to these settings from now on.
fn pin_training(dir: &Path, settings: &RunSettings) -> anyhow::Result<()> {
    let path = Layout::training_settings(dir);
    if !path.is_file() {
        crate::dataset::store::write_atomic(&path, serde_json::to_string_pretty(&settings.training)?.as_bytes())?;
    }
    Ok(())
}

/// Moves `path`, inside the experiment folder, to a free folder under
/// `replaced/` (so that starting it over loses nothing); returns where.
fn set_aside(st: &Setup, path: &Path) -> anyhow::Result<PathBuf> {
    let rel = path.strip_prefix(&st.layout.root).unwrap_or(path);
    let to = st.layout.replaced(rel);
    if let Some(parent) = to.parent() {
        std::fs::create_dir_all(parent).with_context(|| parent.display().to_string())?;
    }
    std::fs::rename(path, &to).with_context(|| format!("moving {} to {}", path.display(), to.display()))?;
    Ok(to)
}

/// Seconds a run took: in this invocation, and in all (its marker's).
#[derive(Debug, Clone, Copy)]
struct Took {
    now: f64,
    total: f64,
}

/// Trains and evaluates one run, continuing whatever is there.
fn run_one(st: &Setup, spec: &RunSpec) -> anyhow::Result<Took> {
    let cfg = &st.cfg;
    let dir = st.layout.run(spec);
    let log = dir.with_extension("log");
    let started = Running::now();
    let settings = cfg.settings(spec);
    let state = status(&dir, spec, &settings);
    if state == RunStatus::Done {
        pin_training(&dir, &settings)?;
        return Ok(Took { now: 0.0, total: 0.0 });
    }
    if state == RunStatus::Broken {
        // A run trained with other settings (it has a checkpoint or a
        // marker) is kept aside; anything else there is a start cut off.
        if dir.join("checkpoint").exists() || Layout::done_marker(&dir).exists() {
            let to = set_aside(st, &dir)?;
            eprintln!("{}: trained with other settings; kept in {}, starting over", spec.id, to.display());
        } else {
            std::fs::remove_dir_all(&dir).with_context(|| dir.display().to_string())?;
        }
    }
    // A marker left from a smaller budget or other evaluation settings goes
    // first, so that an interruption from here on leaves an unfinished run.
    // Its seconds carry over into the new marker: a continued run's cost is
    // the whole run's.
    let marker = Layout::done_marker(&dir);
    let before = read_marker(&marker, spec).map_or(0.0, |m| m.seconds);
    if marker.exists() {
        std::fs::remove_file(&marker).with_context(|| marker.display().to_string())?;
    }
    std::fs::create_dir_all(&dir).with_context(|| dir.display().to_string())?;
    pin_training(&dir, &settings)?;
    let human = st.layout.human(&spec.scenario);
    if state != RunStatus::Trained {
        let mut c = st.una();
        c.args(["train", "--method", &spec.method, "--scenario", &spec.scenario, "--uncertainty", &spec.uncertainty]);
        c.args(["--steps", &cfg.steps.to_string(), "--seed", &spec.seed.to_string()]);
        c.args(["--learning-starts", &cfg.learning_starts.to_string(), "--checkpoint-every", &cfg.checkpoint_every.to_string()]);
        c.args(["--eval-every", "0"]);
        c.args(settings.training.train_args());
        if spec.has_human() {
            c.arg("--human").arg(&human).arg("--demos").arg(st.demos(&spec.scenario));
            if cfg.corrector != "none" {
                c.args(["--corrections", &format!("scripted:{}", cfg.corrector)]);
            }
        }
        c.arg("--out").arg(&dir);
        if matches!(state, RunStatus::Partial(_)) {
            c.arg("--resume");
        }
        run_child(st, c, &log, &format!("training {}", spec.id))?;
    }
    // The evaluation is cheap next to training: a partial one starts over.
    let eval_dir = dir.join("eval");
    if eval_dir.exists() {
        std::fs::remove_dir_all(&eval_dir).with_context(|| eval_dir.display().to_string())?;
    }
    let mut c = st.una();
    c.arg("eval").arg("--run").arg(&dir).args(["--episodes", &cfg.eval_episodes.to_string(), "--seed", &cfg.eval_seed.to_string()]);
    c.args(["--noise", &cfg.noise.join(","), "--noise-std", &cfg.noise_std.to_string()]);
    c.arg("--human").arg(&human).arg("--out").arg(&eval_dir);
    run_child(st, c, &log, &format!("evaluating {}", spec.id))?;
    let now = started.seconds();
    let done = DoneMarker {
        spec: spec.clone(),
        steps: settings.steps,
        eval_episodes: settings.eval_episodes,
        evaluation: Some(settings.evaluation),
        seconds: before + now,
    };
    crate::dataset::store::write_atomic(&marker, serde_json::to_string_pretty(&done)?.as_bytes())?;
    Ok(Took { now, total: done.seconds })
}

/// The marker of `spec` at `path`, if there is one for it.
fn read_marker(path: &Path, spec: &RunSpec) -> Option<DoneMarker> {
    let marker: DoneMarker = serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()?;
    (marker.spec == *spec).then_some(marker)
}

fn fmt_duration(s: f64) -> String {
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
struct Timeline {
    path: PathBuf,
    started: Running,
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
struct Running {
    since: Instant,
    stopped_ms: u64,
}

impl Running {
    fn now() -> Self {
        Self { since: Instant::now(), stopped_ms: STOPPED_MS.load(Ordering::Relaxed) }
    }

    /// Seconds since it started, less [`Running::stopped_s`].
    fn seconds(&self) -> f64 {
        (self.since.elapsed().as_secs_f64() - self.stopped_s()).max(0.0)
    }

    /// Seconds the process was stopped since it started.
    fn stopped_s(&self) -> f64 {
        STOPPED_MS.load(Ordering::Relaxed).saturating_sub(self.stopped_ms) as f64 / 1e3
    }
}

/// The stop in a gap of `gap` between two looks at the clock due [`TICK`]
/// apart, if it was one.
fn stop_in(gap: Duration) -> Option<Duration> {
    (gap > TICK + STOP_GAP).then(|| gap.saturating_sub(TICK))
}

/// Watches for stops of this process until [`StopWatch::end`], adding them
/// to [`STOPPED_MS`] and noting each in `timeline`, and notes every
/// [`ALIVE`] that the grid still runs.
fn watch_for_stops(timeline: Timeline) -> StopWatch {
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
struct StopWatch {
    tx: mpsc::Sender<()>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl StopWatch {
    /// Stops the watch and waits for it, so that it notes nothing after this.
    fn end(self) {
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
    fn note(&self, event: &str, fields: serde_json::Value) {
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
fn timeline_wall_s(text: &str) -> (f64, usize) {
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
fn run_kind(spec: &RunSpec) -> String {
    format!("{}-{}", spec.method, spec.uncertainty)
}

/// A run not finished yet, for the ETA.
#[derive(Debug, Clone)]
struct Left {
    kind: String,
    /// The share of its training still to do: 1 for a run from scratch,
    /// less for one continued from a checkpoint, 0 for one that only needs
    /// its evaluation.
    share: f64,
    /// Seconds it has run in this invocation.
    ran: f64,
}

impl Left {
    fn new(spec: &RunSpec, state: RunStatus, steps: u64) -> Self {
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
fn eta_s(finished: &[(String, f64)], left: &[Left], jobs: usize) -> Option<f64> {
    let mean = |kind: Option<&str>| {
        let xs: Vec<f64> = finished.iter().filter(|(k, _)| kind.is_none_or(|want| k == want)).map(|(_, s)| *s).collect();
        (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64)
    };
    let overall = mean(None)?;
    let rest: Vec<f64> = left.iter().map(|l| (mean(Some(&l.kind)).unwrap_or(overall) * l.share - l.ran).max(0.0)).collect();
    let longest = rest.iter().copied().fold(0.0, f64::max);
    Some((rest.iter().sum::<f64>() / jobs.max(1) as f64).max(longest))
}

/// What [`run_grid`] saw end otherwise than finished.
#[derive(Debug)]
struct GridEnd {
    /// Each failed run's id and error.
    failures: Vec<String>,
    /// The ids of the runs that Ctrl-C or SIGTERM stopped.
    stopped: Vec<String>,
    /// Runs of the grid finished.
    done: usize,
}

/// Runs every unfinished run with `jobs` at once, until all have ended or
/// the experiment is asked to stop.
fn run_grid(st: &Arc<Setup>, jobs: usize) -> GridEnd {
    let runs = st.cfg.runs();
    let total = runs.len();
    let mut todo = VecDeque::new();
    let mut shares = HashMap::new();
    for r in runs {
        let settings = st.cfg.settings(&r);
        let state = status(&st.layout.run(&r), &r, &settings);
        if state == RunStatus::Done {
            if let Err(e) = pin_training(&st.layout.run(&r), &settings) {
                eprintln!("{}: {e:#}", r.id);
            }
        } else {
            shares.insert(r.id.clone(), Left::new(&r, state, st.cfg.steps));
            todo.push_back(r);
        }
    }
    let shares = Arc::new(shares);
    let already = total - todo.len();
    // The seconds of the runs finished before (their markers hold them), for
    // the ETA; a run that finishes replaces its old marker's.
    let mut finished = runs_done(st);
    eprintln!("{total} runs: {already} finished, {} to run, {} at once", todo.len(), jobs.max(1));
    let timeline = Timeline { path: st.layout.root.join("timeline.jsonl"), started: Running::now() };
    timeline.note("start", serde_json::json!({ "jobs": jobs.max(1), "runs": total, "finished": already }));
    let watch = watch_for_stops(timeline.clone());
    let queue = Arc::new(Mutex::new(todo));
    let running: Arc<Mutex<HashMap<String, (Left, Running)>>> = Arc::default();
    let (tx, rx) = mpsc::channel::<(String, anyhow::Result<Took>)>();
    let workers: Vec<_> = (0..jobs.max(1))
        .map(|_| {
            let (st, queue, running, shares, tx) =
                (Arc::clone(st), Arc::clone(&queue), Arc::clone(&running), Arc::clone(&shares), tx.clone());
            std::thread::spawn(move || {
                while !st.stopping() {
                    let next = queue.lock().ok().and_then(|mut q| q.pop_front());
                    let Some(spec) = next else { break };
                    if let Ok(mut r) = running.lock() {
                        let left = shares.get(&spec.id).cloned().unwrap_or_else(|| Left::new(&spec, RunStatus::Missing, 1));
                        r.insert(spec.id.clone(), (left, Running::now()));
                    }
                    let result = run_one(&st, &spec);
                    if tx.send((spec.id.clone(), result)).is_err() {
                        break;
                    }
                }
            })
        })
        .collect();
    drop(tx);
    let started = timeline.started;
    let (mut done, mut failures, mut cut_off) = (already, Vec::new(), Vec::new());
    for (id, result) in rx {
        let kind = running.lock().ok().and_then(|mut r| r.remove(&id)).map(|(l, _)| l.kind);
        if let Some(s) = result.as_ref().err().and_then(|e| e.downcast_ref::<Stopped>()) {
            timeline.note("interrupted", serde_json::json!({ "id": id }));
            eprintln!("[{done}/{total}] {id} interrupted{}", if s.last.is_empty() { String::new() } else { format!(": {}", s.last) });
            cut_off.push(id);
            continue;
        }
        done += 1;
        match result {
            Ok(Took { now: sec, total: whole }) => {
                timeline.note("run", serde_json::json!({ "id": id, "seconds": sec }));
                if whole > 0.0 {
                    finished.insert(id.clone(), (kind.unwrap_or_default(), whole));
                }
                let mut left: Vec<Left> =
                    running.lock().map(|r| r.values().map(|(l, t)| Left { ran: t.seconds(), ..l.clone() }).collect()).unwrap_or_default();
                let now_running = left.len();
                if let Ok(q) = queue.lock() {
                    left.extend(q.iter().filter_map(|r| shares.get(&r.id).cloned()));
                }
                let prices: Vec<(String, f64)> = finished.values().cloned().collect();
                let eta = eta_s(&prices, &left, jobs).map_or_else(|| "–".to_owned(), fmt_duration);
                eprintln!("[{done}/{total} done, {now_running} running, {} left, ETA {eta}] {id} in {sec:.1} s", left.len() - now_running);
            }
            Err(e) => {
                timeline.note("failed", serde_json::json!({ "id": id }));
                eprintln!("[{done}/{total}] {id} FAILED: {e:#}");
                failures.push(format!("{id}: {e:#}"));
            }
        }
    }
    for w in workers {
        let _ = w.join();
    }
    watch.end();
    timeline.note("end", serde_json::json!({ "wall_s": started.seconds(), "interrupted": st.stopping() }));
    let (all, invocations) = std::fs::read_to_string(&timeline.path).map_or((0.0, 0), |t| timeline_wall_s(&t));
    let stopped = started.stopped_s();
    let not_counted = if stopped > 0.0 { format!(", not counting {} stopped", fmt_duration(stopped)) } else { String::new() };
    eprintln!(
        "grid {} {}{not_counted} (the whole grid: {} over {invocations} invocation(s), {})",
        if st.stopping() { "stopped after" } else { "finished in" },
        fmt_duration(started.seconds()),
        fmt_duration(all),
        timeline.path.display()
    );
    GridEnd { failures, stopped: cut_off, done }
}

/// The error an experiment stopped by Ctrl-C or SIGTERM ends with.
fn interrupted(what: &str) -> anyhow::Error {
    anyhow::anyhow!(
        "interrupted: {what}; run the same una experiment command again to go on from there (runs in training resume from the checkpoint they wrote)"
    )
}

/// `id → (kind, seconds)` of every run of the grid that has finished, from
/// the markers in their folders, the seconds scaled to the experiment's
/// budget (a run finished for half the steps costs half a run).
fn runs_done(st: &Setup) -> HashMap<String, (String, f64)> {
    st.cfg
        .runs()
        .iter()
        .filter_map(|spec| {
            let marker = read_marker(&Layout::done_marker(&st.layout.run(spec)), spec)?;
            let whole = marker.seconds * st.cfg.steps as f64 / marker.steps.max(1) as f64;
            (whole > 0.0).then(|| (spec.id.clone(), (run_kind(spec), whole)))
        })
        .collect()
}

/// Builds every figure and `report.md` in `out` from the runs under
/// `runs_root`: all of them for `--collect`, only those of the grid (`only`)
/// after running it, so that runs a changed experiment file no longer names
/// (a seed, method or task taken out) stay out of its report.
fn build_report(
    assets: &Assets,
    cfg: &ExperimentConfig,
    runs_root: &Path,
    out: &Path,
    only: Option<&[RunSpec]>,
) -> anyhow::Result<PathBuf> {
    #[cfg(not(feature = "render"))]
    let _ = assets;
    let mut runs = figures::collect_runs(runs_root).map_err(anyhow::Error::msg)?;
    if let Some(grid) = only {
        let found = runs.len();
        runs.retain(|r| grid.contains(&r.spec));
        if runs.len() < found {
            eprintln!(
                "report: {} finished run(s) under {} that the experiment file does not name left out",
                found - runs.len(),
                runs_root.display()
            );
        }
    }
    anyhow::ensure!(!runs.is_empty(), "{}: no finished runs (no done.json) to report on", runs_root.display());
    let main: Vec<&RunData> = runs.iter().filter(|r| !r.spec.estimator_study).collect();
    let estimator: Vec<&RunData> = runs.iter().filter(|r| r.spec.estimator_study).collect();
    let table = figures::eval_table(&main);
    let dir = out.join("figures");
    std::fs::create_dir_all(&dir).with_context(|| dir.display().to_string())?;
    let m = cfg.methods.clone();
    let sc = cfg.scenarios.clone();
    let mut files = Vec::new();
    let err = anyhow::Error::msg;
    files.extend(figures::save(&Fig4 { runs: main.clone(), methods: m.clone(), scenarios: sc.clone() }, &dir).map_err(err)?);
    files.extend(
        figures::save(
            &Fig5 {
                runs: estimator.clone(),
                methods: cfg.estimator_methods.clone(),
                scenarios: sc.clone(),
                estimators: cfg.estimators.clone(),
            },
            &dir,
        )
        .map_err(err)?,
    );
    let fig6_runs: Vec<&RunData> = sc
        .iter()
        .filter_map(|t| main.iter().copied().filter(|r| &r.spec.scenario == t && r.spec.method == "una-sac").min_by_key(|r| r.spec.seed))
        .collect();
    files.extend(figures::save(&Fig6 { runs: fig6_runs }, &dir).map_err(err)?);
    files.extend(
        figures::save(&Fig7 { table: &table, methods: m.clone(), scenarios: sc.clone(), noises: cfg.noise.clone() }, &dir).map_err(err)?,
    );
    files.extend(
        figures::save(&Fig8 { table: &table, methods: m.clone(), scenarios: sc.clone(), noises: cfg.noise.clone() }, &dir).map_err(err)?,
    );
    files.extend(
        figures::save(&Fig9 { runs: main.clone(), methods: m.clone(), scenarios: sc.clone(), noises: cfg.noise.clone() }, &dir)
            .map_err(err)?,
    );
    #[cfg(feature = "render")]
    files.extend(trajectory_overlays(assets, &main, &sc, &dir));
    let rel: Vec<String> = files.iter().filter_map(|f| f.strip_prefix(out).ok()).map(|p| p.display().to_string()).collect();
    let inputs = ReportInputs {
        name: &cfg.name,
        main,
        estimator,
        methods: &cfg.methods,
        scenarios: &cfg.scenarios,
        noises: &cfg.noise,
        estimators: &cfg.estimators,
        table: &table,
        figures: &rel,
        demos: &report::demos_sources(&runs.iter().collect::<Vec<_>>()),
    };
    let claims = report::claims(&inputs);
    let md = report::render(&inputs, &claims);
    let path = out.join("report.md");
    crate::dataset::store::write_atomic(&path, md.as_bytes())?;
    crate::dataset::store::write_atomic(&out.join("claims.json"), serde_json::to_string_pretty(&claims)?.as_bytes())?;
    Ok(path)
}

/// Bird's-eye pictures of each task with every method's first noise-free
/// evaluation episode (lowest seed) as a trail in the method's colour, drawn
/// by the renderer. Optional: without a graphics adapter they are skipped
/// with a warning.
#[cfg(feature = "render")]
fn trajectory_overlays(assets: &Assets, main: &[&RunData], scenarios: &[String], dir: &Path) -> Vec<PathBuf> {
    use crate::render::{FrameState, Gpu, Offscreen, View};
    let linear = |c: u8| (f32::from(c) / 255.0).powf(2.2);
    let mut target = match Gpu::headless().and_then(|gpu| Offscreen::new(gpu, 1280, 720)) {
        Ok(t) => t,
        Err(e) => {
            tracing::warn!("trajectory overlays skipped: {e}");
            return Vec::new();
        }
    };
    let mut files = Vec::new();
    for task_name in scenarios {
        let mut runs: Vec<&RunData> = main.iter().copied().filter(|r| &r.spec.scenario == task_name && r.trajectory.len() >= 2).collect();
        runs.sort_by_key(|r| r.spec.seed);
        if runs.is_empty() {
            continue;
        }
        let task = match assets.task(task_name) {
            Ok(t) => t,
            Err(e) => {
                tracing::warn!("trajectory overlay of {task_name} skipped: {e}");
                continue;
            }
        };
        let mut frame = FrameState::at_start(&task, 0);
        frame.traffic.clear();
        frame.ego = task.start_pose;
        let mut seen = std::collections::BTreeSet::new();
        for r in runs.iter().filter(|r| seen.insert(r.spec.method.clone())) {
            let c = figures::method_color(&r.spec.method);
            frame.trails.push((r.trajectory.clone(), [linear(c.0), linear(c.1), linear(c.2)]));
        }
        let path = dir.join(format!("trajectories-{task_name}.png"));
        match target.render(&task, View::Bev, &frame).and_then(|(img, _)| img.save_png(&path)) {
            Ok(()) => files.push(path),
            Err(e) => tracing::warn!("{}: {e}", path.display()),
        }
    }
    files
}

/// Writes the Slurm job-array script and the per-run command lines.
fn emit_slurm(st: &Setup, quick: bool) -> anyhow::Result<PathBuf> {
    let runs = st.cfg.runs();
    let dir = st.layout.root.join("slurm");
    std::fs::create_dir_all(dir.join("logs")).with_context(|| dir.display().to_string())?;
    let q = if quick { " --quick" } else { "" };
    let abs = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let demos = st.cfg.demos.as_ref().map_or(String::new(), |d| format!(" --demos '{}'", s(&abs(d))));
    let base = format!(
        "\"$UNA\" --assets '{}' experiment --config '{}'{q}{demos} --out '{}'",
        s(&abs(&st.assets)),
        s(&abs(&st.config_path)),
        s(&abs(&st.layout.root))
    );
    let mut commands = String::new();
    for (i, r) in runs.iter().enumerate() {
        commands.push_str(&format!("{i}\t{}\t{base} --run-index {i}\n", r.id));
    }
    crate::dataset::store::write_atomic(&dir.join("commands.txt"), commands.as_bytes())?;
    let script = format!(
        "#!/usr/bin/env bash\n\
         # {name}: {n} runs, one per array task. Submit with `sbatch {path}`;\n\
         # afterwards `una experiment --config ... --collect {root}` builds the figures and report.\n\
         #SBATCH --job-name=una-experiment\n\
         #SBATCH --array=0-{last}\n\
         #SBATCH --cpus-per-task=1\n\
         #SBATCH --mem=4G\n\
         #SBATCH --output={logs}/%A_%a.out\n\
         set -euo pipefail\n\
         UNA=\"${{UNA:-{exe}}}\"\n\
         # The demonstrations and human models are shared: the first task makes them, the others wait.\n\
         flock '{lock}' {base} --prepare-only\n\
         exec {base} --run-index \"$SLURM_ARRAY_TASK_ID\"\n",
        name = st.cfg.name.replace('\n', " "),
        n = runs.len(),
        path = s(&abs(&dir.join("array.sbatch"))),
        root = s(&abs(&st.layout.root)),
        last = runs.len().saturating_sub(1),
        logs = s(&abs(&dir.join("logs"))),
        exe = s(&st.exe),
        lock = s(&abs(&dir.join("prepare.lock"))),
    );
    let path = dir.join("array.sbatch");
    crate::dataset::store::write_atomic(&path, script.as_bytes())?;
    Ok(path)
}

/// Runs `una experiment`.
pub fn run(assets: &Assets, a: &ExperimentArgs) -> anyhow::Result<()> {
    let config_path = a.config.clone().unwrap_or_else(|| assets.root().join("experiments/paper.toml"));
    let mut full: ExperimentConfig = crate::config::load_toml(&config_path)?;
    full.validate(&config_path)?;
    // The dataset given, as an absolute path (the file's is relative to the
    // file's folder), checked before anything is recorded or trained.
    let given = match (&a.demos, &full.demos) {
        (Some(d), _) => Some(("--demos".to_owned(), d.clone())),
        (None, Some(d)) => Some((format!("{}: demos", config_path.display()), config_path.parent().unwrap_or(Path::new("")).join(d))),
        (None, None) => None,
    };
    (full.demos, full.demos_version) = (None, None);
    if let Some((what, d)) = given.filter(|_| a.collect.is_none()) {
        full.demos_version = Some(super::args::check_demos_dataset(&what, &d, &full.scenarios)?);
        full.demos = Some(std::fs::canonicalize(&d).with_context(|| format!("{what} {}", d.display()))?);
    }
    // Names that only the assets know, checked before anything is recorded
    // or trained (a wrong one would otherwise fail every run that uses it).
    for scenario in &full.scenarios {
        assets.task(scenario).with_context(|| config_path.display().to_string())?;
    }
    if full.corrector != "none" {
        assets.persona(&full.corrector).with_context(|| format!("{}: corrector", config_path.display()))?;
    }
    anyhow::ensure!(a.jobs >= 1, "--jobs must be at least 1 (runs at once)");
    let cfg = if a.quick { full.quick() } else { full };
    let stem = config_path.file_stem().map_or("experiment".to_owned(), |s| s.to_string_lossy().into_owned());
    if let Some(src) = &a.collect {
        anyhow::ensure!(src.is_dir(), "{}: not a folder", src.display());
        let out = a.out.clone().unwrap_or_else(|| src.clone());
        // The report goes beside the runs it reads, or into a folder of its own.
        if out != *src && !out.join("experiment.json").is_file() {
            super::args::check_results_folder(&out, "an experiment's report", |n| matches!(n, "figures" | "report.md" | "claims.json"))?;
        }
        let report = build_report(assets, &cfg, src, &out, None)?;
        println!("report: {}", report.display());
        return Ok(());
    }
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from("results").join(if a.quick { format!("{stem}-quick") } else { stem }));
    // The experiment moves what it starts over aside (its own recordings
    // among them): a dataset given from inside its folder could be moved
    // from under it.
    if let (Some(d), Ok(root)) = (&cfg.demos, std::fs::canonicalize(&out)) {
        anyhow::ensure!(
            !d.starts_with(&root),
            "the demonstrations given ({}) are inside the experiment folder {}, which the experiment rearranges: give a dataset outside it",
            d.display(),
            out.display()
        );
    }
    if let Some(k) = a.run_index {
        let n = cfg.runs().len();
        anyhow::ensure!(k < n, "--run-index {k}: the grid has {n} runs (0..{})", n.saturating_sub(1));
    }
    if !out.join("experiment.json").is_file() {
        super::args::check_results_folder(&out, "an experiment's (that folder has no experiment.json)", |n| n == "experiment.json")?;
    }
    // The whole grid here holds the folder; a job array's tasks (each one
    // run, `--run-index`) share it, each run under its own lock.
    let _lock = if a.run_index.is_none() && !a.prepare_only && a.emit.is_none() {
        Some(super::args::lock_folder(&out, "experiment")?)
    } else {
        std::fs::create_dir_all(&out).with_context(|| out.display().to_string())?;
        None
    };
    let exe = std::env::current_exe().context("locating the una binary")?;
    let st = Arc::new(Setup {
        cfg,
        config_path,
        layout: Layout { root: out.clone() },
        exe,
        assets: assets.root().to_path_buf(),
        stop: Arc::default(),
    });
    let record = serde_json::json!({ "config": st.cfg, "file": st.config_path, "quick": a.quick, "runs": st.cfg.runs() });
    crate::dataset::store::write_atomic(&out.join("experiment.json"), serde_json::to_string_pretty(&record)?.as_bytes())?;
    if a.emit.is_some() {
        let path = emit_slurm(&st, a.quick)?;
        println!("{} array tasks: sbatch {}", st.cfg.runs().len(), path.display());
        return Ok(());
    }
    let runs = st.cfg.runs();
    // Checked above.
    let one = a.run_index.and_then(|k| runs.get(k));
    let interrupt = super::interrupt::Interrupt::arm_on(Arc::clone(&st.stop)).context("catching Ctrl-C")?;
    let stopped = |e: anyhow::Error| match e.downcast_ref::<Stopped>() {
        Some(s) => interrupted(&s.to_string()),
        None => e,
    };
    prepare(&st).map_err(stopped)?;
    if a.prepare_only {
        return Ok(());
    }
    if let Some(spec) = one {
        let took = run_one(&st, spec).map_err(stopped)?;
        println!("{} finished in {:.1} s", spec.id, took.now);
        return Ok(());
    }
    let end = run_grid(&st, a.jobs);
    drop(interrupt);
    if st.stopping() {
        // The report waits for the next invocation: it is rebuilt then.
        let mut what = format!("{} of {} runs finished, {} stopped", end.done, runs.len(), end.stopped.len());
        if let Some(first) = end.stopped.first() {
            what.push_str(&format!(" ({first}{})", if end.stopped.len() > 1 { ", …" } else { "" }));
        }
        if !end.failures.is_empty() {
            what.push_str(&format!(", {} failed (above)", end.failures.len()));
        }
        return Err(interrupted(&what));
    }
    let failures = end.failures;
    let report = build_report(assets, &st.cfg, &out.join("runs"), &out, Some(&runs))?;
    println!("report: {}", report.display());
    if !failures.is_empty() {
        // Each failure has had its own line (`FAILED`) as it happened.
        let more = if failures.len() > 1 { format!(" (and {} more above)", failures.len() - 1) } else { String::new() };
        bail!("{} run(s) failed (the report covers the others): {}{more}", failures.len(), failures[0]);
    }
    Ok(())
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
