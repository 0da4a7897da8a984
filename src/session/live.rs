//! The live driving loop behind `una drive`: a driver at an input source
//! (wheel, gamepad, keyboard or a replayed script) drives episodes in real
//! time while the recorder writes them. It runs on its own thread at the
//! physics rate — every physics step reads the newest input — and publishes
//! a [`LiveStatus`] after each step for whatever shows it (the app's window
//! draws it at the display rate and interpolates between the last two
//! steps). It never waits on the window or on disk: the recorder writes on
//! its own thread.
//!
//! Each episode: a countdown (the car waits at the start; nothing is
//! recorded), driving (recorded), then the outcome for a moment. Commands
//! (from wheel buttons or keys): start, pause/resume, end now (kept as
//! `interrupted`), discard the episode in progress, re-record the last saved
//! one. A disconnected device pauses the episode and says so; it resumes
//! when the device is back.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, Sender};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use super::{
    ActionSources, ControlThread, NoInput, SessionError, dataset_spec, frame_for_step, send_wheel_force, traffic_boxes, wait_for_slot,
    world_pose,
};
use crate::dataset::{EpisodeKind, EpisodeStart, Recorder, RecorderEvent};
use crate::env::{DrivingEnv, Env, Outcome};
use crate::input::ffb::ForceFeedback;
use crate::input::{Command, ForceGuard, InputFrame, InputSource};
use crate::sim::{Controls, OrientedBox, Pose2, Task, World};

/// What a live session does.
#[derive(Debug, Clone)]
pub struct LiveConfig {
    /// The task driven.
    pub task: Arc<Task>,
    /// The driver's name (recorded with each episode).
    pub driver: String,
    /// Episodes to record.
    pub episodes: u32,
    /// Episode `k` of the session uses environment seed `seed + k`.
    pub seed: u64,
    /// Countdown before each episode, s.
    pub countdown_s: f64,
    /// How long the outcome is shown before the next countdown, s.
    pub outcome_s: f64,
    /// Simulated seconds per wall-clock second (1 = real time); 0 runs flat out.
    pub speed: f64,
    /// The dataset folder.
    pub dataset: PathBuf,
    /// Start the first countdown at once instead of waiting for `Start`.
    pub autostart: bool,
}

/// Why the session is paused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PauseReason {
    /// The driver paused.
    Driver,
    /// The input device went away.
    Disconnected,
}

/// Where the session is.
#[derive(Debug, Clone, PartialEq)]
pub enum Phase {
    /// Waiting for `Start`.
    Ready,
    /// Counting down to the episode, seconds left.
    Countdown(f64),
    /// Driving and recording.
    Driving,
    /// Paused mid-episode (nothing is recorded).
    Paused(PauseReason),
    /// The episode ended this way; seconds the outcome is still shown.
    Outcome(String, f64),
    /// Every episode is recorded (or the session was stopped).
    Finished,
}

/// Everything a window shows, published after every physics step.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveStatus {
    /// The phase.
    pub phase: Phase,
    /// Episode of the session, 1-based (the one driven or next).
    pub episode: u32,
    /// Episodes to record.
    pub episodes: u32,
    /// Episodes saved so far in this session.
    pub saved: u32,
    /// A frame is being recorded now.
    pub recording: bool,
    /// How the last episode ended.
    pub last_outcome: Option<String>,
    /// The last thing that happened, for the status line.
    pub message: String,
    /// Car speed, m/s.
    pub speed_mps: f64,
    /// Applied controls.
    pub controls: Controls,
    /// Offset from the lane centre (left +), m.
    pub lane_offset_m: f64,
    /// Time in the episode, s.
    pub episode_time_s: f64,
    /// Session clock (simulated seconds since the session began).
    pub session_time_s: f64,
    /// The input source.
    pub input: String,
    /// The input device is there.
    pub connected: bool,
    /// The takeover button is held.
    pub takeover: bool,
    /// The ego pose before and after the last physics step (to interpolate).
    pub ego: [Pose2; 2],
    /// Traffic after the last physics step.
    pub traffic: Vec<OrientedBox>,
    /// Ego half-extents (length, width), m.
    pub ego_half_extents_m: (f64, f64),
    /// The path driven in this episode (every control step).
    pub trail: Vec<[f64; 2]>,
    /// When the last physics step was published.
    pub published: Instant,
    /// Wall-clock length of one physics step at this speed, s.
    pub step_wall_s: f64,
    /// Physics steps run.
    pub ticks: u64,
    /// "Camera" presses to pass on to the view.
    pub view_presses: u32,
    /// The error that stopped the session, if any.
    pub error: Option<String>,
}

