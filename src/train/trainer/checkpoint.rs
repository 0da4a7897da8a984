//! Checkpoints of a training run: everything needed to continue it exactly.
//!
//! `out/checkpoint/` holds the agent's networks, target networks, variance
//! estimator, temperatures and optimiser states (burnpack files), the replay
//! buffer (`replay.bin`), the run's copy of the human model with its
//! optimiser state (`human/`), and `meta.json`: format version, environment fingerprint (observation
//! layout and task), dimensions, method, the full config, counters, RNG
//! states, and the actions of the episode in progress — replayed on a reset
//! environment at resume, which restores its state exactly because the
//! environments are deterministic. The corrections gathered so far are the
//! first `correction_episodes` episodes of the run's `corrections/`
//! dataset: a resume drops any recorded after the checkpoint, re-records the
//! episode in progress, and rebuilds `D_H` from them. A new checkpoint is written to
//! `checkpoint.tmp/` and swapped in by renames, so a crash leaves the last
//! complete one (as `checkpoint/` or `checkpoint.old/`).

use std::path::{Path, PathBuf};

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::{EpisodeInfo, EpisodeSums, EvalRecord, TrainConfig, TrainError, TrainHuman, Trainer, add_interventions, episode_seed};
use crate::env::{Env, observation_layout_hash};
use crate::train::agent::{Agent, AgentState};
use crate::train::human::{HumanModel, HumanModelError};
use crate::train::nets::GaussianActor;
use crate::train::replay::ReplayBuffer;

/// Name of this format.
pub const CHECKPOINT_FORMAT: &str = "una-checkpoint";
/// This build's checkpoint version; a newer major version is refused.
pub const CHECKPOINT_VERSION: (u32, u32) = (2, 0);

/// `meta.json` of a checkpoint.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CheckpointMeta {
    /// [`CHECKPOINT_FORMAT`].
    pub format: String,
    /// `major.minor`.
    pub format_version: String,
    /// The environment's fingerprint (observation layout, task).
    pub env_fingerprint: String,
    /// Observation length.
    pub obs_dim: usize,
    /// Action length.
    pub act_dim: usize,
    /// The run's configuration.
    pub config: TrainConfig,
    /// Environment steps done.
    pub step: u64,
    /// Episodes finished.
    pub episode: u64,
    /// Return of the episode in progress.
    pub episode_return: f64,
    /// Steps of the episode in progress.
    pub episode_len: u32,
    /// Its actions so far, flat.
    pub episode_actions: Vec<f32>,
    /// Sums over the episode in progress.
    pub episode_sums: EpisodeSums,
    /// The trainer's RNG (exploration before learning, sampling).
    pub trainer_rng: ChaCha8Rng,
    /// The agent's RNGs, counters and σ_h scale.
    pub agent: AgentState,
    /// Correction episodes committed.
    pub correction_episodes: u64,
    /// Takeover frames so far.
    pub interventions_total: u64,
    /// The human model's last loss.
    #[serde(deserialize_with = "crate::train::sac::f64_or_nan")]
    pub human_loss: f64,
    /// The last evaluation.
    pub last_eval: Option<EvalRecord>,
    /// `config`'s human model and demonstrations as seen from the run
    /// folder (`config` names them as they were named where the run
    /// started), so that a study folder moved or opened from elsewhere
    /// still finds them ([`locate_inputs`]).
    #[serde(default)]
    pub inputs_from_run: RunInputs,
    /// The probe episodes' state (runs with `--probe-share` > 0 only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub probe: Option<super::ProbeState>,
    /// The updates since the last row of `updates.csv` (none in a
    /// checkpoint of an older build: its resume starts a new window).
    #[serde(default)]
    pub update_window: super::UpdateWindow,
}

/// A run's human model and demonstrations, relative to the run folder.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunInputs {
    /// The human model's folder; none without one, or where it was not
    /// there when the checkpoint was written.
    pub human_model: Option<PathBuf>,
    /// The demonstrations' folder, likewise.
    pub demos: Option<PathBuf>,
}

