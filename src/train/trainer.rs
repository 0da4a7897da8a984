//! The trainer: one environment step plus its updates per [`Trainer::step`]
//! call, so that an interactive app can drive it from a worker thread; the
//! blocking [`train`] loop is built on it. Metrics go to `metrics.csv`,
//! `metrics.jsonl` and `eval.csv` in the run folder.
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

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::agent::{ActOptions, Agent, HumanSource};
use super::human::{HumanFrames, HumanModel};
use super::method::{Method, SharedControlConfig};
use super::replay::{Batch, ReplayBuffer};
use super::rollout::{Driver, RolloutOptions, rollout};
use super::sac::{SacConfig, UpdateError, UpdateStats};
use crate::drivers::{ComfortEnvelope, Policy};
use crate::env::{DrivingInfo, Env, Outcome};
use crate::session::corrections::{CorrectionHook, InterventionFrame, SharedStep};

/// Per-episode information a trainer reports: success and distance.
pub trait EpisodeInfo {
    /// `Some(true)` on a successful last step, `None` where the task has no notion of success.
    fn success(&self) -> Option<bool>;

    /// Distance driven so far, where the task has one, m.
    fn distance_m(&self) -> Option<f64> {
        None
    }

    /// Where the vehicle is after the step (x, y), where the task has a map, m.
    fn position_m(&self) -> Option<[f64; 2]> {
        None
    }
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

    fn distance_m(&self) -> Option<f64> {
        Some(self.distance_m)
    }

    fn position_m(&self) -> Option<[f64; 2]> {
        Some([self.x_m, self.y_m])
    }
}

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
    fn try_clone(&self) -> Option<Self> {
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

/// A [`HumanSource`] as a [`Policy`] (for evaluation rollouts).
struct SourcePolicy<'a>(&'a dyn HumanSource);

impl Policy for SourcePolicy<'_> {
    fn reset(&mut self, _seed: u64) {}

    fn act(&mut self, obs: &[f32]) -> [f32; 2] {
        let a = self.0.actions(obs, 1);
        [a.first().copied().unwrap_or(0.0), a.get(1).copied().unwrap_or(0.0)]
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

/// One finished training episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// Environment steps so far.
    pub step: u64,
    /// Episode number.
    pub episode: u64,
    /// Sum of rewards (unshaped).
    pub episode_return: f64,
    /// Steps in the episode.
    pub length: u32,
    /// Success, where the task has it.
    pub success: Option<bool>,
    /// Distance driven, where the task has it, m.
    pub distance_m: Option<f64>,
    /// Mean losses and statistics over the episode's updates.
    pub updates: UpdateStats,
    /// Share of the episode's steps where the corrector took over.
    pub intervention_rate: f64,
    /// Takeover frames over the run so far.
    pub interventions_total: u64,
    /// Mean σ_h over the episode's steps (NaN without σ_h).
    pub sigma_h: f64,
    /// Share of the steps with σ_h at its lower clamp.
    pub sigma_h_at_min: f64,
    /// Share at its upper clamp.
    pub sigma_h_at_max: f64,
    /// Mean `V_ai` over the steps.
    pub v_ai: f64,
    /// Mean `V_h` over the steps.
    pub v_h: f64,
    /// Mean ULA `λ` over steps and dimensions (NaN for other methods).
    pub lambda: f64,
    /// Mean fused weights `w̃` over the steps (UNA).
    pub fused_weights: Vec<f64>,
    /// The human model's last Eq. 47 loss (NaN before any update).
    pub human_loss: f64,
    /// Environment steps per second since the run started (or resumed).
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
    /// The human's mean weight in the executed action
    /// ([`Acted::human_weight`](super::agent::Acted::human_weight)), where
    /// the method blends the human's Gaussian with the AI's.
    #[serde(default)]
    pub human_weight: Option<f64>,
}

/// What one call of [`Trainer::step`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct StepReport {
    /// The episode that ended with this step.
    pub episode: Option<EpisodeRecord>,
    /// The evaluation run after this step.
    pub eval: Option<EvalRecord>,
}

