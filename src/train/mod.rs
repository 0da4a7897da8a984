//! Learning: every method of the paper on burn. This is the only layer that
//! uses burn; the device is chosen in [`device`].
//!
//! - [`mixture`]: the densities of shared control (mixture, human Gaussian,
//!   their product, σ_h) on tensors;
//! - [`nets`]: actor, critics, temperatures;
//! - [`method`]: the methods and their settings;
//! - [`agent`]: one agent for every method (acting and updates);
//! - [`replay`], [`trainer`], [`checkpoint`]: the training run;
//! - [`rollout`]: one evaluation episode (training-time evaluation, `una eval`);
//! - [`human`]: the learned human model π_φ.

pub mod agent;
pub mod checkpoint;
pub mod codrive;
pub mod device;
pub mod human;
pub mod method;
pub mod mixture;
pub mod nets;
pub mod replay;
pub mod rollout;
pub mod sac;
pub mod trainer;

pub use agent::{ActOptions, Acted, Agent, HumanSource};
pub use method::{METHODS, Method, SharedControlConfig, Uncertainty};
pub use replay::{Batch, ReplayBuffer};
pub use sac::{SacConfig, UpdateError, UpdateStats};

/// The fingerprint of the driving task a run trains on: observation layout
/// and task (checkpoints refuse to load into another).
#[must_use]
pub fn driving_fingerprint(task: &crate::sim::Task) -> String {
    format!("driving:{}:obs-{:016x}:task-{:016x}", task.scenario.name, crate::env::observation_layout_hash(), task.fingerprint())
}
