//! The classic Pendulum swing-up, with Gymnasium's `Pendulum-v1` dynamics and
//! reward exactly: the known answer SAC is checked against before it is
//! trusted on the driving task.
//!
//! `g = 10`, `m = l = 1`, `dt = 0.05`, speed clipped to ±8 rad/s, torque
//! ±2 N·m (the action in `[-1, 1]` is scaled by 2), reward
//! `−(θ² + 0.1·θ̇² + 0.001·u²)` with θ normalised to `[-π, π)`, 200 steps
//! (a truncation, never a termination), start θ ~ U[-π, π], θ̇ ~ U[-1, 1].
//! Observation `[cos θ, sin θ, θ̇]`.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{Env, Step};

/// Steps per episode.
pub const PENDULUM_STEPS: u32 = 200;

/// `Pendulum-v1`.
#[derive(Debug, Clone)]
pub struct Pendulum {
    theta_rad: f64,
    theta_dot_radps: f64,
    steps: u32,
}

impl Default for Pendulum {
    fn default() -> Self {
        Self::new()
    }
}

fn angle_normalize(x: f64) -> f64 {
    (x + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

impl Pendulum {
    const G: f64 = 10.0;
    const M: f64 = 1.0;
    const L: f64 = 1.0;
    const DT: f64 = 0.05;
    const MAX_SPEED: f64 = 8.0;
    const MAX_TORQUE: f64 = 2.0;

    /// A pendulum hanging still; call [`Env::reset`] to start an episode.
    #[must_use]
    pub fn new() -> Self {
        Self { theta_rad: std::f64::consts::PI, theta_dot_radps: 0.0, steps: 0 }
    }

    fn obs(&self) -> Vec<f32> {
        vec![self.theta_rad.cos() as f32, self.theta_rad.sin() as f32, self.theta_dot_radps as f32]
    }
}

impl Env for Pendulum {
    type Info = ();

    fn observation_dim(&self) -> usize {
        3
    }

    fn action_dim(&self) -> usize {
        1
    }

    fn reset(&mut self, seed: u64) -> Vec<f32> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        self.theta_rad = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        self.theta_dot_radps = rng.random_range(-1.0..1.0);
        self.steps = 0;
        self.obs()
    }

    fn step(&mut self, action: &[f32]) -> Step<()> {
        let a = action.first().map_or(0.0, |v| f64::from(*v));
        let a = if a.is_finite() { a.clamp(-1.0, 1.0) } else { 0.0 };
        let u = (a * Self::MAX_TORQUE).clamp(-Self::MAX_TORQUE, Self::MAX_TORQUE);
        let th = self.theta_rad;
        let thdot = self.theta_dot_radps;
        let cost = angle_normalize(th).powi(2) + 0.1 * thdot * thdot + 0.001 * u * u;
        let new_thdot = (thdot + (3.0 * Self::G / (2.0 * Self::L) * th.sin() + 3.0 / (Self::M * Self::L * Self::L) * u) * Self::DT)
            .clamp(-Self::MAX_SPEED, Self::MAX_SPEED);
        self.theta_rad = th + new_thdot * Self::DT;
        self.theta_dot_radps = new_thdot;
        self.steps += 1;
        Step { obs: self.obs(), reward: -cost, terminated: false, truncated: self.steps >= PENDULUM_STEPS, info: () }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upright_and_still_costs_nothing_and_hanging_costs_pi_squared() {
        let mut p = Pendulum { theta_rad: 0.0, theta_dot_radps: 0.0, steps: 0 };
        assert_eq!(p.step(&[0.0]).reward, 0.0);
        let mut p = Pendulum { theta_rad: std::f64::consts::PI, theta_dot_radps: 0.0, steps: 0 };
        let r = p.step(&[0.0]).reward;
        assert!((r + std::f64::consts::PI.powi(2)).abs() < 1e-9, "{r}");
    }

    #[test]
    fn episodes_truncate_after_200_steps_and_speed_is_clipped() {
        let mut p = Pendulum::new();
        p.reset(3);
        for k in 1..=PENDULUM_STEPS {
            let s = p.step(&[1.0]);
            assert!(!s.terminated);
            assert_eq!(s.truncated, k == PENDULUM_STEPS);
            assert!(s.obs[2].abs() <= 8.0);
        }
    }

    #[test]
    fn matches_gymnasium_for_one_step() {
        // θ = 1, θ̇ = 0.5, u = 1.5 (action 0.75): Gymnasium's formulas by hand.
        let mut p = Pendulum { theta_rad: 1.0, theta_dot_radps: 0.5, steps: 0 };
        let s = p.step(&[0.75]);
        let new_thdot = 0.5 + (15.0 * 1.0_f64.sin() + 3.0 * 1.5) * 0.05;
        let new_th = 1.0 + new_thdot * 0.05;
        assert!((s.reward + (1.0 + 0.1 * 0.25 + 0.001 * 2.25)).abs() < 1e-12);
        assert!((f64::from(s.obs[2]) - new_thdot).abs() < 1e-6);
        assert!((f64::from(s.obs[0]) - new_th.cos()).abs() < 1e-6);
    }
}