impl LiveStatus {
    /// The status of a session before its first physics step: `world` as
    /// reset, nothing recorded, the input not yet read.
    pub(super) fn new(world: &mut World, phase: Phase, episodes: u32, message: String, step_wall_s: f64) -> Self {
        let snap = world.snapshot();
        Self {
            phase,
            episode: 1,
            episodes,
            saved: 0,
            recording: false,
            last_outcome: None,
            message,
            speed_mps: snap.ego.speed_mps(),
            controls: Controls::default(),
            lane_offset_m: 0.0,
            episode_time_s: 0.0,
            session_time_s: 0.0,
            input: String::new(),
            connected: true,
            takeover: false,
            ego: [snap.ego.pose; 2],
            traffic: snap.traffic,
            ego_half_extents_m: snap.ego_half_extents_m,
            trail: Vec::new(),
            published: Instant::now(),
            step_wall_s,
            ticks: 0,
            view_presses: 0,
            error: None,
        }
    }
}

/// How a session ended.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveSummary {
    /// Episodes saved (dataset indices).
    pub saved: Vec<u64>,
    /// Physics steps run.
    pub ticks: u64,
    /// The worst lateness of a physics step behind its schedule, s.
    pub max_lag_s: f64,
    /// What happened when, by session clock: episodes started and ended,
    /// pauses and resumes, discards, re-records.
    pub log: Vec<(f64, String)>,
}

/// A running live session.
pub struct LiveSession {
    status: Arc<Mutex<LiveStatus>>,
    tx: Sender<Command>,
    thread: ControlThread<LiveSummary>,
}

impl std::fmt::Debug for LiveSession {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveSession").finish_non_exhaustive()
    }
}

/// Makes the input source on the session's thread (device handles need not
/// be `Send`-able across the UI).
pub type InputFactory = Box<dyn FnOnce() -> Result<Box<dyn InputSource>, InputFactoryError> + Send>;

/// Why an [`InputFactory`] made no source: the source's own error (a
/// device, a profile; the session does not know which kinds there are).
pub type InputFactoryError = Box<dyn std::error::Error + Send + Sync>;

impl LiveSession {
    /// Opens the dataset and starts the session's thread.
    ///
    /// # Errors
    /// When the dataset cannot be opened for this task.
    pub fn start(cfg: LiveConfig, input: InputFactory) -> Result<Self, SessionError> {
        if cfg.episodes == 0 {
            return Err(SessionError::NoEpisodes);
        }
        let spec = dataset_spec(std::slice::from_ref(&cfg.task))?;
        let recorder = Recorder::open(&cfg.dataset, &spec)?;
        let mut env = DrivingEnv::new(Arc::clone(&cfg.task));
        env.reset(cfg.seed);
        let status = Arc::new(Mutex::new(initial_status(&cfg, env.world_mut())));
        let (tx, rx) = mpsc::channel();
        let stop = Arc::new(AtomicBool::new(false));
        let (s2, stop2) = (Arc::clone(&status), Arc::clone(&stop));
        let thread = ControlThread::spawn("una-control", stop, move || {
            let input = match input() {
                Ok(i) => i,
                Err(e) => {
                    let _ = recorder.finish();
                    if let Ok(mut s) = s2.lock() {
                        s.phase = Phase::Finished;
                        s.error = Some(e.to_string());
                    }
                    return Err(SessionError::Input(e));
                }
            };
            let mut lp = Loop::new(cfg, env, recorder, input, Arc::clone(&s2), rx, stop2);
            let r = lp.run();
            let r = lp.close(r);
            if let Ok(mut s) = s2.lock() {
                s.phase = Phase::Finished;
                s.recording = false;
                if let Err(e) = &r {
                    s.error = Some(e.to_string());
                }
            }
            r
        })?;
        Ok(Self { status, tx, thread })
    }

