//! The dataset recorder's cost per frame in the control loop: its hand-off
//! to the writer thread, against the baseline of encoding and writing each
//! frame to a journal from the loop itself, with an environment step for
//! scale. Real frames: the steady driver's episodes on one task.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use super::{BenchError, io};
use crate::env::{DrivingEnv, Env};
use crate::sim::Task;

#[derive(Debug, Serialize)]
/// A per-frame cost, µs.
pub struct Latency {
    /// Mean.
    pub mean_us: f64,
    /// Median.
    pub p50_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// Largest.
    pub max_us: f64,
}

/// The [`Latency`] of costs in ns.
fn latency(mut ns: Vec<u64>) -> Latency {
    ns.sort_unstable();
    let n = ns.len().max(1);
    let at = |q: f64| ns.get(((n as f64 - 1.0) * q) as usize).copied().unwrap_or(0) as f64 / 1000.0;
    Latency { mean_us: ns.iter().sum::<u64>() as f64 / n as f64 / 1000.0, p50_us: at(0.5), p99_us: at(0.99), max_us: at(1.0) }
}

#[derive(Debug, Serialize)]
/// The recorder's cost per frame against the baseline's.
pub struct RecordBenchReport {
    /// Frames recorded.
    pub frames: usize,
    /// Their episodes.
    pub episodes: usize,
    /// The recorder's hand-off to its writer thread.
    pub recorder_push: Latency,
    /// The baseline: encoding and writing each frame from the loop itself.
    pub baseline_synchronous_journal_write: Latency,
    /// An environment step, for scale.
    pub env_step: Latency,
    /// Mean push over mean step.
    pub push_vs_env_step: f64,
    /// Mean push over the baseline's mean.
    pub push_vs_synchronous: f64,
    /// The goal for the mean push, µs.
    pub goal_mean_us: f64,
    /// The goal for the largest push, µs.
    pub goal_max_us: f64,
}

/// Episodes of real frames of `task` (the default persona), with the time
/// each env step took.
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

/// Records `frames` frames of `task` into `scratch/dataset` (the folder is
/// cleared first: give one of this benchmark's own) and writes them the
/// baseline's way to `scratch/sync.journal`.
///
/// # Errors
/// When the scratch files cannot be written.
pub fn measure(task: &Arc<Task>, frames: usize, scratch: &Path) -> Result<RecordBenchReport, BenchError> {
    use std::io::Write as _;

    use crate::dataset::{EpisodeKind, EpisodeStart, Recorder};
    let spec = crate::session::dataset_spec(std::slice::from_ref(task))?;
    let _ = std::fs::remove_dir_all(scratch);
    std::fs::create_dir_all(scratch).map_err(io(scratch))?;
    let (episodes, step_ns) = bench_frames(task, frames);

    // The recorder: hand-off to the writer thread.
    let mut rec = Recorder::open(&scratch.join("dataset"), &spec)?;
    let mut push_ns = Vec::with_capacity(frames);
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
    let journal = scratch.join("sync.journal");
    let mut file = std::io::BufWriter::with_capacity(1 << 16, std::fs::File::create(&journal).map_err(io(&journal))?);
    let mut sync_ns = Vec::with_capacity(frames);
    let (mut buf, mut scratch_buf) = (Vec::new(), Vec::new());
    for ep in &episodes {
        for f in ep {
            let t = Instant::now();
            buf.clear();
            crate::dataset::journal::encode_frame(&mut buf, &mut scratch_buf, f);
            file.write_all(&buf).map_err(io(&journal))?;
            file.flush().map_err(io(&journal))?;
            sync_ns.push(t.elapsed().as_nanos() as u64);
        }
    }
    Ok(RecordBenchReport {
        frames: push_ns.len(),
        episodes: episodes.len(),
        push_vs_env_step: latency(push_ns.clone()).mean_us / latency(step_ns.clone()).mean_us.max(1e-9),
        push_vs_synchronous: latency(push_ns.clone()).mean_us / latency(sync_ns.clone()).mean_us.max(1e-9),
        recorder_push: latency(push_ns),
        baseline_synchronous_journal_write: latency(sync_ns),
        env_step: latency(step_ns),
        goal_mean_us: 5.0,
        goal_max_us: 1000.0,
    })
}
