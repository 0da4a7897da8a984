//! `una bench`: the arguments of each benchmark and what it prints (the
//! measurements are [`crate::bench`]'s). `sim`, `record` and `update` are
//! here; `methods`, `render` and `input` have a file each. Results go to
//! stdout; `docs/benchmarks.md` keeps the record.

use clap::{Args, Subcommand};

use super::args::{JsonArgs, ScenarioArgs, SeedArgs};
use crate::config::Assets;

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
    /// Per-frame cost of the dataset recorder in the control loop.
    Record(RecordBenchArgs),
    /// SAC gradient updates per second at the paper's sizes, and the whole
    /// training loop in environment steps per second.
    Update(UpdateBenchArgs),
    /// Training cost per environment step of every method, relative to sac.
    Methods(super::bench_methods::MethodsBenchArgs),
    /// Frame time of each view at 1280x720 on the graphics adapter, against a clear-only frame.
    #[cfg(feature = "render")]
    Render(super::bench_render::RenderBenchArgs),
    /// Wheel-event-to-physics latency of the live loop, idle and with training in another thread.
    Input(super::bench_input::InputBenchArgs),
}

#[derive(Debug, Clone, Args)]
struct UpdateBenchArgs {
    /// Updates timed per round (after 20 of warm-up).
    #[arg(long, default_value_t = 300)]
    updates: usize,
    /// Rounds, each timing burn and then PyTorch; the ratio reported is the
    /// median of the ratios within a round (the machine's speed drifts).
    #[arg(long, default_value_t = 5)]
    rounds: usize,
    /// Environment steps of the training-loop measurement (0 skips it).
    #[arg(long, default_value_t = 1_500)]
    loop_steps: u64,
    /// Python interpreter for the PyTorch comparison (run when it can import torch).
    #[arg(long, default_value = "python3")]
    python: String,
    #[command(flatten)]
    device: super::args::DeviceArgs,
    #[command(flatten)]
    json: JsonArgs,
}

#[derive(Debug, Clone, Args)]
struct RecordBenchArgs {
    /// Frames recorded (in episodes of the steady driver on t1-straight).
    #[arg(long, default_value_t = 50_000)]
    frames: usize,
    /// Scratch folder for the datasets written [default: a folder under runs/].
    #[arg(long)]
    out: Option<std::path::PathBuf>,
    #[command(flatten)]
    json: JsonArgs,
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

/// Runs `una bench …`.
pub fn run(assets: &Assets, a: &BenchArgs) -> anyhow::Result<()> {
    match &a.what {
        BenchWhat::Sim(b) => sim(assets, b),
        BenchWhat::Record(b) => record(assets, b),
        BenchWhat::Update(b) => update(assets, b),
        BenchWhat::Methods(b) => super::bench_methods::run(b),
        #[cfg(feature = "render")]
        BenchWhat::Render(b) => super::bench_render::run(assets, b),
        BenchWhat::Input(b) => super::bench_input::run(assets, b),
    }
}

fn sim(assets: &Assets, b: &SimBenchArgs) -> anyhow::Result<()> {
    anyhow::ensure!(b.steps > 0 && b.repeats > 0, "--steps and --repeats must be at least 1");
    let tasks = b.scenarios.scenarios.iter().map(|name| assets.task(name)).collect::<Result<Vec<_>, _>>()?;
    let rows = crate::bench::sim::measure(&tasks, b.steps, b.repeats, b.seed.seed);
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

fn record(assets: &Assets, b: &RecordBenchArgs) -> anyhow::Result<()> {
    anyhow::ensure!(b.frames > 0, "--frames must be at least 1");
    let task = assets.task("t1-straight")?;
    let scratch = b.out.clone().unwrap_or_else(|| std::path::PathBuf::from("runs/bench-record"));
    // Cleared whole before each run: only ever a folder of this benchmark's.
    super::args::check_results_folder(&scratch, "this benchmark's scratch data", |n| matches!(n, "dataset" | "sync.journal"))?;
    let report = crate::bench::record::measure(&task, b.frames, &scratch)?;
    if b.json.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!("{:<34} {:>9} {:>9} {:>9} {:>10}", "per frame (µs)", "mean", "p50", "p99", "max");
        for (name, l) in [
            ("recorder push (writer thread)", &report.recorder_push),
            ("baseline: synchronous write", &report.baseline_synchronous_journal_write),
            ("env step (for scale)", &report.env_step),
        ] {
            println!("{name:<34} {:>9.3} {:>9.3} {:>9.3} {:>10.1}", l.mean_us, l.p50_us, l.p99_us, l.max_us);
        }
        println!(
            "{} frames in {} episodes; push = {:.2}× an env step, {:.2}× the synchronous write; goal: mean < 5 µs, max < 1000 µs",
            report.frames, report.episodes, report.push_vs_env_step, report.push_vs_synchronous
        );
    }
    Ok(())
}

fn update(assets: &Assets, b: &UpdateBenchArgs) -> anyhow::Result<()> {
    anyhow::ensure!(b.updates > 0, "--updates must be at least 1");
    anyhow::ensure!(b.rounds > 0, "--rounds must be at least 1");
    let device = b.device.device()?;
    // The training loop's task, loaded only when it is measured.
    let task = if b.loop_steps > 0 { Some(assets.task("t1-straight")?) } else { None };
    let settings =
        crate::bench::update::UpdateSettings { updates: b.updates, rounds: b.rounds, loop_steps: b.loop_steps, python: b.python.clone() };
    let report = crate::bench::update::measure(task.as_ref(), &settings, &device)?;
    if b.json.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!(
            "SAC update (batch {}, 2x{} ReLU, obs {}): {:.1} updates/s (burn, device {}; median of {} rounds)",
            report.batch_size, report.hidden, report.obs_dim, report.updates_per_s, b.device.device, report.rounds
        );
        match (report.torch_updates_per_s, report.ratio_vs_torch, report.ratio_range) {
            (Some(t), Some(r), Some((lo, hi))) => {
                println!("{}: {t:.1} updates/s; ratio burn/torch {r:.2} (median within a round; range {lo:.2}-{hi:.2})", report.torch_note);
            }
            _ => println!("{}", report.torch_note),
        }
        if let Some(l) = report.training_loop_env_steps_per_s {
            println!("training loop (t1-straight, 1 update per step): {l:.1} env steps/s");
        }
    }
    Ok(())
}
