//! Online corrections (SPEC.md "Online corrections"): one [`Corrector`]
//! trait for every source — a scripted persona headless, the live driver in
//! the app. Each control step it sees the state and the shared-control
//! action and may take over.

use serde::{Deserialize, Serialize};

use super::Policy;
use crate::env::ObsView;
use crate::env::observation::idx;

/// Anything that may take over from shared control.
pub trait Corrector {
    /// Starts a new episode.
    fn reset(&mut self, seed: u64);

    /// `Some(action)` to take over this control step, `None` to let the
    /// shared-control action drive.
    fn correct(&mut self, obs: &[f32], shared_action: &[f32]) -> Option<[f32; 2]>;
}

/// When a scripted corrector takes over (and hands back).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ComfortEnvelope {
    /// Take over beyond this lateral offset from the lane centre, m.
    pub lateral_offset_m: f64,
    /// Take over beyond this heading error, rad.
    pub heading_error_rad: f64,
    /// Predicted lane departure: take over when the offset this far ahead
    /// in time (at the current lateral drift) leaves the lane half-width, s.
    pub departure_horizon_s: f64,
    /// Half-width of the lane for the departure prediction, m.
    pub lane_half_width_m: f64,
    /// Take over below this time-to-collision with the car ahead, s.
    pub time_to_collision_s: f64,
    /// Hand back when every measure is below this share of its threshold.
    pub release_fraction: f64,
    /// Hold a takeover at least this many control steps.
    pub min_takeover_steps: u32,
}

impl Default for ComfortEnvelope {
    fn default() -> Self {
        Self {
            lateral_offset_m: 1.0,
            heading_error_rad: 0.2,
            departure_horizon_s: 1.0,
            lane_half_width_m: 1.75,
            time_to_collision_s: 2.5,
            release_fraction: 0.5,
            min_takeover_steps: 5,
        }
    }
}

impl ComfortEnvelope {
    /// The largest of the measures relative to their thresholds (1.0 = at
    /// the edge of the envelope).
    #[must_use]
    pub fn excess(&self, obs: &[f32]) -> f64 {
        let v = ObsView(obs);
        let offset = v.lateral_offset_m();
        let drift = v.raw(idx::HEADING_ERROR).sin() * v.speed_mps() + v.raw(idx::LATERAL_VELOCITY);
        let predicted = (offset + drift * self.departure_horizon_s).abs();
        let ttc = match v.lead_gap_m() {
            Some(gap) if v.lead_closing_mps() > 0.1 => gap / v.lead_closing_mps(),
            _ => f64::INFINITY,
        };
        let ratios = [
            offset.abs() / self.lateral_offset_m.max(1e-6),
            v.heading_error_rad().abs() / self.heading_error_rad.max(1e-6),
            predicted / self.lane_half_width_m.max(1e-6),
            self.time_to_collision_s / ttc.max(1e-6),
        ];
        ratios.into_iter().fold(0.0, f64::max)
    }
}

/// A scripted persona as a corrector: it drives along in its head every
/// step (so its delays and noise stay consistent) and takes over when the
/// car leaves the comfort envelope, handing back once well inside again.
pub struct ScriptedCorrector {
    driver: Box<dyn Policy + Send>,
    envelope: ComfortEnvelope,
    active: bool,
    held: u32,
}

impl std::fmt::Debug for ScriptedCorrector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ScriptedCorrector").field("envelope", &self.envelope).field("active", &self.active).finish_non_exhaustive()
    }
}

impl ScriptedCorrector {
    /// A corrector driven by `driver`.
    #[must_use]
    pub fn new(driver: Box<dyn Policy + Send>, envelope: ComfortEnvelope) -> Self {
        Self { driver, envelope, active: false, held: 0 }
    }
}

impl Corrector for ScriptedCorrector {
    fn reset(&mut self, seed: u64) {
        self.driver.reset(seed);
        self.active = false;
        self.held = 0;
    }

    fn correct(&mut self, obs: &[f32], _shared_action: &[f32]) -> Option<[f32; 2]> {
        let action = self.driver.act(obs);
        let excess = self.envelope.excess(obs);
        if self.active {
            self.held += 1;
            if self.held >= self.envelope.min_takeover_steps && excess < self.envelope.release_fraction {
                self.active = false;
            }
        } else if excess >= 1.0 {
            self.active = true;
            self.held = 0;
        }
        self.active.then_some(action)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::observation::{OBS_DIM, RawObservation};

    struct Fixed;
    impl Policy for Fixed {
        fn reset(&mut self, _seed: u64) {}
        fn act(&mut self, _obs: &[f32]) -> [f32; 2] {
            [0.25, 0.5]
        }
    }

    fn obs(offset_m: f64) -> Vec<f32> {
        let mut raw = RawObservation::default();
        raw.values[idx::SPEED] = 10.0;
        raw.values[idx::LATERAL_OFFSET] = offset_m;
        raw.values[idx::LEAD_GAP] = 50.0;
        let v = raw.encode();
        assert_eq!(v.len(), OBS_DIM);
        v
    }

    #[test]
    fn takes_over_outside_the_envelope_and_hands_back_inside() {
        let mut c = ScriptedCorrector::new(Box::new(Fixed), ComfortEnvelope::default());
        c.reset(1);
        assert_eq!(c.correct(&obs(0.1), &[0.0, 0.0]), None);
        assert_eq!(c.correct(&obs(1.3), &[0.0, 0.0]), Some([0.25, 0.5]));
        // Held while still outside the release band, and for the minimum time.
        for _ in 0..3 {
            assert!(c.correct(&obs(0.1), &[0.0, 0.0]).is_some());
        }
        assert!(c.correct(&obs(0.7), &[0.0, 0.0]).is_some(), "0.7 m is not yet inside the release band");
        assert_eq!(c.correct(&obs(0.1), &[0.0, 0.0]), None);
    }
}
