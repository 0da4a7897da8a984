//! The ego vehicle: a dynamic bicycle model with linear tyres and a friction
//! limit, blended into the kinematic bicycle model at low speed so that
//! standing starts and full-lock manoeuvres stay stable.
//!
//! States: position `x, y`, yaw, body-frame velocities `v_x, v_y`, yaw rate,
//! and the road-wheel angle of the steering actuator. Inputs ([`Controls`]):
//! steering (−1 full left … +1 full right, the action convention of SPEC.md),
//! throttle and brake in `[0, 1]`. No reverse gear: `v_x` never goes negative.

use serde::{Deserialize, Serialize};

use super::geometry::Pose2;

/// Standard gravity, m/s².
pub const GRAVITY_MPS2: f64 = 9.81;

/// Physical parameters of a car, as written in `assets/vehicles/*.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VehicleParams {
    /// Name of the vehicle.
    pub name: String,
    /// Mass, kg.
    pub mass_kg: f64,
    /// Yaw moment of inertia, kg·m².
    pub yaw_inertia_kgm2: f64,
    /// Distance from the centre of gravity to the front axle, m.
    pub cg_to_front_m: f64,
    /// Distance from the centre of gravity to the rear axle, m.
    pub cg_to_rear_m: f64,
    /// Body length, m.
    pub length_m: f64,
    /// Body width, m.
    pub width_m: f64,
    /// Cornering stiffness of the front axle, N/rad.
    pub cornering_stiffness_front_npr: f64,
    /// Cornering stiffness of the rear axle, N/rad.
    pub cornering_stiffness_rear_npr: f64,
    /// Tyre–road friction coefficient.
    pub friction_coefficient: f64,
    /// Largest road-wheel angle, degrees.
    pub max_wheel_angle_deg: f64,
    /// Fastest road-wheel angle change, degrees per second.
    pub max_wheel_rate_degps: f64,
    /// Largest tractive force, N.
    pub max_drive_force_n: f64,
    /// Engine power at the wheels, W.
    pub max_power_w: f64,
    /// Largest braking force, N (also limited by friction).
    pub max_brake_force_n: f64,
    /// Drag coefficient times frontal area, m².
    pub drag_area_m2: f64,
    /// Air density, kg/m³.
    pub air_density_kgpm3: f64,
    /// Rolling-resistance coefficient.
    pub rolling_resistance: f64,
    /// Below this speed the model is purely kinematic, m/s.
    pub kinematic_below_mps: f64,
    /// Above this speed the model is purely dynamic, m/s.
    pub dynamic_above_mps: f64,
}

impl Default for VehicleParams {
    fn default() -> Self {
        Self {
            name: "midsize".into(),
            mass_kg: 1500.0,
            yaw_inertia_kgm2: 2600.0,
            cg_to_front_m: 1.2,
            cg_to_rear_m: 1.6,
            length_m: 4.7,
            width_m: 1.85,
            cornering_stiffness_front_npr: 90_000.0,
            cornering_stiffness_rear_npr: 110_000.0,
            friction_coefficient: 0.9,
            max_wheel_angle_deg: 32.0,
            max_wheel_rate_degps: 60.0,
            max_drive_force_n: 5500.0,
            max_power_w: 110_000.0,
            max_brake_force_n: 12_000.0,
            drag_area_m2: 0.68,
            air_density_kgpm3: 1.2,
            rolling_resistance: 0.012,
            kinematic_below_mps: 2.0,
            dynamic_above_mps: 5.0,
        }
    }
}