impl RunInputs {
    /// The inputs of `cfg` seen from the run folder `out`.
    fn of(cfg: &TrainConfig, out: &Path) -> Self {
        let from_out = |p: &Option<PathBuf>| p.as_deref().and_then(|p| relative_path(out, p));
        Self { human_model: from_out(&cfg.human_model), demos: from_out(&cfg.demos) }
    }
}

/// The path that leads from folder `from` to `to` (both existing), from
/// their canonical forms: `../models/human` for `study/runs/x` and
/// `study/models/human`. None where either is missing.
#[must_use]
pub fn relative_path(from: &Path, to: &Path) -> Option<PathBuf> {
    let (from, to) = (std::fs::canonicalize(from).ok()?, std::fs::canonicalize(to).ok()?);
    let (a, b): (Vec<_>, Vec<_>) = (from.components().collect(), to.components().collect());
    let common = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
    let mut path: PathBuf = std::iter::repeat_n(std::path::Component::ParentDir, a.len() - common).collect();
    path.extend(&b[common..]);
    Some(if path.as_os_str().is_empty() { PathBuf::from(".") } else { path })
}

/// Points `cfg`'s human model and demonstrations (named as they were where
/// the run in `run` started, which may not be here) at folders that exist
/// from here: each where the run's checkpoint says it lies relative to the
/// run folder, when it is there (a study folder moved whole, or a run
/// opened from another folder), else as `cfg` names it. A path that is
/// found neither way is left as it is, for its reader to report.
pub fn locate_inputs(run: &Path, cfg: &mut TrainConfig) {
    let Ok(from_run) = locate(run).and_then(|dir| read_meta(&dir)).map(|m| m.inputs_from_run) else { return };
    let pick = |named: &mut Option<PathBuf>, rel: Option<PathBuf>| {
        let (Some(path), Some(rel)) = (named.as_ref(), rel) else { return };
        let found = run.join(rel);
        let same = |a: &Path, b: &Path| matches!((std::fs::canonicalize(a), std::fs::canonicalize(b)), (Ok(x), Ok(y)) if x == y);
        if found.exists() && !same(path, &found) {
            *named = Some(std::fs::canonicalize(&found).unwrap_or(found));
        }
    };
    pick(&mut cfg.human_model, from_run.human_model);
    pick(&mut cfg.demos, from_run.demos);
}

fn ck_err(path: &Path, message: impl Into<String>) -> TrainError {
    TrainError::Checkpoint { path: path.to_owned(), message: message.into() }
}

/// Writes the trainer's checkpoint into `out/checkpoint`.
pub(super) fn save<E: Env + Clone>(t: &mut Trainer<E>, out: &Path) -> Result<(), TrainError>
where
    E::Info: EpisodeInfo,
{
    let tmp = out.join("checkpoint.tmp");
    let final_dir = out.join("checkpoint");
    let old = out.join("checkpoint.old");
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|e| ck_err(&tmp, e.to_string()))?;
    let agent = t.agent.save(&tmp).map_err(|e| ck_err(&tmp, e.to_string()))?;
    if let Some(TrainHuman::Model(m)) = &t.human {
        m.save_training_state(&tmp.join("human")).map_err(|e| ck_err(&tmp, e.to_string()))?;
    }
    let correction_episodes = match t.corrections.as_mut() {
        Some(c) => c.committed().map_err(|e| ck_err(&tmp, format!("corrections: {e}")))?,
        None => 0,
    };
    // Synced like the networks' files (burn-pack syncs each), so that the
    // renames below never leave a checkpoint whose buffer a power loss cut.
    let replay = tmp.join("replay.bin");
    crate::dataset::store::write_atomic(&replay, &t.replay.to_bytes()).map_err(|e| super::dataset_io_err(&replay, e))?;
    let meta = CheckpointMeta {
        format: CHECKPOINT_FORMAT.into(),
        format_version: format!("{}.{}", CHECKPOINT_VERSION.0, CHECKPOINT_VERSION.1),
        env_fingerprint: t.env_fingerprint.clone(),
        obs_dim: t.env.observation_dim(),
        act_dim: t.env.action_dim(),
        config: t.cfg.clone(),
        step: t.step,
        episode: t.episode,
        episode_return: t.episode_return,
        episode_len: t.episode_len,
        episode_actions: t.episode_actions.clone(),
        episode_sums: t.sums.clone(),
        trainer_rng: t.rng.clone(),
        agent,
        correction_episodes,
        interventions_total: t.interventions_total,
        human_loss: t.human_loss,
        last_eval: t.last_eval,
        inputs_from_run: RunInputs::of(&t.cfg, out),
        probe: t.probe.clone(),
        update_window: t.window.clone(),
    };
    let meta_path = tmp.join("meta.json");
    let json = serde_json::to_vec_pretty(&meta).map_err(|e| ck_err(&meta_path, e.to_string()))?;
    crate::dataset::store::write_atomic(&meta_path, &json).map_err(|e| ck_err(&meta_path, e.to_string()))?;
    let _ = std::fs::remove_dir_all(&old);
    if final_dir.exists() {
        std::fs::rename(&final_dir, &old).map_err(|e| ck_err(&final_dir, e.to_string()))?;
    }
    std::fs::rename(&tmp, &final_dir).map_err(|e| ck_err(&final_dir, e.to_string()))?;
    crate::dataset::store::sync_dir(out).map_err(|e| super::dataset_io_err(out, e))?;
    let _ = std::fs::remove_dir_all(&old);
    Ok(())
}