/// Sums over the steps and updates of the episode in progress.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct EpisodeSums {
    /// Summed update statistics and their count.
    pub updates: UpdateStats,
    /// Updates summed.
    pub update_count: u32,
    /// Takeover steps.
    pub interventions: u32,
    /// Σ σ_h, its count, clamp counts.
    pub sigma: (f64, u32, u32, u32),
    /// Σ V_ai, Σ V_h.
    pub variances: (f64, f64),
    /// Σ λ and its count.
    pub lambda: (f64, u32),
    /// Σ w̃ per component and the count.
    pub fused: (Vec<f64>, u32),
    /// Per step of the episode: the human's action, the AI's, whether a
    /// takeover happened (to restore the corrections recording on resume).
    pub steps: Vec<SharedStep>,
}

fn add_stats(acc: &mut UpdateStats, u: &UpdateStats) {
    acc.critic_loss += u.critic_loss;
    acc.actor_loss += u.actor_loss;
    acc.alpha_loss += u.alpha_loss;
    acc.entropy += u.entropy;
    acc.variance_loss += u.variance_loss;
    acc.sigma_h += u.sigma_h;
    acc.sigma_h_at_min += u.sigma_h_at_min;
    acc.sigma_h_at_max += u.sigma_h_at_max;
    acc.v_ai += u.v_ai;
    acc.v_h += u.v_h;
    acc.alpha = u.alpha;
    acc.alphas.clone_from(&u.alphas);
    if acc.weights.len() != u.weights.len() {
        acc.weights = vec![0.0; u.weights.len()];
    }
    for (a, w) in acc.weights.iter_mut().zip(&u.weights) {
        *a += w;
    }
}

/// The means over an episode's `n` updates; with none (before learning
/// starts) every statistic is NaN (blank in `metrics.csv`, null in
/// `metrics.jsonl`), not a loss or temperature of 0.
fn mean_stats(acc: &UpdateStats, n: u32) -> UpdateStats {
    if n == 0 {
        let nan = f64::NAN;
        return UpdateStats {
            critic_loss: nan,
            actor_loss: nan,
            alpha_loss: nan,
            alpha: nan,
            entropy: nan,
            variance_loss: nan,
            sigma_h: nan,
            sigma_h_at_min: nan,
            sigma_h_at_max: nan,
            v_ai: nan,
            v_h: nan,
            ..UpdateStats::default()
        };
    }
    let nf = f64::from(n);
    UpdateStats {
        critic_loss: acc.critic_loss / nf,
        actor_loss: acc.actor_loss / nf,
        alpha_loss: acc.alpha_loss / nf,
        alpha: acc.alpha,
        entropy: acc.entropy / nf,
        variance_loss: acc.variance_loss / nf,
        alphas: acc.alphas.clone(),
        weights: acc.weights.iter().map(|w| w / nf).collect(),
        sigma_h: acc.sigma_h / nf,
        sigma_h_at_min: acc.sigma_h_at_min / nf,
        sigma_h_at_max: acc.sigma_h_at_max / nf,
        v_ai: acc.v_ai / nf,
        v_h: acc.v_h / nf,
    }
}

fn ratio(sum: f64, n: u32) -> f64 {
    if n == 0 { f64::NAN } else { sum / f64::from(n) }
}

fn join(v: &[f64]) -> String {
    v.iter().map(|x| format!("{x:.5}")).collect::<Vec<_>>().join(";")
}

fn opt_num(x: f64) -> String {
    if x.is_finite() { format!("{x:.6}") } else { String::new() }
}

/// The header of `metrics.csv`.
pub const METRICS_HEADER: &str = "step,episode,return,length,success,distance_m,critic_loss,actor_loss,variance_loss,entropy,alpha,alphas,weights,fused_weights,sigma_h,sigma_h_at_min,sigma_h_at_max,v_ai,v_h,lambda,intervention_rate,interventions_total,human_loss,steps_per_s";

