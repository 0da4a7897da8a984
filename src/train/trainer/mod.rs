//! The trainer: one environment step plus its updates per [`Trainer::step`]
//! call, so that an interactive app can drive it from a worker thread; the
//! blocking [`train`] loop is built on it. Metrics go to `metrics.csv`,
//! `metrics.jsonl` and `eval.csv` in the run folder ([`metrics`]).
//!
//! The rollout loop is here; the run's settings and errors are in
//! [`config`], its gradient updates (in line or on a thread of their own)
//! in `updates.rs`, the episodes' ends with the human model's updates from
//! corrections in `episodes.rs`, evaluation in `evaluate.rs`, and
//! checkpoints in [`checkpoint`].
//!
//! A run of a method with a human holds the human ([`TrainHuman`]): the
//! learned model's copy (saved in the run folder and its checkpoints; the
//! fitted model it started from is never modified), or a synthetic source.
//! With corrections ([`CorrectionHook`]), each step the corrector may take
//! over; whole episodes go to `corrections/` and after each episode with a
//! takeover the copy takes gradient steps on Eq. 47 with samples from the
//! demonstrations plus every intervention frame so far.
//!
//! Before `learning_starts`, `sac` acts uniformly at random; methods with a
//! human act with their (untrained) shared-control rule, so that the first
//! data already shows the human's driving.

pub mod checkpoint;
pub mod config;
mod episodes;
mod evaluate;
pub mod events;
pub mod metrics;
pub mod parts;
mod updates;

use std::path::{Path, PathBuf};
use std::thread::JoinHandle;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub use self::config::{CorrectionConfig, EpisodeInfo, RunParts, TrainConfig, TrainError, TrainHuman};
pub use self::episodes::ProbeState;
pub(super) use self::episodes::add_interventions;
pub use self::evaluate::EVAL_SEED_BASE;
pub(super) use self::metrics::dataset_io_err;
pub use self::metrics::{EpisodeRecord, EpisodeSums, EvalRecord, StepReport, UpdateWindow, metrics_header};
use self::metrics::{Metrics, io_err, write_config};
use self::updates::Learned;
use crate::env::Env;
use crate::session::corrections::{CorrectionHook, SharedStep};
use crate::train::agent::{ActOptions, Agent, HumanSource};
use crate::train::human::HumanFrames;
use crate::train::replay::{Batch, ReplayBuffer};

/// A steppable training run of any method on an environment.
pub struct Trainer<E: Env + Clone>
where
    E::Info: EpisodeInfo,
{
    pub(super) cfg: TrainConfig,
    pub(super) env_fingerprint: String,
    pub(super) env: E,
    pub(super) eval_env: E,
    pub(super) agent: Agent,
    pub(super) human: Option<TrainHuman>,
    /// `D_H`: demonstrations plus every intervention frame so far.
    pub(super) human_frames: HumanFrames,
    pub(super) human_loss: f64,
    pub(super) corrections: Option<Box<dyn CorrectionHook<E>>>,
    pub(super) interventions_total: u64,
    pub(super) replay: ReplayBuffer,
    pub(super) batch: Batch,
    pub(super) rng: ChaCha8Rng,
    pub(super) obs: Vec<f32>,
    /// The human's action at `obs`.
    pub(super) human_action: Option<Vec<f32>>,
    pub(super) step: u64,
    pub(super) episode: u64,
    pub(super) episode_return: f64,
    pub(super) episode_len: u32,
    /// The actions of the episode in progress, flat: a checkpoint replays
    /// them on a reset environment to restore its state exactly.
    pub(super) episode_actions: Vec<f32>,
    pub(super) sums: EpisodeSums,
    /// The updates since the last row of `updates.csv`
    /// ([`metrics::UPDATE_ROW_EVERY`] to a row).
    pub(super) window: UpdateWindow,
    pub(super) started: (Instant, u64),
    pub(super) out: Option<PathBuf>,
    pub(super) metrics: Option<Metrics>,
    pub(super) last_eval: Option<EvalRecord>,
    pub(super) last_checkpoint: Option<u64>,
    /// What the agent's last act produced (σ_h, λ, w̃ for a live display).
    pub(super) last_acted: Option<crate::train::agent::Acted>,
    /// Updates run on a thread of their own ([`Trainer::update_in_background`]).
    pub(super) background: bool,
    /// ... below normal priority, as do the human model's updates and the
    /// evaluations.
    pub(super) background_lowered: bool,
    /// The update running there.
    pub(super) learner: Option<JoinHandle<Learned>>,
    /// The error of one that failed where it could not be returned.
    pub(super) learner_error: Option<TrainError>,
    /// Probe episodes (`--probe-share` > 0; none at 0, which draws nothing).
    pub(super) probe: Option<ProbeState>,
    /// The run folder's `.lock`, held while the run lives: two processes
    /// training one folder would overwrite each other's metrics and
    /// checkpoints.
    pub(super) _lock: Option<std::fs::File>,
}