/// The checkpoint folder to load: `checkpoint/`, else `checkpoint.old/`.
pub(super) fn locate(out: &Path) -> Result<PathBuf, TrainError> {
    for name in ["checkpoint", "checkpoint.old"] {
        let p = out.join(name);
        // Anything there is taken (and refused when it is not a regular file).
        if std::fs::symlink_metadata(p.join("meta.json")).is_ok() {
            return Ok(p);
        }
    }
    Err(ck_err(&out.join("checkpoint"), "no checkpoint here (the run has not saved one yet, or this is not a run folder)"))
}

/// The configuration of the run in `out`, from the checkpoint a resume
/// loads.
///
/// # Errors
/// When `out` has no checkpoint, or its metadata cannot be read.
pub fn saved_config(out: &Path) -> Result<TrainConfig, TrainError> {
    Ok(read_meta(&locate(out)?)?.config)
}

/// The run's configuration: its `config.json`, or where that is missing or
/// gone bad, its checkpoint's (the one the evaluation loads, which a resume
/// also trusts over `config.json`).
///
/// # Errors
/// When neither can be read.
pub fn run_config(run: &Path) -> Result<TrainConfig, TrainError> {
    let path = run.join("config.json");
    let read = crate::config::read_text_file(&path)
        .map_err(|e| TrainError::Io { path: path.clone(), message: format!("{e} (is this a run folder?)") })
        .and_then(|text| {
            serde_json::from_str(&text).map_err(|e| TrainError::Io { path: path.clone(), message: format!("not a run configuration: {e}") })
        });
    read.or_else(|e| saved_config(run).map_err(|_| e))
}

/// Whether `out` holds a run's checkpoint: `checkpoint/`, or the
/// `checkpoint.old/` a save cut short between its renames leaves (which a
/// resume takes).
#[must_use]
pub fn holds_a_checkpoint(out: &Path) -> bool {
    ["checkpoint", "checkpoint.old"].iter().any(|c| out.join(c).exists())
}

/// Whether `name` is one of what a training run's folder holds: the run's
/// own files (before its first checkpoint, all a start cut short
/// can have left, with the copy of the human model it started from), its
/// evaluation (`una eval`'s default `eval/`) and the settings
/// and marker `una experiment` keeps with each of its runs.
#[must_use]
pub fn is_run_file(name: &str) -> bool {
    matches!(
        name,
        "config.json"
            | "metrics.csv"
            | "metrics.jsonl"
            | "updates.csv"
            | "eval.csv"
            | "checkpoint"
            | "human"
            | "corrections"
            | "eval"
            | "training.json"
            | "done.json"
            | super::events::EVENTS_FILE
    )
}

