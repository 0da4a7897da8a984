//! The end of a training episode: its row of metrics, and with online
//! corrections the intervention frames added to `D_H` and the human
//! model's gradient steps on them (Eq. 47); and the per-step statistics of
//! what the agent did that go into the row.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::env::Env;
use crate::session::corrections::InterventionFrame;
use crate::train::human::HumanFrames;

use super::config::{EpisodeInfo, TrainError, TrainHuman};
use super::metrics::{EpisodeRecord, mean_stats, ratio};
use super::{Trainer, no_thread};

/// The probe episodes of a run with `--probe-share ε > 0` (SPEC.md "Beyond
/// the paper"): a share `ε` of training episodes, drawn from a random
/// stream of their own, in which the AI's own sample drives and the
/// corrector is off.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProbeState {
    /// One draw per episode, at its start.
    pub rng: ChaCha8Rng,
    /// Whether the episode in progress is a probe.
    pub now: bool,
}

impl ProbeState {
    pub(super) fn new(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(19);
        Self { rng, now: false }
    }

    /// Whether the episode that starts now is a probe, at share `share`.
    pub(super) fn draw(&mut self, share: f64) {
        self.now = self.rng.random::<f64>() < share;
    }
}

/// Driver index of intervention frames in `D_H` (they are not one of the
/// demonstrations' drivers).
const CORRECTION_DRIVER: usize = usize::MAX;

/// Appends intervention frames to `D_H`.
pub(in crate::train) fn add_interventions(frames: &mut HumanFrames, new: &[InterventionFrame]) {
    for f in new {
        frames.push(&f.obs, f.action, CORRECTION_DRIVER);
    }
}

impl<E: Env + Clone> Trainer<E>
where
    E::Info: EpisodeInfo,
{
    /// What the agent's last act produced (for a live display).
    #[must_use]
    pub fn last_acted(&self) -> Option<&crate::train::agent::Acted> {
        self.last_acted.as_ref()
    }

    pub(super) fn note_acted(&mut self, acted: &crate::train::agent::Acted) {
        self.last_acted = Some(acted.clone());
        let sums = &mut self.sums;
        if acted.sigma_h.is_finite() {
            let var = acted.sigma_h * acted.sigma_h;
            let (lo, hi) = crate::train::mixture::at_clamp(var, &self.cfg.shared.sigma_h);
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

    /// Whether the episode in progress is a probe.
    #[must_use]
    pub fn probing(&self) -> bool {
        self.probe.as_ref().is_some_and(|p| p.now)
    }

    pub(super) fn end_episode(&mut self, s: &crate::env::Step<E::Info>) -> Result<EpisodeRecord, TrainError> {
        let probe = self.probing();
        if let (false, Some(c)) = (probe, self.corrections.as_mut()) {
            let frames = c.end(s).map_err(|e| TrainError::Corrections(e.to_string()))?;
            if !frames.is_empty() {
                add_interventions(&mut self.human_frames, &frames);
                if let Some(TrainHuman::Model(m)) = self.human.as_mut() {
                    let (frames, n) = (&self.human_frames, self.cfg.corrections.human_updates);
                    let r = if self.background_lowered {
                        crate::train::in_background(|| m.update(frames, n)).map_err(no_thread)?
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
            probe,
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
}
