//! The human model π_φ (SPEC.md "Human model", Eq. 45–47): an MLP of the
//! actor's shape whose output `tanh(mean)` is the human's action, fitted by
//! minimising `E‖a_h − π_φ(s)‖²` on demonstrations, and updated
//! incrementally with new frames (online corrections). The frames it is
//! fitted on are read in `data.rs`.

mod data;
#[cfg(test)]
mod tests;

use std::collections::BTreeMap;
use std::path::Path;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor, TensorData};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

pub use self::data::{Demonstrations, HumanFrames, read_demonstrations};
use super::nets::GaussianActor;
use crate::drivers::Policy;

/// Name of the model format.
pub const HUMAN_MODEL_FORMAT: &str = "una-human-model";
/// This build's version; a newer major version is refused.
pub const HUMAN_MODEL_VERSION: (u32, u32) = (1, 0);

/// Fitting hyper-parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HumanFitConfig {
    /// Hidden units per layer (two layers), as the actor.
    pub hidden: usize,
    /// Adam learning rate.
    pub learning_rate: f64,
    /// Mini-batch size.
    pub batch_size: usize,
    /// Most epochs over the training split.
    pub max_epochs: usize,
    /// Stop after this many epochs without a better validation loss.
    pub patience: usize,
    /// Every this-many-th episode goes to the validation split.
    pub validation_every: usize,
    /// Seed of the initialisation and the shuffles.
    pub seed: u64,
    /// Observation entries the model does not see (set to 0). By default the
    /// previous longitudinal action: a model that may copy the last pedal
    /// value learns to (pedal inputs are smooth), and then its own throttle
    /// feeds back into itself and the speed runs away — the causal confusion
    /// of imitation (de Haan et al. 2019). Measured on `t1-straight`: with it
    /// visible the fitted model succeeded in 11 of 20 episodes, masked in 20
    /// of 20; masking the previous steering as well made lateral control
    /// worse (1 of 20), since it stands for the driver's steering state.
    pub masked_inputs: Vec<String>,
}

impl Default for HumanFitConfig {
    fn default() -> Self {
        Self {
            hidden: 256,
            learning_rate: 1e-3,
            batch_size: 256,
            max_epochs: 60,
            patience: 8,
            validation_every: 5,
            seed: 1,
            masked_inputs: vec!["previous_longitudinal".into()],
        }
    }
}

/// Where [`HumanModel::save`] writes new weights before its commit.
const NEXT_WEIGHTS: &str = "model.next.bpk";

