//! The reward of the driving tasks (paper Section VII-A), term by term.
//! Every coefficient and threshold comes from the scenario's
//! [`RewardConfig`]; the per-term breakdown goes into the step info.

use crate::sim::RewardConfig;

/// What one control step looked like, as far as the reward is concerned.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RewardInputs {
    /// Offset from the route lane's centre, m.
    pub lateral_offset_m: f64,
    /// Speed over ground, m/s.
    pub speed_mps: f64,
    /// Longitudinal acceleration over the step, m/s².
    pub accel_mps2: f64,
    /// Heading error to the lane, rad.
    pub heading_error_rad: f64,
    /// Angle between the velocity and the direction to the foresight point, rad.
    pub foresight_angle_rad: f64,
    /// Steering action of this step.
    pub steer: f64,
    /// Steering action of the previous step.
    pub previous_steer: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate_radps: f64,
    /// The ego hit a car.
    pub collided: bool,
    /// The ego left the road.
    pub off_road: bool,
    /// The ego reached the target.
    pub success: bool,
}

/// The reward split into its terms; penalties are stored as negative numbers.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct RewardTerms {
    /// Lane keeping.
    pub lane_keeping: f64,
    /// Speed stability.
    pub speed_stability: f64,
    /// Directional (heading) consistency.
    pub directional_consistency: f64,
    /// Trajectory foresight.
    pub trajectory_foresight: f64,
    /// Steering smoothness.
    pub steering_smoothness: f64,
    /// Starting acceleration bonus.
    pub start_acceleration: f64,
    /// Abrupt steering penalty.
    pub abrupt_steering: f64,
    /// Counter-steering penalty.
    pub counter_steering: f64,
    /// Severe yaw-rate penalty.
    pub severe_yaw_rate: f64,
    /// Lane departure penalty.
    pub lane_departure: f64,
    /// Collision penalty.
    pub collision: f64,
    /// Off-road penalty.
    pub off_road: f64,
    /// Success reward.
    pub success: f64,
}

impl RewardTerms {
    /// Names of the terms, in [`RewardTerms::values`] order.
    pub const NAMES: [&'static str; 13] = [
        "lane_keeping",
        "speed_stability",
        "directional_consistency",
        "trajectory_foresight",
        "steering_smoothness",
        "start_acceleration",
        "abrupt_steering",
        "counter_steering",
        "severe_yaw_rate",
        "lane_departure",
        "collision",
        "off_road",
        "success",
    ];

    /// The terms as an array, in [`RewardTerms::NAMES`] order.
    #[must_use]
    pub fn values(&self) -> [f64; 13] {
        [
            self.lane_keeping,
            self.speed_stability,
            self.directional_consistency,
            self.trajectory_foresight,
            self.steering_smoothness,
            self.start_acceleration,
            self.abrupt_steering,
            self.counter_steering,
            self.severe_yaw_rate,
            self.lane_departure,
            self.collision,
            self.off_road,
            self.success,
        ]
    }

    /// The reward: the sum of all terms.
    #[must_use]
    pub fn total(&self) -> f64 {
        self.values().iter().sum()
    }
}

