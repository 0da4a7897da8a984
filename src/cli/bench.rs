//! `una bench sim`: how fast the simulator steps on one core.
//!
//! Three measurements in the same run: control steps per second of the full
//! environment with traffic (observation, reward, collisions included); the
//! same with the road projection done by full search instead of from the last
//! segment (the baseline the ratio is against); and bare physics sub-steps of
//! the ego alone. Results go to stdout; `docs/benchmarks.md` keeps the record.

use std::sync::Arc;
use std::time::Instant;

use clap::{Args, Subcommand};
use serde::Serialize;

use super::args::{JsonArgs, ScenarioArgs, SeedArgs};
use crate::config::Assets;
use crate::env::{DrivingEnv, Env};
use crate::sim::{Controls, ProjectionMode, Task};

/// Arguments of `una bench`.
#[derive(Debug, Clone, Args)]
pub struct BenchArgs {
    /// What to measure.
    #[command(subcommand)]
    what: BenchWhat,
}

/// Benchmarks.
#[derive(Debug, Clone, Subcommand)]
enum BenchWhat {
    /// Environment control steps per second on one core, with traffic.
    Sim(SimBenchArgs),
}

#[derive(Debug, Clone, Args)]
struct SimBenchArgs {
    #[command(flatten)]
    scenarios: ScenarioArgs,
    /// Control steps measured per scenario and variant.
    #[arg(long, default_value_t = 400_000)]
    steps: u64,
    /// Repetitions; the median is reported.
    #[arg(long, default_value_t = 3)]
    repeats: u32,
    #[command(flatten)]
    seed: SeedArgs,
    #[command(flatten)]
    json: JsonArgs,
}

#[derive(Debug, Serialize)]
struct SimBenchRow {
    scenario: String,
    traffic_cars: usize,
    substeps_per_control_step: u32,
    env_steps_per_s: f64,
    baseline_brute_force_steps_per_s: f64,
    speedup_vs_baseline: f64,
    physics_substeps_per_s: f64,
    env_physics_substeps_per_s: f64,
    goal_steps_per_s: f64,
    fraction_of_goal: f64,
}

const GOAL_STEPS_PER_S: f64 = 500_000.0;

/// Runs `una bench …`.
pub fn run(assets: &Assets, a: &BenchArgs) -> anyhow::Result<()> {
    match &a.what {
        BenchWhat::Sim(b) => sim(assets, b),
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// A deterministic, cheap action sequence that keeps the car on the move.
fn action_at(step: u64) -> [f32; 2] {
    let t = step as f32 * 0.05;
    [0.04 * (0.7 * t).sin(), 0.35]
}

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

fn sim(assets: &Assets, b: &SimBenchArgs) -> anyhow::Result<()> {
    anyhow::ensure!(b.steps > 0 && b.repeats > 0, "--steps and --repeats must be at least 1");
    let mut rows = Vec::new();
    for name in &b.scenarios.scenarios {
        let task = assets.task(name)?;
        let substeps = task.scenario.rates.substeps();
        // Warm-up.
        env_rate(&task, ProjectionMode::Hinted, b.steps / 10 + 1, b.seed.seed);
        let mut fast = Vec::new();
        let mut base = Vec::new();
        let mut phys = Vec::new();
        for _ in 0..b.repeats {
            fast.push(env_rate(&task, ProjectionMode::Hinted, b.steps, b.seed.seed));
            base.push(env_rate(&task, ProjectionMode::BruteForce, b.steps, b.seed.seed));
            phys.push(physics_rate(&task, b.steps * u64::from(substeps), b.seed.seed));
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
    if b.json.json {
        println!("{}", serde_json::to_string(&rows)?);
    } else {
        println!(
            "{:<12} {:>5} {:>14} {:>16} {:>8} {:>18} {:>8}",
            "scenario", "cars", "env steps/s", "brute-force /s", "speedup", "ego substeps/s", "of goal"
        );
        for r in &rows {
            println!(
                "{:<12} {:>5} {:>14.0} {:>16.0} {:>7.2}x {:>18.0} {:>7.0}%",
                r.scenario,
                r.traffic_cars,
                r.env_steps_per_s,
                r.baseline_brute_force_steps_per_s,
                r.speedup_vs_baseline,
                r.physics_substeps_per_s,
                100.0 * r.fraction_of_goal
            );
        }
    }
    Ok(())
}
