//! Driving sessions: the loops that connect a driver, the environment and
//! the recorder. Headless recording with scripted drivers lives here; the
//! interactive app's live loop and the online-correction loop build on the
//! same pieces ([`dataset_spec`], [`frame_for_step`]).

pub mod codrive;
pub mod corrections;
pub mod live;

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::dataset::{DatasetError, DatasetSpec, EpisodeKind, EpisodeStart, Frame, Recorder, ScenarioEntry};
use crate::drivers::Policy;
use crate::env::DrivingInfo;
use crate::env::observation::OBS_FIELDS;
use crate::env::{DrivingEnv, Env, Outcome, Step, observation_layout_hash};
use crate::input::InputSource;
use crate::input::ffb::{FfbInput, ForceFeedback};
use crate::sim::{Task, World};

/// Why the tasks cannot be recorded into one dataset ([`dataset_spec`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SpecError {
    /// No task at all.
    #[error("no scenario to record")]
    NoScenario,
    /// Two tasks run at different rates.
    #[error("scenario '{scenario}' runs at other rates than '{first}'")]
    Rates {
        /// The task whose rates differ.
        scenario: String,
        /// The first task.
        first: String,
    },
    /// Two tasks share a task index.
    #[error("scenarios '{first}' and '{second}' share task_index {task_index}")]
    TaskIndex {
        /// The task that has the index already.
        first: String,
        /// The task that has it too.
        second: String,
        /// The index.
        task_index: u64,
    },
}

/// Why a live or co-driving session (`una drive`, `una codrive`) could not
/// start, or stopped.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// A live session asked to record no episode.
    #[error("nothing to record: --episodes is 0")]
    NoEpisodes,
    /// The task cannot be recorded.
    #[error(transparent)]
    Spec(#[from] SpecError),
    /// The dataset could not be opened or written.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// The input source could not be made.
    #[error(transparent)]
    Input(live::InputFactoryError),
    /// The recorder's writer failed; `note` says what is on disk. (The
    /// error is in the message, so it is not also the `source`: a chain
    /// printed in full would say it twice.)
    #[error("{error}; {note}")]
    Recorder {
        /// The writer's error.
        error: DatasetError,
        /// What the recorder kept ([`Recorder::stopped_note`]).
        note: String,
    },
    /// No control thread could be started.
    #[error("cannot start the control thread: {0}")]
    Spawn(std::io::Error),
    /// The control thread panicked.
    #[error("the control thread panicked")]
    Panicked,
    /// The session was stopped before.
    #[error("the session was already stopped")]
    AlreadyStopped,
}

/// A session's control thread and the flag that asks it to stop, shared by
/// `una drive`'s and `una codrive`'s sessions; dropping it stops the thread
/// and waits for it (so that whatever it was writing is on disk).
pub(crate) struct ControlThread<T> {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<Result<T, SessionError>>>,
}

impl<T: Send + 'static> ControlThread<T> {
    /// Runs `body` on a thread named `name`; `stop` is the flag it watches.
    ///
    /// # Errors
    /// When no thread can be started.
    pub(crate) fn spawn(
        name: &str,
        stop: Arc<AtomicBool>,
        body: impl FnOnce() -> Result<T, SessionError> + Send + 'static,
    ) -> Result<Self, SessionError> {
        let handle = std::thread::Builder::new().name(name.into()).spawn(body).map_err(SessionError::Spawn)?;
        Ok(Self { stop, handle: Some(handle) })
    }
}

impl<T> ControlThread<T> {
    /// Asks the thread to stop, without waiting.
    pub(crate) fn request_stop(&self) {
        self.stop.store(true, Ordering::SeqCst);
    }

    /// The thread has ended.
    pub(crate) fn is_finished(&self) -> bool {
        self.handle.as_ref().is_none_or(JoinHandle::is_finished)
    }

    /// Stops the thread and returns what it returned.
    ///
    /// # Errors
    /// The thread's own error, or that it panicked.
    pub(crate) fn stop(mut self) -> Result<T, SessionError> {
        self.request_stop();
        match self.handle.take().map(JoinHandle::join) {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err(SessionError::Panicked),
            None => Err(SessionError::AlreadyStopped),
        }
    }
}

