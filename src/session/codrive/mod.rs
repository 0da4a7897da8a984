//! Online-correction sessions at the wheel (`una codrive`): a trained
//! co-driver drives with its shared-control policy in real time while the
//! driver holds the wheel and takes over when they want to — by moving the
//! wheel or a pedal beyond a threshold, or holding the takeover button
//! ([`TakeoverRule`]); the driver is the live [`crate::drivers::Corrector`]
//! of SPEC.md "Online corrections".
//!
//! Two threads. The control thread (here) runs the physics at its fixed
//! rate, reads the input at every physics step, applies the driver's
//! controls at once when they intervene and the co-driver's action
//! otherwise, and records every shared-control episode into a corrections
//! dataset (`kind = correction`, per-frame `intervention`). The training
//! thread (`crate::train::codrive`) runs the ordinary [`crate::train`]
//! trainer on a [`LiveEnv`]: each step hands the co-driver's action to the
//! control thread ([`Env::start_step`]), does its gradient updates while the
//! car drives that control step, and then gets the step's result back
//! ([`Env::finish_step`]), so that only acting lies between a control step's
//! end and the next action; after each episode with takeovers the run's
//! human model learns from them. The control thread waits for the
//! trainer's next action only until the next physics step is due: if it is
//! late, the car keeps the last one for those physics steps (counted and
//! shown, with the longest wait).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

mod link;

use self::link::{FromControl, ToControl};
pub use self::link::{LiveCorrections, LiveEnv, LiveLink};
use super::corrections::InterventionFrame;
use super::live::{InputFactory, LiveStatus, PauseReason, Phase};
use super::{
    ActionSources, ControlThread, NoInput, SessionError, dataset_spec, frame_for_step, send_wheel_force, traffic_boxes, wait_for_slot,
    world_pose,
};
use crate::dataset::{EpisodeKind, EpisodeStart, Recorder, RecorderEvent};
use crate::env::{DrivingEnv, Env, Outcome};
use crate::input::ffb::ForceFeedback;
use crate::input::{Command, InputFrame, InputSource, MappedState};
use crate::sim::{Controls, Task};

/// When the driver's input counts as taking over.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TakeoverRule {
    /// Steering command beyond which the driver takes over (0 … 1).
    pub steer: f64,
    /// Throttle or brake beyond which the driver takes over (0 … 1).
    pub pedal: f64,
    /// A takeover ends when every input is below this share of its threshold.
    pub release: f64,
}

impl Default for TakeoverRule {
    fn default() -> Self {
        Self { steer: 0.12, pedal: 0.1, release: 0.5 }
    }
}

impl TakeoverRule {
    /// Whether the driver is intervening, given whether they were.
    #[must_use]
    pub fn intervening(&self, s: &MappedState, was: bool) -> bool {
        if s.takeover_held {
            return true;
        }
        let c = s.controls();
        let m = (c.steer.abs() / self.steer).max(c.throttle / self.pedal).max(c.brake / self.pedal);
        if was { m > self.release } else { m > 1.0 }
    }
}

/// What a co-driving session does.
#[derive(Debug, Clone)]
pub struct CodriveConfig {
    /// The task.
    pub task: Arc<Task>,
    /// The driver's name (recorded with each episode).
    pub driver: String,
    /// Countdown before each episode, s.
    pub countdown_s: f64,
    /// Simulated seconds per wall-clock second (1 = real time).
    pub speed: f64,
    /// The corrections dataset.
    pub corrections: PathBuf,
    /// When input counts as a takeover.
    pub takeover: TakeoverRule,
}

/// The co-driver's side of one step, as the training thread reports it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Authority {
    /// The method.
    pub method: String,
    /// `σ_h` (NaN where the method has none).
    pub sigma_h: f32,
    /// ULA's λ per action dimension.
    pub lambda: Vec<f32>,
    /// UNA's fused weights `w̃`.
    pub fused_weights: Vec<f32>,
    /// `V_ai`, `V_h`.
    pub v_ai: f32,
    /// `V_h`.
    pub v_h: f32,
}