/// Takes the run folder's lock (the folder exists).
///
/// # Errors
/// [`TrainError::Setup`] when another process holds it, else
/// [`TrainError::Io`].
fn lock_run(dir: &Path) -> Result<std::fs::File, TrainError> {
    crate::dataset::store::try_lock_folder(dir).map_err(|e| dataset_io_err(&dir.join(".lock"), e))?.ok_or_else(|| {
        TrainError::Setup(format!(
            "{}: another process is training this run (it holds {}); wait for it to end or choose another --out",
            dir.display(),
            dir.join(".lock").display()
        ))
    })
}

fn no_thread(e: std::io::Error) -> TrainError {
    TrainError::Setup(format!("cannot start a background thread: {e}"))
}

/// The seed of training episode `k` of a run.
pub(super) fn episode_seed(run_seed: u64, episode: u64) -> u64 {
    run_seed.wrapping_mul(1_000_003).wrapping_add(episode)
}

/// Extra replay fields per step: `a_h`, `a_ai`, σ_h, V_ai, V_h, intervention.
fn extra_dim(act_dim: usize) -> usize {
    2 * act_dim + 4
}

fn as2(v: &[f32]) -> [f32; 2] {
    [v.first().copied().unwrap_or(0.0), v.get(1).copied().unwrap_or(0.0)]
}