/// Reads a checkpoint's metadata, checking its format version.
///
/// # Errors
/// When it is missing, corrupt or newer than this build.
pub fn read_meta(dir: &Path) -> Result<CheckpointMeta, TrainError> {
    let p = dir.join("meta.json");
    let text = crate::config::read_text_file(&p).map_err(|e| ck_err(&p, e.to_string()))?;
    let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| ck_err(&p, format!("corrupt: {e}")))?;
    if value["format"].as_str() != Some(CHECKPOINT_FORMAT) {
        return Err(ck_err(&p, "not a una checkpoint"));
    }
    let version = value["format_version"].as_str().unwrap_or("");
    let major = version
        .split('.')
        .next()
        .and_then(|m| m.parse::<u32>().ok())
        .ok_or_else(|| ck_err(&p, format!("bad format_version '{version}'")))?;
    if major > CHECKPOINT_VERSION.0 {
        return Err(ck_err(
            &p,
            format!("format {version} is newer than this build reads ({}.{})", CHECKPOINT_VERSION.0, CHECKPOINT_VERSION.1),
        ));
    }
    let meta: CheckpointMeta = serde_json::from_value(value).map_err(|e| ck_err(&p, format!("corrupt: {e}")))?;
    // Sizes from a file are checked before anything is built on them.
    let c = &meta.config;
    let components = if c.method == crate::train::Method::UnaSac { c.shared.components } else { 1 };
    crate::train::sizes::check_saved_sizes(
        c.sac.hidden,
        c.sac.batch_size,
        components,
        c.sac.replay_capacity,
        crate::train::sizes::memory_total_bytes(),
    )
    .map_err(|m| ck_err(&p, format!("config: {m}")))?;
    if !(1..=4096).contains(&meta.obs_dim) || !(1..=64).contains(&meta.act_dim) {
        return Err(ck_err(&p, format!("obs_dim {} / act_dim {}: outside 1 … 4096 / 1 … 64", meta.obs_dim, meta.act_dim)));
    }
    Ok(meta)
}

/// What differs between the checkpoint's configuration and this run's, as
/// `field: VALUE in the checkpoint, VALUE here` for up to three fields
/// (nested ones by their path, as in `config.json`).
fn config_differences(checkpoint: &TrainConfig, here: &TrainConfig) -> String {
    fn walk(path: &str, a: &serde_json::Value, b: &serde_json::Value, out: &mut Vec<String>) {
        match (a, b) {
            (serde_json::Value::Object(x), serde_json::Value::Object(y)) => {
                let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
                keys.sort();
                keys.dedup();
                for k in keys {
                    let null = serde_json::Value::Null;
                    let sub = if path.is_empty() { k.clone() } else { format!("{path}.{k}") };
                    walk(&sub, x.get(k).unwrap_or(&null), y.get(k).unwrap_or(&null), out);
                }
            }
            _ if a != b => out.push(format!("{path}: {a} in the checkpoint, {b} here")),
            _ => {}
        }
    }
    let (Ok(a), Ok(b)) = (serde_json::to_value(checkpoint), serde_json::to_value(here)) else {
        return "(the configurations cannot be compared)".to_owned();
    };
    let mut out = Vec::new();
    walk("", &a, &b, &mut out);
    let more = out.len().saturating_sub(3);
    out.truncate(3);
    if more > 0 {
        out.push(format!("and {more} more"));
    }
    out.join("; ")
}