impl Authority {
    /// One line for the HUD.
    #[must_use]
    pub fn describe(&self) -> String {
        let mut s = format!("Co-driver: {}", self.method);
        if !self.fused_weights.is_empty() {
            let w: Vec<String> = self.fused_weights.iter().map(|w| format!("{w:.2}")).collect();
            s.push_str(&format!(" · fused weights [{}]", w.join(" ")));
        }
        if !self.lambda.is_empty() {
            let l: Vec<String> = self.lambda.iter().map(|w| format!("{w:.2}")).collect();
            s.push_str(&format!(" · λ [{}]", l.join(" ")));
        }
        if self.sigma_h.is_finite() {
            s.push_str(&format!(" · σ_h {:.3}", self.sigma_h));
        }
        s
    }
}

/// One finished training episode, for the dashboard's curves.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EpisodePoint {
    /// Episode number.
    pub episode: u64,
    /// Its return.
    pub episode_return: f64,
    /// Success (1) or not (0), where defined.
    pub success: Option<bool>,
    /// Share of steps the driver was in control.
    pub intervention_rate: f64,
    /// Mean σ_h.
    pub sigma_h: f64,
    /// Mean V_ai.
    pub v_ai: f64,
    /// Mean V_h.
    pub v_h: f64,
}

/// Everything the window shows.
#[derive(Debug, Clone, PartialEq)]
pub struct CodriveStatus {
    /// The driving part (the HUD's data).
    pub live: LiveStatus,
    /// The driver is intervening now.
    pub intervening: bool,
    /// The co-driver's last action.
    pub ai_action: [f32; 2],
    /// The co-driver's authority values.
    pub authority: Authority,
    /// Finished episodes.
    pub episodes: Vec<EpisodePoint>,
    /// Training steps done.
    pub train_steps: u64,
    /// Training steps to do.
    pub train_steps_total: u64,
    /// Gradient updates done in this session (fewer than steps when the machine is busy:
    /// the updates run in the background and the co-driver does not wait
    /// for them).
    pub train_updates: u64,
    /// The longest the car waited for the co-driver's next action, ms.
    pub worst_wait_ms: f64,
    /// Physics steps the car held the last action for, waiting.
    pub held_ticks: u64,
    /// The trainer stopped with this error.
    pub train_error: Option<String>,
    /// Training has finished (its checkpoint is written).
    pub train_done: bool,
}

/// A running co-driving session's control thread.
pub struct CodriveSession {
    status: Arc<Mutex<CodriveStatus>>,
    commands: Sender<Command>,
    thread: ControlThread<Vec<u64>>,
    link: LiveLink,
}

impl std::fmt::Debug for CodriveSession {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CodriveSession").finish_non_exhaustive()
    }
}

