//! The link between a co-driving session's two threads: what the trainer
//! hands the control thread and gets back ([`LiveLink`]), the task as the
//! trainer sees it ([`LiveEnv`]), and the corrections hook that reads the
//! driver's takeovers from the control thread ([`LiveCorrections`]).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use super::super::corrections::{CorrectionHook, InterventionFrame, SharedStep};
use super::CodriveStatus;
use crate::dataset::DatasetError;
use crate::env::{DrivingEnv, DrivingInfo, Env, Step};
use crate::sim::Task;

pub(super) enum ToControl {
    Reset(u64),
    Act([f32; 2]),
    /// The session's last training step is driven: end the episode and
    /// stop the car (the trainer evaluates and saves, headless).
    Park,
}

pub(super) enum FromControl {
    Started(Vec<f32>),
    Stepped(Box<Step<DrivingInfo>>),
}

/// The training thread's end of the link to the control thread.
#[derive(Clone)]
pub struct LiveLink {
    pub(super) tx: Sender<ToControl>,
    pub(super) rx: Arc<Mutex<Receiver<FromControl>>>,
    pub(super) status: Arc<Mutex<CodriveStatus>>,
    pub(super) interventions: Arc<Mutex<Vec<InterventionFrame>>>,
    pub(super) stop: Arc<AtomicBool>,
    pub(super) task: Arc<Task>,
    /// An action was handed to the control thread and its step's result is
    /// still to be received ([`Env::start_step`]).
    pub(super) pending: bool,
    /// Actions handed over, and the session's training steps (after the
    /// last one the car is parked).
    pub(super) acts: u64,
    pub(super) steps: u64,
}

impl std::fmt::Debug for LiveLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveLink").finish_non_exhaustive()
    }
}

impl LiveLink {
    /// The shared status (the training thread writes its part).
    #[must_use]
    pub fn status(&self) -> &Arc<Mutex<CodriveStatus>> {
        &self.status
    }

    /// The session is stopping: the trainer should finish.
    #[must_use]
    pub fn stopping(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }

    /// Asks the session to stop.
    pub fn request_stop(&self) {
        self.stop.store(true, Ordering::SeqCst);
    }

    /// The task driven.
    #[must_use]
    pub fn task(&self) -> &Arc<Task> {
        &self.task
    }

    fn recv(&self) -> Option<FromControl> {
        let rx = self.rx.lock().ok()?;
        loop {
            match rx.recv_timeout(Duration::from_millis(100)) {
                Ok(m) => return Some(m),
                Err(RecvTimeoutError::Timeout) if !self.stopping() => {}
                Err(_) => return None,
            }
        }
    }
}

/// The driving task as the trainer sees it in a co-driving session: live
/// (each step is a real-time control step at the wheel), or — for the
/// trainer's evaluation episodes, which must not drive the car the driver
/// sits in — a headless copy of the task. Cloning a live one gives the
/// headless copy.
#[derive(Debug)]
pub enum LiveEnv {
    /// The car at the wheel.
    Live(LiveLink),
    /// A headless copy (evaluation).
    Headless(Box<DrivingEnv>),
}

impl Clone for LiveEnv {
    fn clone(&self) -> Self {
        match self {
            Self::Live(l) => Self::Headless(Box::new(DrivingEnv::new(Arc::clone(&l.task)))),
            Self::Headless(e) => Self::Headless(e.clone()),
        }
    }
}

fn stopped_step(obs_dim: usize) -> Step<DrivingInfo> {
    Step { obs: vec![0.0; obs_dim], reward: 0.0, terminated: false, truncated: true, info: DrivingInfo::default() }
}

impl Env for LiveEnv {
    type Info = DrivingInfo;

    fn observation_dim(&self) -> usize {
        crate::env::observation::OBS_DIM
    }

    fn action_dim(&self) -> usize {
        2
    }

    fn reset(&mut self, seed: u64) -> Vec<f32> {
        match self {
            Self::Headless(e) => e.reset(seed),
            Self::Live(l) => {
                let _ = l.tx.send(ToControl::Reset(seed));
                match l.recv() {
                    Some(FromControl::Started(obs)) => obs,
                    _ => vec![0.0; crate::env::observation::OBS_DIM],
                }
            }
        }
    }

    fn step(&mut self, action: &[f32]) -> Step<DrivingInfo> {
        if self.start_step(action) {
            self.finish_step().unwrap_or_else(|| stopped_step(crate::env::observation::OBS_DIM))
        } else if let Self::Headless(e) = self {
            e.step(action)
        } else {
            stopped_step(crate::env::observation::OBS_DIM)
        }
    }

    /// Live: hands the action to the control thread, which applies it at its
    /// next control step; the trainer updates while the car drives it.
    fn start_step(&mut self, action: &[f32]) -> bool {
        let Self::Live(l) = self else { return false };
        let a = [action.first().copied().unwrap_or(0.0), action.get(1).copied().unwrap_or(0.0)];
        l.pending = l.tx.send(ToControl::Act(a)).is_ok();
        l.acts += 1;
        if l.acts == l.steps {
            let _ = l.tx.send(ToControl::Park);
        }
        true
    }

    fn finish_step(&mut self) -> Option<Step<DrivingInfo>> {
        let Self::Live(l) = self else { return None };
        if !std::mem::take(&mut l.pending) {
            return Some(stopped_step(crate::env::observation::OBS_DIM));
        }
        Some(match l.recv() {
            Some(FromControl::Stepped(s)) => *s,
            _ => stopped_step(crate::env::observation::OBS_DIM),
        })
    }
}

/// The trainer's corrections hook in a co-driving session: the driver's
/// takeover (read at each control step's start) is the correction; the
/// control thread records the episodes; the intervention frames come back
/// for the human model.
#[derive(Debug)]
pub struct LiveCorrections {
    link: LiveLink,
    episodes: u64,
}

impl LiveCorrections {
    /// The hook for `link`.
    #[must_use]
    pub fn new(link: LiveLink) -> Self {
        Self { link, episodes: 0 }
    }
}

impl CorrectionHook<LiveEnv> for LiveCorrections {
    fn begin(&mut self, _env: &mut LiveEnv, _seed: u64) -> Result<(), DatasetError> {
        Ok(())
    }

    fn correct(&mut self, env: &mut LiveEnv, _obs: &[f32], _action: &[f32]) -> Option<[f32; 2]> {
        if !matches!(env, LiveEnv::Live(_)) {
            return None;
        }
        let s = self.link.status.lock().ok()?;
        s.intervening.then(|| {
            let c = s.live.controls;
            [c.steer as f32, c.longitudinal() as f32]
        })
    }

    fn record(&mut self, _obs: Vec<f32>, _step: &Step<DrivingInfo>, _who: SharedStep) -> Result<(), DatasetError> {
        Ok(())
    }

    fn end(&mut self, _step: &Step<DrivingInfo>) -> Result<Vec<InterventionFrame>, DatasetError> {
        self.episodes += 1;
        Ok(self.link.interventions.lock().map(|mut v| std::mem::take(&mut *v)).unwrap_or_default())
    }

    fn committed(&mut self) -> Result<u64, DatasetError> {
        Ok(self.episodes)
    }

    fn interventions(&self, _episodes: u64) -> Result<Vec<InterventionFrame>, DatasetError> {
        Ok(Vec::new())
    }
}