/// A vehicle parameter that is not physically meaningful.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VehicleError {
    /// A parameter that must be positive is not (or is not a number).
    #[error("{name} must be a positive number, got {value}")]
    NotPositive {
        /// The parameter, as the file names it.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// A parameter is past any road vehicle's.
    #[error("{name} = {value:e} is more than {max:e}")]
    TooLarge {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The most it may be.
        max: f64,
    },
    /// A parameter that must be at least 0 is not (or is not a number).
    #[error("{name} must be a non-negative number, got {value}")]
    Negative {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// The dynamic model would take over below the kinematic one.
    #[error("dynamic_above_mps must exceed kinematic_below_mps")]
    DynamicBelowKinematic,
    /// The road wheels turn 60° or more.
    #[error("max_wheel_angle_deg must be under 60")]
    WheelAngle,
}

impl VehicleParams {
    /// Wheelbase, m.
    #[must_use]
    pub fn wheelbase_m(&self) -> f64 {
        self.cg_to_front_m + self.cg_to_rear_m
    }

    /// Largest road-wheel angle, radians.
    #[must_use]
    pub fn max_wheel_angle_rad(&self) -> f64 {
        self.max_wheel_angle_deg.to_radians()
    }

    /// Checks that every parameter is physically meaningful.
    ///
    /// # Errors
    /// [`VehicleError`] naming the first parameter that is not.
    pub fn validate(&self) -> Result<(), VehicleError> {
        let positive = [
            ("mass_kg", self.mass_kg),
            ("yaw_inertia_kgm2", self.yaw_inertia_kgm2),
            ("cg_to_front_m", self.cg_to_front_m),
            ("cg_to_rear_m", self.cg_to_rear_m),
            ("length_m", self.length_m),
            ("width_m", self.width_m),
            ("cornering_stiffness_front_npr", self.cornering_stiffness_front_npr),
            ("cornering_stiffness_rear_npr", self.cornering_stiffness_rear_npr),
            ("friction_coefficient", self.friction_coefficient),
            ("max_wheel_angle_deg", self.max_wheel_angle_deg),
            ("max_wheel_rate_degps", self.max_wheel_rate_degps),
            ("max_drive_force_n", self.max_drive_force_n),
            ("max_power_w", self.max_power_w),
            ("max_brake_force_n", self.max_brake_force_n),
            ("air_density_kgpm3", self.air_density_kgpm3),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(VehicleError::NotPositive { name, value: v });
            }
        }
        // Bounds far past any road vehicle's, so that no number from a file
        // can overflow the dynamics into infinity or NaN.
        let at_most = [
            ("mass_kg", self.mass_kg, 1e5),
            ("yaw_inertia_kgm2", self.yaw_inertia_kgm2, 1e7),
            ("cg_to_front_m", self.cg_to_front_m, 20.0),
            ("cg_to_rear_m", self.cg_to_rear_m, 20.0),
            ("length_m", self.length_m, 30.0),
            ("width_m", self.width_m, 5.0),
            ("cornering_stiffness_front_npr", self.cornering_stiffness_front_npr, 1e7),
            ("cornering_stiffness_rear_npr", self.cornering_stiffness_rear_npr, 1e7),
            ("friction_coefficient", self.friction_coefficient, 3.0),
            ("max_wheel_rate_degps", self.max_wheel_rate_degps, 3600.0),
            ("max_drive_force_n", self.max_drive_force_n, 1e6),
            ("max_power_w", self.max_power_w, 1e7),
            ("max_brake_force_n", self.max_brake_force_n, 1e6),
            ("air_density_kgpm3", self.air_density_kgpm3, 10.0),
            ("drag_area_m2", self.drag_area_m2, 100.0),
            ("rolling_resistance", self.rolling_resistance, 1.0),
            ("kinematic_below_mps", self.kinematic_below_mps, 50.0),
            ("dynamic_above_mps", self.dynamic_above_mps, 100.0),
        ];
        if let Some((name, v, max)) = at_most.into_iter().find(|(_, v, max)| *v > *max) {
            return Err(VehicleError::TooLarge { name, value: v, max });
        }
        for (name, v) in [
            ("drag_area_m2", self.drag_area_m2),
            ("rolling_resistance", self.rolling_resistance),
            ("kinematic_below_mps", self.kinematic_below_mps),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(VehicleError::Negative { name, value: v });
            }
        }
        if !(self.dynamic_above_mps.is_finite() && self.dynamic_above_mps > self.kinematic_below_mps) {
            return Err(VehicleError::DynamicBelowKinematic);
        }
        if self.max_wheel_angle_deg >= 60.0 {
            return Err(VehicleError::WheelAngle);
        }
        Ok(())
    }
}

/// What the driver applies during one physics step.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Controls {
    /// Steering command, −1 full left … +1 full right.
    pub steer: f64,
    /// Throttle, 0 … 1.
    pub throttle: f64,
    /// Brake, 0 … 1.
    pub brake: f64,
}

impl Controls {
    /// From the two-dimensional action of SPEC.md: `[steer, longitudinal]`
    /// with longitudinal −1 full brake … 0 coast … +1 full throttle.
    /// Non-finite entries count as 0 and everything is clamped to range.
    #[must_use]
    pub fn from_action(steer: f64, longitudinal: f64) -> Self {
        let clean = |v: f64| if v.is_finite() { v.clamp(-1.0, 1.0) } else { 0.0 };
        let s = clean(steer);
        let l = clean(longitudinal);
        Self { steer: s, throttle: l.max(0.0), brake: (-l).max(0.0) }
    }

    /// The longitudinal action these controls correspond to (throttle − brake).
    #[must_use]
    pub fn longitudinal(&self) -> f64 {
        self.throttle - self.brake
    }

    /// Clamps to range and replaces non-finite values by 0.
    #[must_use]
    pub fn sanitized(self) -> Self {
        let clean = |v: f64, lo: f64| if v.is_finite() { v.clamp(lo, 1.0) } else { 0.0 };
        Self { steer: clean(self.steer, -1.0), throttle: clean(self.throttle, 0.0), brake: clean(self.brake, 0.0) }
    }
}