impl CodriveSession {
    /// Opens the corrections dataset and starts the control thread; the
    /// returned link is the training thread's [`LiveEnv`] and hook.
    ///
    /// # Errors
    /// When the corrections dataset cannot be opened for this task.
    pub fn start(cfg: CodriveConfig, input: InputFactory, method: &str, train_steps: u64) -> Result<Self, SessionError> {
        let spec = dataset_spec(std::slice::from_ref(&cfg.task))?;
        let recorder = Recorder::open(&cfg.corrections, &spec)?;
        let mut env = DrivingEnv::new(Arc::clone(&cfg.task));
        env.reset(0);
        let step_wall_s = cfg.task.scenario.rates.physics_dt_s() / cfg.speed.max(1e-6);
        let live = LiveStatus::new(env.world_mut(), Phase::Ready, 0, "waiting for the co-driver".to_owned(), step_wall_s);
        let status = Arc::new(Mutex::new(CodriveStatus {
            live,
            intervening: false,
            ai_action: [0.0; 2],
            authority: Authority { method: method.to_owned(), sigma_h: f32::NAN, ..Authority::default() },
            episodes: Vec::new(),
            train_steps: 0,
            train_steps_total: train_steps,
            train_updates: 0,
            worst_wait_ms: 0.0,
            held_ticks: 0,
            train_error: None,
            train_done: false,
        }));
        let (to_tx, to_rx) = mpsc::channel();
        let (from_tx, from_rx) = mpsc::channel();
        let (cmd_tx, cmd_rx) = mpsc::channel();
        let stop = Arc::new(AtomicBool::new(false));
        let interventions = Arc::new(Mutex::new(Vec::new()));
        let link = LiveLink {
            tx: to_tx,
            rx: Arc::new(Mutex::new(from_rx)),
            status: Arc::clone(&status),
            interventions: Arc::clone(&interventions),
            stop: Arc::clone(&stop),
            task: Arc::clone(&cfg.task),
            pending: false,
            acts: 0,
            steps: train_steps,
        };
        let (s2, stop2) = (Arc::clone(&status), Arc::clone(&stop));
        let thread = ControlThread::spawn("una-codrive-control", stop, move || {
            let input = match input() {
                Ok(i) => i,
                Err(e) => {
                    stop2.store(true, Ordering::SeqCst);
                    let _ = recorder.finish();
                    return Err(SessionError::Input(e));
                }
            };
            let ffb = input.force_settings().map(ForceFeedback::new);
            let mut c = Control {
                cfg,
                env,
                recorder,
                input,
                status: s2,
                to_rx,
                from_tx,
                cmd_rx,
                stop: stop2,
                interventions,
                ticks: 0,
                t0: Instant::now(),
                last: InputFrame { connected: true, ..InputFrame::default() },
                intervening: false,
                held: Controls::default(),
                obs: Vec::new(),
                k: 0,
                saved: Vec::new(),
                paused: None,
                waiting_since: None,
                parked: false,
                ffb,
            };
            let r = c.run();
            if let Some(f) = c.ffb.as_mut() {
                f.stop();
            }
            c.input.set_force(0.0);
            c.stop.store(true, Ordering::SeqCst);
            let note = c.recorder.stopped_note();
            let fin = c.recorder.finish().map_err(|error| SessionError::Recorder { error, note: note.clone() });
            r?;
            let mut saved = c.saved;
            for ev in fin? {
                match ev {
                    // Episodes ended in the loop are there already.
                    RecorderEvent::Saved(m) if !saved.contains(&m.episode_index) => saved.push(m.episode_index),
                    RecorderEvent::Error(error) => return Err(SessionError::Recorder { error, note }),
                    _ => {}
                }
            }
            Ok(saved)
        })?;
        Ok(Self { status, commands: cmd_tx, thread, link })
    }

    /// The link the training thread drives the car through.
    #[must_use]
    pub fn link(&self) -> LiveLink {
        self.link.clone()
    }

    /// The latest status.
    #[must_use]
    pub fn status(&self) -> CodriveStatus {
        match self.status.lock() {
            Ok(s) => s.clone(),
            Err(p) => p.into_inner().clone(),
        }
    }

    /// Sends a command (pause, view, end).
    pub fn send(&self, cmd: Command) {
        let _ = self.commands.send(cmd);
    }

    /// Asks everything to stop (the trainer finishes its step and saves).
    pub fn request_stop(&self) {
        self.thread.request_stop();
    }

    /// The control thread has ended.
    #[must_use]
    pub fn is_finished(&self) -> bool {
        self.thread.is_finished()
    }

    /// Stops the control thread (an episode in progress is kept as
    /// `interrupted`) and returns the saved correction episodes.
    ///
    /// # Errors
    /// The error that stopped it.
    pub fn stop(self) -> Result<Vec<u64>, SessionError> {
        self.thread.stop()
    }
}

struct Control {
    cfg: CodriveConfig,
    env: DrivingEnv,
    recorder: Recorder,
    input: Box<dyn InputSource>,
    status: Arc<Mutex<CodriveStatus>>,
    to_rx: Receiver<ToControl>,
    from_tx: Sender<FromControl>,
    cmd_rx: Receiver<Command>,
    stop: Arc<AtomicBool>,
    interventions: Arc<Mutex<Vec<InterventionFrame>>>,
    ticks: u64,
    t0: Instant,
    last: InputFrame,
    intervening: bool,
    /// What the car does while it waits for the co-driver.
    held: Controls,
    obs: Vec<f32>,
    k: u32,
    saved: Vec<u64>,
    paused: Option<PauseReason>,
    /// When the last control step's result went to the trainer.
    waiting_since: Option<Instant>,
    /// The session's training steps are all driven ([`ToControl::Park`]).
    parked: bool,
    /// Wheel forces, where the input takes them (as in `una drive`:
    /// self-centring while the car drives, a jolt on a crash or kerb strike,
    /// zero in countdowns, pauses, after a disconnect and at the end).
    ffb: Option<ForceFeedback>,
}

impl Control {
    fn dt(&self) -> f64 {
        self.cfg.task.scenario.rates.physics_dt_s()
    }