/// Finishes a save of a model in `dir` that a crash cut short after its
/// commit: where `meta.json`'s CRC-32 is `model.next.bpk`'s, that file is
/// renamed over `model.bpk`. Nothing to do otherwise.
fn finish_save(dir: &Path) -> Result<(), HumanModelError> {
    let next = dir.join(NEXT_WEIGHTS);
    let err = |e: &dyn std::fmt::Display| HumanModelError::File { path: next.clone(), message: e.to_string() };
    let Ok(weights) = std::fs::read(&next) else { return Ok(()) };
    let crc = crate::config::read_text_file(&dir.join("meta.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|m| m["model_crc32"].as_u64());
    if crc == Some(u64::from(crc32fast::hash(&weights))) {
        std::fs::rename(&next, dir.join("model.bpk")).map_err(|e| err(&e))?;
        crate::dataset::store::sync_dir(dir).map_err(|e| err(&e))?;
    }
    Ok(())
}

/// `meta.json` of a saved human model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HumanModelMeta {
    /// [`HUMAN_MODEL_FORMAT`].
    pub format: String,
    /// `major.minor`.
    pub format_version: String,
    /// Observation-layout hash (hex) of the data it was fitted on.
    pub observation_layout_hash: String,
    /// Observation length.
    pub obs_dim: usize,
    /// Indices of the observation entries set to 0 before the network.
    pub masked_indices: Vec<usize>,
    /// Action length (2).
    pub act_dim: usize,
    /// Drivers it was fitted on.
    pub drivers: Vec<String>,
    /// The fitting configuration.
    pub config: HumanFitConfig,
    /// Final validation loss (mean squared action error); NaN for a model
    /// that was never fitted (written as `null`).
    #[serde(deserialize_with = "nan_if_null")]
    pub validation_loss: f64,
    /// Validation loss per driver.
    pub validation_loss_per_driver: BTreeMap<String, f64>,
    /// Frames it was trained on, including later updates.
    pub frames_seen: u64,
    /// Where the network started (Eq. 46): `None` for a freshly initialised
    /// actor, else the reference policy it was copied from.
    #[serde(default)]
    pub reference: Option<String>,
    /// CRC-32 of the `model.bpk` saved with this metadata. The two files
    /// are written one after the other, so a save cut short between them
    /// (a refit killed) would pair new weights with the old metadata; the
    /// load sees the mismatch instead. `None` in models saved before it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model_crc32: Option<u32>,
}

/// A number that JSON holds as `null` where it was NaN (serde_json writes
/// NaN so).
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Why a human model could not be fitted, saved or loaded.
#[derive(Debug, thiserror::Error)]
pub enum HumanModelError {
    /// A file problem.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A loss became NaN or infinite.
    #[error("the human-model loss became {0}")]
    NonFinite(f64),
}

/// The learned human.
#[derive(Clone)]
pub struct HumanModel {
    net: GaussianActor,
    input_mask: Tensor<2>,
    opt: ModuleOptimizer,
    device: Device,
    obs_dim: usize,
    /// The model's metadata.
    pub meta: HumanModelMeta,
    rng: ChaCha8Rng,
}

impl std::fmt::Debug for HumanModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HumanModel").field("meta", &self.meta).finish_non_exhaustive()
    }
}

fn matrix(v: &[f32], rows: usize, cols: usize, device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v.to_vec(), [rows, cols]), device)
}

impl HumanModel {
    /// A model initialised from a fresh actor (Eq. 46's default reference
    /// policy). `observation_names` resolve [`HumanFitConfig::masked_inputs`].
    #[must_use]
    pub fn new(obs_dim: usize, observation_names: &[String], observation_layout_hash: &str, cfg: HumanFitConfig, device: &Device) -> Self {
        let masked_indices: Vec<usize> =
            observation_names.iter().enumerate().filter(|(_, n)| cfg.masked_inputs.contains(n)).map(|(i, _)| i).collect();
        Self::with_mask(obs_dim, masked_indices, observation_layout_hash, cfg, device)
    }

    fn with_mask(obs_dim: usize, masked_indices: Vec<usize>, observation_layout_hash: &str, cfg: HumanFitConfig, device: &Device) -> Self {
        let mask: Vec<f32> = (0..obs_dim).map(|i| if masked_indices.contains(&i) { 0.0 } else { 1.0 }).collect();
        let input_mask = matrix(&mask, 1, obs_dim, device);
        let net = super::device::seeded(device, cfg.seed, || GaussianActor::new(obs_dim, 2, cfg.hidden, device));
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        rng.set_stream(5);
        Self {
            net,
            input_mask,
            opt: AdamConfig::new().with_epsilon(1e-8).init(),
            device: device.clone(),
            obs_dim,
            meta: HumanModelMeta {
                format: HUMAN_MODEL_FORMAT.into(),
                format_version: format!("{}.{}", HUMAN_MODEL_VERSION.0, HUMAN_MODEL_VERSION.1),
                observation_layout_hash: observation_layout_hash.to_owned(),
                obs_dim,
                masked_indices,
                act_dim: 2,
                drivers: Vec::new(),
                config: cfg,
                validation_loss: f64::NAN,
                validation_loss_per_driver: BTreeMap::new(),
                frames_seen: 0,
                reference: None,
                model_crc32: None,
            },
            rng,
        }
    }