impl<T> Drop for ControlThread<T> {
    fn drop(&mut self) {
        self.request_stop();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// The dataset spec for recording the given tasks.
///
/// # Errors
/// When the tasks run at different rates or share a task index (they cannot
/// share one dataset).
pub fn dataset_spec(tasks: &[Arc<Task>]) -> Result<DatasetSpec, SpecError> {
    let first = tasks.first().ok_or(SpecError::NoScenario)?;
    let rates = first.scenario.rates;
    let mut scenarios = BTreeMap::new();
    for t in tasks {
        if t.scenario.rates != rates {
            return Err(SpecError::Rates { scenario: t.scenario.name.clone(), first: first.scenario.name.clone() });
        }
        let entry = ScenarioEntry { task_index: u64::from(t.scenario.task_index), fingerprint: format!("{:016x}", t.fingerprint()) };
        if let Some((other, _)) =
            scenarios.iter().find(|(n, e): &(&String, &ScenarioEntry)| **n != t.scenario.name && e.task_index == entry.task_index)
        {
            return Err(SpecError::TaskIndex { first: other.clone(), second: t.scenario.name.clone(), task_index: entry.task_index });
        }
        scenarios.insert(t.scenario.name.clone(), entry);
    }
    Ok(DatasetSpec {
        fps: rates.control_hz,
        physics_hz: rates.physics_hz,
        observation_names: OBS_FIELDS.iter().map(|f| f.name.to_owned()).collect(),
        observation_layout_hash: observation_layout_hash(),
        scenarios,
    })
}

/// What the world looked like when the observation was taken: the vehicle
/// state and traffic poses recorded with a frame.
#[must_use]
pub fn world_pose(world: &mut World) -> ([f64; 7], Vec<[f64; 3]>) {
    let e = world.ego;
    let vehicle = [e.pose.x_m, e.pose.y_m, e.pose.yaw_rad, e.vx_mps, e.vy_mps, e.yaw_rate_radps, e.wheel_angle_rad];
    let traffic = world.traffic_footprints().iter().map(|b| [b.pose.x_m, b.pose.y_m, b.pose.yaw_rad]).collect();
    (vehicle, traffic)
}

/// Who produced an action, for the frame's human/AI columns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActionSources {
    /// The human's action, if a human acted.
    pub human: Option<[f32; 2]>,
    /// The AI's action, if an AI acted.
    pub ai: Option<[f32; 2]>,
    /// The human was in control.
    pub intervention: bool,
    /// Raw device values, if a device was read.
    pub raw_input: Option<[f32; 4]>,
}

/// Builds the frame of control step `k` from the observation it acted on,
/// the world pose at that observation and the step's result.
#[must_use]
pub fn frame_for_step(
    k: u32,
    dt_s: f64,
    obs: Vec<f32>,
    pose: ([f64; 7], Vec<[f64; 3]>),
    step: &Step<DrivingInfo>,
    src: ActionSources,
) -> Frame {
    Frame {
        timestamp_s: (f64::from(k) * dt_s) as f32,
        observation: obs,
        action: step.info.applied_action,
        action_human: src.human,
        action_ai: src.ai,
        intervention: src.intervention,
        reward: step.reward,
        terminated: step.terminated,
        truncated: step.truncated,
        vehicle: pose.0,
        traffic: pose.1,
        raw_input: src.raw_input,
    }
}

/// Real-time pacing: sleeps until simulated time `t_s` is due at `speed`
/// simulated seconds per wall-clock second from `t0` (0 or less runs flat
/// out). Returns how late the slot already was, s (0 when on time).
pub(crate) fn wait_for_slot(t0: Instant, t_s: f64, speed: f64) -> f64 {
    if speed <= 0.0 {
        return 0.0;
    }
    let due = Duration::from_secs_f64(t_s / speed);
    let now = t0.elapsed();
    match due.checked_sub(now) {
        Some(wait) => {
            std::thread::sleep(wait);
            0.0
        }
        None => (now - due).as_secs_f64(),
    }
}

/// Advances the wheel's force feedback by `dt` and sends the force to
/// `input` (nothing where the input takes no forces): self-centring at
/// `speed_mps` for the wheel at `wheel_position` while `active`, plus a
/// jolt starting now when `jolt`; zero at once when not `active`.
pub(crate) fn send_wheel_force(
    ffb: Option<&mut ForceFeedback>,
    input: &mut dyn InputSource,
    dt: f64,
    speed_mps: f64,
    wheel_position: f64,
    jolt: bool,
    active: bool,
) {
    if let Some(f) = ffb {
        input.set_force(f.update(dt, FfbInput { speed_mps, wheel_position, jolt, active }));
    }
}

/// The traffic cars' footprints, from a shared view of the world (for the
/// live loops' status, which cannot borrow the world mutably).
pub(crate) fn traffic_boxes(world: &World) -> Vec<crate::sim::OrientedBox> {
    let mut t = world.traffic.clone();
    (0..t.cars.len()).map(|i| t.footprint(&world.town, i)).collect()
}

/// Stands in for a live loop's input while a control step borrows it.
pub(crate) struct NoInput;

impl crate::input::InputSource for NoInput {
    fn describe(&self) -> String {
        String::new()
    }
    fn poll(&mut self, _t_s: f64) -> crate::input::InputFrame {
        crate::input::InputFrame::default()
    }
}

/// A scripted driver's "device": its action as steering and pedal values.
#[must_use]
pub fn scripted_raw_input(action: [f32; 2]) -> [f32; 4] {
    [action[0], action[1].max(0.0), (-action[1]).max(0.0), 0.0]
}

/// What a recorded episode came to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecordedEpisode {
    /// Its index in the dataset.
    pub episode_index: u64,
    /// How it ended.
    pub outcome: Outcome,
    /// Frames recorded.
    pub frames: u32,
    /// Sum of rewards.
    pub episode_return: f64,
}