/// Computes every term.
#[must_use]
pub fn compute(c: &RewardConfig, lane_half_width_m: f64, x: &RewardInputs) -> RewardTerms {
    let offset = x.lateral_offset_m.abs();
    let d_steer = x.steer - x.previous_steer;
    let speed_err = (x.speed_mps - c.reference_speed_mps) / c.speed_tolerance_mps.max(1e-6);
    let abrupt_excess = (d_steer.abs() - c.abrupt_threshold).max(0.0) / c.abrupt_threshold.max(1e-6);
    let yaw_excess = (x.yaw_rate_radps.abs() - c.yaw_rate_threshold_radps).max(0.0) / c.yaw_rate_threshold_radps.max(1e-6);
    let reversed = x.steer * x.previous_steer < 0.0 && x.steer.abs() > c.counter_threshold && x.previous_steer.abs() > c.counter_threshold;
    let departure = ((offset - c.departure_offset_m).max(0.0) / c.departure_scale_m.max(1e-6)).min(1.0);
    let start = if x.speed_mps < c.start_speed_mps { (x.accel_mps2 / c.start_accel_mps2.max(1e-6)).clamp(0.0, 1.0) } else { 0.0 };
    let flag = |b: bool| if b { 1.0 } else { 0.0 };
    // The driving-quality terms pay in proportion to speed below the full speed.
    let gate = if c.quality_full_speed_mps > 0.0 { (x.speed_mps / c.quality_full_speed_mps).clamp(0.0, 1.0) } else { 1.0 };
    RewardTerms {
        lane_keeping: gate * c.lane_keeping * (1.0 - (offset / lane_half_width_m.max(1e-6)).min(1.0)),
        speed_stability: c.speed_stability * (-speed_err * speed_err).exp(),
        directional_consistency: gate * c.directional_consistency * x.heading_error_rad.cos(),
        trajectory_foresight: gate * c.trajectory_foresight * x.foresight_angle_rad.cos(),
        steering_smoothness: gate * c.steering_smoothness * (-(d_steer / c.smoothness_scale.max(1e-6)).powi(2)).exp(),
        start_acceleration: c.start_acceleration * start,
        abrupt_steering: -c.abrupt_steering * abrupt_excess,
        counter_steering: -c.counter_steering * flag(reversed),
        severe_yaw_rate: -c.severe_yaw_rate * yaw_excess,
        lane_departure: -c.lane_departure * departure,
        collision: -c.collision * flag(x.collided),
        off_road: -c.off_road * flag(x.off_road),
        success: c.success * flag(x.success),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base() -> RewardInputs {
        RewardInputs { speed_mps: 11.0, ..RewardInputs::default() }
    }

    #[test]
    fn centred_steady_driving_pays_every_positive_term() {
        let c = RewardConfig::default();
        let t = compute(&c, 1.75, &base());
        assert!(t.lane_keeping > 0.29 && t.speed_stability > 0.29 && t.steering_smoothness > 0.09);
        assert!(t.abrupt_steering == 0.0 && t.lane_departure == 0.0 && t.collision == 0.0);
        assert_eq!(RewardTerms::NAMES.len(), t.values().len());
    }

    #[test]
    fn each_penalty_costs_reward() {
        let c = RewardConfig::default();
        let good = compute(&c, 1.75, &base()).total();
        let cases = [
            RewardInputs { lateral_offset_m: 1.6, ..base() },
            RewardInputs { steer: 0.6, previous_steer: -0.1, ..base() },
            RewardInputs { steer: 0.3, previous_steer: -0.3, ..base() },
            RewardInputs { yaw_rate_radps: 1.2, ..base() },
            RewardInputs { collided: true, ..base() },
            RewardInputs { off_road: true, ..base() },
        ];
        for case in cases {
            assert!(compute(&c, 1.75, &case).total() < good, "{case:?}");
        }
        assert!(compute(&c, 1.75, &RewardInputs { success: true, ..base() }).total() > good + 40.0);
    }

    #[test]
    fn standing_still_earns_almost_nothing_so_stalling_never_pays() {
        let c = RewardConfig::default();
        let still = compute(&c, 1.75, &RewardInputs { speed_mps: 0.0, ..base() }).total();
        let driving = compute(&c, 1.75, &base()).total();
        assert!(still.abs() < 0.01, "standing still pays {still} per step");
        // A whole time limit of crawling at half speed earns less than a
        // quick successful drive (t1: ~200 m at 11 m/s ≈ 370 steps).
        let crawl = compute(&c, 1.75, &RewardInputs { speed_mps: 5.5, ..base() }).total();
        assert!(900.0 * crawl < 370.0 * driving + c.success, "crawl {crawl}, drive {driving}");
    }
}
