//! The trainer: one environment step plus its updates per [`Trainer::step`]
//! call, so that an interactive app can drive it from a worker thread; the
//! blocking [`train`] loop is built on it. Metrics go to `metrics.csv`,
//! `metrics.jsonl` and `eval.csv` in the run folder.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::replay::{Batch, ReplayBuffer};
use super::sac::{Sac, SacConfig, UpdateError, UpdateStats};
use crate::env::{DrivingInfo, Env, Outcome};

/// Per-episode information a trainer reports: whether it was a success.
pub trait EpisodeInfo {
    /// `Some(true)` on a successful last step, `None` where the task has no notion of success.
    fn success(&self) -> Option<bool>;
}

impl EpisodeInfo for () {
    fn success(&self) -> Option<bool> {
        None
    }
}

impl EpisodeInfo for DrivingInfo {
    fn success(&self) -> Option<bool> {
        Some(self.outcome == Some(Outcome::Success))
    }
}

/// The whole configuration of a training run, saved as `config.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// `pendulum` or a scenario name.
    pub env: String,
    /// The method.
    pub method: String,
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
}

fn default_checkpoint_every() -> u64 {
    5_000
}

/// Why training stopped early.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// An update produced NaN or infinity.
    #[error("training stopped at step {step}: {source}")]
    NonFinite {
        /// Environment step.
        step: u64,
        /// The failing update.
        source: UpdateError,
    },
    /// A checkpoint could not be written, read, or does not fit this run.
    #[error("checkpoint {path}: {message}")]
    Checkpoint {
        /// The checkpoint folder.
        path: PathBuf,
        /// What is wrong.
        message: String,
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

/// One finished training episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EpisodeRecord {
    /// Environment steps so far.
    pub step: u64,
    /// Episode number.
    pub episode: u64,
    /// Sum of rewards.
    pub episode_return: f64,
    /// Steps in the episode.
    pub length: u32,
    /// Success, where the task has it.
    pub success: Option<bool>,
    /// Mean losses over the episode's updates.
    pub critic_loss: f64,
    /// Actor loss.
    pub actor_loss: f64,
    /// Entropy estimate.
    pub entropy: f64,
    /// Temperature.
    pub alpha: f64,
    /// Environment steps per second since the run started.
    pub steps_per_s: f64,
}

/// One evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EvalRecord {
    /// Environment steps so far.
    pub step: u64,
    /// Mean return of the deterministic policy.
    pub mean_return: f64,
    /// Standard deviation of the return.
    pub std_return: f64,
    /// Success rate, where the task has it.
    pub success_rate: Option<f64>,
}

/// What one call of [`Trainer::step`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// The episode that ended with this step.
    pub episode: Option<EpisodeRecord>,
    /// The evaluation run after this step.
    pub eval: Option<EvalRecord>,
}

/// The rows of a metrics file whose step (first CSV field, or the JSON
/// record's `step`) is at most `step`, header excluded.
fn keep_rows_up_to(path: &Path, step: u64, has_header: bool) -> String {
    let Ok(text) = std::fs::read_to_string(path) else { return String::new() };
    let mut out = String::new();
    for line in text.lines().skip(usize::from(has_header)) {
        let row_step = if has_header {
            line.split(',').next().and_then(|v| v.parse::<u64>().ok())
        } else {
            serde_json::from_str::<serde_json::Value>(line).ok().and_then(|v| v["record"]["step"].as_u64())
        };
        if row_step.is_some_and(|s| s <= step) {
            out.push_str(line);
            out.push('\n');
        }
    }
    out
}

pub(super) struct Metrics {
    dir: PathBuf,
    csv: std::io::BufWriter<std::fs::File>,
    jsonl: std::io::BufWriter<std::fs::File>,
    eval: std::io::BufWriter<std::fs::File>,
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> TrainError + '_ {
    move |e| TrainError::Io { path: path.to_owned(), message: e.to_string() }
}

