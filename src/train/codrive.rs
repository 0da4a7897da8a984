//! The training thread of a co-driving session (`una codrive`, see
//! [`crate::session::codrive`]): a trained run's agent keeps learning on the
//! live car — the ordinary [`Trainer`] on a [`LiveEnv`] — while the driver's
//! takeovers are its corrections and update the run's copy of the human
//! model after each episode. This thread acts at normal priority, at once
//! when a control step's result comes back; the gradient updates run on a
//! thread of their own below it (`UNA_TRAINER_SCHED`,
//! [`Trainer::update_in_background`]), as do the human model's updates,
//! the evaluation and the checkpoint's writing, so that a busy machine gives the co-driver fewer updates
//! rather than late actions. The session is a new run folder: its
//! `config.json`, metrics, checkpoint and human model, started from the
//! trained run's networks.

use std::path::{Path, PathBuf};
use std::thread::JoinHandle;

use super::human::{HumanModel, HumanModelError, read_demonstrations};
use super::trainer::checkpoint::load_agent;
use super::trainer::{EvalRecord, RunParts, TrainError, TrainHuman, Trainer};
use super::{device::training_device, driving_fingerprint};
use crate::dataset::DatasetError;
use crate::env::observation_layout_hash;
use crate::session::codrive::{EpisodePoint, LiveCorrections, LiveEnv, LiveLink};

/// What the training thread does.
#[derive(Debug, Clone)]
pub struct CodriveTraining {
    /// The trained run to start from (its checkpoint and human model).
    pub run: PathBuf,
    /// The session's own run folder.
    pub out: PathBuf,
    /// Environment steps to train for.
    pub steps: u64,
    /// The session's seed (its episodes' seeds).
    pub seed: u64,
    /// The driver's name (recorded as the corrector).
    pub driver: String,
}