    /// The latest status.
    #[must_use]
    pub fn status(&self) -> LiveStatus {
        match self.status.lock() {
            Ok(s) => s.clone(),
            Err(p) => p.into_inner().clone(),
        }
    }

    /// Sends a command (from the window's keys or buttons).
    pub fn send(&self, cmd: Command) {
        let _ = self.tx.send(cmd);
    }

    /// The session's thread has ended.
    #[must_use]
    pub fn is_finished(&self) -> bool {
        self.thread.is_finished()
    }

    /// Stops the session (an episode in progress is kept as
    /// `interrupted`), waits until everything is on disk and returns how it
    /// went.
    ///
    /// # Errors
    /// The error that stopped the session, or a failed write.
    pub fn stop(self) -> Result<LiveSummary, SessionError> {
        self.thread.stop()
    }
}

fn initial_status(cfg: &LiveConfig, world: &mut World) -> LiveStatus {
    let phase = if cfg.autostart { Phase::Countdown(cfg.countdown_s) } else { Phase::Ready };
    LiveStatus::new(world, phase, cfg.episodes, format!("recording into {}", cfg.dataset.display()), step_wall_s(cfg))
}

fn step_wall_s(cfg: &LiveConfig) -> f64 {
    let dt = cfg.task.scenario.rates.physics_dt_s();
    if cfg.speed > 0.0 { dt / cfg.speed } else { 0.0 }
}

struct Loop {
    cfg: LiveConfig,
    env: DrivingEnv,
    recorder: Recorder,
    input: ForceGuard,
    /// Wheel forces, where the input takes them.
    ffb: Option<ForceFeedback>,
    status: Arc<Mutex<LiveStatus>>,
    rx: Receiver<Command>,
    stop: Arc<AtomicBool>,
    phase: Phase,
    /// Session episode index (0-based) being driven or next.
    k: u32,
    saved: Vec<u64>,
    ticks: u64,
    t0: Instant,
    max_lag_s: f64,
    last: InputFrame,
    obs: Vec<f32>,
    episode_step: u32,
    log: Vec<(f64, String)>,
}

impl Loop {
    fn new(
        cfg: LiveConfig,
        env: DrivingEnv,
        recorder: Recorder,
        input: Box<dyn InputSource>,
        status: Arc<Mutex<LiveStatus>>,
        rx: Receiver<Command>,
        stop: Arc<AtomicBool>,
    ) -> Self {
        let phase = if cfg.autostart { Phase::Countdown(cfg.countdown_s) } else { Phase::Ready };
        let name = input.describe();
        let ffb = input.force_settings().map(ForceFeedback::new);
        let mut lp = Self {
            cfg,
            env,
            recorder,
            input: ForceGuard(input),
            ffb,
            status,
            rx,
            stop,
            phase,
            k: 0,
            saved: Vec::new(),
            ticks: 0,
            t0: Instant::now(),
            max_lag_s: 0.0,
            last: InputFrame { connected: true, ..InputFrame::default() },
            obs: Vec::new(),
            episode_step: 0,
            log: Vec::new(),
        };
        lp.obs = lp.env.reset(lp.cfg.seed);
        lp.publish(|s| s.input = name);
        lp
    }

    /// Logs an event and shows it in the status line.
    fn note(&mut self, msg: String) {
        self.log.push((self.session_time(), msg.clone()));
        self.publish(|s| s.message = msg);
    }

    fn dt(&self) -> f64 {
        self.cfg.task.scenario.rates.physics_dt_s()
    }

    fn session_time(&self) -> f64 {
        self.ticks as f64 * self.dt()
    }

    fn publish(&self, f: impl FnOnce(&mut LiveStatus)) {
        let mut g = match self.status.lock() {
            Ok(g) => g,
            Err(p) => p.into_inner(),
        };
        f(&mut g);
    }

