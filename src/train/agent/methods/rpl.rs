//! `rpl-sac`: residual policy learning on the human's action (Schaff &
//! Walter 2020). The actor sees `(s, a_h)` and outputs the residual `δ`;
//! the executed action is `clip(a_h + δ)`, replay stores `δ` (for a
//! corrector's takeover, the residual that gives the corrector's action),
//! and the agent trains on `r − λ_res‖δ‖²`.

use super::{Acting, Rule, sac};
use crate::train::agent::{Acted, Agent};
use crate::train::method::SharedControlConfig;
use crate::train::ops::to_vec;

/// RPL-SAC.
pub(in crate::train) struct Rpl;

impl Rule for Rpl {
    fn augments_state(&self) -> bool {
        true
    }

    fn act(&self, agent: &mut Agent, x: Acting<'_>) -> Acted {
        let delta = to_vec(sac::ai_action(agent, &x.m, x.opts));
        let action = delta.iter().zip(x.h).map(|(d, ah)| (ah + d).clamp(-1.0, 1.0)).collect();
        Acted { action, replay_action: delta.clone(), ai_action: delta, ..Acted::default() }
    }

    fn stored_takeover(&self, executed: &[f32], a_h: &[f32], act_dim: usize) -> Vec<f32> {
        (0..act_dim).map(|j| (executed[j] - a_h.get(j).copied().unwrap_or(0.0)).clamp(-1.0, 1.0)).collect()
    }

    fn training_reward(&self, reward: f32, replay_action: &[f32], shared: &SharedControlConfig) -> f32 {
        reward - shared.residual_penalty * replay_action.iter().map(|d| d * d).sum::<f32>()
    }
}
