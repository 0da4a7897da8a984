//! The frames a human model is fitted on: the demonstrations' observations
//! and actions by driver, read from a dataset with a validation split.

use std::collections::BTreeMap;
use std::path::Path;

use crate::dataset::{DatasetError, Store};

/// Frames for fitting: observations and the human's actions, flat.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HumanFrames {
    /// `[n, obs_dim]`.
    pub obs: Vec<f32>,
    /// `[n, 2]`.
    pub action: Vec<f32>,
    /// Driver of each frame (index into the driver list).
    pub driver: Vec<usize>,
}

impl HumanFrames {
    /// Frames held.
    #[must_use]
    pub fn len(&self) -> usize {
        self.driver.len()
    }

    /// Whether none are held.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.driver.is_empty()
    }

    fn push_from(&mut self, other: &Self, i: usize, obs_dim: usize) {
        self.obs.extend_from_slice(&other.obs[i * obs_dim..(i + 1) * obs_dim]);
        self.action.extend_from_slice(&other.action[2 * i..2 * i + 2]);
        self.driver.push(other.driver[i]);
    }
}

/// Demonstrations read from a dataset, split by episode.
#[derive(Debug, Clone, Default)]
pub struct Demonstrations {
    /// Observation length.
    pub obs_dim: usize,
    /// The dataset's observation-layout hash (hex).
    pub observation_layout_hash: String,
    /// Names of the observation entries.
    pub observation_names: Vec<String>,
    /// Drivers, in index order.
    pub drivers: Vec<String>,
    /// Training frames.
    pub train: HumanFrames,
    /// Validation frames.
    pub validation: HumanFrames,
    /// What the dataset held as these frames were read.
    pub version: crate::dataset::DatasetVersion,
}

/// Reads the human frames (`action.human`, where the human was in control)
/// of the given drivers (all when empty) from the committed episodes of
/// a dataset (read without a lock), putting every
/// `validation_every`-th episode of each driver into the validation split.
///
/// # Errors
/// When the dataset cannot be opened or read, or holds no matching frame.
pub fn read_demonstrations(path: &Path, drivers: &[String], validation_every: usize) -> Result<Demonstrations, DatasetError> {
    let mut store = Store::open_read(path)?;
    // Episode files the log lost would be left out without a word. (One
    // that a recording committed between the two looks, read again.)
    let mut left = store.leftovers();
    if !left.unindexed.is_empty() {
        store = Store::open_read(path)?;
        left = store.leftovers();
    }
    if let Some(first) = left.unindexed.first() {
        return Err(DatasetError::Unindexed { root: path.to_owned(), count: left.unindexed.len(), first: first.clone() });
    }
    let obs_dim = store
        .info()
        .features
        .get("observation.state")
        .and_then(|f| f.shape.first().copied())
        .and_then(|d| usize::try_from(d).ok())
        .unwrap_or(0);
    let observation_names = store.info().features.get("observation.state").and_then(|f| f.names.clone()).unwrap_or_default();
    let mut out = Demonstrations {
        obs_dim,
        observation_layout_hash: store.info().una.observation_layout_hash.clone(),
        observation_names,
        version: store.version(),
        ..Demonstrations::default()
    };
    // A driver named that the dataset has no episode of is a typo or the
    // wrong dataset: said, rather than fitting on the others.
    let recorded: std::collections::BTreeSet<&str> = store.episodes().iter().map(|e| e.driver.as_str()).collect();
    if let Some(missing) = drivers.iter().find(|d| !recorded.contains(d.as_str())) {
        let has = recorded.iter().copied().collect::<Vec<_>>().join(", ");
        return Err(DatasetError::Mismatch {
            path: path.to_owned(),
            message: format!("no episode of driver '{missing}' (its drivers: {})", if has.is_empty() { "none" } else { &has }),
        });
    }
    let mut per_driver: BTreeMap<String, usize> = BTreeMap::new();
    for e in store.episodes() {
        if !drivers.is_empty() && !drivers.contains(&e.driver) {
            continue;
        }
        let driver = match out.drivers.iter().position(|d| *d == e.driver) {
            Some(i) => i,
            None => {
                out.drivers.push(e.driver.clone());
                out.drivers.len() - 1
            }
        };
        let count = per_driver.entry(e.driver.clone()).or_insert(0);
        let split =
            if validation_every > 0 && *count % validation_every == validation_every - 1 { &mut out.validation } else { &mut out.train };
        *count += 1;
        for (obs, a) in store.human_frames(e.episode_index)? {
            split.obs.extend_from_slice(&obs);
            split.action.extend_from_slice(&a);
            split.driver.push(driver);
        }
    }
    if out.train.is_empty() {
        return Err(DatasetError::Mismatch { path: path.to_owned(), message: "no human frames for the chosen drivers".into() });
    }
    Ok(out)
}

impl HumanFrames {
    /// Appends one frame.
    pub fn push(&mut self, obs: &[f32], action: [f32; 2], driver: usize) {
        self.obs.extend_from_slice(obs);
        self.action.extend_from_slice(&action);
        self.driver.push(driver);
    }

    /// Appends frames (e.g. the intervention frames of a correction episode).
    pub fn extend(&mut self, other: &Self) {
        let obs_dim = if other.is_empty() { 0 } else { other.obs.len() / other.len() };
        for i in 0..other.len() {
            self.push_from(other, i, obs_dim);
        }
    }
}