/// The rows of a metrics file whose step (first CSV field, or the JSON
/// record's `step`) is at most `step`, header excluded. A row cut short
/// (fewer fields than the file's own header, or JSON that does not parse)
/// is left out; a file that is not there has none.
///
/// # Errors
/// When the file is there but cannot be read: its rows are not to be
/// replaced by none.
fn keep_rows_up_to(path: &Path, step: u64, has_header: bool) -> Result<String, TrainError> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(String::new()),
        Err(e) => return Err(io_err(path)(e)),
    };
    let text = String::from_utf8_lossy(&bytes);
    let fields = text.lines().next().map_or(0, |h| h.split(',').count());
    let mut out = String::new();
    for line in text.lines().skip(usize::from(has_header)) {
        let row_step = if has_header {
            let cells: Vec<&str> = line.split(',').collect();
            cells.first().filter(|_| cells.len() == fields).and_then(|v| v.parse::<u64>().ok())
        } else {
            serde_json::from_str::<serde_json::Value>(line).ok().and_then(|v| v["record"]["step"].as_u64())
        };
        if row_step.is_some_and(|s| s <= step) {
            out.push_str(line);
            out.push('\n');
        }
    }
    Ok(out)
}

pub(super) struct Metrics {
    dir: PathBuf,
    csv: std::io::BufWriter<std::fs::File>,
    jsonl: std::io::BufWriter<std::fs::File>,
    eval: std::io::BufWriter<std::fs::File>,
}

/// Writes the run's `config.json` in `dir` (atomically: a resume rewrites it).
fn write_config(dir: &Path, cfg: &TrainConfig) -> Result<(), TrainError> {
    let p = dir.join("config.json");
    let text = serde_json::to_string_pretty(cfg).unwrap_or_default();
    crate::dataset::store::write_atomic(&p, text.as_bytes()).map_err(|e| dataset_io_err(&p, e))
}

/// A failed [`crate::dataset::store::write_atomic`] of `path` as a training error.
pub(super) fn dataset_io_err(path: &Path, e: crate::dataset::DatasetError) -> TrainError {
    TrainError::Io {
        path: path.to_owned(),
        message: match e {
            crate::dataset::DatasetError::Io { message, .. } => message,
            other => other.to_string(),
        },
    }
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> TrainError + '_ {
    move |e| TrainError::Io { path: path.to_owned(), message: e.to_string() }
}

impl Metrics {
    /// Opens the metrics files; when `resume_at` is given, keeps the rows up
    /// to that step (written before the checkpoint) and appends after them.
    /// The kept rows are written aside and renamed over the file, so that a
    /// resume that fails or is killed there leaves the run's history whole.
    fn create(dir: &Path, resume_at: Option<u64>) -> Result<Self, TrainError> {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        let open = |name: &str, header: Option<&str>| -> Result<std::io::BufWriter<std::fs::File>, TrainError> {
            let p = dir.join(name);
            let mut start = header.map(|h| format!("{h}\n")).unwrap_or_default();
            let file = match resume_at {
                Some(step) => {
                    start.push_str(&keep_rows_up_to(&p, step, header.is_some())?);
                    crate::dataset::store::write_atomic(&p, start.as_bytes()).map_err(|e| dataset_io_err(&p, e))?;
                    std::fs::OpenOptions::new().append(true).open(&p).map_err(io_err(&p))?
                }
                None => {
                    let mut f = std::fs::File::create(&p).map_err(io_err(&p))?;
                    f.write_all(start.as_bytes()).map_err(io_err(&p))?;
                    f
                }
            };
            Ok(std::io::BufWriter::new(file))
        };
        Ok(Self {
            dir: dir.to_owned(),
            csv: open("metrics.csv", Some(METRICS_HEADER))?,
            jsonl: open("metrics.jsonl", None)?,
            eval: open("eval.csv", Some("step,mean_return,std_return,success_rate"))?,
        })
    }

