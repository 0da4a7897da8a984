//! The parts of a driving run beside its environment ([`RunParts`]): the
//! human model it trains its copy of, the demonstrations, and the online
//! corrections hook with its scripted corrector.

use std::path::{Path, PathBuf};

use super::checkpoint::corrections_in_checkpoint;
use super::{RunParts, TrainConfig, TrainError, TrainHuman};
use crate::config::Assets;
use crate::drivers::{ScriptedCorrector, ScriptedDriver};
use crate::env::{DrivingEnv, observation_layout_hash};
use crate::session::corrections::DrivingCorrections;
use crate::train::Method;
use crate::train::human::{HumanModel, HumanModelError, read_demonstrations};

/// Why a driving run's parts could not be put together.
#[derive(Debug, thiserror::Error)]
pub enum PartsError {
    /// `sac` was given a corrector.
    #[error("sac has no human: --corrections needs another method")]
    NoHumanToCorrect,
    /// A method with a human has none.
    #[error("method {0} needs --human MODEL_DIR")]
    NeedsHuman(Method),
    /// The corrections setting names no scripted persona.
    #[error("--corrections '{0}': expected scripted:<persona> or none")]
    NotACorrector(String),
    /// A start found the corrections of an earlier start with no checkpoint.
    #[error(
        "{}: the corrections of a run that ended before its first checkpoint (nothing to resume): remove them or choose another --out",
        .0.display()
    )]
    CorrectionsLeft(PathBuf),
    /// A resume found its demonstrations changed since the run started.
    #[error(
        "--demos {}: the demonstrations changed since this run started (then {then}, now {now}); its corrections' human-model updates sample them, so resumed on them it would not end as one run in one go: start a new run in another --out",
        demos.display()
    )]
    DemosChanged {
        /// The demonstrations.
        demos: PathBuf,
        /// What they held when the run started.
        then: String,
        /// What they hold now.
        now: String,
    },
    /// The human model could not be loaded.
    #[error(transparent)]
    Human(#[from] HumanModelError),
    /// The corrector's persona or the task could not be loaded.
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// The demonstrations or the corrections dataset could not be read.
    #[error(transparent)]
    Dataset(#[from] crate::dataset::DatasetError),
    /// The checkpoint could not be read.
    #[error(transparent)]
    Train(#[from] TrainError),
}

/// The human model, demonstrations and corrections hook of a driving run.
/// It notes in `cfg` what the demonstrations held as it read them
/// ([`TrainConfig::demos_version`]).
///
/// # Errors
/// When the human model or demonstrations cannot be read, the corrector is
/// unknown, or a resume finds its demonstrations changed since the run
/// started.
pub fn driving_parts(
    assets: &Assets,
    cfg: &mut TrainConfig,
    out: &Path,
    resume: bool,
    device: &burn::tensor::Device,
) -> Result<RunParts<DrivingEnv>, PartsError> {
    let mut parts = RunParts::default();
    if !cfg.method.has_human() {
        if cfg.corrections.corrector.is_some() {
            return Err(PartsError::NoHumanToCorrect);
        }
        // Not used in training, but the run's config keeps it as the human
        // that `una eval` pairs with this run: a wrong path fails now.
        if let Some(path) = &cfg.human_model {
            HumanModel::load(path, &format!("{:016x}", observation_layout_hash()), device)?;
        }
        return Ok(parts);
    }
    let path = cfg.human_model.as_deref().ok_or(PartsError::NeedsHuman(cfg.method))?;
    let model = HumanModel::load(path, &format!("{:016x}", observation_layout_hash()), device)?;
    parts.human = Some(TrainHuman::Model(Box::new(model)));
    let Some(spec) = cfg.corrections.corrector.as_deref() else { return Ok(parts) };
    let persona_name = spec.strip_prefix("scripted:").ok_or_else(|| PartsError::NotACorrector(spec.to_owned()))?;
    let persona = assets.persona(persona_name)?;
    let task = assets.task(&cfg.env)?;
    let driver =
        ScriptedDriver::new(persona, task.scenario.rates.control_dt_s(), task.vehicle.wheelbase_m(), task.vehicle.max_wheel_angle_rad());
    let corrector = ScriptedCorrector::new(Box::new(driver), cfg.corrections.envelope.clone());
    let keep = if resume { Some(corrections_in_checkpoint(out)?) } else { None };
    let root = out.join("corrections");
    if !resume {
        // A run with a checkpoint was refused before; this is a start that
        // ended before its first one, so there is nothing to resume.
        if root.exists() {
            return Err(PartsError::CorrectionsLeft(root));
        }
    }
    // The demonstrations first: a bad --demos leaves no corrections dataset
    // behind to refuse the corrected command.
    if let Some(demos) = &cfg.demos {
        let read = read_demonstrations(demos, &[], 0)?;
        // A resume on demonstrations changed since the run started would
        // not end where one run in one go would: its corrections'
        // human-model updates sample them.
        if let Some(then) = cfg.demos_version.as_ref().filter(|then| resume && **then != read.version) {
            return Err(PartsError::DemosChanged { demos: demos.clone(), then: then.to_string(), now: read.version.to_string() });
        }
        cfg.demos_version = Some(read.version);
        parts.demos = read.train;
    }
    let hook = DrivingCorrections::open(&root, &task, Box::new(corrector), spec, keep)?;
    parts.corrections = Some(Box::new(hook));
    Ok(parts)
}