    fn publish(&self, f: impl FnOnce(&mut CodriveStatus)) {
        let mut g = match self.status.lock() {
            Ok(g) => g,
            Err(p) => p.into_inner(),
        };
        f(&mut g);
    }

    /// Waits for the next physics slot, reads the input, handles commands.
    fn tick(&mut self) {
        self.ticks += 1;
        let t = self.ticks as f64 * self.dt();
        wait_for_slot(self.t0, t, self.cfg.speed);
        let f = self.input.poll(t);
        let mut cmds = f.commands.clone();
        cmds.extend(self.cmd_rx.try_iter());
        for c in cmds {
            match c {
                Command::Pause if self.paused == Some(PauseReason::Driver) => self.paused = None,
                Command::Pause => self.paused = Some(PauseReason::Driver),
                Command::View => self.publish(|s| s.live.view_presses += 1),
                Command::End => self.stop.store(true, Ordering::SeqCst),
                _ => {}
            }
        }
        if !f.connected {
            self.paused = Some(PauseReason::Disconnected);
        } else if self.paused == Some(PauseReason::Disconnected) {
            self.paused = None;
        }
        self.intervening = f.connected && self.cfg.takeover.intervening(&f.state, self.intervening);
        self.last = f;
    }

    fn stopping(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }

    /// The trainer's next order, waited for until the next physics step is
    /// due: an action that comes in time drives that physics step (the
    /// control step starts on schedule, from the observation the action was
    /// computed on); only one that misses it makes the car hold the last
    /// action for a physics step.
    fn next_order(&self) -> Result<ToControl, RecvTimeoutError> {
        let due = Duration::try_from_secs_f64((self.ticks + 1) as f64 * self.dt() / self.cfg.speed).unwrap_or(Duration::ZERO);
        self.to_rx.recv_timeout(due.saturating_sub(self.t0.elapsed()))
    }

    /// One physics step of waiting (countdown, pause, or the co-driver's
    /// action not there yet): the car keeps what it was doing.
    fn hold_tick(&mut self, phase: Phase, step_physics: bool) {
        self.tick();
        // The car moves (waiting for the co-driver): the wheel centres; a
        // jolt may finish; otherwise (countdown, pause) the wheel is free.
        let (dt, speed, wheel) = (self.dt(), self.env.world().ego.speed_mps(), self.last.state.axes[0].position);
        let jolting = self.ffb.as_ref().is_some_and(ForceFeedback::jolting);
        let active = (step_physics || jolting) && self.paused.is_none() && self.last.connected;
        send_wheel_force(self.ffb.as_mut(), self.input.as_mut(), dt, speed, wheel, false, active);
        if step_physics {
            let c = if self.intervening { self.last.state.controls() } else { self.held };
            let before = self.env.world().ego.pose;
            self.env.world_mut().step(&c);
            let after = self.env.world().ego.pose;
            self.publish(|s| {
                s.live.ego = [before, after];
                s.held_ticks += 1;
            });
        }
        let (last, t, ticks, intervening) = (self.last.clone(), self.ticks as f64 * self.dt(), self.ticks, self.intervening);
        let phase = self.paused.map_or(phase, Phase::Paused);
        self.publish(|s| {
            s.live.phase = phase;
            s.live.connected = last.connected;
            s.live.takeover = last.state.takeover_held;
            s.live.session_time_s = t;
            s.live.ticks = ticks;
            s.live.published = Instant::now();
            s.intervening = intervening;
            if !step_physics {
                s.live.ego = [s.live.ego[1]; 2];
            }
        });
    }

    fn reset(&mut self, seed: u64) -> Result<(), SessionError> {
        self.obs = self.env.reset(seed);
        self.held = Controls::default();
        let start = EpisodeStart {
            driver: self.cfg.driver.clone(),
            scenario: self.cfg.task.scenario.name.clone(),
            seed,
            kind: EpisodeKind::Correction,
        };
        self.recorder.begin_episode(start)?;
        self.k = 0;
        let (ego, traffic) = (self.env.world().ego.pose, traffic_boxes(self.env.world()));
        let episode = self.saved.len() as u32 + 1;
        self.publish(|s| {
            s.live.episode = episode;
            s.live.ego = [ego; 2];
            s.live.traffic = traffic;
            s.live.trail.clear();
            s.live.episode_time_s = 0.0;
            s.live.message = format!("episode with seed {seed}: the co-driver drives, take over any time");
        });
        let mut left = self.cfg.countdown_s;
        while left > 1e-9 && !self.stopping() {
            self.hold_tick(Phase::Countdown(left), false);
            if self.paused.is_none() {
                left -= self.dt();
            }
        }
        let _ = self.from_tx.send(FromControl::Started(self.obs.clone()));
        Ok(())
    }