    /// Starts the network from a reference policy (Eq. 46) instead of the
    /// fresh actor; `source` names it in the metadata. The hidden size
    /// becomes the reference's.
    ///
    /// # Errors
    /// When the reference does not map this model's observation to two actions.
    pub fn init_from(&mut self, reference: GaussianActor, source: &str) -> Result<(), HumanModelError> {
        let (inputs, hidden, actions) = reference.shape();
        if inputs != self.obs_dim || actions != 2 {
            return Err(HumanModelError::File {
                path: source.into(),
                message: format!(
                    "the reference policy maps {inputs} inputs to {actions} actions; the human model maps the {}-entry observation to 2",
                    self.obs_dim
                ),
            });
        }
        self.net = reference;
        self.meta.config.hidden = hidden;
        self.meta.reference = Some(source.to_owned());
        Ok(())
    }

    /// The network (the policy `π_φ`).
    #[must_use]
    pub fn network(&self) -> &GaussianActor {
        &self.net
    }

    fn input(&self, obs: &[f32], rows: usize) -> Tensor<2> {
        matrix(obs, rows, self.obs_dim, &self.device).mul(self.input_mask.clone())
    }

    /// The model's actions for a batch of observations, `[rows, 2]` flat.
    #[must_use]
    pub fn predict(&self, obs: &[f32], rows: usize) -> Vec<f32> {
        // On the plain device (no autodiff graph is recorded).
        let (mean, _) = self.net.valid().forward(self.input(obs, rows).inner());
        mean.tanh().detach().into_data().try_to_vec::<f32>().unwrap_or_else(|_| vec![0.0; 2 * rows])
    }

    /// Mean squared action error on `frames`, overall and per driver index.
    #[must_use]
    pub fn evaluate(&self, frames: &HumanFrames) -> (f64, BTreeMap<usize, f64>) {
        let mut sums: BTreeMap<usize, (f64, usize)> = BTreeMap::new();
        let n = frames.len();
        let chunk = 4096;
        let mut start = 0;
        while start < n {
            let rows = chunk.min(n - start);
            let pred = self.predict(&frames.obs[start * self.obs_dim..(start + rows) * self.obs_dim], rows);
            for r in 0..rows {
                let i = start + r;
                let e: f64 = (0..2).map(|k| f64::from(pred[2 * r + k] - frames.action[2 * i + k]).powi(2)).sum();
                let s = sums.entry(frames.driver[i]).or_insert((0.0, 0));
                s.0 += e / 2.0;
                s.1 += 1;
            }
            start += rows;
        }
        let total: f64 = sums.values().map(|s| s.0).sum();
        let count: usize = sums.values().map(|s| s.1).sum();
        (total / count.max(1) as f64, sums.into_iter().map(|(d, (s, c))| (d, s / c.max(1) as f64)).collect())
    }

    /// `steps` gradient steps of Eq. 47 on mini-batches drawn from `frames`.
    /// This is the incremental update the online-correction loop calls.
    ///
    /// # Errors
    /// [`HumanModelError::NonFinite`] when the loss diverges (the model is
    /// then left as before that step).
    pub fn update(&mut self, frames: &HumanFrames, steps: usize) -> Result<f64, HumanModelError> {
        let b = self.meta.config.batch_size.min(frames.len()).max(1);
        let mut last = 0.0;
        let (mut obs, mut act) = (Vec::with_capacity(b * self.obs_dim), Vec::with_capacity(2 * b));
        for _ in 0..steps {
            obs.clear();
            act.clear();
            for _ in 0..b {
                let i = self.rng.random_range(0..frames.len());
                obs.extend_from_slice(&frames.obs[i * self.obs_dim..(i + 1) * self.obs_dim]);
                act.extend_from_slice(&frames.action[2 * i..2 * i + 2]);
            }
            last = self.gradient_step(&obs, &act, b)?;
        }
        self.meta.frames_seen += (steps * b) as u64;
        Ok(last)
    }

