//! How fast the simulator steps on one core. Three measurements in the
//! same run: control steps per second of the full environment with traffic
//! (observation, reward, collisions included); the same with the road
//! projection done by full search instead of from the last segment (the
//! baseline the ratio is against); and bare physics sub-steps of the ego
//! alone.

use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use super::median;
use crate::env::{DrivingEnv, Env};
use crate::sim::{Controls, ProjectionMode, Task};

/// One task's rates.
#[derive(Debug, Serialize)]
pub struct SimBenchRow {
    /// The task.
    pub scenario: String,
    /// Its traffic cars.
    pub traffic_cars: usize,
    /// Physics sub-steps per control step.
    pub substeps_per_control_step: u32,
    /// Control steps per second of the environment.
    pub env_steps_per_s: f64,
    /// The same with the road projection by full search (the baseline).
    pub baseline_brute_force_steps_per_s: f64,
    /// `env_steps_per_s` over the baseline.
    pub speedup_vs_baseline: f64,
    /// Bare physics sub-steps per second of the ego alone.
    pub physics_substeps_per_s: f64,
    /// The environment's physics sub-steps per second.
    pub env_physics_substeps_per_s: f64,
    /// The goal, control steps per second.
    pub goal_steps_per_s: f64,
    /// `env_steps_per_s` over the goal.
    pub fraction_of_goal: f64,
}

/// The environment's goal, control steps per second on one core.
pub const GOAL_STEPS_PER_S: f64 = 500_000.0;

/// A deterministic, cheap action sequence that keeps the car on the move.
fn action_at(step: u64) -> [f32; 2] {
    let t = step as f32 * 0.05;
    [0.04 * (0.7 * t).sin(), 0.35]
}

/// Control steps per second of `steps` steps of the environment with
/// traffic, its road projection done by `mode`.
fn env_rate(task: &Arc<Task>, mode: ProjectionMode, steps: u64, seed: u64) -> f64 {
    let mut env = DrivingEnv::new(Arc::clone(task));
    let mut episode = seed;
    env.reset(episode);
    env.world_mut().projection = mode;
    let start = Instant::now();
    for k in 0..steps {
        let s = env.step(&action_at(k));
        if s.terminated || s.truncated {
            episode += 1;
            env.reset(episode);
            env.world_mut().projection = mode;
        }
        std::hint::black_box(&s.obs);
    }
    steps as f64 / start.elapsed().as_secs_f64()
}

/// Physics sub-steps per second of the ego alone.
fn physics_rate(task: &Arc<Task>, substeps: u64, seed: u64) -> f64 {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut world = task.spawn(&mut rng);
    world.traffic.cars.clear();
    let start = Instant::now();
    for k in 0..substeps {
        let a = action_at(k / 5);
        world.step(&Controls::from_action(f64::from(a[0]), f64::from(a[1])));
        if k % 2000 == 1999 {
            world = task.spawn(&mut rng);
            world.traffic.cars.clear();
        }
    }
    std::hint::black_box(world.ego);
    substeps as f64 / start.elapsed().as_secs_f64()
}

/// Each task's rates: `steps` control steps a measurement, the median of
/// `repeats`, after a warm-up.
#[must_use]
pub fn measure(tasks: &[Arc<Task>], steps: u64, repeats: u32, seed: u64) -> Vec<SimBenchRow> {
    let mut rows = Vec::new();
    for task in tasks {
        let substeps = task.scenario.rates.substeps();
        // Warm-up.
        env_rate(task, ProjectionMode::Hinted, steps / 10 + 1, seed);
        let mut fast = Vec::new();
        let mut base = Vec::new();
        let mut phys = Vec::new();
        for _ in 0..repeats {
            fast.push(env_rate(task, ProjectionMode::Hinted, steps, seed));
            base.push(env_rate(task, ProjectionMode::BruteForce, steps, seed));
            phys.push(physics_rate(task, steps * u64::from(substeps), seed));
        }
        let (f, bl, p) = (median(fast), median(base), median(phys));
        rows.push(SimBenchRow {
            scenario: task.scenario.name.clone(),
            traffic_cars: task.scenario.traffic.len(),
            substeps_per_control_step: substeps,
            env_steps_per_s: f,
            baseline_brute_force_steps_per_s: bl,
            speedup_vs_baseline: f / bl,
            physics_substeps_per_s: p,
            env_physics_substeps_per_s: f * f64::from(substeps),
            goal_steps_per_s: GOAL_STEPS_PER_S,
            fraction_of_goal: f / GOAL_STEPS_PER_S,
        });
    }
    rows
}
