//! The persona controller; see the module docs of [`crate::drivers`].

use std::collections::VecDeque;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::Policy;
use crate::env::ObsView;
use crate::env::observation::LOOKAHEAD_M;

/// A persona's traits, as written in `assets/drivers/*.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Persona {
    /// Name of the driver.
    pub name: String,
    /// One-line description.
    pub description: String,
    /// Perception delay: the driver acts on what it saw this long ago, s.
    pub reaction_delay_s: f64,
    /// Look-ahead distance at standstill, m.
    pub lookahead_base_m: f64,
    /// Extra look-ahead per m/s of speed, s.
    pub lookahead_time_s: f64,
    /// Multiplier on the pure-pursuit steering (below 1: lazy, above: eager).
    pub steering_gain: f64,
    /// Fastest change of the steering command, per second (full range is 2).
    pub steering_rate_per_s: f64,
    /// Preferred cruising speed, m/s.
    pub preferred_speed_mps: f64,
    /// Largest lateral acceleration the driver accepts in curves, m/s².
    pub max_lateral_accel_mps2: f64,
    /// Preferred time gap to the car ahead, s.
    pub time_gap_s: f64,
    /// Preferred standstill gap, m.
    pub min_gap_m: f64,
    /// Acceleration the driver likes, m/s².
    pub comfortable_accel_mps2: f64,
    /// Braking the driver likes, m/s².
    pub comfortable_decel_mps2: f64,
    /// Longitudinal command per m/s² of wanted acceleration.
    pub accel_to_command: f64,
    /// Integral gain of the speed loop, command per (m/s · s).
    pub speed_integral_gain: f64,
    /// Steering noise: stationary standard deviation (in command units).
    pub steer_noise: f64,
    /// Longitudinal noise: stationary standard deviation.
    pub pedal_noise: f64,
    /// Noise correlation time, s.
    pub noise_time_s: f64,
    /// Expected lapses of attention per minute.
    pub lapses_per_min: f64,
    /// Length of a lapse, s.
    pub lapse_s: f64,
}

impl Default for Persona {
    fn default() -> Self {
        Self {
            name: "steady".into(),
            description: "an experienced, calm driver".into(),
            reaction_delay_s: 0.15,
            lookahead_base_m: 6.0,
            lookahead_time_s: 0.8,
            steering_gain: 1.0,
            steering_rate_per_s: 2.0,
            preferred_speed_mps: 11.0,
            max_lateral_accel_mps2: 2.5,
            time_gap_s: 1.6,
            min_gap_m: 3.0,
            comfortable_accel_mps2: 1.5,
            comfortable_decel_mps2: 2.5,
            accel_to_command: 0.3,
            speed_integral_gain: 0.03,
            steer_noise: 0.01,
            pedal_noise: 0.02,
            noise_time_s: 1.0,
            lapses_per_min: 0.0,
            lapse_s: 0.0,
        }
    }
}