/// Loads the checkpoint of `out` into a freshly built trainer; returns its step.
pub(super) fn load<E: Env + Clone>(t: &mut Trainer<E>, out: &Path, device: &burn::tensor::Device) -> Result<u64, TrainError>
where
    E::Info: EpisodeInfo,
{
    let dir = locate(out)?;
    let meta = read_meta(&dir)?;
    let mismatch = |what: String| ck_err(&dir, format!("does not match this run: {what}"));
    if meta.env_fingerprint != t.env_fingerprint {
        return Err(mismatch(format!("environment {} here, {} in the checkpoint", t.env_fingerprint, meta.env_fingerprint)));
    }
    if (meta.obs_dim, meta.act_dim) != (t.env.observation_dim(), t.env.action_dim()) {
        return Err(mismatch(format!("dimensions {}/{} in the checkpoint", meta.obs_dim, meta.act_dim)));
    }
    let mut same = meta.config.clone();
    same.steps = t.cfg.steps;
    // Where the human model and the demonstrations were read from is not
    // part of the run (it trains its own copy of the model, in the
    // checkpoint): a moved experiment folder resumes. Whether it has them
    // must still match.
    if same.human_model.is_some() == t.cfg.human_model.is_some() {
        same.human_model.clone_from(&t.cfg.human_model);
    }
    if same.demos.is_some() == t.cfg.demos.is_some() {
        same.demos.clone_from(&t.cfg.demos);
    }
    if same != t.cfg {
        return Err(mismatch(format!("the configuration differs: {}", config_differences(&same, &t.cfg))));
    }
    if meta.step > t.cfg.steps {
        return Err(mismatch(format!("the checkpoint is at step {}, beyond --steps {}", meta.step, t.cfg.steps)));
    }
    t.agent.load(&dir, meta.agent.clone()).map_err(|e| ck_err(&dir, e.to_string()))?;
    let replay_path = dir.join("replay.bin");
    let bytes = std::fs::read(&replay_path).map_err(|e| ck_err(&replay_path, e.to_string()))?;
    t.replay =
        ReplayBuffer::from_bytes(&bytes, t.replay.dims(), t.cfg.sac.replay_capacity).map_err(|e| ck_err(&replay_path, e.to_string()))?;
    if let Some(TrainHuman::Model(_)) = &t.human {
        let h = HumanModel::load_training_state(&dir.join("human"), &format!("{:016x}", observation_layout_hash()), device)
            .map_err(|e| ck_err(&dir, e.to_string()))?;
        t.human = Some(TrainHuman::Model(Box::new(h)));
    }
    if let Some(c) = t.corrections.as_ref() {
        let frames = c.interventions(meta.correction_episodes).map_err(|e| ck_err(&dir, format!("corrections: {e}")))?;
        add_interventions(&mut t.human_frames, &frames);
    }
    t.rng = meta.trainer_rng;
    t.step = meta.step;
    t.episode = meta.episode;
    t.episode_return = meta.episode_return;
    t.episode_len = meta.episode_len;
    t.sums = meta.episode_sums;
    t.interventions_total = meta.interventions_total;
    t.human_loss = meta.human_loss;
    t.last_eval = meta.last_eval;
    t.probe = meta.probe.or(t.probe.take());
    t.window = meta.update_window;
    let probing = t.probing();
    // Restore the environment (and the corrector, and the recording of the
    // episode) mid-episode by replaying the episode's actions.
    let a = t.env.action_dim().max(1);
    let seed = episode_seed(t.cfg.seed, t.episode);
    t.obs = t.env.reset(seed);
    let mut hook = if probing { None } else { t.corrections.as_mut() };
    if let Some(c) = hook.as_mut() {
        c.begin(&mut t.env, seed).map_err(|e| ck_err(&dir, format!("corrections: {e}")))?;
    }
    for (i, action) in meta.episode_actions.chunks(a).enumerate() {
        if let Some(c) = hook.as_mut() {
            let _ = c.correct(&mut t.env, &t.obs, action);
        }
        let s = t.env.step(action);
        if let Some(c) = hook.as_mut() {
            let who = t.sums.steps.get(i).copied().unwrap_or_default();
            c.record(t.obs.clone(), &s, who).map_err(|e| ck_err(&dir, format!("corrections: {e}")))?;
        }
        t.obs = s.obs;
    }
    t.human_action = t.human.as_ref().map(|h| crate::train::agent::HumanSource::actions(h, &t.obs, 1));
    t.episode_actions = meta.episode_actions;
    t.last_checkpoint = Some(meta.step);
    Ok(meta.step)
}

