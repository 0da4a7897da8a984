//! Scripted human drivers: personas that stand in for the paper's five
//! drivers when there is no one at the wheel (headless runs, tests, CI).
//!
//! A persona is a geometric controller — pure-pursuit steering on the
//! observation's look-ahead points and IDM-style speed control with an
//! integral term — wrapped in human traits: a perception delay, a limited
//! steering rate, a preferred speed and gap, correlated (Ornstein–Uhlenbeck)
//! noise on both controls, and occasional lapses of attention during which
//! the controls are held. It sees only the observation vector, so a persona,
//! a learned human model and a live wheel are interchangeable [`Policy`]s.
//! A [`Corrector`] is a driver who may take over from shared control
//! (online corrections). [`PendulumHuman`]s are the synthetic humans of
//! the Pendulum known-answer check.

mod corrector;
mod pendulum;
mod persona;
mod rollout;

pub use corrector::{ComfortEnvelope, Corrector, ScriptedCorrector};
pub use pendulum::{PENDULUM_HUMANS, PendulumHuman, UnknownPendulumHuman};
pub use persona::{Persona, PersonaError, ScriptedDriver};
pub use rollout::{EpisodeSummary, run_episode};

/// Anything that drives: observation in, `[steer, longitudinal]` out.
pub trait Policy {
    /// Starts a new episode; noise streams are seeded from `seed`.
    fn reset(&mut self, seed: u64);

    /// The action for this control step.
    fn act(&mut self, obs: &[f32]) -> [f32; 2];
}

/// The five personas shipped in `assets/drivers/`, in study order.
pub const PERSONA_NAMES: [&str; 5] = ["steady", "cautious", "sporty", "novice", "distracted"];