    fn episode(&mut self, r: &EpisodeRecord) -> Result<(), TrainError> {
        let p = self.dir.join("metrics.csv");
        let success = r.success.map_or(String::new(), |s| u8::from(s).to_string());
        let u = &r.updates;
        writeln!(
            self.csv,
            "{},{},{:.6},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{:.4},{},{},{:.1}",
            r.step,
            r.episode,
            r.episode_return,
            r.length,
            success,
            r.distance_m.map_or(String::new(), |d| format!("{d:.2}")),
            opt_num(u.critic_loss),
            opt_num(u.actor_loss),
            opt_num(u.variance_loss),
            opt_num(u.entropy),
            opt_num(u.alpha),
            join(&u.alphas),
            join(&u.weights),
            join(&r.fused_weights),
            opt_num(r.sigma_h),
            opt_num(r.sigma_h_at_min),
            opt_num(r.sigma_h_at_max),
            opt_num(r.v_ai),
            opt_num(r.v_h),
            opt_num(r.lambda),
            r.intervention_rate,
            r.interventions_total,
            opt_num(r.human_loss),
            r.steps_per_s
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
    pub(super) started: (Instant, u64),
    pub(super) out: Option<PathBuf>,
    pub(super) metrics: Option<Metrics>,
    pub(super) last_eval: Option<EvalRecord>,
    pub(super) last_checkpoint: Option<u64>,
    /// What the agent's last act produced (σ_h, λ, w̃ for a live display).
    pub(super) last_acted: Option<super::agent::Acted>,
    /// Updates run on a thread of their own ([`Trainer::update_in_background`]).
    pub(super) background: bool,
    /// ... below normal priority, as do the human model's updates and the
    /// evaluations.
    pub(super) background_lowered: bool,
    /// The update running there.
    pub(super) learner: Option<JoinHandle<Learned>>,
    /// The error of one that failed where it could not be returned.
    pub(super) learner_error: Option<TrainError>,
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

/// What a background update hands back.
pub(super) struct Learned {
    agent: Box<Agent>,
    /// The environment step it started at, and its updates' statistics.
    step: u64,
    result: Result<Vec<UpdateStats>, UpdateError>,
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

/// Driver index of intervention frames in `D_H` (they are not one of the
/// demonstrations' drivers).
const CORRECTION_DRIVER: usize = usize::MAX;

/// Appends intervention frames to `D_H`.
pub(super) fn add_interventions(frames: &mut HumanFrames, new: &[InterventionFrame]) {
    for f in new {
        frames.push(&f.obs, f.action, CORRECTION_DRIVER);
    }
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
                Some(Metrics::create(dir, None)?)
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
            _lock: None,
        })
    }

    /// Continues the run whose checkpoint is in `out/checkpoint`, to
    /// `cfg.steps` steps. Everything else in `cfg` must match the run, but
    /// for where the human model and demonstrations are read from. The
    /// checkpoint's copy of the human model replaces the one in `parts`;
    /// the corrections hook must have been opened keeping the checkpoint's
    /// episodes ([`corrections_in_checkpoint`]).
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
        super::checkpoint::locate(out)?;
        let lock = lock_run(out)?;
        let mut t = Self::fresh(cfg, env, env_fingerprint, Some(out), device, 1, parts)?;
        t._lock = Some(lock);
        let step = super::checkpoint::load(&mut t, out, device)?;
        // The configuration the checkpoint was just checked against, with
        // this invocation's --steps: `config.json` says what the run is now
        // (and is whole again should it have gone bad; `una eval` reads it).
        write_config(out, &t.cfg)?;
        t.metrics = Some(Metrics::create(out, Some(step))?);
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
    /// ([`super::run_in_background`]), and so do the human model's updates,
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
        if let Some(c) = self.corrections.as_mut() {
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
            super::agent::Acted { action: a.clone(), replay_action: a.clone(), ai_action: a, ..super::agent::Acted::default() }
        } else {
            self.agent.act(&self.obs, a_h.as_deref(), ActOptions::default())
        };
        let mut action = acted.action.clone();
        let mut stored = acted.replay_action.clone();
        let mut takeover = None;
        if let (true, Some(c)) = (self.budget_left(), self.corrections.as_mut()) {
            takeover = c.correct(&mut self.env, &self.obs, &action);
        }
        if let Some(t) = takeover {
            action = t[..a_dim.min(2)].to_vec();
            stored = if self.cfg.method == Method::RplSac {
                let h = a_h.as_deref().unwrap_or(&[]);
                (0..a_dim).map(|j| (action[j] - h.get(j).copied().unwrap_or(0.0)).clamp(-1.0, 1.0)).collect()
            } else {
                action.clone()
            };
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
        if let Some(c) = self.corrections.as_mut() {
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
            let e = if self.background_lowered { super::in_background(|| self.evaluate()).map_err(no_thread)?? } else { self.evaluate()? };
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

    /// The gradient updates of environment step `step` (counted from 1),
    /// once `learning_starts` steps are done and the replay holds data.
    fn update(&mut self, step: u64) -> Result<(), TrainError> {
        if (step as usize) < self.cfg.sac.learning_starts || self.replay.is_empty() {
            return Ok(());
        }
        for _ in 0..self.cfg.sac.updates_per_step {
            self.replay.sample_into(self.cfg.sac.batch_size, &mut self.rng, &mut self.batch);
            let human = self.human.as_ref().map(|h| h as &dyn HumanSource);
            let u = self.agent.update(&self.batch, human).map_err(|source| TrainError::NonFinite { step, source })?;
            add_stats(&mut self.sums.updates, &u);
            self.sums.update_count += 1;
        }
        Ok(())
    }

    /// Starts the updates of environment step `step` on a thread of their
    /// own ([`Self::update_in_background`]) unless the last ones still run.
    fn start_update(&mut self, step: u64) -> Result<(), TrainError> {
        if self.learner.is_some() || (step as usize) < self.cfg.sac.learning_starts || self.replay.is_empty() {
            return Ok(());
        }
        let human = match self.human.as_ref().map(TrainHuman::try_clone) {
            Some(None) => return self.update(step),
            Some(h) => h,
            None => None,
        };
        let batches: Vec<Batch> = (0..self.cfg.sac.updates_per_step)
            .map(|_| {
                let mut b = Batch::default();
                self.replay.sample_into(self.cfg.sac.batch_size, &mut self.rng, &mut b);
                b
            })
            .collect();
        let mut agent = Box::new(self.agent.learner_copy());
        let lowered = self.background_lowered;
        let spawned = std::thread::Builder::new().name("una-learner".into()).spawn(move || {
            if lowered {
                let _ = super::run_in_background();
            }
            let mut stats = Vec::with_capacity(batches.len());
            for b in &batches {
                match agent.update(b, human.as_ref().map(|h| h as &dyn HumanSource)) {
                    Ok(u) => stats.push(u),
                    Err(e) => return Learned { agent, step, result: Err(e) },
                }
            }
            Learned { agent, step, result: Ok(stats) }
        });
        match spawned {
            Ok(h) => {
                self.learner = Some(h);
                Ok(())
            }
            // No thread to be had: this step's updates in line.
            Err(_) => self.update(step),
        }
    }

    /// Takes in the background update's networks and statistics once it
    /// has finished (with `wait`, waiting for it).
    fn collect_update(&mut self, wait: bool) -> Result<(), TrainError> {
        let Some(h) = self.learner.take_if(|h| wait || h.is_finished()) else { return Ok(()) };
        let learned = h.join().map_err(|_| TrainError::Setup("the background update panicked".to_owned()))?;
        // A failed update's networks are not taken in: the agent keeps the
        // last good ones.
        let stats = learned.result.map_err(|source| TrainError::NonFinite { step: learned.step, source })?;
        self.agent.adopt(*learned.agent);
        for u in stats {
            add_stats(&mut self.sums.updates, &u);
            self.sums.update_count += 1;
        }
        Ok(())
    }

    /// What the agent's last act produced (for a live display).
    #[must_use]
    pub fn last_acted(&self) -> Option<&super::agent::Acted> {
        self.last_acted.as_ref()
    }

    fn note_acted(&mut self, acted: &super::agent::Acted) {
        self.last_acted = Some(acted.clone());
        let sums = &mut self.sums;
        if acted.sigma_h.is_finite() {
            let var = acted.sigma_h * acted.sigma_h;
            let (lo, hi) = super::mixture::at_clamp(var, &self.cfg.shared.sigma_h);
            sums.sigma.0 += f64::from(acted.sigma_h);
            sums.sigma.1 += 1;
            sums.sigma.2 += u32::from(lo);
            sums.sigma.3 += u32::from(hi);
            sums.variances.0 += f64::from(acted.v_ai);
            sums.variances.1 += f64::from(acted.v_h);
        }
        if !acted.lambda.is_empty() {
            sums.lambda.0 += acted.lambda.iter().map(|l| f64::from(*l)).sum::<f64>() / acted.lambda.len() as f64;
            sums.lambda.1 += 1;
        }
        if !acted.fused_weights.is_empty() {
            if sums.fused.0.len() != acted.fused_weights.len() {
                sums.fused.0 = vec![0.0; acted.fused_weights.len()];
            }
            for (a, w) in sums.fused.0.iter_mut().zip(&acted.fused_weights) {
                *a += f64::from(*w);
            }
            sums.fused.1 += 1;
        }
    }

    fn end_episode(&mut self, s: &crate::env::Step<E::Info>) -> Result<EpisodeRecord, TrainError> {
        if let Some(c) = self.corrections.as_mut() {
            let frames = c.end(s).map_err(|e| TrainError::Corrections(e.to_string()))?;
            if !frames.is_empty() {
                add_interventions(&mut self.human_frames, &frames);
                if let Some(TrainHuman::Model(m)) = self.human.as_mut() {
                    let (frames, n) = (&self.human_frames, self.cfg.corrections.human_updates);
                    let r = if self.background_lowered {
                        super::in_background(|| m.update(frames, n)).map_err(no_thread)?
                    } else {
                        m.update(frames, n)
                    };
                    self.human_loss = r.map_err(|e| TrainError::Corrections(format!("human-model update: {e}")))?;
                }
            }
        }
        let sums = std::mem::take(&mut self.sums);
        let n = sums.sigma.1;
        let rec = EpisodeRecord {
            step: self.step,
            episode: self.episode,
            episode_return: self.episode_return,
            length: self.episode_len,
            success: s.info.success(),
            distance_m: s.info.distance_m(),
            updates: mean_stats(&sums.updates, sums.update_count),
            intervention_rate: f64::from(sums.interventions) / f64::from(self.episode_len.max(1)),
            interventions_total: self.interventions_total,
            sigma_h: ratio(sums.sigma.0, n),
            sigma_h_at_min: ratio(f64::from(sums.sigma.2), n),
            sigma_h_at_max: ratio(f64::from(sums.sigma.3), n),
            v_ai: ratio(sums.variances.0, n),
            v_h: ratio(sums.variances.1, n),
            lambda: ratio(sums.lambda.0, sums.lambda.1),
            fused_weights: sums.fused.0.iter().map(|w| w / f64::from(sums.fused.1.max(1))).collect(),
            human_loss: self.human_loss,
            steps_per_s: (self.step - self.started.1) as f64 / self.started.0.elapsed().as_secs_f64().max(1e-9),
        };
        if let Some(m) = self.metrics.as_mut() {
            m.episode(&rec)?;
        }
        self.episode += 1;
        self.episode_return = 0.0;
        self.episode_len = 0;
        self.episode_actions.clear();
        Ok(rec)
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
            super::in_background(move || super::checkpoint::save(this, &out)).map_err(no_thread)??;
        } else {
            super::checkpoint::save(self, &out)?;
        }
        self.last_checkpoint = Some(self.step);
        Ok(())
    }

    /// Runs the method's deterministic shared-control policy with the run's
    /// (current, frozen) human for the configured number of evaluation
    /// episodes, on fixed seeds (the same for every method and run).
    ///
    /// # Errors
    /// [`TrainError::EvaluationNonFinite`] when an action of the policy is
    /// NaN or infinite (the simulator would take it as no input).
    pub fn evaluate(&mut self) -> Result<EvalRecord, TrainError> {
        let n = self.cfg.eval_episodes.max(1);
        let mut returns = Vec::with_capacity(n as usize);
        let mut successes = 0u32;
        let mut has_success = false;
        let (mut weight_sum, mut weight_steps) = (0.0, 0u64);
        let opts = RolloutOptions { keep_steps: true, ..RolloutOptions::default() };
        for k in 0..n {
            let seed = EVAL_SEED_BASE + u64::from(k);
            let r = match self.human.as_ref() {
                Some(h) => {
                    let mut p = SourcePolicy(h);
                    rollout(&mut self.eval_env, Driver::Shared(&mut self.agent, Some(&mut p)), seed, opts)
                }
                None => rollout(&mut self.eval_env, Driver::Shared(&mut self.agent, None), seed, opts),
            };
            if let Some(at) = r.non_finite_step {
                return Err(TrainError::EvaluationNonFinite { step: self.step, seed, at });
            }
            for w in r.log.iter().map(|l| f64::from(l.human_weight)).filter(|w| w.is_finite()) {
                weight_sum += w;
                weight_steps += 1;
            }
            if let Some(ok) = r.success {
                has_success = true;
                successes += u32::from(ok);
            }
            returns.push(r.episode_return);
        }
        let nf = f64::from(n);
        let mean = returns.iter().sum::<f64>() / nf;
        let std = (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / nf).sqrt();
        Ok(EvalRecord {
            step: self.step,
            mean_return: mean,
            std_return: std,
            success_rate: has_success.then(|| f64::from(successes) / nf),
            human_weight: (weight_steps > 0).then(|| weight_sum / weight_steps as f64),
        })
    }
}

/// Seeds of the evaluation episodes: `EVAL_SEED_BASE + k`.
pub const EVAL_SEED_BASE: u64 = 1_000_000;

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

#[cfg(test)]
mod tests {
    #![allow(clippy::expect_used, clippy::unwrap_used)]

    use super::keep_rows_up_to;

    #[test]
    fn a_resume_keeps_the_whole_rows_up_to_its_checkpoint() {
        let dir = tempfile::tempdir().expect("tempdir");
        let csv = dir.path().join("eval.csv");
        let header = "step,mean_return,std_return,success_rate";
        std::fs::write(&csv, format!("{header}\n100,1.0,0.5,0.2\n200,2.0,0.5,\n250,3.0\n300,4.0,0.5,0.9\n")).expect("write");
        assert_eq!(keep_rows_up_to(&csv, 250, true).expect("read"), "100,1.0,0.5,0.2\n200,2.0,0.5,\n", "the cut row is left out");
        // Whole is as long as the file's own header (an older build's, say).
        let older = dir.path().join("older.csv");
        std::fs::write(&older, "step,mean_return\n100,1.0\n300,2.0\n").expect("write");
        assert_eq!(keep_rows_up_to(&older, 250, true).expect("read"), "100,1.0\n");
        let jsonl = dir.path().join("metrics.jsonl");
        let row = |step: u64| format!("{{\"kind\":\"episode\",\"record\":{{\"step\":{step}}}}}\n");
        std::fs::write(&jsonl, format!("{}{}{{\"kind\":\"epis\n{}", row(100), row(200), row(300))).expect("write");
        assert_eq!(keep_rows_up_to(&jsonl, 250, false).expect("read"), row(100) + &row(200));
        assert_eq!(keep_rows_up_to(&dir.path().join("none.csv"), 250, true).expect("no file: no rows"), "");
        // A file that cannot be read is an error, not a history of no rows.
        assert!(keep_rows_up_to(dir.path(), 250, true).is_err());
    }
}
