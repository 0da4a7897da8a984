//! The experiment grid: every run of an experiment file as its own `una
//! train` and `una eval` processes, `jobs` of them at once. Finished runs
//! are skipped, half-trained ones resume from their checkpoint, broken ones
//! start over, so an interrupted experiment picks up where it stopped.
//!
//! When [`Grid::stop`] is set (the command line sets it on Ctrl-C or
//! SIGTERM), no new run starts, and each run in training is asked to write
//! a checkpoint at its step and end (SIGTERM).

use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::Duration;

use super::timeline::{Left, Running, Timeline, eta_s, fmt_duration, run_kind, timeline_wall_s, watch_for_stops};
use super::{PARENT_ENV, RESUME_ADVICE, StudyError, io, io_doing};
use crate::eval::experiment::{DemosMarker, DoneMarker, ExperimentConfig, Layout, RunSettings, RunSpec, RunStatus, status};

/// An experiment's grid, ready to run.
pub struct Grid {
    /// The experiment file's settings (its `[quick]` ones applied).
    pub cfg: ExperimentConfig,
    /// The experiment file.
    pub config_path: PathBuf,
    /// The experiment folder.
    pub layout: Layout,
    /// The `una` binary that the runs are processes of.
    pub exe: PathBuf,
    /// The assets folder the runs are given.
    pub assets: PathBuf,
    /// When set, no run starts and the runs in training are asked to stop.
    pub stop: Arc<AtomicBool>,
    /// Where the grid's progress lines go (the command line prints them).
    pub say: Box<dyn Fn(&str) + Send + Sync>,
}

impl Grid {
    /// The demonstrations of a task: the dataset given, or the scripted
    /// drivers' recording in the experiment folder.
    fn demos(&self, task: &str) -> PathBuf {
        self.cfg.demos.clone().unwrap_or_else(|| self.layout.demos(task))
    }

    /// Whether Ctrl-C or SIGTERM has asked the experiment to stop.
    pub fn stopping(&self) -> bool {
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

/// A step of the experiment that Ctrl-C or SIGTERM stopped, or kept from
/// starting: not a failure (a re-run of the experiment continues it).
#[derive(Debug, thiserror::Error)]
#[error("{what}: stopped by the interrupt{}", if last.is_empty() { String::new() } else { format!(" ({last})") })]
pub struct Stopped {
    /// The step.
    pub what: String,
    /// The child's last line (a run in training names its checkpoint), if it ran.
    pub last: String,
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
fn run_child(st: &Grid, mut cmd: Command, log: &Path, what: &str) -> Result<(), StudyError> {
    if st.stopping() {
        return Err(Stopped { what: what.to_owned(), last: String::new() }.into());
    }
    if let Some(dir) = log.parent() {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
    }
    let file = std::fs::OpenOptions::new().create(true).append(true).open(log).map_err(io(log))?;
    let err = file.try_clone().map_err(io(log))?;
    let mut child = cmd.stdin(Stdio::null()).stdout(file).stderr(err).spawn().map_err(io_doing(format!("starting {what}")))?;
    let mut passed_on = false;
    let status = loop {
        if let Some(status) = child.try_wait().map_err(io_doing(format!("waiting for {what}")))? {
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
            let advice = format!("; {}", RESUME_ADVICE);
            let last = said.split_once(advice.as_str()).map_or(said, |(what, _)| what).to_owned();
            return Err(Stopped { what: what.to_owned(), last }.into());
        }
        return Err(StudyError::Failed { what: what.to_owned(), status, last, log: log.to_owned() });
    }
    Ok(())
}

/// Records the demonstrations and fits the human model of every task.
pub fn prepare(st: &Grid) -> Result<(), StudyError> {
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
                        (st.say)(&format!("{task}: other demonstrations asked for: {} kept in {}", old.display(), to.display()));
                    }
                }
            } else if demos.exists() {
                // A recording cut off before its end.
                std::fs::remove_dir_all(&demos).map_err(io(&demos))?;
            }
            if let Some(given) = &st.cfg.demos {
                (st.say)(&format!("{task}: demonstrations from {} (given: read, not recorded)", given.display()));
            } else {
                (st.say)(&format!("{task}: recording {} demonstrations per scripted driver", st.cfg.demos_per_driver));
                let mut c = st.una();
                c.args(["record", "--headless", "--driver", "all", "--scenario", task, "--episodes"]);
                c.arg(st.cfg.demos_per_driver.to_string()).args(["--seed", "1", "--out"]).arg(&demos);
                run_child(st, c, &log, &format!("recording the {task} demonstrations"))?;
            }
            if let Some(parent) = recorded.parent() {
                std::fs::create_dir_all(parent).map_err(io(parent))?;
            }
            crate::dataset::store::write_atomic(&recorded, serde_json::to_string(&want)?.as_bytes())?;
        }
        if !human.join("meta.json").is_file() {
            (st.say)(&format!("{task}: fitting the human model"));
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
fn pin_training(dir: &Path, settings: &RunSettings) -> Result<(), StudyError> {
    let path = Layout::training_settings(dir);
    if !path.is_file() {
        crate::dataset::store::write_atomic(&path, serde_json::to_string_pretty(&settings.training)?.as_bytes())?;
    }
    Ok(())
}

/// Moves `path`, inside the experiment folder, to a free folder under
/// `replaced/` (so that starting it over loses nothing); returns where.
fn set_aside(st: &Grid, path: &Path) -> Result<PathBuf, StudyError> {
    let rel = path.strip_prefix(&st.layout.root).unwrap_or(path);
    let to = st.layout.replaced(rel);
    if let Some(parent) = to.parent() {
        std::fs::create_dir_all(parent).map_err(io(parent))?;
    }
    std::fs::rename(path, &to).map_err(io_doing(format!("moving {} to {}", path.display(), to.display())))?;
    Ok(to)
}

/// Seconds a run took: in this invocation, and in all (its marker's).
#[derive(Debug, Clone, Copy)]
pub struct Took {
    /// Seconds in this invocation.
    pub now: f64,
    /// Seconds in all.
    pub total: f64,
}

/// Trains and evaluates one run, continuing whatever is there.
pub fn run_one(st: &Grid, spec: &RunSpec) -> Result<Took, StudyError> {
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
            (st.say)(&format!("{}: trained with other settings; kept in {}, starting over", spec.id, to.display()));
        } else {
            std::fs::remove_dir_all(&dir).map_err(io(&dir))?;
        }
    }
    // A marker left from a smaller budget or other evaluation settings goes
    // first, so that an interruption from here on leaves an unfinished run.
    // Its seconds carry over into the new marker: a continued run's cost is
    // the whole run's.
    let marker = Layout::done_marker(&dir);
    let before = read_marker(&marker, spec).map_or(0.0, |m| m.seconds);
    if marker.exists() {
        std::fs::remove_file(&marker).map_err(io(&marker))?;
    }
    std::fs::create_dir_all(&dir).map_err(io(&dir))?;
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
        std::fs::remove_dir_all(&eval_dir).map_err(io(&eval_dir))?;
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