/// The full state of the ego vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct VehicleState {
    /// Position and heading of the centre of gravity.
    pub pose: Pose2,
    /// Longitudinal body velocity, m/s (never negative).
    pub vx_mps: f64,
    /// Lateral body velocity (left positive), m/s.
    pub vy_mps: f64,
    /// Yaw rate (counter-clockwise positive), rad/s.
    pub yaw_rate_radps: f64,
    /// Road-wheel angle (left positive), rad.
    pub wheel_angle_rad: f64,
    /// Longitudinal acceleration in the last step, m/s².
    pub ax_mps2: f64,
}

impl VehicleState {
    /// Speed over ground, m/s.
    #[must_use]
    pub fn speed_mps(&self) -> f64 {
        (self.vx_mps * self.vx_mps + self.vy_mps * self.vy_mps).sqrt()
    }
}

/// Smooth 0→1 ramp between `lo` and `hi`.
fn smoothstep(lo: f64, hi: f64, x: f64) -> f64 {
    let t = ((x - lo) / (hi - lo)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Advances the vehicle by `dt_s` with the given controls (semi-implicit Euler).
pub fn step_vehicle(p: &VehicleParams, state: &mut VehicleState, controls: &Controls, dt_s: f64) {
    let c = controls.sanitized();
    // Steering actuator: target angle, rate-limited. Right steer is a negative
    // (clockwise) road-wheel angle.
    let max_delta = p.max_wheel_angle_rad();
    let target = -c.steer * max_delta;
    let max_change = p.max_wheel_rate_degps.to_radians() * dt_s;
    state.wheel_angle_rad += (target - state.wheel_angle_rad).clamp(-max_change, max_change);
    let delta = state.wheel_angle_rad;

    let m = p.mass_kg;
    let lf = p.cg_to_front_m;
    let lr = p.cg_to_rear_m;
    let wheelbase = lf + lr;
    let vx = state.vx_mps;
    let vy = state.vy_mps;
    let r = state.yaw_rate_radps;

    // Longitudinal forces.
    let drive = c.throttle * p.max_drive_force_n.min(p.max_power_w / vx.max(1.0));
    let brake = (c.brake * p.max_brake_force_n).min(p.friction_coefficient * m * GRAVITY_MPS2);
    let drag = 0.5 * p.air_density_kgpm3 * p.drag_area_m2 * vx * vx;
    let rolling = p.rolling_resistance * m * GRAVITY_MPS2;
    let resist = drag + rolling + brake;

    // Dynamic model: linear tyres clipped at the friction limit.
    let blend = smoothstep(p.kinematic_below_mps, p.dynamic_above_mps, vx);
    let (mut vx_dot, mut vy_dyn, mut r_dyn) = (0.0, vy, r);
    let (sin_d, cos_d) = delta.sin_cos();
    if blend > 0.0 {
        let fz_front = m * GRAVITY_MPS2 * lr / wheelbase;
        let fz_rear = m * GRAVITY_MPS2 * lf / wheelbase;
        let alpha_front = delta - (vy + lf * r).atan2(vx);
        let alpha_rear = -(vy - lr * r).atan2(vx);
        let lim_f = p.friction_coefficient * fz_front;
        let lim_r = p.friction_coefficient * fz_rear;
        let fy_front = (p.cornering_stiffness_front_npr * alpha_front).clamp(-lim_f, lim_f);
        let fy_rear = (p.cornering_stiffness_rear_npr * alpha_rear).clamp(-lim_r, lim_r);
        vx_dot = vy * r - fy_front * sin_d / m;
        let vy_dot = (fy_rear + fy_front * cos_d) / m - vx * r;
        let r_dot = (lf * fy_front * cos_d - lr * fy_rear) / p.yaw_inertia_kgm2;
        vy_dyn = vy + vy_dot * dt_s;
        r_dyn = r + r_dot * dt_s;
    }
    vx_dot = blend * vx_dot + (drive - resist) / m;
    let mut vx_new = vx + vx_dot * dt_s;
    if vx_new < 0.0 {
        // Resistance and brakes stop the car; they never push it backward.
        vx_new = 0.0;
    }
    state.ax_mps2 = (vx_new - vx) / dt_s;

    // Kinematic model at the new speed (reference point: centre of gravity).
    let tan_d = delta.tan();
    let vy_kin = vx_new * tan_d * lr / wheelbase;
    let r_kin = vx_new * tan_d / wheelbase;
    state.vx_mps = vx_new;
    state.vy_mps = blend * vy_dyn + (1.0 - blend) * vy_kin;
    state.yaw_rate_radps = blend * r_dyn + (1.0 - blend) * r_kin;

    let (sin_y, cos_y) = state.pose.yaw_rad.sin_cos();
    state.pose.x_m += (state.vx_mps * cos_y - state.vy_mps * sin_y) * dt_s;
    state.pose.y_m += (state.vx_mps * sin_y + state.vy_mps * cos_y) * dt_s;
    state.pose.yaw_rad = super::geometry::wrap_angle(state.pose.yaw_rad + state.yaw_rate_radps * dt_s);
}
