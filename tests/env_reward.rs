//! Reward signs and terminations in the real environment.

#![allow(clippy::expect_used, clippy::unwrap_used)] // test code: a failed expect is a failed test

mod common;

use std::sync::Arc;

use una::drivers::{Policy, run_episode};
use una::env::{DrivingEnv, Env, Outcome};
use una::sim::Task;

fn variant(base: &str, edit: impl FnOnce(&mut una::sim::Scenario)) -> Arc<Task> {
    let t = common::task(base);
    let mut sc = t.scenario.clone();
    edit(&mut sc);
    Arc::new(Task::new(sc, Arc::clone(&t.town), t.vehicle.clone()).expect("variant is valid"))
}

#[test]
fn reaching_the_target_pays() {
    for scenario in ["t1-straight", "t2-curve"] {
        let task = common::task(scenario);
        let mut env = DrivingEnv::new(Arc::clone(&task));
        let mut driver = common::driver(&task, "steady");
        let mut last = None;
        let s = run_episode(&mut env, &mut driver, 5, |_, step| last = Some(step.clone()));
        let last = last.expect("at least one step");
        assert_eq!(s.outcome, Outcome::Success);
        assert!(last.terminated && !last.truncated);
        assert!(last.info.terms.success > 0.0 && last.reward > 40.0, "{:?}", last.info.terms);
        assert!(last.info.target_distance_m <= 5.0);
    }
}

#[test]
fn a_collision_costs_reward_and_ends_the_episode() {
    // No traffic but one parked car 25 m ahead in the ego's lane; full throttle.
    let task = variant("t1-straight", |sc| {
        sc.traffic.truncate(1);
        sc.traffic[0].s_m = 70.0;
        sc.traffic[0].speed_mps = 0.0;
        sc.traffic[0].desired_speed_mps = Some(0.0);
        sc.traffic[0].jitter_s_m = 0.0;
    });
    let mut env = DrivingEnv::new(task);
    env.reset(1);
    let mut outcome = None;
    for _ in 0..400 {
        let s = env.step(&[0.0, 1.0]);
        if s.terminated {
            outcome = s.info.outcome;
            assert!(s.info.terms.collision < 0.0 && s.reward < -40.0);
            break;
        }
    }
    assert_eq!(outcome, Some(Outcome::Collision));
}

#[test]
fn lane_departure_and_leaving_the_road_cost_reward() {
    let task = variant("t1-straight", |sc| sc.traffic.clear());
    let mut env = DrivingEnv::new(task);
    env.reset(2);
    let mut departed = false;
    let mut end = None;
    for k in 0..600 {
        // Straight for a while, then steer right off the road.
        let steer = if k < 60 { 0.0 } else { 0.15 };
        let s = env.step(&[steer, 0.4]);
        if s.info.terms.lane_departure < 0.0 {
            departed = true;
        }
        if s.terminated || s.truncated {
            end = Some(s);
            break;
        }
    }
    let end = end.expect("the episode ends");
    assert!(departed, "crossing the lane marking was not penalised");
    assert_eq!(end.info.outcome, Some(Outcome::OffRoad));
    assert!(end.terminated && end.info.terms.off_road < 0.0 && end.reward < -40.0);
}

#[test]
fn abrupt_and_counter_steering_cost_reward() {
    let task = variant("t1-straight", |sc| sc.traffic.clear());
    let mut env = DrivingEnv::new(task);
    env.reset(3);
    for _ in 0..40 {
        env.step(&[0.0, 0.5]);
    }
    let smooth = env.step(&[0.0, 0.5]);
    let jerk = env.step(&[0.6, 0.5]);
    let back = env.step(&[-0.6, 0.5]);
    assert!(jerk.info.terms.abrupt_steering < 0.0);
    assert!(back.info.terms.counter_steering < 0.0);
    assert!(jerk.reward < smooth.reward && back.reward < smooth.reward);
}

#[test]
fn the_time_limit_truncates_rather_than_terminates() {
    let task = variant("t1-straight", |sc| {
        sc.traffic.clear();
        sc.time_limit_s = 2.0;
    });
    let mut env = DrivingEnv::new(task);
    env.reset(4);
    let mut last = None;
    for _ in 0..100 {
        let s = env.step(&[0.0, 0.0]);
        let done = s.terminated || s.truncated;
        last = Some(s);
        if done {
            break;
        }
    }
    let last = last.expect("steps");
    assert!(last.truncated && !last.terminated);
    assert_eq!(last.info.outcome, Some(Outcome::Timeout));
    assert_eq!(last.info.step, 40);
}

#[test]
fn non_finite_actions_are_ignored_and_the_observation_stays_finite() {
    let task = common::task("t2-curve");
    let mut env = DrivingEnv::new(task);
    let obs = env.reset(9);
    assert_eq!(obs.len(), env.observation_dim());
    for _ in 0..50 {
        let s = env.step(&[f32::NAN, f32::INFINITY]);
        assert!(s.obs.iter().all(|v| v.is_finite()) && s.reward.is_finite());
        assert_eq!(s.info.applied_action, [0.0, 0.0]);
    }
}

/// A driver that pushes the throttle and never steers.
struct Straight;
impl Policy for Straight {
    fn reset(&mut self, _seed: u64) {}
    fn act(&mut self, _obs: &[f32]) -> [f32; 2] {
        [0.0, 0.6]
    }
}

#[test]
fn ignoring_the_curve_ends_off_road() {
    let task = variant("t2-curve", |sc| sc.traffic.clear());
    let mut env = DrivingEnv::new(task);
    let s = run_episode(&mut env, &mut Straight, 1, |_, _| {});
    assert_eq!(s.outcome, Outcome::OffRoad);
}