impl Metrics {
    /// Opens the metrics files; when `resume_at` is given, keeps the rows up
    /// to that step (written before the checkpoint) and appends after them.
    fn create(dir: &Path, resume_at: Option<u64>) -> Result<Self, TrainError> {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        let open = |name: &str, header: Option<&str>| -> Result<std::io::BufWriter<std::fs::File>, TrainError> {
            let p = dir.join(name);
            let kept = match resume_at {
                Some(step) => keep_rows_up_to(&p, step, header.is_some()),
                None => String::new(),
            };
            let mut w = std::io::BufWriter::new(std::fs::File::create(&p).map_err(io_err(&p))?);
            if let Some(h) = header {
                writeln!(w, "{h}").map_err(io_err(&p))?;
            }
            w.write_all(kept.as_bytes()).map_err(io_err(&p))?;
            Ok(w)
        };
        Ok(Self {
            dir: dir.to_owned(),
            csv: open("metrics.csv", Some("step,episode,return,length,success,critic_loss,actor_loss,entropy,alpha,steps_per_s"))?,
            jsonl: open("metrics.jsonl", None)?,
            eval: open("eval.csv", Some("step,mean_return,std_return,success_rate"))?,
        })
    }

    fn episode(&mut self, r: &EpisodeRecord) -> Result<(), TrainError> {
        let p = self.dir.join("metrics.csv");
        let success = r.success.map_or(String::new(), |s| u8::from(s).to_string());
        writeln!(
            self.csv,
            "{},{},{:.6},{},{},{:.6},{:.6},{:.6},{:.6},{:.1}",
            r.step, r.episode, r.episode_return, r.length, success, r.critic_loss, r.actor_loss, r.entropy, r.alpha, r.steps_per_s
        )
        .and_then(|()| self.csv.flush())
        .map_err(io_err(&p))?;
        let line = serde_json::to_string(&serde_json::json!({ "kind": "episode", "record": r })).unwrap_or_default();
        writeln!(self.jsonl, "{line}").and_then(|()| self.jsonl.flush()).map_err(io_err(&self.dir.join("metrics.jsonl")))
    }

    fn evaluation(&mut self, r: &EvalRecord) -> Result<(), TrainError> {
        let p = self.dir.join("eval.csv");
        let rate = r.success_rate.map_or(String::new(), |s| format!("{s:.4}"));
        writeln!(self.eval, "{},{:.6},{:.6},{rate}", r.step, r.mean_return, r.std_return)
            .and_then(|()| self.eval.flush())
            .map_err(io_err(&p))?;
        let line = serde_json::to_string(&serde_json::json!({ "kind": "eval", "record": r })).unwrap_or_default();
        writeln!(self.jsonl, "{line}").and_then(|()| self.jsonl.flush()).map_err(io_err(&self.dir.join("metrics.jsonl")))
    }
}

/// A steppable SAC training run on an environment.
pub struct Trainer<E: Env + Clone>
where
    E::Info: EpisodeInfo,
{
    pub(super) cfg: TrainConfig,
    pub(super) env_fingerprint: String,
    pub(super) env: E,
    pub(super) eval_env: E,
    pub(super) agent: Sac,
    pub(super) replay: ReplayBuffer,
    pub(super) batch: Batch,
    pub(super) rng: ChaCha8Rng,
    pub(super) obs: Vec<f32>,
    pub(super) step: u64,
    pub(super) episode: u64,
    pub(super) episode_return: f64,
    pub(super) episode_len: u32,
    /// The actions of the episode in progress, flat: a checkpoint replays
    /// them on a reset environment to restore its state exactly.
    pub(super) episode_actions: Vec<f32>,
    pub(super) episode_stats: (UpdateStats, u32),
    pub(super) started: Instant,
    pub(super) out: Option<PathBuf>,
    pub(super) metrics: Option<Metrics>,
    pub(super) last_eval: Option<EvalRecord>,
    pub(super) last_checkpoint: Option<u64>,
}

/// The seed of training episode `k` of a run.
pub(super) fn episode_seed(run_seed: u64, episode: u64) -> u64 {
    run_seed.wrapping_mul(1_000_003).wrapping_add(episode)
}