    /// One control step with the co-driver's `ai` action; the driver's
    /// input overrides it at every physics step they intervene in.
    fn act(&mut self, ai: [f32; 2]) -> Result<(), SessionError> {
        if let Some(t) = self.waiting_since.take() {
            let ms = t.elapsed().as_secs_f64() * 1e3;
            self.publish(|s| s.worst_wait_ms = s.worst_wait_ms.max(ms));
        }
        while self.paused.is_some() && !self.stopping() {
            self.hold_tick(Phase::Paused(self.paused.unwrap_or(PauseReason::Driver)), false);
        }
        let pose = world_pose(self.env.world_mut());
        let ai_controls = Controls::from_action(f64::from(ai[0]), f64::from(ai[1]));
        let substeps = self.cfg.task.scenario.rates.substeps();
        let (mut human_sum, mut any_intervention) = ([0.0f64; 2], false);
        let mut me = std::mem::replace(&mut self.input, Box::new(NoInput));
        let mut ffb = self.ffb.take();
        let (t0, speed, dt) = (self.t0, self.cfg.speed, self.dt());
        let (status, rule, cmd_rx) = (Arc::clone(&self.status), self.cfg.takeover, &self.cmd_rx);
        let (ticks, intervening, last, stop) = (&mut self.ticks, &mut self.intervening, &mut self.last, &self.stop);
        let step = self.env.step_live(|_, world| {
            *ticks += 1;
            let t = *ticks as f64 * dt;
            wait_for_slot(t0, t, speed);
            let f = me.poll(t);
            for c in f.commands.iter().copied().chain(cmd_rx.try_iter()) {
                if c == Command::End {
                    stop.store(true, Ordering::SeqCst);
                }
            }
            *intervening = f.connected && rule.intervening(&f.state, *intervening);
            let human = f.state.controls();
            any_intervention |= *intervening;
            human_sum[0] += human.steer;
            human_sum[1] += human.longitudinal();
            let c = if *intervening { human } else { ai_controls };
            send_wheel_force(ffb.as_mut(), me.as_mut(), dt, world.ego.speed_mps(), f.state.axes[0].position, false, f.connected);
            if let Ok(mut s) = status.lock() {
                s.live.ego = [s.live.ego[1], world.ego.pose];
                s.live.controls = c;
                s.intervening = *intervening;
                s.ai_action = ai;
                s.live.ticks = *ticks;
                s.live.published = Instant::now();
            }
            *last = f;
            c
        });
        self.input = me;
        self.ffb = ffb;
        self.held = if self.intervening { self.last.state.controls() } else { ai_controls };
        let n = f64::from(substeps);
        let human = [(human_sum[0] / n) as f32, (human_sum[1] / n) as f32];
        let src = ActionSources {
            human: Some(human),
            ai: Some(ai),
            intervention: any_intervention,
            // As SPEC.md records it: the device's values at the last sub-step.
            raw_input: Some(self.last.state.raw_input()),
        };
        let obs = std::mem::replace(&mut self.obs, step.obs.clone());
        if any_intervention && let Ok(mut v) = self.interventions.lock() {
            v.push(InterventionFrame { obs: obs.clone(), action: step.info.applied_action });
        }
        let dt_c = self.cfg.task.scenario.rates.control_dt_s();
        self.recorder.push(frame_for_step(self.k, dt_c, obs, pose, &step, src))?;
        self.k += 1;
        let info = step.info;
        let traffic = traffic_boxes(self.env.world());
        self.publish(|s| {
            s.live.phase = Phase::Driving;
            s.live.recording = true;
            s.live.speed_mps = info.speed_mps;
            s.live.lane_offset_m = info.lateral_offset_m;
            s.live.episode_time_s = f64::from(info.step) * dt_c;
            s.live.trail.push([info.x_m, info.y_m]);
            s.live.traffic = traffic;
        });
        if step.terminated || step.truncated {
            if matches!(info.outcome, Some(Outcome::Collision | Outcome::OffRoad)) {
                // The crash or kerb strike is felt in the wheel.
                let wheel = self.last.state.axes[0].position;
                send_wheel_force(self.ffb.as_mut(), self.input.as_mut(), dt, info.speed_mps, wheel, true, true);
            }
            let outcome = info.outcome.map_or("timeout", |o| o.as_str());
            let idx = self.recorder.end_episode(outcome)?;
            self.saved.push(idx);
            self.publish(|s| {
                s.live.last_outcome = Some(outcome.to_owned());
                s.live.saved += 1;
                s.live.recording = false;
                s.live.message = format!("episode ended: {outcome}");
            });
        }
        let done = step.terminated || step.truncated;
        let _ = self.from_tx.send(FromControl::Stepped(Box::new(step)));
        if !done {
            self.waiting_since = Some(Instant::now());
        }
        Ok(())
    }