    fn gradient_step(&mut self, obs: &[f32], act: &[f32], rows: usize) -> Result<f64, HumanModelError> {
        let (mean, _) = self.net.forward(self.input(obs, rows));
        let loss = mean.tanh().sub(matrix(act, rows, 2, &self.device)).square().mean();
        let v = f64::from(loss.clone().detach().into_data().try_to_vec::<f32>().ok().and_then(|v| v.first().copied()).unwrap_or(f32::NAN));
        if !v.is_finite() {
            return Err(HumanModelError::NonFinite(v));
        }
        let grads = GradientsParams::from_grads(loss.backward(), &self.net);
        self.net = self.opt.step(self.meta.config.learning_rate, self.net.clone(), grads);
        Ok(v)
    }

    /// Fits on demonstrations with early stopping on the validation loss;
    /// keeps the best epoch's weights. Reports `(epoch, train, validation)`
    /// after every epoch.
    ///
    /// # Errors
    /// When the loss diverges.
    pub fn fit(&mut self, demos: &Demonstrations, mut progress: impl FnMut(usize, f64, f64)) -> Result<(), HumanModelError> {
        let cfg = self.meta.config.clone();
        let val = if demos.validation.is_empty() { &demos.train } else { &demos.validation };
        let mut order: Vec<usize> = (0..demos.train.len()).collect();
        let mut best = (f64::INFINITY, self.net.clone(), 0usize);
        let b = cfg.batch_size.max(1);
        let (mut obs, mut act) = (Vec::new(), Vec::new());
        for epoch in 0..cfg.max_epochs {
            order.shuffle(&mut self.rng);
            let mut train_loss = 0.0;
            let mut batches = 0;
            for chunk in order.chunks(b) {
                obs.clear();
                act.clear();
                for &i in chunk {
                    obs.extend_from_slice(&demos.train.obs[i * self.obs_dim..(i + 1) * self.obs_dim]);
                    act.extend_from_slice(&demos.train.action[2 * i..2 * i + 2]);
                }
                train_loss += self.gradient_step(&obs, &act, chunk.len())?;
                batches += 1;
            }
            self.meta.frames_seen += demos.train.len() as u64;
            let (v, _) = self.evaluate(val);
            progress(epoch, train_loss / f64::from(batches.max(1)), v);
            if v < best.0 {
                best = (v, self.net.clone(), epoch);
            } else if epoch - best.2 >= cfg.patience {
                break;
            }
        }
        self.net = best.1;
        let (v, per) = self.evaluate(val);
        self.meta.validation_loss = v;
        self.meta.validation_loss_per_driver =
            per.into_iter().map(|(d, l)| (demos.drivers.get(d).cloned().unwrap_or_default(), l)).collect();
        self.meta.drivers.clone_from(&demos.drivers);
        Ok(())
    }

    /// Saves `model.bpk` and `meta.json` into `dir`. A model already there
    /// (a refit) stays whole until the new one is: the new weights go to
    /// `model.next.bpk` first, `meta.json` (with their CRC-32) is replaced
    /// atomically, the commit point, and only then are they renamed over
    /// `model.bpk`. [`HumanModel::load`] takes `model.next.bpk` where a save
    /// was cut short after its commit.
    ///
    /// # Errors
    /// When the files cannot be written.
    pub fn save(&self, dir: &Path) -> Result<(), HumanModelError> {
        let err = |p: &Path, m: String| HumanModelError::File { path: p.to_owned(), message: m };
        std::fs::create_dir_all(dir).map_err(|e| err(dir, e.to_string()))?;
        let (model, next) = (dir.join("model.bpk"), dir.join(NEXT_WEIGHTS));
        // An earlier save cut short after its commit is finished first:
        // its weights are the model until this one's commit.
        finish_save(dir)?;
        self.net.clone().save_file(&next).map_err(|e| err(&next, e.to_string()))?;
        let weights = std::fs::read(&next).map_err(|e| err(&next, e.to_string()))?;
        std::fs::File::open(&next).and_then(|f| f.sync_all()).map_err(|e| err(&next, e.to_string()))?;
        let meta = dir.join("meta.json");
        let saved = HumanModelMeta { model_crc32: Some(crc32fast::hash(&weights)), ..self.meta.clone() };
        let json = serde_json::to_vec_pretty(&saved).map_err(|e| err(&meta, e.to_string()))?;
        crate::dataset::store::write_atomic(&meta, &json).map_err(|e| err(&meta, e.to_string()))?;
        std::fs::rename(&next, &model).map_err(|e| err(&model, e.to_string()))?;
        crate::dataset::store::sync_dir(dir).map_err(|e| err(dir, e.to_string()))
    }

