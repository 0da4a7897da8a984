//! Reinforcement-learning environments on the simulator.
//!
//! [`Env`] is the interface every learner, recorder and evaluator uses;
//! [`DrivingEnv`] is the driving task of the paper on top of [`crate::sim`].
//! The observation is documented in [`observation`], the reward in [`reward`].

pub mod driving;
pub mod observation;
pub mod pendulum;
pub mod reward;

use serde::{Deserialize, Serialize};

pub use driving::{DrivingEnv, DrivingInfo};
pub use observation::{OBS_DIM, ObsView, observation_layout_hash};
pub use pendulum::Pendulum;
pub use reward::RewardTerms;

/// The result of one environment step.
#[derive(Debug, Clone, PartialEq)]
pub struct Step<I> {
    /// Observation after the step.
    pub obs: Vec<f32>,
    /// Reward for the step.
    pub reward: f64,
    /// The episode ended in a terminal state (success, collision, off-road):
    /// no future reward is bootstrapped.
    pub terminated: bool,
    /// The episode was cut by the time limit (not a terminal state).
    pub truncated: bool,
    /// Environment-specific details.
    pub info: I,
}

/// A seeded, episodic environment with continuous actions in `[-1, 1]^d`
/// (`Send`: a co-driving trainer evaluates on a background thread).
pub trait Env: Send {
    /// Environment-specific step details.
    type Info;

    /// Length of the observation vector.
    fn observation_dim(&self) -> usize;

    /// Length of the action vector.
    fn action_dim(&self) -> usize;

    /// Starts a new episode; the same seed always gives the same episode.
    fn reset(&mut self, seed: u64) -> Vec<f32>;

    /// Applies an action (entries outside `[-1, 1]` are clamped, non-finite
    /// entries count as 0) and advances one control step.
    fn step(&mut self, action: &[f32]) -> Step<Self::Info>;

    /// For an environment that runs on its own clock (the live car of
    /// `una codrive`, whose control step lasts 50 ms of real time): starts
    /// the step with `action` and returns true, and [`Env::finish_step`]
    /// waits for its result. The trainer does the step's gradient updates in
    /// between, so that the next action is ready when the step ends. The
    /// default returns false: the trainer calls [`Env::step`].
    fn start_step(&mut self, action: &[f32]) -> bool {
        let _ = action;
        false
    }

    /// The result of the step [`Env::start_step`] started (`None` where none was).
    fn finish_step(&mut self) -> Option<Step<Self::Info>> {
        None
    }
}

/// How a driving episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Outcome {
    /// The ego reached the target.
    Success,
    /// The ego hit a traffic car.
    Collision,
    /// The ego left the road.
    OffRoad,
    /// The time limit ran out.
    Timeout,
}

impl Outcome {
    /// Name as written in tables and datasets.
    #[must_use]
    pub fn as_str(&self) -> &'static str {
        match self {
            Outcome::Success => "success",
            Outcome::Collision => "collision",
            Outcome::OffRoad => "off-road",
            Outcome::Timeout => "timeout",
        }
    }
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}