impl<E: Env + Clone> Trainer<E>
where
    E::Info: EpisodeInfo,
{
    /// A fresh run on `env`. `env_fingerprint` identifies the environment
    /// (observation layout, task) for checkpoints. With `out`, writes
    /// `config.json` there first, then metrics and checkpoints as it goes.
    ///
    /// # Errors
    /// When the run folder or its files cannot be written.
    pub fn new(
        cfg: TrainConfig,
        env: E,
        env_fingerprint: &str,
        out: Option<&Path>,
        device: &burn::tensor::Device,
    ) -> Result<Self, TrainError> {
        let metrics = match out {
            Some(dir) => {
                std::fs::create_dir_all(dir).map_err(io_err(dir))?;
                let p = dir.join("config.json");
                std::fs::write(&p, serde_json::to_string_pretty(&cfg).unwrap_or_default()).map_err(io_err(&p))?;
                Some(Metrics::create(dir, None)?)
            }
            None => None,
        };
        let capacity = cfg.sac.replay_capacity;
        let mut t = Self::fresh(cfg, env, env_fingerprint, out, device, capacity);
        t.metrics = metrics;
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
    ) -> Self {
        let (o, a) = (env.observation_dim(), env.action_dim());
        let agent = Sac::new(o, a, cfg.sac.clone(), cfg.seed, device);
        let replay = ReplayBuffer::new(o, a, replay_capacity);
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        rng.set_stream(3);
        let mut env = env;
        let eval_env = env.clone();
        let obs = env.reset(episode_seed(cfg.seed, 0));
        Self {
            cfg,
            env_fingerprint: env_fingerprint.to_owned(),
            env,
            eval_env,
            agent,
            replay,
            batch: Batch::default(),
            rng,
            obs,
            step: 0,
            episode: 0,
            episode_return: 0.0,
            episode_len: 0,
            episode_actions: Vec::new(),
            episode_stats: (UpdateStats::default(), 0),
            started: Instant::now(),
            out: out.map(Path::to_owned),
            metrics: None,
            last_eval: None,
            last_checkpoint: None,
        }
    }

    /// Continues the run whose checkpoint is in `out/checkpoint`, to
    /// `cfg.steps` steps. Everything else in `cfg` must match the run.
    ///
    /// # Errors
    /// [`TrainError::Checkpoint`] when there is no checkpoint, it is corrupt,
    /// or it belongs to another environment, method or configuration.
    pub fn resume(cfg: TrainConfig, env: E, env_fingerprint: &str, out: &Path, device: &burn::tensor::Device) -> Result<Self, TrainError> {
        let mut t = Self::fresh(cfg, env, env_fingerprint, Some(out), device, 1);
        let step = super::checkpoint::load(&mut t, out)?;
        t.metrics = Some(Metrics::create(out, Some(step))?);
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

    /// The agent.
    pub fn agent_mut(&mut self) -> &mut Sac {
        &mut self.agent
    }

    /// The last evaluation.
    #[must_use]
    pub fn last_eval(&self) -> Option<EvalRecord> {
        self.last_eval
    }

    /// One environment step and its updates (and an evaluation when due).
    ///
    /// # Errors
    /// [`TrainError::NonFinite`] when an update diverges; metrics I/O errors.
    pub fn step(&mut self) -> Result<StepReport, TrainError> {
        let a_dim = self.env.action_dim();
        let action: Vec<f32> = if (self.step as usize) < self.cfg.sac.learning_starts {
            (0..a_dim).map(|_| self.rng.random_range(-1.0..=1.0)).collect()
        } else {
            self.agent.act(&self.obs, false)
        };
        let s = self.env.step(&action);
        self.replay.push(&self.obs, &action, s.reward as f32, &s.obs, s.terminated);
        self.episode_actions.extend_from_slice(&action);
        self.step += 1;
        self.episode_return += s.reward;
        self.episode_len += 1;
        if (self.step as usize) >= self.cfg.sac.learning_starts {
            for _ in 0..self.cfg.sac.updates_per_step {
                self.replay.sample_into(self.cfg.sac.batch_size, &mut self.rng, &mut self.batch);
                let u = self.agent.update(&self.batch).map_err(|source| TrainError::NonFinite { step: self.step, source })?;
                let (acc, n) = &mut self.episode_stats;
                acc.critic_loss += u.critic_loss;
                acc.actor_loss += u.actor_loss;
                acc.entropy += u.entropy;
                acc.alpha = u.alpha;
                *n += 1;
            }
        }
        let mut report = StepReport { episode: None, eval: None };
        if s.terminated || s.truncated {
            let (acc, n) = self.episode_stats;
            let nf = f64::from(n.max(1));
            let rec = EpisodeRecord {
                step: self.step,
                episode: self.episode,
                episode_return: self.episode_return,
                length: self.episode_len,
                success: s.info.success(),
                critic_loss: acc.critic_loss / nf,
                actor_loss: acc.actor_loss / nf,
                entropy: acc.entropy / nf,
                alpha: acc.alpha,
                steps_per_s: self.step as f64 / self.started.elapsed().as_secs_f64().max(1e-9),
            };
            if let Some(m) = self.metrics.as_mut() {
                m.episode(&rec)?;
            }
            report.episode = Some(rec);
            self.episode += 1;
            self.episode_return = 0.0;
            self.episode_len = 0;
            self.episode_stats = (UpdateStats::default(), 0);
            self.episode_actions.clear();
            self.obs = self.env.reset(episode_seed(self.cfg.seed, self.episode));
        } else {
            self.obs = s.obs;
        }
        let due = self.step == self.cfg.steps || (self.cfg.eval_every > 0 && self.step.is_multiple_of(self.cfg.eval_every));
        if due {
            let e = self.evaluate();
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
    /// the previous one stays valid until the new one is complete).
    ///
    /// # Errors
    /// When the run has no folder or the files cannot be written.
    pub fn save_checkpoint(&mut self) -> Result<(), TrainError> {
        let out =
            self.out.clone().ok_or_else(|| TrainError::Checkpoint { path: PathBuf::from("."), message: "the run has no folder".into() })?;
        super::checkpoint::save(self, &out)?;
        self.last_checkpoint = Some(self.step);
        Ok(())
    }

    /// Runs the deterministic policy for the configured number of evaluation
    /// episodes, on fixed seeds (the same for every method and run).
    pub fn evaluate(&mut self) -> EvalRecord {
        let n = self.cfg.eval_episodes.max(1);
        let mut returns = Vec::with_capacity(n as usize);
        let mut successes = 0u32;
        let mut has_success = false;
        for k in 0..n {
            let mut obs = self.eval_env.reset(EVAL_SEED_BASE + u64::from(k));
            let mut ret = 0.0;
            loop {
                let a = self.agent.act(&obs, true);
                let s = self.eval_env.step(&a);
                ret += s.reward;
                if s.terminated || s.truncated {
                    if let Some(ok) = s.info.success() {
                        has_success = true;
                        successes += u32::from(ok);
                    }
                    break;
                }
                obs = s.obs;
            }
            returns.push(ret);
        }
        let nf = f64::from(n);
        let mean = returns.iter().sum::<f64>() / nf;
        let std = (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / nf).sqrt();
        EvalRecord { step: self.step, mean_return: mean, std_return: std, success_rate: has_success.then(|| f64::from(successes) / nf) }
    }
}

/// Seeds of the evaluation episodes: `EVAL_SEED_BASE + k`.
pub const EVAL_SEED_BASE: u64 = 1_000_000;

/// Runs a trainer to its configured number of steps, reporting progress
/// after every step through `progress`.
///
/// # Errors
/// As [`Trainer::step`].
pub fn train<E: Env + Clone>(trainer: &mut Trainer<E>, mut progress: impl FnMut(u64, &StepReport)) -> Result<Option<EvalRecord>, TrainError>
where
    E::Info: EpisodeInfo,
{
    while trainer.steps_done() < trainer.cfg.steps {
        let r = trainer.step()?;
        progress(trainer.steps_done(), &r);
    }
    Ok(trainer.last_eval())
}