    /// Loads a saved model, refusing one fitted on another observation layout.
    ///
    /// # Errors
    /// When files are missing or corrupt, the version is newer, or the layout differs.
    pub fn load(dir: &Path, observation_layout_hash: &str, device: &Device) -> Result<Self, HumanModelError> {
        let meta_path = dir.join("meta.json");
        let err = |p: &Path, m: String| HumanModelError::File { path: p.to_owned(), message: m };
        // Anything there is read (and refused when it is not a regular file).
        if std::fs::symlink_metadata(&meta_path).is_err() {
            let what =
                if dir.is_dir() { "not a human model (no meta.json; make one with `una fit-human`)" } else { "no such human model folder" };
            return Err(err(dir, what.into()));
        }
        let text = crate::config::read_text_file(&meta_path).map_err(|e| err(&meta_path, e.to_string()))?;
        let meta: HumanModelMeta = serde_json::from_str(&text).map_err(|e| err(&meta_path, format!("corrupt: {e}")))?;
        if meta.format != HUMAN_MODEL_FORMAT {
            return Err(err(&meta_path, "not a una human model".into()));
        }
        let major = meta.format_version.split('.').next().and_then(|m| m.parse::<u32>().ok()).unwrap_or(u32::MAX);
        if major > HUMAN_MODEL_VERSION.0 {
            return Err(err(&meta_path, format!("format {} is newer than this build reads", meta.format_version)));
        }
        if meta.observation_layout_hash != observation_layout_hash {
            return Err(err(
                &meta_path,
                format!("fitted on observation layout {}, this build uses {observation_layout_hash}", meta.observation_layout_hash),
            ));
        }
        // Sizes from the file are checked before anything is built on them.
        let driving = observation_layout_hash == format!("{:016x}", crate::env::observation_layout_hash());
        let obs_dim = meta.obs_dim;
        let fits = if driving { obs_dim == crate::env::observation::OBS_DIM } else { (1..=4096).contains(&obs_dim) };
        if !fits || meta.act_dim != 2 {
            let layout =
                if driving { format!("this layout has {} / 2", crate::env::observation::OBS_DIM) } else { "1 … 4096 / 2".to_owned() };
            return Err(err(&meta_path, format!("obs_dim {obs_dim} / act_dim {}: {layout}", meta.act_dim)));
        }
        if let Some(i) = meta.masked_indices.iter().find(|i| **i >= obs_dim) {
            return Err(err(&meta_path, format!("masked index {i} is past the observation's {obs_dim} entries")));
        }
        super::sizes::check_saved_sizes(meta.config.hidden, meta.config.batch_size, 1, 1, super::sizes::memory_total_bytes())
            .map_err(|m| err(&meta_path, format!("config: {m}")))?;
        let mut m = Self::with_mask(meta.obs_dim, meta.masked_indices.clone(), observation_layout_hash, meta.config.clone(), device);
        let model = dir.join("model.bpk");
        // The weights are read once: the bytes checked against meta.json's
        // CRC are the bytes loaded (a model saved before the CRC is loaded
        // from its file).
        m.net = match meta.model_crc32 {
            Some(crc) => {
                // A save cut short after its commit: its weights are whole
                // beside the old ones (or alone, for a first save).
                let weights = match (std::fs::read(&model), std::fs::read(dir.join(NEXT_WEIGHTS))) {
                    (Ok(w), Ok(next)) if crc32fast::hash(&w) != crc && crc32fast::hash(&next) == crc => next,
                    (Ok(w), _) => w,
                    (Err(_), Ok(next)) if crc32fast::hash(&next) == crc => next,
                    (Err(e), _) => return Err(err(&model, e.to_string())),
                };
                if crc32fast::hash(&weights) != crc {
                    return Err(err(
                        &model,
                        "is not the one meta.json was saved with (a save was cut short between the two): fit the model again".into(),
                    ));
                }
                let record = burn::store::ModuleRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(weights))
                    .map_err(|e| err(&model, e.to_string()))?;
                m.net.clone().try_load_record(record)
            }
            None => m.net.clone().try_load_file(&model),
        }
        .map_err(|e| err(&model, e.to_string()))?;
        let bad = super::nets::non_finite_parameters(&m.net);
        if bad > 0 {
            return Err(err(&model, format!("holds {bad} NaN or infinite parameter value(s)")));
        }
        m.meta = meta;
        Ok(m)
    }
}

