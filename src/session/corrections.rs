//! The online-correction loop's bookkeeping (SPEC.md "Online corrections",
//! Algorithm 1 lines 28–31): a [`Corrector`] watches shared control and may
//! take over; whole shared-control episodes go to a corrections dataset
//! (`kind = correction`) with the per-frame `intervention` flag, and the
//! intervention frames come back for the human model's update.
//!
//! [`CorrectionHook`] is what the trainer calls, generic over the
//! environment; [`DrivingCorrections`] is the driving task's hook.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::{ActionSources, dataset_spec, frame_for_step, world_pose};
use crate::dataset::{DatasetError, EpisodeKind, EpisodeStart, Recorder, Store};
use crate::drivers::Corrector;
use crate::env::{DrivingEnv, DrivingInfo, Env, Outcome, Step};
use crate::sim::Task;

/// A frame where the human took over: the observation and their action.
#[derive(Debug, Clone, PartialEq)]
pub struct InterventionFrame {
    /// The observation.
    pub obs: Vec<f32>,
    /// The human's action.
    pub action: [f32; 2],
}

/// Who acted in a shared-control step, as the hook records it.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct SharedStep {
    /// The human's (model's) action `a_h`, if any.
    pub human: Option<[f32; 2]>,
    /// The AI's own action `a_ai`.
    pub ai: [f32; 2],
    /// The corrector took over.
    pub intervention: bool,
    /// The corrector's action on a takeover.
    pub takeover: Option<[f32; 2]>,
}

/// What the trainer calls around each step of a run with corrections.
pub trait CorrectionHook<E: Env>: Send {
    /// A training episode starts on `env` (already reset with `seed`).
    ///
    /// # Errors
    /// When the corrections dataset refuses the episode.
    fn begin(&mut self, env: &mut E, seed: u64) -> Result<(), DatasetError>;

    /// Before `env` steps with the shared-control `action` from `obs`: the
    /// corrector's takeover action, if it takes over.
    fn correct(&mut self, env: &mut E, obs: &[f32], action: &[f32]) -> Option<[f32; 2]>;

    /// After the step: records the frame.
    ///
    /// # Errors
    /// When the recorder refuses the frame.
    fn record(&mut self, obs: Vec<f32>, step: &Step<E::Info>, who: SharedStep) -> Result<(), DatasetError>;

    /// The episode ended: commits it and returns its intervention frames.
    ///
    /// # Errors
    /// When the recorder cannot commit it.
    fn end(&mut self, step: &Step<E::Info>) -> Result<Vec<InterventionFrame>, DatasetError>;

    /// Episodes committed so far (after waiting for the writer).
    ///
    /// # Errors
    /// When the writer failed.
    fn committed(&mut self) -> Result<u64, DatasetError>;

    /// The intervention frames of the first `episodes` committed episodes
    /// (to rebuild a resumed run's `D_H`).
    ///
    /// # Errors
    /// When the corrections dataset cannot be read.
    fn interventions(&self, episodes: u64) -> Result<Vec<InterventionFrame>, DatasetError>;
}

/// The driving task's corrections: a corrector and a recorder.
pub struct DrivingCorrections {
    corrector: Box<dyn Corrector + Send>,
    name: String,
    recorder: Recorder,
    root: PathBuf,
    dt_s: f64,
    k: u32,
    pose: Option<([f64; 7], Vec<[f64; 3]>)>,
    interventions: Vec<InterventionFrame>,
}

impl std::fmt::Debug for DrivingCorrections {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DrivingCorrections").field("name", &self.name).field("root", &self.root).finish_non_exhaustive()
    }
}