    /// Waits for the next physics step's slot, reads the input and the
    /// window's commands; returns the commands.
    fn tick(&mut self) -> Vec<Command> {
        self.ticks += 1;
        self.max_lag_s = self.max_lag_s.max(wait_for_slot(self.t0, self.session_time(), self.cfg.speed));
        let frame = self.input.0.poll(self.session_time());
        let mut cmds = frame.commands.clone();
        cmds.extend(self.rx.try_iter());
        self.last = frame;
        // Outside driving the wheel is free: no force (a jolt may finish).
        let jolting = matches!(self.phase, Phase::Outcome(..)) && self.ffb.as_ref().is_some_and(ForceFeedback::jolting);
        let (dt, speed, wheel) = (self.dt(), self.env.world().ego.speed_mps(), self.last.state.axes[0].position);
        send_wheel_force(self.ffb.as_mut(), self.input.0.as_mut(), dt, speed, wheel, false, jolting && self.last.connected);
        cmds
    }

    fn stopping(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }

    fn start_episode(&mut self) -> Result<(), SessionError> {
        let seed = self.cfg.seed.wrapping_add(u64::from(self.k));
        let start = EpisodeStart {
            driver: self.cfg.driver.clone(),
            scenario: self.cfg.task.scenario.name.clone(),
            seed,
            kind: EpisodeKind::Demonstration,
        };
        self.recorder.begin_episode(start)?;
        self.episode_step = 0;
        self.phase = Phase::Driving;
        self.note(format!("episode {} of {} started (seed {seed})", self.k + 1, self.cfg.episodes));
        Ok(())
    }

    fn reset_episode(&mut self) {
        self.obs = self.env.reset(self.cfg.seed.wrapping_add(u64::from(self.k)));
        let ego = self.env.world().ego.pose;
        let traffic = traffic_boxes(self.env.world());
        self.publish(|s| {
            s.ego = [ego; 2];
            s.traffic = traffic;
            s.trail.clear();
            s.episode_time_s = 0.0;
            s.lane_offset_m = 0.0;
            s.speed_mps = 0.0;
        });
    }

    fn countdown(&mut self) {
        self.phase = Phase::Countdown(self.cfg.countdown_s);
        self.reset_episode();
    }

    /// Recorder events become status messages; a write error stops the session.
    fn drain_recorder(&mut self) -> Result<(), SessionError> {
        for ev in self.recorder.poll_events() {
            let msg = match ev {
                RecorderEvent::Saved(m) => format!("saved episode {} ({}, {} frames)", m.episode_index, m.outcome, m.length),
                RecorderEvent::Removed(m) => format!("removed episode {} to drive it again", m.episode_index),
                RecorderEvent::Discarded(i) => format!("discarded episode {i}"),
                RecorderEvent::Error(error) => return Err(SessionError::Recorder { error, note: self.recorder.stopped_note() }),
            };
            self.note(msg);
        }
        Ok(())
    }

    fn handle(&mut self, cmds: &[Command]) -> Result<(), SessionError> {
        for c in cmds {
            match (c, &self.phase) {
                (Command::View, _) => self.publish(|s| s.view_presses += 1),
                (Command::Start, Phase::Ready) => self.countdown(),
                (Command::Start, Phase::Outcome(..)) if self.k < self.cfg.episodes => self.countdown(),
                (Command::Pause, Phase::Driving) => {
                    self.phase = Phase::Paused(PauseReason::Driver);
                    self.note("paused by the driver".to_owned());
                }
                (Command::Pause, Phase::Paused(PauseReason::Driver)) => {
                    self.phase = Phase::Driving;
                    self.note("resumed".to_owned());
                }
                (Command::End, Phase::Driving | Phase::Paused(PauseReason::Driver)) => self.end_episode("interrupted")?,
                (Command::Discard, Phase::Driving | Phase::Paused(_) | Phase::Countdown(_)) => {
                    if self.recorder.in_episode() {
                        self.recorder.discard_episode()?;
                    }
                    self.note(format!("episode {} discarded: driving it again", self.k + 1));
                    self.countdown();
                }
                (Command::Rerecord, Phase::Driving | Phase::Paused(_) | Phase::Countdown(_) | Phase::Outcome(..) | Phase::Finished) => {
                    if self.saved.is_empty() {
                        self.note("nothing saved in this session to re-record".to_owned());
                        continue;
                    }
                    let idx = self.recorder.rerecord_last()?;
                    self.saved.retain(|i| *i != idx);
                    self.k = self.k.saturating_sub(1);
                    self.note(format!("re-recording episode {} (dataset episode {idx})", self.k + 1));
                    self.countdown();
                }
                _ => {}
            }
        }
        Ok(())
    }