    /// After the session's last training step: the episode in progress is
    /// kept as `interrupted` and the car stands until the session stops.
    fn park(&mut self) -> Result<(), SessionError> {
        self.parked = true;
        if self.recorder.in_episode() {
            let idx = self.recorder.end_episode("interrupted")?;
            self.saved.push(idx);
        }
        let saved = self.saved.len() as u32;
        self.publish(|s| {
            s.live.phase = Phase::Finished;
            s.live.recording = false;
            s.live.saved = saved;
            s.live.message = "training steps done: evaluating the co-driver headless and saving".to_owned();
        });
        Ok(())
    }

    fn run(&mut self) -> Result<(), SessionError> {
        self.t0 = Instant::now();
        let name = self.input.describe();
        self.publish(|s| s.live.input = name);
        while !self.stopping() {
            for ev in self.recorder.poll_events() {
                if let RecorderEvent::Error(error) = ev {
                    return Err(SessionError::Recorder { error, note: self.recorder.stopped_note() });
                }
            }
            match self.next_order() {
                Ok(ToControl::Reset(seed)) => self.reset(seed)?,
                Ok(ToControl::Act(a)) => self.act(a)?,
                Ok(ToControl::Park) => self.park()?,
                Err(RecvTimeoutError::Timeout) => {
                    // The co-driver's next action is late: the car keeps going.
                    let driving = self.recorder.in_episode();
                    let phase = if driving {
                        Phase::Driving
                    } else if self.parked {
                        Phase::Finished
                    } else {
                        Phase::Ready
                    };
                    self.hold_tick(phase, driving && self.paused.is_none());
                }
                Err(RecvTimeoutError::Disconnected) => break,
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::mapping::AxisReading;

    fn state(steer: f64, throttle: f64, button: bool) -> MappedState {
        let a = |v: f64| AxisReading { position: v, value: v };
        MappedState { axes: [a(steer), a(throttle), a(0.0), a(0.0)], takeover_held: button }
    }

    #[test]
    fn takeover_beyond_a_threshold_or_with_the_button_and_release_with_hysteresis() {
        let r = TakeoverRule::default();
        assert!(!r.intervening(&state(0.05, 0.0, false), false), "a hand resting on the wheel");
        assert!(r.intervening(&state(0.2, 0.0, false), false), "steering");
        assert!(r.intervening(&state(0.0, 0.3, false), false), "throttle");
        assert!(r.intervening(&state(0.0, 0.0, true), false), "the button");
        // Once in control, the driver keeps it until well below the threshold.
        assert!(r.intervening(&state(0.08, 0.0, false), true));
        assert!(!r.intervening(&state(0.05, 0.0, false), true));
    }

    #[test]
    fn the_authority_line_names_what_the_method_has() {
        let a = Authority { method: "una-sac".into(), sigma_h: 0.123, fused_weights: vec![0.6, 0.4], ..Authority::default() };
        assert_eq!(a.describe(), "Co-driver: una-sac · fused weights [0.60 0.40] · σ_h 0.123");
        let b = Authority { method: "ula-sac".into(), sigma_h: f32::NAN, lambda: vec![0.25, 0.5], ..Authority::default() };
        assert_eq!(b.describe(), "Co-driver: ula-sac · λ [0.25 0.50]");
    }
}