/// What [`run_grid`] saw end otherwise than finished.
#[derive(Debug)]
pub struct GridEnd {
    /// Each failed run's id and error.
    pub failures: Vec<String>,
    /// The ids of the runs that Ctrl-C or SIGTERM stopped.
    pub stopped: Vec<String>,
    /// Runs of the grid finished.
    pub done: usize,
}

/// Runs every unfinished run with `jobs` at once, until all have ended or
/// the experiment is asked to stop.
pub fn run_grid(st: &Arc<Grid>, jobs: usize) -> GridEnd {
    let runs = st.cfg.runs();
    let total = runs.len();
    let mut todo = VecDeque::new();
    let mut shares = HashMap::new();
    for r in runs {
        let settings = st.cfg.settings(&r);
        let state = status(&st.layout.run(&r), &r, &settings);
        if state == RunStatus::Done {
            if let Err(e) = pin_training(&st.layout.run(&r), &settings) {
                (st.say)(&format!("{}: {e}", r.id));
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
    (st.say)(&format!("{total} runs: {already} finished, {} to run, {} at once", todo.len(), jobs.max(1)));
    let timeline = Timeline { path: st.layout.root.join("timeline.jsonl"), started: Running::now() };
    timeline.note("start", serde_json::json!({ "jobs": jobs.max(1), "runs": total, "finished": already }));
    let watch = watch_for_stops(timeline.clone());
    let queue = Arc::new(Mutex::new(todo));
    let running: Arc<Mutex<HashMap<String, (Left, Running)>>> = Arc::default();
    let (tx, rx) = mpsc::channel::<(String, Result<Took, StudyError>)>();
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
        if let Some(s) = result.as_ref().err().and_then(|e| if let StudyError::Stopped(s) = e { Some(s) } else { None }) {
            timeline.note("interrupted", serde_json::json!({ "id": id }));
            (st.say)(&format!(
                "[{done}/{total}] {id} interrupted{}",
                if s.last.is_empty() { String::new() } else { format!(": {}", s.last) }
            ));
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
                (st.say)(&format!(
                    "[{done}/{total} done, {now_running} running, {} left, ETA {eta}] {id} in {sec:.1} s",
                    left.len() - now_running
                ));
            }
            Err(e) => {
                timeline.note("failed", serde_json::json!({ "id": id }));
                (st.say)(&format!("[{done}/{total}] {id} FAILED: {e}"));
                failures.push(format!("{id}: {e}"));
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
    (st.say)(&format!(
        "grid {} {}{not_counted} (the whole grid: {} over {invocations} invocation(s), {})",
        if st.stopping() { "stopped after" } else { "finished in" },
        fmt_duration(started.seconds()),
        fmt_duration(all),
        timeline.path.display()
    ));
    GridEnd { failures, stopped: cut_off, done }
}

/// `id → (kind, seconds)` of every run of the grid that has finished, from
/// the markers in their folders, the seconds scaled to the experiment's
/// budget (a run finished for half the steps costs half a run).
fn runs_done(st: &Grid) -> HashMap<String, (String, f64)> {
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
