//! Scenario definitions, as written in `assets/scenarios/*.toml`: where the
//! task starts and ends, its traffic, its time limit and rates, and every
//! reward coefficient. The types here are plain data; loading them from disk
//! is the job of [`crate::config`].

use serde::{Deserialize, Serialize};

use super::traffic::IdmParams;

/// A driving task from a green start to a red target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name, e.g. `t1-straight`.
    pub name: String,
    /// Index of the task in datasets (`task_index`).
    pub task_index: u32,
    /// One-line description of the task.
    pub description: String,
    /// Town file name (in `assets/towns/`, without `.toml`).
    pub town: String,
    /// Vehicle file name (in `assets/vehicles/`, without `.toml`).
    pub vehicle: String,
    /// Episode time limit, s.
    pub time_limit_s: f64,
    /// Simulation and control rates.
    #[serde(default)]
    pub rates: Rates,
    /// Start of the task.
    pub start: StartSpec,
    /// End of the task.
    pub target: TargetSpec,
    /// Off-road tolerance.
    #[serde(default)]
    pub termination: TerminationSpec,
    /// Defaults for every traffic car.
    #[serde(default)]
    pub idm: IdmParams,
    /// The traffic cars.
    #[serde(default)]
    pub traffic: Vec<TrafficSpec>,
    /// Reward coefficients.
    #[serde(default)]
    pub reward: RewardConfig,
}

/// Physics and control rates (SPEC.md "Rates").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Rates {
    /// Physics steps per second.
    pub physics_hz: u32,
    /// Control steps per second (each action is held for `physics_hz / control_hz` physics steps).
    pub control_hz: u32,
}

impl Default for Rates {
    fn default() -> Self {
        Self { physics_hz: 100, control_hz: 20 }
    }
}

impl Rates {
    /// Physics sub-steps per control step.
    #[must_use]
    pub fn substeps(&self) -> u32 {
        (self.physics_hz / self.control_hz.max(1)).max(1)
    }

    /// Physics time step, s.
    #[must_use]
    pub fn physics_dt_s(&self) -> f64 {
        1.0 / f64::from(self.physics_hz.max(1))
    }

    /// Control time step, s.
    #[must_use]
    pub fn control_dt_s(&self) -> f64 {
        self.physics_dt_s() * f64::from(self.substeps())
    }
}

/// The green start marker and the ego's initial state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartSpec {
    /// Road name.
    pub road: String,
    /// Lane number (negative: right of the reference, driven toward +s).
    pub lane: i8,
    /// Reference arc length of the start, m.
    pub s_m: f64,
    /// Initial speed, m/s.
    #[serde(default)]
    pub speed_mps: f64,
    /// Uniform jitter of the start along the road, ± m.
    #[serde(default)]
    pub jitter_s_m: f64,
    /// Uniform lateral jitter, ± m.
    #[serde(default)]
    pub jitter_d_m: f64,
    /// Uniform heading jitter, ± degrees.
    #[serde(default)]
    pub jitter_heading_deg: f64,
}

/// The red target marker.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetSpec {
    /// Reference arc length of the target on the start's road and lane, m.
    pub s_m: f64,
    /// Success radius around the target, m.
    #[serde(default = "default_success_radius")]
    pub radius_m: f64,
}

fn default_success_radius() -> f64 {
    5.0
}

/// When the car counts as off the road.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TerminationSpec {
    /// How far the body may cross the road edge (onto the kerb) before the
    /// episode ends as off-road, m.
    pub off_road_margin_m: f64,
}

impl Default for TerminationSpec {
    fn default() -> Self {
        Self { off_road_margin_m: 0.3 }
    }
}

/// One traffic car of a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrafficSpec {
    /// Road name (defaults to the start's road).
    #[serde(default)]
    pub road: Option<String>,
    /// Lane number.
    pub lane: i8,
    /// Reference arc length where it spawns, m.
    pub s_m: f64,
    /// Initial speed, m/s.
    #[serde(default)]
    pub speed_mps: f64,
    /// Desired speed (overrides the scenario's IDM default), m/s.
    #[serde(default)]
    pub desired_speed_mps: Option<f64>,
    /// Uniform spawn jitter along the lane, ± m.
    #[serde(default)]
    pub jitter_s_m: f64,
    /// Body length, m.
    #[serde(default = "default_car_length")]
    pub length_m: f64,
    /// Body width, m.
    #[serde(default = "default_car_width")]
    pub width_m: f64,
}