impl<E: Env + Clone> Trainer<E>
where
    E::Info: EpisodeInfo,
{
    /// A fresh run on `env`. `env_fingerprint` identifies the environment
    /// (observation layout, task) for checkpoints. With `out`, writes
    /// `config.json` there first (and the run's copy of the human model in
    /// `human/`), then metrics and checkpoints as it goes.
    ///
    /// # Errors
    /// When the run folder or its files cannot be written, or a method with
    /// a human is given none.
    pub fn new(
        cfg: TrainConfig,
        env: E,
        env_fingerprint: &str,
        out: Option<&Path>,
        device: &burn::tensor::Device,
        parts: RunParts<E>,
    ) -> Result<Self, TrainError> {
        if let Some(dir) = out {
            std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        }
        let lock = out.map(lock_run).transpose()?;
        let metrics = match out {
            Some(dir) => {
                write_config(dir, &cfg)?;
                if let Some(TrainHuman::Model(m)) = &parts.human {
                    let h = dir.join("human");
                    m.save(&h).map_err(|e| TrainError::Io { path: h.clone(), message: e.to_string() })?;
                }
                Some(Metrics::create(dir, None, &cfg)?)
            }
            None => None,
        };
        let capacity = cfg.sac.replay_capacity;
        let mut t = Self::fresh(cfg, env, env_fingerprint, out, device, capacity, parts)?;
        t.metrics = metrics;
        t._lock = lock;
        t.begin_episode()?;
        Ok(t)
    }

    /// A run at step 0 without metrics files; `replay_capacity` sizes the
    /// buffer (a resumed run replaces it with the checkpoint's).
    fn fresh(
        cfg: TrainConfig,
        env: E,
        env_fingerprint: &str,
        out: Option<&Path>,
        device: &burn::tensor::Device,
        replay_capacity: usize,
        parts: RunParts<E>,
    ) -> Result<Self, TrainError> {
        cfg.shared.check_trust(cfg.method).map_err(|e| TrainError::Setup(e.to_string()))?;
        if cfg.method.has_human() && parts.human.is_none() {
            return Err(TrainError::Setup(format!("method {} needs a human model (--human)", cfg.method)));
        }
        let (o, a) = (env.observation_dim(), env.action_dim());
        let agent = Agent::with_method(cfg.method, o, a, cfg.sac.clone(), cfg.shared.clone(), cfg.seed, device);
        let replay = ReplayBuffer::with_extra(agent.state_dim(), a, extra_dim(a), replay_capacity);
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        rng.set_stream(3);
        let mut env = env;
        let eval_env = env.clone();
        let obs = env.reset(episode_seed(cfg.seed, 0));
        let probe = (cfg.shared.probe_share > 0.0).then(|| ProbeState::new(cfg.seed));
        let human = if cfg.method.has_human() { parts.human } else { None };
        let human_action = human.as_ref().map(|h| h.actions(&obs, 1));
        Ok(Self {
            cfg,
            env_fingerprint: env_fingerprint.to_owned(),
            env,
            eval_env,
            agent,
            human,
            human_frames: parts.demos,
            human_loss: f64::NAN,
            corrections: parts.corrections,
            interventions_total: 0,
            replay,
            batch: Batch::default(),
            rng,
            obs,
            human_action,
            step: 0,
            episode: 0,
            episode_return: 0.0,
            episode_len: 0,
            episode_actions: Vec::new(),
            sums: EpisodeSums::default(),
            window: UpdateWindow::default(),
            started: (Instant::now(), 0),
            out: out.map(Path::to_owned),
            metrics: None,
            last_eval: None,
            last_checkpoint: None,
            last_acted: None,
            background: false,
            background_lowered: false,
            learner: None,
            learner_error: None,
            probe,
            _lock: None,
        })
    }

    /// Continues the run whose checkpoint is in `out/checkpoint`, to
    /// `cfg.steps` steps. Everything else in `cfg` must match the run, but
    /// for where the human model and demonstrations are read from. The
    /// checkpoint's copy of the human model replaces the one in `parts`;
    /// the corrections hook must have been opened keeping the checkpoint's
    /// episodes ([`corrections_in_checkpoint`](crate::train::trainer::checkpoint::corrections_in_checkpoint)).
    ///
    /// # Errors
    /// [`TrainError::Checkpoint`] when there is no checkpoint, it is corrupt,
    /// or it belongs to another environment, method or configuration.
    pub fn resume(
        cfg: TrainConfig,
        env: E,
        env_fingerprint: &str,
        out: &Path,
        device: &burn::tensor::Device,
        parts: RunParts<E>,
    ) -> Result<Self, TrainError> {
        // Checked before the lock, whose file would make a folder there.
        crate::train::trainer::checkpoint::locate(out)?;
        let lock = lock_run(out)?;
        let mut t = Self::fresh(cfg, env, env_fingerprint, Some(out), device, 1, parts)?;
        t._lock = Some(lock);
        let step = crate::train::trainer::checkpoint::load(&mut t, out, device)?;
        // The configuration the checkpoint was just checked against, with
        // this invocation's --steps: `config.json` says what the run is now
        // (and is whole again should it have gone bad; `una eval` reads it).
        write_config(out, &t.cfg)?;
        t.metrics = Some(Metrics::create(out, Some(step), &t.cfg)?);
        t.started = (Instant::now(), step);
        Ok(t)
    }

    /// The step of the last checkpoint written or loaded.
    #[must_use]
    pub fn last_checkpoint(&self) -> Option<u64> {
        self.last_checkpoint
    }

    /// Environment steps taken.
    #[must_use]
    pub fn steps_done(&self) -> u64 {
        self.step
    }

    /// The configuration.
    #[must_use]
    pub fn config(&self) -> &TrainConfig {
        &self.cfg
    }

    /// Gradient updates done.
    #[must_use]
    pub fn updates_done(&self) -> u64 {
        self.agent.updates()
    }

    /// The trained agent, ending the run (after a background update still
    /// running; a failed one's networks are left out).
    #[must_use]
    pub fn into_agent(mut self) -> Agent {
        let _ = self.collect_update(true);
        self.agent
    }

    /// The agent (after a background update still running has been taken
    /// in; a failed one is left out, and the next [`Self::step`] returns
    /// its error).
    pub fn agent_mut(&mut self) -> &mut Agent {
        if let Err(e) = self.collect_update(true) {
            self.learner_error = Some(e);
        }
        &mut self.agent
    }

    /// Runs the gradient updates on a thread of their own while this one
    /// acts at once on the networks of the last finished update: for an
    /// environment on a real-time clock ([`Env::start_step`]: a co-driving
    /// session), whose next action must not wait for an update. A step
    /// whose update would start while the last one is still running starts
    /// none, so a busy machine gets fewer updates per step instead of late
    /// actions. With `lowered`, that thread runs below normal priority
    /// ([`crate::train::run_in_background`]), and so do the human model's updates,
    /// the evaluations and the checkpoints' writing, each on a thread of its
    /// own. Off by default (and
    /// with a fixed human source, which cannot be copied to that thread):
    /// the updates then run in each step, in order, and the run is
    /// reproducible from its seed.
    pub fn update_in_background(&mut self, on: bool, lowered: bool) {
        self.background = on && self.human.as_ref().is_none_or(|h| h.try_clone().is_some());
        self.background_lowered = self.background && lowered;
    }

    /// The run's human.
    #[must_use]
    pub fn human(&self) -> Option<&TrainHuman> {
        self.human.as_ref()
    }

    /// The last evaluation.
    #[must_use]
    pub fn last_eval(&self) -> Option<EvalRecord> {
        self.last_eval
    }

    fn begin_episode(&mut self) -> Result<(), TrainError> {
        let seed = episode_seed(self.cfg.seed, self.episode);
        if let Some(p) = self.probe.as_mut() {
            p.draw(self.cfg.shared.probe_share);
        }
        if let (false, Some(c)) = (self.probing(), self.corrections.as_mut()) {
            c.begin(&mut self.env, seed).map_err(|e| TrainError::Corrections(e.to_string()))?;
        }
        Ok(())
    }

    fn budget_left(&self) -> bool {
        self.cfg.corrections.budget_frames.is_none_or(|b| self.interventions_total < b)
    }

    /// One environment step and its updates (and an evaluation when due).
    ///
    /// # Errors
    /// [`TrainError::NonFinite`] when an update diverges; metrics,
    /// corrections and checkpoint I/O errors.
    pub fn step(&mut self) -> Result<StepReport, TrainError> {
        if let Some(e) = self.learner_error.take() {
            return Err(e);
        }
        self.collect_update(false)?;
        let a_dim = self.env.action_dim();
        let warm = (self.step as usize) < self.cfg.sac.learning_starts;
        let a_h = self.human_action.clone();
        let acted = if warm && !self.cfg.method.has_human() {
            let a: Vec<f32> = (0..a_dim).map(|_| self.rng.random_range(-1.0..=1.0)).collect();
            crate::train::agent::Acted {
                action: a.clone(),
                replay_action: a.clone(),
                ai_action: a,
                ..crate::train::agent::Acted::default()
            }
        } else {
            self.agent.act(&self.obs, a_h.as_deref(), ActOptions::default())
        };
        let probing = self.probing();
        // A probe executes (and replay stores) the AI's own sample.
        let mut action = if probing { acted.ai_action.clone() } else { acted.action.clone() };
        let mut stored = if probing { acted.ai_action.clone() } else { acted.replay_action.clone() };
        let mut takeover = None;
        if let (true, false, Some(c)) = (self.budget_left(), probing, self.corrections.as_mut()) {
            takeover = c.correct(&mut self.env, &self.obs, &action);
        }
        if let Some(t) = takeover {
            action = t[..a_dim.min(2)].to_vec();
            stored = self.agent.stored_takeover(&action, a_h.as_deref().unwrap_or(&[]));
            self.interventions_total += 1;
            self.sums.interventions += 1;
        }
        // An environment on its own clock drives the step while the updates
        // run (they then sample the replay without this step's transition).
        let pipelined = self.env.start_step(&action);
        let s = if pipelined {
            if self.background {
                self.start_update(self.step + 1)?;
            } else {
                self.update(self.step + 1)?;
            }
            self.env.finish_step()
        } else {
            None
        };
        let s = s.unwrap_or_else(|| self.env.step(&action));
        let who = SharedStep { human: a_h.as_deref().map(as2), ai: as2(&acted.ai_action), intervention: takeover.is_some(), takeover };
        if let (false, Some(c)) = (probing, self.corrections.as_mut()) {
            c.record(self.obs.clone(), &s, who).map_err(|e| TrainError::Corrections(e.to_string()))?;
        }
        self.sums.steps.push(who);
        let next_h = self.human.as_ref().map(|h| h.actions(&s.obs, 1));
        let state = self.agent.state(&self.obs, a_h.as_deref());
        let next_state = self.agent.state(&s.obs, next_h.as_deref());
        let reward = self.agent.training_reward(s.reward as f32, &stored);
        let mut extra: Vec<f32> = Vec::with_capacity(extra_dim(a_dim));
        extra.extend((0..a_dim).map(|j| a_h.as_deref().and_then(|h| h.get(j).copied()).unwrap_or(f32::NAN)));
        extra.extend((0..a_dim).map(|j| acted.ai_action.get(j).copied().unwrap_or(f32::NAN)));
        extra.extend([acted.sigma_h, acted.v_ai, acted.v_h, f32::from(u8::from(takeover.is_some()))]);
        self.replay.push_with_extra(&state, &stored, reward, &next_state, s.terminated, &extra);
        self.note_acted(&acted);
        self.episode_actions.extend_from_slice(&action);
        self.step += 1;
        self.episode_return += s.reward;
        self.episode_len += 1;
        if !pipelined {
            self.update(self.step)?;
        }
        let mut report = StepReport { episode: None, eval: None };
        if s.terminated || s.truncated {
            report.episode = Some(self.end_episode(&s)?);
            self.obs = self.env.reset(episode_seed(self.cfg.seed, self.episode));
            self.human_action = self.human.as_ref().map(|h| h.actions(&self.obs, 1));
            self.begin_episode()?;
        } else {
            self.obs = s.obs;
            self.human_action = next_h;
        }
        let due = self.step == self.cfg.steps || (self.cfg.eval_every > 0 && self.step.is_multiple_of(self.cfg.eval_every));
        if due {
            self.collect_update(true)?;
            let e = if self.background_lowered {
                crate::train::in_background(|| self.evaluate()).map_err(no_thread)??
            } else {
                self.evaluate()?
            };
            if let Some(m) = self.metrics.as_mut() {
                m.evaluation(&e)?;
            }
            self.last_eval = Some(e);
            report.eval = Some(e);
        }
        let checkpoint_due = self.cfg.checkpoint_every > 0 && self.step.is_multiple_of(self.cfg.checkpoint_every);
        if self.out.is_some() && (checkpoint_due || self.step == self.cfg.steps) {
            self.save_checkpoint()?;
        }
        Ok(report)
    }

    /// Writes a checkpoint of everything into `out/checkpoint` (atomically:
    /// the previous one stays valid until the new one is complete). A
    /// trainer whose updates run lowered ([`Self::update_in_background`])
    /// writes it from a lowered thread too: the serialisation of every
    /// network and optimiser state (≈ 35 ms of CPU at the paper's sizes)
    /// would otherwise take a core from the window it runs beside.
    ///
    /// # Errors
    /// When the run has no folder or the files cannot be written.
    pub fn save_checkpoint(&mut self) -> Result<(), TrainError> {
        self.collect_update(true)?;
        let out =
            self.out.clone().ok_or_else(|| TrainError::Checkpoint { path: PathBuf::from("."), message: "the run has no folder".into() })?;
        if self.background_lowered {
            let this = &mut *self;
            crate::train::in_background(move || crate::train::trainer::checkpoint::save(this, &out)).map_err(no_thread)??;
        } else {
            crate::train::trainer::checkpoint::save(self, &out)?;
        }
        self.last_checkpoint = Some(self.step);
        Ok(())
    }
}

/// Runs a trainer to its configured number of steps, reporting progress
/// after every step through `progress`.
///
/// # Errors
/// As [`Trainer::step`].
pub fn train<E: Env + Clone>(trainer: &mut Trainer<E>, progress: impl FnMut(u64, &StepReport)) -> Result<Option<EvalRecord>, TrainError>
where
    E::Info: EpisodeInfo,
{
    train_until(trainer, || false, progress)
}

/// [`train`], stopping early (between two steps) once `stop` says so.
///
/// # Errors
/// As [`train`].
pub fn train_until<E: Env + Clone>(
    trainer: &mut Trainer<E>,
    stop: impl Fn() -> bool,
    mut progress: impl FnMut(u64, &StepReport),
) -> Result<Option<EvalRecord>, TrainError>
where
    E::Info: EpisodeInfo,
{
    while trainer.steps_done() < trainer.cfg.steps && !stop() {
        let r = trainer.step()?;
        progress(trainer.steps_done(), &r);
    }
    Ok(trainer.last_eval())
}