impl super::agent::HumanSource for HumanModel {
    fn actions(&self, obs: &[f32], rows: usize) -> Vec<f32> {
        self.predict(obs, rows)
    }

    fn owned_copy(&self) -> Option<Box<dyn super::agent::HumanSource + Send>> {
        Some(Box::new(self.clone()))
    }
}

/// The optimiser and RNG of a human model inside a training checkpoint.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct HumanTrainingState {
    rng: ChaCha8Rng,
}

impl HumanModel {
    /// Saves the model with its optimiser state and RNG (a training run's
    /// copy inside a checkpoint), so that further updates continue exactly.
    ///
    /// # Errors
    /// When the files cannot be written.
    pub fn save_training_state(&self, dir: &Path) -> Result<(), HumanModelError> {
        self.save(dir)?;
        let err = |p: &Path, m: String| HumanModelError::File { path: p.to_owned(), message: m };
        let opt = dir.join("opt.bpk");
        self.opt.save(&opt).map_err(|e| err(&opt, e.to_string()))?;
        let state = dir.join("state.json");
        let json = serde_json::to_vec(&HumanTrainingState { rng: self.rng.clone() }).map_err(|e| err(&state, e.to_string()))?;
        crate::dataset::store::write_atomic(&state, &json).map_err(|e| err(&state, e.to_string()))
    }

    /// Loads what [`HumanModel::save_training_state`] wrote.
    ///
    /// # Errors
    /// As [`HumanModel::load`], and when the optimiser state or RNG is missing.
    pub fn load_training_state(dir: &Path, observation_layout_hash: &str, device: &Device) -> Result<Self, HumanModelError> {
        let mut m = Self::load(dir, observation_layout_hash, device)?;
        let err = |p: &Path, m: String| HumanModelError::File { path: p.to_owned(), message: m };
        let opt = dir.join("opt.bpk");
        m.opt = AdamConfig::new().with_epsilon(1e-8).init().load(&opt).map_err(|e| err(&opt, e.to_string()))?;
        let state = dir.join("state.json");
        let text = crate::config::read_text_file(&state).map_err(|e| err(&state, e.to_string()))?;
        let s: HumanTrainingState = serde_json::from_str(&text).map_err(|e| err(&state, format!("corrupt: {e}")))?;
        m.rng = s.rng;
        Ok(m)
    }
}

/// A human model as a driver.
impl Policy for HumanModel {
    fn reset(&mut self, _seed: u64) {}

    fn act(&mut self, obs: &[f32]) -> [f32; 2] {
        let a = self.predict(obs, 1);
        [a.first().copied().unwrap_or(0.0), a.get(1).copied().unwrap_or(0.0)]
    }
}