/// A persona trait that is not usable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PersonaError {
    /// A trait that must be at least 0 is not (or is not a number).
    #[error("{name} must be a non-negative number, got {value}")]
    Negative {
        /// The trait, as the file names it.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// A trait that must be positive is not (or is not a number).
    #[error("{name} must be a positive number, got {value}")]
    NotPositive {
        /// The trait.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// The reaction delay is over 2 s.
    #[error("reaction_delay_s must be at most 2")]
    ReactionDelay,
    /// A trait is past any driver's.
    #[error("{name} = {value:e} is more than {max}")]
    TooLarge {
        /// The trait.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The most it may be.
        max: f64,
    },
}

impl Persona {
    /// Checks the traits are usable.
    ///
    /// # Errors
    /// [`PersonaError`] naming the first trait that is not.
    pub fn validate(&self) -> Result<(), PersonaError> {
        let non_negative = [
            ("reaction_delay_s", self.reaction_delay_s),
            ("lookahead_time_s", self.lookahead_time_s),
            ("speed_integral_gain", self.speed_integral_gain),
            ("steer_noise", self.steer_noise),
            ("pedal_noise", self.pedal_noise),
            ("lapses_per_min", self.lapses_per_min),
            ("lapse_s", self.lapse_s),
            ("min_gap_m", self.min_gap_m),
            ("time_gap_s", self.time_gap_s),
        ];
        for (n, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(PersonaError::Negative { name: n, value: v });
            }
        }
        let positive = [
            ("lookahead_base_m", self.lookahead_base_m),
            ("steering_gain", self.steering_gain),
            ("steering_rate_per_s", self.steering_rate_per_s),
            ("preferred_speed_mps", self.preferred_speed_mps),
            ("max_lateral_accel_mps2", self.max_lateral_accel_mps2),
            ("comfortable_accel_mps2", self.comfortable_accel_mps2),
            ("comfortable_decel_mps2", self.comfortable_decel_mps2),
            ("accel_to_command", self.accel_to_command),
            ("noise_time_s", self.noise_time_s),
        ];
        for (n, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(PersonaError::NotPositive { name: n, value: v });
            }
        }
        if self.reaction_delay_s > 2.0 {
            return Err(PersonaError::ReactionDelay);
        }
        // Bounds far past any driver's, so that no trait from a file can
        // overflow a drive into infinity or NaN.
        let at_most = [
            ("lookahead_base_m", self.lookahead_base_m, 100.0),
            ("lookahead_time_s", self.lookahead_time_s, 10.0),
            ("steering_gain", self.steering_gain, 100.0),
            ("steering_rate_per_s", self.steering_rate_per_s, 100.0),
            ("preferred_speed_mps", self.preferred_speed_mps, 100.0),
            ("max_lateral_accel_mps2", self.max_lateral_accel_mps2, 20.0),
            ("time_gap_s", self.time_gap_s, 10.0),
            ("min_gap_m", self.min_gap_m, 100.0),
            ("comfortable_accel_mps2", self.comfortable_accel_mps2, 20.0),
            ("comfortable_decel_mps2", self.comfortable_decel_mps2, 20.0),
            ("accel_to_command", self.accel_to_command, 100.0),
            ("speed_integral_gain", self.speed_integral_gain, 10.0),
            ("steer_noise", self.steer_noise, 1.0),
            ("pedal_noise", self.pedal_noise, 1.0),
            ("noise_time_s", self.noise_time_s, 100.0),
            ("lapses_per_min", self.lapses_per_min, 60.0),
            ("lapse_s", self.lapse_s, 60.0),
        ];
        if let Some((name, v, max)) = at_most.into_iter().find(|(_, v, max)| *v > *max) {
            return Err(PersonaError::TooLarge { name, value: v, max });
        }
        Ok(())
    }
}

/// A persona driving at a given control rate.
#[derive(Debug, Clone)]
pub struct ScriptedDriver {
    persona: Persona,
    dt_s: f64,
    wheelbase_m: f64,
    max_wheel_angle_rad: f64,
    delay_steps: usize,
    seen: VecDeque<Vec<f32>>,
    rng: ChaCha8Rng,
    steer: f64,
    longitudinal: f64,
    speed_integral: f64,
    noise: [f64; 2],
    lapse_left_s: f64,
}

impl ScriptedDriver {
    /// A driver for a car with the given wheelbase and steering lock, acting
    /// every `control_dt_s` seconds.
    #[must_use]
    pub fn new(persona: Persona, control_dt_s: f64, wheelbase_m: f64, max_wheel_angle_rad: f64) -> Self {
        let delay_steps = (persona.reaction_delay_s / control_dt_s).round() as usize;
        Self {
            persona,
            dt_s: control_dt_s,
            wheelbase_m,
            max_wheel_angle_rad,
            delay_steps,
            seen: VecDeque::with_capacity(delay_steps + 1),
            rng: ChaCha8Rng::seed_from_u64(0),
            steer: 0.0,
            longitudinal: 0.0,
            speed_integral: 0.0,
            noise: [0.0; 2],
            lapse_left_s: 0.0,
        }
    }

    /// The persona's traits.
    #[must_use]
    pub fn persona(&self) -> &Persona {
        &self.persona
    }

    /// Pure pursuit toward the lane-centre point `lookahead` metres ahead.
    fn steering(&self, view: &ObsView<'_>, speed: f64) -> f64 {
        let p = &self.persona;
        let want = (p.lookahead_base_m + p.lookahead_time_s * speed).clamp(LOOKAHEAD_M[0], LOOKAHEAD_M[LOOKAHEAD_M.len() - 1]);
        let mut point = view.lookahead(0);
        for k in 1..LOOKAHEAD_M.len() {
            if want <= LOOKAHEAD_M[k] {
                let w = (want - LOOKAHEAD_M[k - 1]) / (LOOKAHEAD_M[k] - LOOKAHEAD_M[k - 1]);
                let (a, b) = (view.lookahead(k - 1), view.lookahead(k));
                point = (a.0 + w * (b.0 - a.0), a.1 + w * (b.1 - a.1));
                break;
            }
        }
        let dist2 = (point.0 * point.0 + point.1 * point.1).max(1.0);
        let curvature = 2.0 * point.1 / dist2;
        let wheel = (self.wheelbase_m * curvature).atan() * p.steering_gain;
        // Left is a positive wheel angle; the action's steering is right-positive.
        (-wheel / self.max_wheel_angle_rad).clamp(-1.0, 1.0)
    }