    fn end_episode(&mut self, outcome: &str) -> Result<(), SessionError> {
        let idx = self.recorder.end_episode(outcome)?;
        self.saved.push(idx);
        self.k += 1;
        self.phase = Phase::Outcome(outcome.to_owned(), self.cfg.outcome_s);
        let o = outcome.to_owned();
        self.publish(|s| s.last_outcome = Some(o));
        self.note(format!("episode {} ended: {outcome}", self.k));
        Ok(())
    }

    /// One physics step outside driving (countdown, pause, outcome, ready).
    fn idle_step(&mut self) -> Result<(), SessionError> {
        let cmds = self.tick();
        self.handle(&cmds)?;
        let dt = self.dt();
        match self.phase.clone() {
            Phase::Countdown(left) => {
                let left = left - dt;
                if left > 1e-9 {
                    self.phase = Phase::Countdown(left);
                } else {
                    self.start_episode()?;
                    if !self.last.connected {
                        self.phase = Phase::Paused(PauseReason::Disconnected);
                        self.note("input device disconnected: paused until it is back".to_owned());
                    }
                }
            }
            Phase::Outcome(o, left) => {
                let left = left - dt;
                if left > 1e-9 {
                    self.phase = Phase::Outcome(o, left);
                } else if self.k >= self.cfg.episodes {
                    self.phase = Phase::Finished;
                } else {
                    self.countdown();
                }
            }
            Phase::Paused(PauseReason::Disconnected) if self.last.connected => {
                self.phase = Phase::Driving;
                self.note("input device back: driving on".to_owned());
            }
            _ => {}
        }
        self.after_tick(None);
        Ok(())
    }

    fn after_tick(&mut self, stepped: Option<(Pose2, Pose2)>) {
        let (phase, last, ticks, t) = (self.phase.clone(), self.last.clone(), self.ticks, self.session_time());
        let (k, saved, recording) = (self.k, self.saved.len() as u32, self.phase == Phase::Driving);
        let episodes = self.cfg.episodes;
        self.publish(|s| {
            if let Some(poses) = stepped {
                s.ego = [poses.0, poses.1];
            } else {
                s.ego = [s.ego[1]; 2];
            }
            s.phase = phase;
            s.episode = (k + 1).min(episodes);
            s.saved = saved;
            s.recording = recording;
            s.connected = last.connected;
            s.takeover = last.state.takeover_held;
            s.session_time_s = t;
            s.ticks = ticks;
            s.published = Instant::now();
        });
    }

