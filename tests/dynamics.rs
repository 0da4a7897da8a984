//! Sanity of the vehicle model against textbook behaviour.

#![allow(clippy::expect_used, clippy::unwrap_used)] // test code: a failed expect is a failed test

use una::sim::{Controls, VehicleParams, VehicleState, step_vehicle};

const DT: f64 = 0.01;

/// Drives at `speed` with a constant steering command, holding speed with a
/// P-controller, and returns the radius of the path over one revolution.
fn circle_radius(p: &VehicleParams, steer: f64, speed: f64) -> f64 {
    let mut s = VehicleState { vx_mps: speed, ..VehicleState::default() };
    let control = |s: &VehicleState| {
        let u = (0.5 * (speed - s.vx_mps)).clamp(-1.0, 1.0);
        Controls { steer, throttle: u.max(0.0) + 0.05, brake: (-u).max(0.0) }
    };
    // Settle into the steady state.
    for _ in 0..3000 {
        let c = control(&s);
        step_vehicle(p, &mut s, &c, DT);
    }
    // One full revolution, sampled uniformly in time (constant speed: uniform on the circle).
    let mut pts = Vec::new();
    let mut turned = 0.0;
    while turned < std::f64::consts::TAU {
        let yaw0 = s.pose.yaw_rad;
        let c = control(&s);
        step_vehicle(p, &mut s, &c, DT);
        turned += una::sim::wrap_angle(s.pose.yaw_rad - yaw0).abs();
        pts.push((s.pose.x_m, s.pose.y_m));
        assert!(pts.len() < 1_000_000, "never completed a circle");
    }
    let n = pts.len() as f64;
    let cx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let cy = pts.iter().map(|p| p.1).sum::<f64>() / n;
    pts.iter().map(|p| (p.0 - cx).hypot(p.1 - cy)).sum::<f64>() / n
}

#[test]
fn low_speed_circle_matches_the_kinematic_radius() {
    let p = VehicleParams::default();
    for steer in [0.2, 0.5, -0.8] {
        let delta = steer * p.max_wheel_angle_rad();
        let expected = p.wheelbase_m() / delta.abs().tan();
        let r = circle_radius(&p, steer, 2.5);
        assert!((r - expected).abs() / expected < 0.05, "steer {steer}: radius {r:.2} m, L/tan δ = {expected:.2} m");
    }
}

#[test]
fn the_car_understeers_at_speed() {
    let p = VehicleParams::default();
    let steer = 0.05;
    let delta = steer * p.max_wheel_angle_rad();
    let kinematic = p.wheelbase_m() / delta.tan();
    let r = circle_radius(&p, steer, 20.0);
    // Understeer gradient of the default car: K = m_f/C_f − m_r/C_r > 0, so the
    // path at 20 m/s is wider than L/tan δ, by about 1 + K·v²/L.
    let m = p.mass_kg;
    let l = p.wheelbase_m();
    let k = m * p.cg_to_rear_m / l / p.cornering_stiffness_front_npr - m * p.cg_to_front_m / l / p.cornering_stiffness_rear_npr;
    let predicted = kinematic * (1.0 + k * 400.0 / l);
    assert!(r > 1.05 * kinematic, "radius {r:.1} m is not wider than kinematic {kinematic:.1} m");
    assert!((r - predicted).abs() / predicted < 0.10, "radius {r:.1} m, linear theory {predicted:.1} m");
}

#[test]
fn braking_from_50_kmh_stops_in_a_plausible_distance_and_stays_stopped() {
    let p = VehicleParams::default();
    let mut s = VehicleState { vx_mps: 50.0 / 3.6, ..VehicleState::default() };
    let brake = Controls { steer: 0.0, throttle: 0.0, brake: 1.0 };
    let mut steps = 0;
    while s.vx_mps > 0.0 {
        step_vehicle(&p, &mut s, &brake, DT);
        steps += 1;
        assert!(steps < 10_000);
    }
    let distance = s.pose.x_m;
    // Full braking at ~0.8 g from 13.9 m/s: 12 m; road cars take 10–20 m.
    assert!((10.0..20.0).contains(&distance), "stopped in {distance:.1} m");
    for _ in 0..500 {
        step_vehicle(&p, &mut s, &brake, DT);
    }
    assert_eq!(s.vx_mps, 0.0, "no reverse");
    assert!((s.pose.x_m - distance).abs() < 1e-9);
}

#[test]
fn no_nan_at_standstill_full_lock_or_at_the_friction_limit() {
    let p = VehicleParams::default();
    let mut s = VehicleState::default();
    for k in 0..4000 {
        let steer = if (k / 500) % 2 == 0 { 1.0 } else { -1.0 };
        let throttle = if (k / 250) % 2 == 0 { 0.0 } else { 1.0 };
        step_vehicle(&p, &mut s, &Controls { steer, throttle, brake: 0.0 }, DT);
        let v = [s.pose.x_m, s.pose.y_m, s.pose.yaw_rad, s.vx_mps, s.vy_mps, s.yaw_rate_radps, s.wheel_angle_rad];
        assert!(v.iter().all(|x| x.is_finite()), "step {k}: {s:?}");
    }
    // Full lock at 25 m/s saturates the tyres; the state stays finite and bounded.
    let mut s = VehicleState { vx_mps: 25.0, ..VehicleState::default() };
    for _ in 0..2000 {
        step_vehicle(&p, &mut s, &Controls { steer: 1.0, throttle: 1.0, brake: 0.0 }, DT);
        assert!(s.vx_mps.is_finite() && s.vy_mps.is_finite() && s.yaw_rate_radps.abs() < 10.0, "{s:?}");
    }
    // NaN and infinite inputs are ignored, not propagated.
    let mut s = VehicleState { vx_mps: 10.0, ..VehicleState::default() };
    step_vehicle(&p, &mut s, &Controls { steer: f64::NAN, throttle: f64::INFINITY, brake: f64::NAN }, DT);
    assert!(s.vx_mps.is_finite() && s.wheel_angle_rad == 0.0);
}

#[test]
fn steering_actuator_respects_its_rate_limit_and_lock() {
    let p = VehicleParams::default();
    let mut s = VehicleState { vx_mps: 5.0, ..VehicleState::default() };
    step_vehicle(&p, &mut s, &Controls { steer: -1.0, throttle: 0.0, brake: 0.0 }, DT);
    let per_step = p.max_wheel_rate_degps.to_radians() * DT;
    assert!((s.wheel_angle_rad - per_step).abs() < 1e-12, "left steer is a positive wheel angle, rate-limited");
    for _ in 0..200 {
        step_vehicle(&p, &mut s, &Controls { steer: -1.0, throttle: 0.0, brake: 0.0 }, DT);
    }
    assert!((s.wheel_angle_rad - p.max_wheel_angle_rad()).abs() < 1e-12);
}

#[test]
fn throttle_accelerates_to_a_drag_limited_speed() {
    let p = VehicleParams::default();
    let mut s = VehicleState::default();
    for _ in 0..1000 {
        step_vehicle(&p, &mut s, &Controls { steer: 0.0, throttle: 1.0, brake: 0.0 }, DT);
    }
    // 0–100 km/h for a mid-size car: roughly 8–12 s; after 10 s it is between 20 and 35 m/s.
    assert!((20.0..35.0).contains(&s.vx_mps), "{} m/s after 10 s", s.vx_mps);
}