fn default_car_length() -> f64 {
    4.6
}

fn default_car_width() -> f64 {
    1.85
}

/// Every reward coefficient and threshold (the paper's Section VII-A terms).
///
/// Positive terms pay per control step; penalties are subtracted. See
/// `env::reward` for the exact formulas.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RewardConfig {
    /// Lane keeping: `w·(1 − min(|lateral offset| / lane_half_width, 1))`.
    pub lane_keeping: f64,
    /// Speed stability: `w·exp(−((v − v_ref)/v_tol)²)`.
    pub speed_stability: f64,
    /// Reference speed, m/s.
    pub reference_speed_mps: f64,
    /// Speed tolerance, m/s.
    pub speed_tolerance_mps: f64,
    /// Lane keeping, directional consistency, trajectory foresight and
    /// steering smoothness pay in full at this speed and above, and in
    /// proportion to the speed below it (m/s). Without this gate a car that
    /// stands still collects them every step until the time limit, more
    /// than driving to the target earns, and agents learn to stall.
    pub quality_full_speed_mps: f64,
    /// Directional consistency: `w·cos(heading error)`.
    pub directional_consistency: f64,
    /// Trajectory foresight: `w·cos(angle between the velocity and the look-ahead point)`.
    pub trajectory_foresight: f64,
    /// Look-ahead distance for foresight at standstill, m.
    pub foresight_base_m: f64,
    /// Look-ahead time for foresight, s (distance grows with speed).
    pub foresight_time_s: f64,
    /// Steering smoothness: `w·exp(−(Δsteer / smoothness_scale)²)`.
    pub steering_smoothness: f64,
    /// Scale of a steering change per control step for smoothness.
    pub smoothness_scale: f64,
    /// Starting acceleration bonus: `w·clamp(a_x / start_accel_mps2, 0, 1)` below `start_speed_mps`.
    pub start_acceleration: f64,
    /// Speed below which the start bonus applies, m/s.
    pub start_speed_mps: f64,
    /// Acceleration that earns the whole start bonus, m/s².
    pub start_accel_mps2: f64,
    /// Abrupt steering penalty: `w·(|Δsteer| − abrupt_threshold)/abrupt_threshold` above the threshold.
    pub abrupt_steering: f64,
    /// Steering change per control step counted as abrupt.
    pub abrupt_threshold: f64,
    /// Counter-steering penalty: paid when the steering reverses direction
    /// between control steps with both commands beyond `counter_threshold`.
    pub counter_steering: f64,
    /// Steering magnitude for counter-steering.
    pub counter_threshold: f64,
    /// Severe yaw-rate penalty: `w·(|r| − yaw_rate_threshold)/yaw_rate_threshold` above it.
    pub severe_yaw_rate: f64,
    /// Yaw rate counted as severe, rad/s.
    pub yaw_rate_threshold_radps: f64,
    /// Lane departure penalty: `w·min((|offset| − departure_offset)/departure_scale, 1)`.
    pub lane_departure: f64,
    /// Lateral offset at which the body starts crossing the lane marking, m.
    pub departure_offset_m: f64,
    /// Offset beyond that which earns the whole penalty, m.
    pub departure_scale_m: f64,
    /// Collision penalty (once, terminal).
    pub collision: f64,
    /// Off-road penalty (once, terminal).
    pub off_road: f64,
    /// Success reward (once, terminal).
    pub success: f64,
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            lane_keeping: 0.3,
            speed_stability: 0.3,
            reference_speed_mps: 11.0,
            quality_full_speed_mps: 11.0,
            speed_tolerance_mps: 4.0,
            directional_consistency: 0.2,
            trajectory_foresight: 0.2,
            foresight_base_m: 6.0,
            foresight_time_s: 1.0,
            steering_smoothness: 0.1,
            smoothness_scale: 0.05,
            start_acceleration: 0.2,
            start_speed_mps: 5.0,
            start_accel_mps2: 2.0,
            abrupt_steering: 0.5,
            abrupt_threshold: 0.2,
            counter_steering: 0.2,
            counter_threshold: 0.1,
            severe_yaw_rate: 0.5,
            yaw_rate_threshold_radps: 0.6,
            lane_departure: 0.5,
            departure_offset_m: 0.8,
            departure_scale_m: 1.0,
            collision: 50.0,
            off_road: 50.0,
            success: 50.0,
        }
    }
}