/// Why the training thread of a co-driving session did not start or stopped.
#[derive(Debug, thiserror::Error)]
pub enum CodriveTrainError {
    /// The run's checkpoint, or the session's training.
    #[error(transparent)]
    Train(#[from] TrainError),
    /// The run's human model does not load. (Its error is in the
    /// message, so it is not also the `source`: a chain printed in full
    /// would say it twice.)
    #[error("{dir}: {error}")]
    HumanModel {
        /// The model's folder.
        dir: PathBuf,
        /// Why it does not load.
        error: HumanModelError,
    },
    /// The run's demonstrations do not read.
    #[error(transparent)]
    Demonstrations(#[from] DatasetError),
    /// No thread could be started.
    #[error("cannot start the training thread: {0}")]
    Spawn(std::io::Error),
    /// The thread panicked.
    #[error("the training thread panicked")]
    Panicked,
}

/// Checks that `run` holds a checkpoint the co-driver can start from for
/// `task`, and returns its method's name.
///
/// # Errors
/// No checkpoint, or one for another task or observation layout.
pub fn check_run(run: &Path, task: &crate::sim::Task) -> Result<String, CodriveTrainError> {
    let (_, meta) = load_agent(run, &driving_fingerprint(task), &training_device())?;
    Ok(meta.config.method.to_string())
}

fn train(t: &CodriveTraining, link: &LiveLink) -> Result<Option<EvalRecord>, CodriveTrainError> {
    let device = training_device();
    let task = std::sync::Arc::clone(link.task());
    let (agent, meta) = load_agent(&t.run, &driving_fingerprint(&task), &device)?;
    let mut cfg = meta.config.clone();
    // Its demonstrations, found from here (see `locate_inputs`).
    super::trainer::checkpoint::locate_inputs(&t.run, &mut cfg);
    cfg.steps = t.steps;
    cfg.seed = t.seed;
    cfg.eval_every = 0;
    cfg.eval_episodes = cfg.eval_episodes.clamp(1, 5);
    cfg.checkpoint_every = 0;
    cfg.sac.learning_starts = 0;
    cfg.corrections.corrector = Some(format!("live:{}", t.driver));
    // No probe episodes at the wheel: the control thread shares control
    // and records every episode, so the driver's takeovers would drive
    // what replay stores as the AI's own action.
    cfg.shared.probe_share = 0.0;
    let mut parts: RunParts<LiveEnv> = RunParts::default();
    if cfg.method.has_human() {
        let dir = t.run.join("human");
        let model = HumanModel::load(&dir, &format!("{:016x}", observation_layout_hash()), &device)
            .map_err(|error| CodriveTrainError::HumanModel { dir: dir.clone(), error })?;
        parts.human = Some(TrainHuman::Model(Box::new(model)));
        match cfg.demos.as_ref() {
            Some(demos) if demos.join("meta").is_dir() => {
                let read = read_demonstrations(demos, &[], 0)?;
                // This session's config says what they held as it read them.
                cfg.demos_version = Some(read.version);
                parts.demos = read.train;
            }
            Some(demos) => eprintln!(
                "codrive: the run's demonstrations ({}) are not found beside the run nor as named where it trained; \
                 the human model learns from this session's takeovers alone",
                demos.display()
            ),
            None => {}
        }
    }
    parts.corrections = Some(Box::new(LiveCorrections::new(link.clone())));
    let mut trainer = Trainer::new(cfg, LiveEnv::Live(link.clone()), &driving_fingerprint(&task), Some(&t.out), &device, parts)?;
    *trainer.agent_mut() = agent;
    trainer.agent_mut().set_update_threads(super::background_update_threads());
    // This thread acts at normal priority, at once; the updates, the human
    // model's and the evaluation run in the background.
    trainer.update_in_background(true, true);
    let updates_before = trainer.updates_done();
    while trainer.steps_done() < t.steps && !link.stopping() {
        let r = trainer.step()?;
        let acted = trainer.last_acted().cloned();
        let step = trainer.steps_done();
        if let Ok(mut s) = link.status().lock() {
            s.train_steps = step;
            s.train_updates = trainer.updates_done() - updates_before;
            if let Some(a) = acted {
                s.authority.sigma_h = a.sigma_h;
                s.authority.lambda = a.lambda;
                s.authority.fused_weights = a.fused_weights;
                s.authority.v_ai = a.v_ai;
                s.authority.v_h = a.v_h;
            }
            if let Some(e) = &r.episode {
                s.episodes.push(EpisodePoint {
                    episode: e.episode,
                    episode_return: e.episode_return,
                    success: e.success,
                    intervention_rate: e.intervention_rate,
                    sigma_h: e.sigma_h,
                    v_ai: e.v_ai,
                    v_h: e.v_h,
                });
            }
        }
    }
    // A session stopped early has not written its checkpoint yet; one that
    // ran its steps wrote it in its last step.
    if trainer.last_checkpoint() != Some(trainer.steps_done()) {
        trainer.save_checkpoint()?;
    }
    if let Ok(mut s) = link.status().lock() {
        s.train_updates = trainer.updates_done() - updates_before;
    }
    Ok(trainer.last_eval())
}

/// Starts the training thread; when it ends (steps done, stopped, or an
/// error) it marks the status and asks the session to stop.
///
/// # Errors
/// When the thread cannot start.
pub fn spawn(t: CodriveTraining, link: LiveLink) -> Result<JoinHandle<Result<Option<EvalRecord>, CodriveTrainError>>, CodriveTrainError> {
    std::thread::Builder::new()
        .name("una-codrive-train".into())
        .spawn(move || {
            let r = train(&t, &link);
            if let Ok(mut s) = link.status().lock() {
                s.train_done = r.is_ok();
                if let Err(e) = &r {
                    s.train_error = Some(e.to_string());
                }
            }
            link.request_stop();
            r
        })
        .map_err(CodriveTrainError::Spawn)
}