/// How many correction episodes the checkpoint of the run in `out` knows
/// (open the run's corrections dataset keeping that many before resuming).
///
/// # Errors
/// When there is no readable checkpoint.
pub fn corrections_in_checkpoint(out: &Path) -> Result<u64, TrainError> {
    let dir = locate(out)?;
    Ok(read_meta(&dir)?.correction_episodes)
}

/// The trained agent of the run in `out` (for evaluation), with the run's
/// metadata. `env_fingerprint` must match the run's environment.
///
/// # Errors
/// When there is no readable checkpoint or it is for another environment.
pub fn load_agent(out: &Path, env_fingerprint: &str, device: &burn::tensor::Device) -> Result<(Agent, CheckpointMeta), TrainError> {
    let dir = locate(out)?;
    let meta = read_meta(&dir)?;
    if meta.env_fingerprint != env_fingerprint {
        return Err(ck_err(
            &dir,
            format!("was trained on {}, not on {env_fingerprint} (another scenario, observation layout or task)", meta.env_fingerprint),
        ));
    }
    let c = &meta.config;
    c.shared.check_trust(c.method).map_err(|e| ck_err(&dir.join("meta.json"), e.to_string()))?;
    let mut agent = Agent::with_method(c.method, meta.obs_dim, meta.act_dim, c.sac.clone(), c.shared.clone(), c.seed, device);
    agent.load(&dir, meta.agent.clone()).map_err(|e| ck_err(&dir, e.to_string()))?;
    Ok((agent, meta))
}

/// The reference policy of Eq. 46 from `path`: another human model's
/// network (a folder with a human model's `meta.json`), or the actor of a
/// driving run (`runs/X`) whose actor is one Gaussian on the plain
/// observation (`sac`, `una-k1`, `ula-sac`; not a mixture, nor `hil-sac` or
/// `rpl-sac`, whose actors also read the human's action).
///
/// # Errors
/// When `path` is neither, or its observation layout differs from this build's.
pub fn reference_policy(
    path: &Path,
    observation_layout_hash: &str,
    device: &burn::tensor::Device,
) -> Result<GaussianActor, HumanModelError> {
    let err = |m: String| HumanModelError::File { path: path.to_owned(), message: m };
    let human_meta = path.join("meta.json");
    if human_meta.is_file() {
        return Ok(HumanModel::load(path, observation_layout_hash, device)?.network().clone());
    }
    let dir = locate(path).map_err(|_| err("neither a human model (no meta.json) nor a training run (no checkpoint)".into()))?;
    let meta = read_meta(&dir).map_err(|e| err(e.to_string()))?;
    if !meta.env_fingerprint.contains(&format!(":obs-{observation_layout_hash}:")) {
        return Err(err(format!(
            "was trained on {}, not on this build's observation layout {observation_layout_hash}",
            meta.env_fingerprint
        )));
    }
    let (agent, _) = load_agent(path, &meta.env_fingerprint, device).map_err(|e| err(e.to_string()))?;
    if agent.state_dim() != meta.obs_dim {
        return Err(err(format!("{}'s actor also reads the human's action; it cannot stand for the human", meta.config.method)));
    }
    agent.actor().to_gaussian().ok_or_else(|| err(format!("{}'s actor is a mixture of components, not one Gaussian", meta.config.method)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_relative_path_leads_from_one_folder_to_the_other() {
        let dir = tempfile::tempdir().expect("tempdir");
        for d in ["study/runs/x", "study/models/human"] {
            std::fs::create_dir_all(dir.path().join(d)).expect("mkdir");
        }
        let (run, human) = (dir.path().join("study/runs/x"), dir.path().join("study/models/human"));
        let rel = relative_path(&run, &human).expect("both exist");
        assert_eq!(rel, Path::new("../../models/human"));
        assert_eq!(run.join(&rel).canonicalize().ok(), human.canonicalize().ok());
        assert_eq!(relative_path(&run, &run.join("human")), None, "a folder that is not there");
        assert_eq!(relative_path(&run, &run), Some(PathBuf::from(".")));
        std::fs::create_dir_all(run.join("inside")).expect("mkdir");
        assert_eq!(relative_path(&run, &run.join("inside")), Some(PathBuf::from("inside")));
    }
}