    /// One control step of driving: each of its physics steps waits for its
    /// slot and applies the newest input.
    fn drive_step(&mut self) -> Result<(), SessionError> {
        let pose = world_pose(self.env.world_mut());
        let mut pending: Vec<Command> = Vec::new();
        let mut disconnected = false;
        // The closure cannot borrow `self` while `env` is borrowed: take what it needs.
        let mut me = std::mem::replace(&mut self.input.0, Box::new(NoInput));
        let mut ffb = self.ffb.take();
        let status = Arc::clone(&self.status);
        let step = {
            let (t0, speed, dt) = (self.t0, self.cfg.speed, self.dt());
            let ticks = &mut self.ticks;
            let rx = &self.rx;
            let max_lag = &mut self.max_lag_s;
            let last = &mut self.last;
            self.env.step_live(|_, world: &World| {
                *ticks += 1;
                let t = *ticks as f64 * dt;
                *max_lag = max_lag.max(wait_for_slot(t0, t, speed));
                let f = me.poll(t);
                pending.extend(f.commands.iter().copied());
                pending.extend(rx.try_iter());
                disconnected |= !f.connected;
                let controls = if f.connected { f.state.controls() } else { Controls::default() };
                send_wheel_force(ffb.as_mut(), me.as_mut(), dt, world.ego.speed_mps(), f.state.axes[0].position, false, f.connected);
                let before = world.ego.pose;
                if let Ok(mut s) = status.lock() {
                    // The pose this step starts from; the step's result is published after it.
                    s.ego = [s.ego[1], before];
                    s.controls = controls;
                    s.ticks = *ticks;
                    s.published = Instant::now();
                }
                *last = f;
                controls
            })
        };
        self.input.0 = me;
        self.ffb = ffb;
        // As SPEC.md records it: the device's values at the last sub-step.
        let raw = self.last.state.raw_input();
        let action = step.info.applied_action;
        let src = ActionSources { human: Some(action), ai: None, intervention: true, raw_input: Some(raw) };
        let dt_control = self.cfg.task.scenario.rates.control_dt_s();
        let obs = std::mem::replace(&mut self.obs, step.obs.clone());
        self.recorder.push(frame_for_step(self.episode_step, dt_control, obs, pose, &step, src))?;
        self.episode_step += 1;
        let info = step.info;
        let (ego, traffic) = (self.env.world().ego.pose, traffic_boxes(self.env.world()));
        let prev = match self.status.lock() {
            Ok(s) => s.ego[1],
            Err(p) => p.into_inner().ego[1],
        };
        self.publish(|s| {
            s.speed_mps = info.speed_mps;
            s.lane_offset_m = info.lateral_offset_m;
            s.episode_time_s = f64::from(info.step) * dt_control;
            s.trail.push([info.x_m, info.y_m]);
            s.traffic = traffic;
        });
        if step.terminated || step.truncated {
            let outcome = info.outcome.unwrap_or(Outcome::Timeout);
            let dt = self.dt();
            if matches!(outcome, Outcome::Collision | Outcome::OffRoad) {
                // The crash or kerb strike is felt in the wheel.
                let wheel = self.last.state.axes[0].position;
                send_wheel_force(self.ffb.as_mut(), self.input.0.as_mut(), dt, info.speed_mps, wheel, true, true);
            }
            self.end_episode(outcome.as_str())?;
        } else if disconnected {
            self.phase = Phase::Paused(PauseReason::Disconnected);
            self.note("input device disconnected: paused until it is back".to_owned());
        }
        self.handle(&pending)?;
        self.after_tick(Some((prev, ego)));
        Ok(())
    }

    fn run(&mut self) -> Result<(), SessionError> {
        self.t0 = Instant::now();
        loop {
            self.drain_recorder()?;
            if self.stopping() || self.phase == Phase::Finished {
                return Ok(());
            }
            if self.phase == Phase::Driving { self.drive_step()? } else { self.idle_step()? }
        }
    }

    /// Zero force, everything to disk (an open episode kept as
    /// `interrupted`), whatever stopped the loop.
    fn close(mut self, run: Result<(), SessionError>) -> Result<LiveSummary, SessionError> {
        if let Some(f) = self.ffb.as_mut() {
            f.stop();
        }
        self.input.0.set_force(0.0);
        let note = self.recorder.stopped_note();
        let finished = self.recorder.finish().map_err(|error| SessionError::Recorder { error, note: note.clone() });
        run?;
        for ev in finished? {
            match ev {
                RecorderEvent::Error(error) => return Err(SessionError::Recorder { error, note }),
                RecorderEvent::Saved(m) if !self.saved.contains(&m.episode_index) => self.saved.push(m.episode_index),
                _ => {}
            }
        }
        Ok(LiveSummary { saved: self.saved, ticks: self.ticks, max_lag_s: self.max_lag_s, log: self.log })
    }
}