    /// Speed the driver wants now: the preferred speed, lowered so that the
    /// car can brake comfortably to the speed each curve ahead allows
    /// (`v² ≤ v_curve² + 2·b·distance`).
    fn wanted_speed(&self, view: &ObsView<'_>) -> f64 {
        let p = &self.persona;
        let mut wanted = p.preferred_speed_mps;
        for k in 1..LOOKAHEAD_M.len() - 1 {
            let (a, b, c) = (view.lookahead(k - 1), view.lookahead(k), view.lookahead(k + 1));
            let h1 = (b.1 - a.1).atan2(b.0 - a.0);
            let h2 = (c.1 - b.1).atan2(c.0 - b.0);
            let ds = 0.5 * (LOOKAHEAD_M[k + 1] - LOOKAHEAD_M[k - 1]);
            let curvature = (crate::sim::wrap_angle(h2 - h1) / ds).abs();
            if curvature > 1e-4 {
                let v_curve2 = p.max_lateral_accel_mps2 / curvature;
                let allowed = (v_curve2 + 2.0 * p.comfortable_decel_mps2 * LOOKAHEAD_M[k - 1]).sqrt();
                wanted = wanted.min(allowed);
            }
        }
        wanted
    }

    fn longitudinal(&mut self, view: &ObsView<'_>, speed: f64) -> f64 {
        let p = &self.persona;
        let v_des = self.wanted_speed(view);
        let free = 1.0 - (speed / v_des).powi(4);
        let interaction = view.lead_gap_m().map_or(0.0, |gap| {
            let closing = view.lead_closing_mps();
            let s_star = p.min_gap_m
                + (speed * p.time_gap_s + speed * closing / (2.0 * (p.comfortable_accel_mps2 * p.comfortable_decel_mps2).sqrt())).max(0.0);
            (s_star / gap.max(0.5)).powi(2)
        });
        // On a free road the driver slows at most comfortably; a close car ahead may demand more.
        let free_accel = (p.comfortable_accel_mps2 * free).max(-p.comfortable_decel_mps2);
        let accel = free_accel - p.comfortable_accel_mps2 * interaction;
        // The integral term holds cruising speed against drag and rolling resistance.
        if interaction < 0.5 {
            self.speed_integral = (self.speed_integral + (v_des - speed) * self.dt_s).clamp(-5.0, 10.0);
        }
        (accel * p.accel_to_command + p.speed_integral_gain * self.speed_integral).clamp(-1.0, 1.0)
    }

    fn ou_step(&mut self, k: usize, sigma: f64) -> f64 {
        if sigma <= 0.0 {
            return 0.0;
        }
        let theta = 1.0 / self.persona.noise_time_s;
        let a = (-theta * self.dt_s).exp();
        let e: f64 = self.rng.sample(StandardNormal);
        self.noise[k] = a * self.noise[k] + sigma * (1.0 - a * a).sqrt() * e;
        self.noise[k]
    }
}

impl Policy for ScriptedDriver {
    fn reset(&mut self, seed: u64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // A separate stream from the environment's, which uses stream 0 of the same seed.
        rng.set_stream(7);
        self.rng = rng;
        self.seen.clear();
        self.steer = 0.0;
        self.longitudinal = 0.0;
        self.speed_integral = 0.0;
        self.noise = [0.0; 2];
        self.lapse_left_s = 0.0;
    }

    fn act(&mut self, obs: &[f32]) -> [f32; 2] {
        self.seen.push_back(obs.to_vec());
        while self.seen.len() > self.delay_steps + 1 {
            self.seen.pop_front();
        }
        let n_steer = self.ou_step(0, self.persona.steer_noise);
        let n_pedal = self.ou_step(1, self.persona.pedal_noise);
        // Lapses: a Poisson process; while one lasts, the controls are held.
        if self.lapse_left_s > 0.0 {
            self.lapse_left_s -= self.dt_s;
            return [self.steer as f32, self.longitudinal as f32];
        }
        if self.persona.lapses_per_min > 0.0 {
            let p = self.persona.lapses_per_min / 60.0 * self.dt_s;
            if self.rng.random::<f64>() < p {
                self.lapse_left_s = self.persona.lapse_s;
            }
        }
        let Some(delayed) = self.seen.front().cloned() else {
            return [0.0, 0.0];
        };
        let view = ObsView(&delayed);
        let speed = view.speed_mps();
        let target_steer = (self.steering(&view, speed) + n_steer).clamp(-1.0, 1.0);
        let max_change = self.persona.steering_rate_per_s * self.dt_s;
        self.steer += (target_steer - self.steer).clamp(-max_change, max_change);
        self.longitudinal = (self.longitudinal(&view, speed) + n_pedal).clamp(-1.0, 1.0);
        [self.steer as f32, self.longitudinal as f32]
    }
}