impl DrivingCorrections {
    /// Opens (or creates) the corrections dataset at `root` for `task`,
    /// keeping only its first `keep` episodes (a resumed run drops what was
    /// recorded after its checkpoint). `name` is the corrector's driver name.
    ///
    /// # Errors
    /// When the dataset cannot be opened or does not fit the task.
    pub fn open(
        root: &Path,
        task: &Arc<Task>,
        corrector: Box<dyn Corrector + Send>,
        name: &str,
        keep: Option<u64>,
    ) -> Result<Self, DatasetError> {
        let spec = dataset_spec(std::slice::from_ref(task))
            .map_err(|e| DatasetError::Mismatch { path: root.to_owned(), message: e.to_string() })?;
        if let Some(n) = keep {
            let gone = || DatasetError::Mismatch {
                path: root.to_owned(),
                message: format!(
                    "the checkpoint was written after {n} correction episode(s), and they are gone: a resume would train on without them"
                ),
            };
            if n > 0 && !root.join("meta/info.json").is_file() {
                return Err(gone());
            }
            let mut store = Store::create_or_open(root, &spec)?;
            let held = store.episodes().len() as u64;
            if held < n {
                return Err(DatasetError::Mismatch {
                    path: root.to_owned(),
                    message: format!(
                        "holds {held} correction episode(s) but the checkpoint was written after {n}: they were removed since, and a resume would train on without them"
                    ),
                });
            }
            while store.episodes().len() as u64 > n {
                store.remove_last()?;
            }
        }
        let recorder = Recorder::open(root, &spec)?;
        Ok(Self {
            corrector,
            name: name.to_owned(),
            recorder,
            root: root.to_owned(),
            dt_s: task.scenario.rates.control_dt_s(),
            k: 0,
            pose: None,
            interventions: Vec::new(),
        })
    }

    /// The corrections dataset folder.
    #[must_use]
    pub fn root(&self) -> &Path {
        &self.root
    }
}

impl CorrectionHook<DrivingEnv> for DrivingCorrections {
    fn interventions(&self, episodes: u64) -> Result<Vec<InterventionFrame>, DatasetError> {
        if !self.root.join("meta").join("info.json").is_file() {
            return Ok(Vec::new());
        }
        let store = Store::open_read(&self.root)?;
        let mut out = Vec::new();
        for e in store.episodes().iter().take(usize::try_from(episodes).unwrap_or(usize::MAX)) {
            out.extend(store.human_frames(e.episode_index)?.into_iter().map(|(obs, action)| InterventionFrame { obs, action }));
        }
        Ok(out)
    }

    fn begin(&mut self, env: &mut DrivingEnv, seed: u64) -> Result<(), DatasetError> {
        self.corrector.reset(seed);
        self.k = 0;
        self.interventions.clear();
        let scenario = env.task().scenario.name.clone();
        self.recorder.begin_episode(EpisodeStart { driver: self.name.clone(), scenario, seed, kind: EpisodeKind::Correction })?;
        Ok(())
    }

    fn correct(&mut self, env: &mut DrivingEnv, obs: &[f32], action: &[f32]) -> Option<[f32; 2]> {
        self.pose = Some(world_pose(env.world_mut()));
        self.corrector.correct(obs, action)
    }

    fn record(&mut self, obs: Vec<f32>, step: &Step<DrivingInfo>, who: SharedStep) -> Result<(), DatasetError> {
        let pose = self.pose.take().unwrap_or_default();
        // On a takeover the human's column holds the corrector's action (what
        // the human model learns from); otherwise the model's a_h.
        let human = if who.intervention { who.takeover } else { who.human };
        if let (true, Some(a)) = (who.intervention, who.takeover) {
            self.interventions.push(InterventionFrame { obs: obs.clone(), action: a });
        }
        let src = ActionSources { human, ai: Some(who.ai), intervention: who.intervention, raw_input: None };
        self.recorder.push(frame_for_step(self.k, self.dt_s, obs, pose, step, src))?;
        self.k += 1;
        Ok(())
    }

    fn end(&mut self, step: &Step<DrivingInfo>) -> Result<Vec<InterventionFrame>, DatasetError> {
        let outcome = step.info.outcome.unwrap_or(Outcome::Timeout);
        self.recorder.end_episode(outcome.as_str())?;
        Ok(std::mem::take(&mut self.interventions))
    }

    fn committed(&mut self) -> Result<u64, DatasetError> {
        for e in self.recorder.sync()? {
            if let crate::dataset::RecorderEvent::Error(err) = e {
                return Err(err);
            }
        }
        Ok(self.recorder.next_index())
    }
}