/// Records one demonstration: the driver drives alone (`intervention` on
/// every frame). `pace` slows the loop to that many simulated seconds per
/// wall-clock second (1.0 = real time); `None` runs flat out.
///
/// # Errors
/// When the recorder refuses a frame or has stopped.
pub fn record_demonstration(
    env: &mut DrivingEnv,
    driver: &mut dyn Policy,
    driver_name: &str,
    recorder: &mut Recorder,
    seed: u64,
    pace: Option<f64>,
) -> Result<RecordedEpisode, DatasetError> {
    record_demonstration_until(env, driver, driver_name, recorder, seed, pace, &AtomicBool::new(false))?
        .ok_or_else(|| DatasetError::Recorder("the demonstration was stopped".into()))
}

/// [`record_demonstration`] that stops before the next step once `stop` is
/// set, leaving the episode open in `recorder` (its `finish` saves it as
/// `interrupted`); `None` then.
///
/// # Errors
/// When the recorder refuses a frame or has stopped.
pub fn record_demonstration_until(
    env: &mut DrivingEnv,
    driver: &mut dyn Policy,
    driver_name: &str,
    recorder: &mut Recorder,
    seed: u64,
    pace: Option<f64>,
    stop: &AtomicBool,
) -> Result<Option<RecordedEpisode>, DatasetError> {
    let scenario = env.task().scenario.name.clone();
    let dt = env.task().scenario.rates.control_dt_s();
    let start = EpisodeStart { driver: driver_name.to_owned(), scenario, seed, kind: EpisodeKind::Demonstration };
    let episode_index = recorder.begin_episode(start)?;
    let mut obs = env.reset(seed);
    driver.reset(seed);
    let t0 = Instant::now();
    let mut ret = 0.0;
    let mut k = 0u32;
    loop {
        let pose = world_pose(env.world_mut());
        let action = driver.act(&obs);
        let step = env.step(&action);
        ret += step.reward;
        let src = ActionSources { human: Some(action), ai: None, intervention: true, raw_input: Some(scripted_raw_input(action)) };
        let done = step.terminated || step.truncated;
        let next_obs = step.obs.clone();
        recorder.push(frame_for_step(k, dt, obs, pose, &step, src))?;
        k += 1;
        if let Some(speed) = pace {
            wait_for_slot(t0, f64::from(k) * dt, speed);
        }
        if done {
            let outcome = step.info.outcome.unwrap_or(Outcome::Timeout);
            recorder.end_episode(outcome.as_str())?;
            return Ok(Some(RecordedEpisode { episode_index, outcome, frames: k, episode_return: ret }));
        }
        if stop.load(Ordering::Relaxed) {
            return Ok(None);
        }
        obs = next_obs;
    }
}
