//! A training run's settings (`config.json`), its human, what it is given
//! besides, and why it can stop early.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::drivers::ComfortEnvelope;
use crate::env::Env;
use crate::session::corrections::CorrectionHook;
use crate::train::agent::HumanSource;
use crate::train::human::{HumanFrames, HumanModel};
use crate::train::method::{Method, SharedControlConfig};
use crate::train::sac::{SacConfig, UpdateError};

pub use crate::train::rollout::EpisodeInfo;

/// Online-correction settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CorrectionConfig {
    /// The corrector: `scripted:<persona>` (headless), or none.
    pub corrector: Option<String>,
    /// Most takeover frames over the run (the correction budget); `None` = unlimited.
    pub budget_frames: Option<u64>,
    /// Gradient steps of the human model after each episode with a takeover.
    pub human_updates: usize,
    /// When a scripted corrector takes over.
    pub envelope: ComfortEnvelope,
}

impl Default for CorrectionConfig {
    fn default() -> Self {
        Self { corrector: None, budget_frames: None, human_updates: 50, envelope: ComfortEnvelope::default() }
    }
}

/// The whole configuration of a training run, saved as `config.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// `pendulum` or a scenario name.
    pub env: String,
    /// The method.
    pub method: Method,
    /// Environment steps.
    pub steps: u64,
    /// Root seed.
    pub seed: u64,
    /// Evaluate every this many steps (0: only at the end).
    pub eval_every: u64,
    /// Deterministic evaluation episodes.
    pub eval_episodes: u32,
    /// Write a checkpoint every this many steps (and always at the end).
    #[serde(default = "default_checkpoint_every")]
    pub checkpoint_every: u64,
    /// SAC hyper-parameters.
    pub sac: SacConfig,
    /// Shared-control settings (methods with a human).
    #[serde(default)]
    pub shared: SharedControlConfig,
    /// The fitted human model the run starts from (a folder), if any.
    #[serde(default)]
    pub human_model: Option<PathBuf>,
    /// A scripted human in place of a fitted model: one of Pendulum's
    /// controllers ([`crate::drivers::PendulumHuman`]), for the known-answer
    /// check (`--human scripted:NAME`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scripted_human: Option<String>,
    /// The demonstrations the human model's online updates sample from.
    #[serde(default)]
    pub demos: Option<PathBuf>,
    /// What those demonstrations held when the run started (noted by `una
    /// train`; absent in runs of older versions): a resume on
    /// demonstrations changed since is refused, as it would not end where
    /// one run in one go would.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub demos_version: Option<crate::dataset::DatasetVersion>,
    /// Online corrections.
    #[serde(default)]
    pub corrections: CorrectionConfig,
}

impl TrainConfig {
    /// A configuration with the defaults for everything but these.
    #[must_use]
    pub fn new(env: &str, method: Method, steps: u64, seed: u64) -> Self {
        Self {
            env: env.to_owned(),
            method,
            steps,
            seed,
            eval_every: 0,
            eval_episodes: 10,
            checkpoint_every: default_checkpoint_every(),
            sac: SacConfig::default(),
            shared: SharedControlConfig::default(),
            human_model: None,
            scripted_human: None,
            demos: None,
            demos_version: None,
            corrections: CorrectionConfig::default(),
        }
    }
}

/// The human of a training run.
pub enum TrainHuman {
    /// The run's copy of the learned human model (it learns from corrections).
    Model(Box<HumanModel>),
    /// A fixed source of actions (synthetic humans in known-answer tests).
    Source(Box<dyn HumanSource + Send>),
}

impl std::fmt::Debug for TrainHuman {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Model(m) => f.debug_tuple("Model").field(&m.meta.drivers).finish(),
            Self::Source(_) => f.write_str("Source"),
        }
    }
}

impl TrainHuman {
    /// A copy for another thread (a learned model; `None` for a fixed
    /// source, which may not be clonable).
    pub(super) fn try_clone(&self) -> Option<Self> {
        match self {
            Self::Model(m) => Some(Self::Model(m.clone())),
            Self::Source(_) => None,
        }
    }
}

impl HumanSource for TrainHuman {
    fn actions(&self, obs: &[f32], rows: usize) -> Vec<f32> {
        match self {
            Self::Model(m) => m.predict(obs, rows),
            Self::Source(s) => s.actions(obs, rows),
        }
    }

    fn owned_copy(&self) -> Option<Box<dyn HumanSource + Send>> {
        match self {
            Self::Model(m) => m.owned_copy(),
            Self::Source(s) => s.owned_copy(),
        }
    }
}

/// What a run is given besides its configuration and environment.
pub struct RunParts<E: Env> {
    /// The human (methods with a human).
    pub human: Option<TrainHuman>,
    /// `D_H`: the demonstrations online updates sample from.
    pub demos: HumanFrames,
    /// The corrections hook.
    pub corrections: Option<Box<dyn CorrectionHook<E>>>,
}

impl<E: Env> Default for RunParts<E> {
    fn default() -> Self {
        Self { human: None, demos: HumanFrames::default(), corrections: None }
    }
}

fn default_checkpoint_every() -> u64 {
    5_000
}

/// Why training stopped early.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// An update produced NaN or infinity.
    #[error("training stopped at step {step}: {error}")]
    NonFinite {
        /// Environment step.
        step: u64,
        /// The failing update (in the message, so not also its source:
        /// `{e:#}` would print it twice).
        error: UpdateError,
    },
    /// A checkpoint could not be written, read, or does not fit this run.
    #[error("checkpoint {path}: {message}")]
    Checkpoint {
        /// The checkpoint folder.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The run cannot start as configured.
    #[error("{0}")]
    Setup(String),
    /// Recording a correction episode or updating the human model failed.
    #[error("online corrections: {0}")]
    Corrections(String),
    /// The policy's action in an evaluation episode was NaN or infinite.
    #[error(
        "training stopped at step {step}: the policy's action is NaN or infinite at step {at} of the evaluation episode with seed {seed}"
    )]
    EvaluationNonFinite {
        /// Environment step of the run.
        step: u64,
        /// The evaluation episode's seed.
        seed: u64,
        /// Its control step.
        at: u32,
    },
    /// A metrics file could not be written.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        message: String,
    },
}
