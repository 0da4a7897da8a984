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
use super::bench_stats::median;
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
        BenchWhat::Record(b) => record(assets, b),
        BenchWhat::Update(b) => update(assets, b),
        BenchWhat::Methods(b) => super::bench_methods::run(b),
        #[cfg(feature = "render")]
        BenchWhat::Render(b) => super::bench_render::run(assets, b),
        BenchWhat::Input(b) => super::bench_input::run(assets, b),
    }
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

#[derive(Debug, Serialize)]
struct Latency {
    mean_us: f64,
    p50_us: f64,
    p99_us: f64,
    max_us: f64,
}

fn latency(mut ns: Vec<u64>) -> Latency {
    ns.sort_unstable();
    let n = ns.len().max(1);
    let at = |q: f64| ns.get(((n as f64 - 1.0) * q) as usize).copied().unwrap_or(0) as f64 / 1000.0;
    Latency { mean_us: ns.iter().sum::<u64>() as f64 / n as f64 / 1000.0, p50_us: at(0.5), p99_us: at(0.99), max_us: at(1.0) }
}

#[derive(Debug, Serialize)]
struct RecordBenchReport {
    frames: usize,
    episodes: usize,
    recorder_push: Latency,
    baseline_synchronous_journal_write: Latency,
    env_step: Latency,
    push_vs_env_step: f64,
    push_vs_synchronous: f64,
    goal_mean_us: f64,
    goal_max_us: f64,
}

/// Episodes of real frames (steady driver, t1-straight), with the time each env step took.
fn bench_frames(task: &Arc<Task>, frames: usize) -> (Vec<Vec<crate::dataset::Frame>>, Vec<u64>) {
    use crate::drivers::{Policy, ScriptedDriver};
    use crate::session::{ActionSources, frame_for_step, scripted_raw_input, world_pose};
    let mut env = DrivingEnv::new(Arc::clone(task));
    let p = crate::drivers::Persona::default();
    let dt = task.scenario.rates.control_dt_s();
    let mut driver = ScriptedDriver::new(p, dt, task.vehicle.wheelbase_m(), task.vehicle.max_wheel_angle_rad());
    let mut episodes = Vec::new();
    let mut step_ns = Vec::with_capacity(frames);
    let mut total = 0;
    let mut seed = 1;
    while total < frames {
        let mut obs = env.reset(seed);
        driver.reset(seed);
        let mut ep = Vec::new();
        for k in 0.. {
            let pose = world_pose(env.world_mut());
            let a = driver.act(&obs);
            let t = Instant::now();
            let step = env.step(&a);
            step_ns.push(t.elapsed().as_nanos() as u64);
            let src = ActionSources { human: Some(a), ai: None, intervention: true, raw_input: Some(scripted_raw_input(a)) };
            let done = step.terminated || step.truncated || total + ep.len() + 1 >= frames;
            let next = step.obs.clone();
            let mut f = frame_for_step(k, dt, obs, pose, &step, src);
            f.truncated |= done && !f.terminated;
            ep.push(f);
            if done {
                break;
            }
            obs = next;
        }
        total += ep.len();
        episodes.push(ep);
        seed += 1;
    }
    (episodes, step_ns)
}

fn record(assets: &Assets, b: &RecordBenchArgs) -> anyhow::Result<()> {
    use std::io::Write as _;

    use crate::dataset::{EpisodeKind, EpisodeStart, Recorder};
    anyhow::ensure!(b.frames > 0, "--frames must be at least 1");
    let task = assets.task("t1-straight")?;
    let spec = crate::session::dataset_spec(std::slice::from_ref(&task)).map_err(anyhow::Error::msg)?;
    let scratch = b.out.clone().unwrap_or_else(|| std::path::PathBuf::from("runs/bench-record"));
    // Cleared whole before each run: only ever a folder of this benchmark's.
    super::args::check_results_folder(&scratch, "this benchmark's scratch data", |n| matches!(n, "dataset" | "sync.journal"))?;
    let _ = std::fs::remove_dir_all(&scratch);
    std::fs::create_dir_all(&scratch)?;
    let (episodes, step_ns) = bench_frames(&task, b.frames);

    // The recorder: hand-off to the writer thread.
    let mut rec = Recorder::open(&scratch.join("dataset"), &spec)?;
    let mut push_ns = Vec::with_capacity(b.frames);
    for (i, ep) in episodes.iter().enumerate() {
        let start = EpisodeStart {
            driver: "steady".into(),
            scenario: task.scenario.name.clone(),
            seed: i as u64,
            kind: EpisodeKind::Demonstration,
        };
        rec.begin_episode(start)?;
        for f in ep {
            let f = f.clone();
            let t = Instant::now();
            rec.push(f)?;
            push_ns.push(t.elapsed().as_nanos() as u64);
        }
        rec.end_episode("success")?;
    }
    rec.finish()?;

    // Baseline: the naive recorder, encoding and writing each frame to the
    // journal file from the control loop itself (no sync).
    let mut file = std::io::BufWriter::with_capacity(1 << 16, std::fs::File::create(scratch.join("sync.journal"))?);
    let mut sync_ns = Vec::with_capacity(b.frames);
    let (mut buf, mut scratch_buf) = (Vec::new(), Vec::new());
    for ep in &episodes {
        for f in ep {
            let t = Instant::now();
            buf.clear();
            crate::dataset::journal::encode_frame(&mut buf, &mut scratch_buf, f);
            file.write_all(&buf)?;
            file.flush()?;
            sync_ns.push(t.elapsed().as_nanos() as u64);
        }
    }
    let report = RecordBenchReport {
        frames: push_ns.len(),
        episodes: episodes.len(),
        push_vs_env_step: latency(push_ns.clone()).mean_us / latency(step_ns.clone()).mean_us.max(1e-9),
        push_vs_synchronous: latency(push_ns.clone()).mean_us / latency(sync_ns.clone()).mean_us.max(1e-9),
        recorder_push: latency(push_ns),
        baseline_synchronous_journal_write: latency(sync_ns),
        env_step: latency(step_ns),
        goal_mean_us: 5.0,
        goal_max_us: 1000.0,
    };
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

#[derive(Debug, Serialize)]
struct UpdateBenchReport {
    batch_size: usize,
    hidden: usize,
    obs_dim: usize,
    rounds: usize,
    /// Median over the rounds.
    updates_per_s: f64,
    /// Median over the rounds.
    torch_updates_per_s: Option<f64>,
    /// Median of the rounds' ratios.
    ratio_vs_torch: Option<f64>,
    /// Lowest and highest ratio of a round.
    ratio_range: Option<(f64, f64)>,
    torch_note: String,
    training_loop_env_steps_per_s: Option<f64>,
}

/// Updates per second of `bench/sac_update_torch.py` on two threads, and
/// what ran (or why it did not).
fn torch_update_rate(python: &str, script: &std::path::Path, updates: usize) -> (Option<f64>, String) {
    match std::process::Command::new(python)
        .arg(script)
        .arg(updates.to_string())
        .arg("2")
        // PyTorch runs with glibc's defaults, as its users run it (una's own
        // malloc settings are in main.rs).
        .env_remove("GLIBC_TUNABLES")
        .output()
    {
        Ok(o) if o.status.success() => {
            let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_default();
            match v["updates_per_s"].as_f64() {
                Some(r) => (Some(r), "PyTorch, 2 threads".to_owned()),
                None => (None, "PyTorch comparison skipped: the script printed no updates_per_s".to_owned()),
            }
        }
        Ok(o) => (None, format!("PyTorch comparison skipped: {}", String::from_utf8_lossy(&o.stderr).lines().last().unwrap_or("failed"))),
        Err(e) => (None, format!("PyTorch comparison skipped: cannot run {python}: {e}")),
    }
}

fn update(assets: &Assets, b: &UpdateBenchArgs) -> anyhow::Result<()> {
    use crate::train::{Agent, SacConfig};
    use rand::SeedableRng;
    anyhow::ensure!(b.updates > 0, "--updates must be at least 1");
    anyhow::ensure!(b.rounds > 0, "--rounds must be at least 1");
    let device = b.device.device()?;
    let (obs_dim, act_dim) = (crate::env::OBS_DIM, 2);
    let cfg = SacConfig::default();
    let mut sac = Agent::new(obs_dim, act_dim, cfg.clone(), 1, &device);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let batch = crate::train::Batch::uniform(&mut rng, cfg.batch_size, obs_dim, act_dim);
    for _ in 0..20 {
        sac.update(&batch, None)?;
    }
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("bench/sac_update_torch.py");
    let (mut ours, mut theirs, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
    let (mut note, mut torch_runs) = (String::new(), true);
    for _ in 0..b.rounds {
        let start = Instant::now();
        for _ in 0..b.updates {
            sac.update(&batch, None)?;
        }
        let rate = b.updates as f64 / start.elapsed().as_secs_f64();
        ours.push(rate);
        // PyTorch, the same update, in the same round (skipped for good
        // once it cannot run).
        if !torch_runs {
            continue;
        }
        let (torch, why) = torch_update_rate(&b.python, &script, b.updates);
        note = why;
        match torch {
            Some(t) => {
                theirs.push(t);
                ratios.push(rate / t);
            }
            None => torch_runs = false,
        }
    }
    let updates_per_s = median(ours);
    let torch = (!theirs.is_empty()).then(|| median(theirs));
    let ratio_range =
        (!ratios.is_empty()).then(|| (ratios.iter().copied().fold(f64::INFINITY, f64::min), ratios.iter().copied().fold(0.0, f64::max)));
    let ratio = (!ratios.is_empty()).then(|| median(ratios));

    // The whole loop: acting, environment, one update per step.
    let loop_rate = if b.loop_steps > 0 {
        use crate::train::trainer::{RunParts, TrainConfig, Trainer, train};
        let task = assets.task("t1-straight")?;
        let learning_starts = 256usize;
        let mut tc = TrainConfig::new("t1-straight", crate::train::Method::Sac, b.loop_steps + learning_starts as u64, 1);
        tc.eval_episodes = 1;
        tc.checkpoint_every = 0;
        tc.sac = SacConfig { learning_starts, ..SacConfig::default() };
        let mut t = Trainer::new(tc, DrivingEnv::new(task), "bench", None, &device, RunParts::default())?;
        let mut t0 = None;
        train(&mut t, |step, _| {
            if step == learning_starts as u64 {
                t0 = Some(Instant::now());
            }
        })?;
        t0.map(|t0| b.loop_steps as f64 / t0.elapsed().as_secs_f64())
    } else {
        None
    };
    let report = UpdateBenchReport {
        batch_size: cfg.batch_size,
        hidden: cfg.hidden,
        obs_dim,
        rounds: b.rounds,
        updates_per_s,
        torch_updates_per_s: torch,
        ratio_vs_torch: ratio,
        ratio_range,
        torch_note: note,
        training_loop_env_steps_per_s: loop_rate,
    };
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
