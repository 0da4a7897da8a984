//! SAC: seeded determinism, NaN handling, truncation vs termination, and
//! learning on the known answer (Pendulum-v1).
//!
//! The fast tier checks a lower bar on one seed; the full check (mean
//! evaluation return ≥ −200 within 20k steps for 3 seeds) is
//! `cargo test --release --test train -- --ignored`.

#![allow(clippy::expect_used, clippy::unwrap_used)] // test code: a failed expect is a failed test

mod common;

use una::env::{Env, Pendulum};
use una::train::device::training_device;
use una::train::trainer::{RunParts, TrainConfig, Trainer, train};
use una::train::{Agent, Batch, Method, SacConfig, UpdateError};

fn small_sac() -> SacConfig {
    SacConfig { hidden: 32, batch_size: 32, learning_starts: 100, replay_capacity: 10_000, ..SacConfig::default() }
}

fn config(steps: u64, seed: u64, sac: SacConfig) -> TrainConfig {
    let mut c = TrainConfig::new("pendulum", Method::Sac, steps, seed);
    c.eval_episodes = 3;
    c.checkpoint_every = 0;
    c.sac = sac;
    c
}

#[test]
fn the_same_seed_trains_identically_and_another_seed_does_not() {
    let run = |seed: u64| {
        let dir = tempfile::tempdir().unwrap();
        let mut t = Trainer::new(
            config(600, seed, small_sac()),
            Pendulum::new(),
            "pendulum-v1",
            Some(dir.path()),
            &training_device(),
            RunParts::default(),
        )
        .unwrap();
        let last = train(&mut t, |_, _| {}).unwrap().unwrap();
        let metrics = std::fs::read_to_string(dir.path().join("metrics.csv")).unwrap();
        // steps/s is wall-clock: drop that column before comparing.
        let metrics: Vec<String> = metrics.lines().map(|l| l.rsplit_once(',').map_or(l, |(a, _)| a).to_owned()).collect();
        assert!(dir.path().join("config.json").is_file());
        (last.mean_return, metrics)
    };
    let (a, ma) = run(4);
    let (b, mb) = run(4);
    let (c, _) = run(5);
    assert_eq!(ma.len(), 1 + 3, "three 200-step episodes");
    assert_eq!(a.to_bits(), b.to_bits());
    assert_eq!(ma, mb);
    assert_ne!(a.to_bits(), c.to_bits());
}

#[test]
fn a_nan_in_the_batch_is_a_clear_error() {
    let mut sac = Agent::new(3, 1, small_sac(), 1, &training_device());
    let mut batch = Batch {
        size: 2,
        obs: vec![0.0; 6],
        action: vec![0.5, -0.5],
        reward: vec![1.0, f32::NAN],
        next_obs: vec![0.0; 6],
        terminated: vec![0.0, 0.0],
        extra: Vec::new(),
    };
    let err = sac.update(&batch, None).unwrap_err();
    assert!(matches!(err, UpdateError::NonFinite { what: "critic", .. }), "{err}");
    assert!(err.to_string().contains("critic"));
    batch.reward[1] = 1.0;
    assert!(sac.update(&batch, None).is_ok(), "the agent is intact after a refused update");
}

#[test]
fn terminated_stops_bootstrapping_but_truncated_does_not() {
    // One transition repeated: r = 1 from a state to itself. With
    // bootstrapping Q grows toward 1/(1−γ); without, it stays near 1.
    let learn = |terminated: f32| {
        let cfg = SacConfig { hidden: 16, batch_size: 8, learning_rate: 3e-3, initial_alpha: 1e-3, ..small_sac() };
        let mut sac = Agent::new(3, 1, cfg, 2, &training_device());
        let batch = Batch {
            size: 8,
            obs: vec![0.1; 24],
            action: vec![0.0; 8],
            reward: vec![1.0; 8],
            next_obs: vec![0.1; 24],
            terminated: vec![terminated; 8],
            extra: Vec::new(),
        };
        let mut loss = 0.0;
        for _ in 0..600 {
            loss = sac.update(&batch, None).unwrap().critic_loss;
        }
        (sac.q_value(&[0.1, 0.1, 0.1], &[0.0]), loss)
    };
    let (q_term, _) = learn(1.0);
    let (q_boot, _) = learn(0.0);
    assert!((q_term - 1.0).abs() < 0.2, "terminal Q {q_term}");
    assert!(q_boot > 3.0, "bootstrapped Q {q_boot}");
}

fn pendulum_eval(steps: u64, seed: u64) -> f64 {
    let sac = SacConfig { learning_starts: 1000, ..SacConfig::default() };
    let mut cfg = config(steps, seed, sac);
    cfg.eval_episodes = 10;
    let mut t = Trainer::new(cfg, Pendulum::new(), "pendulum-v1", None, &training_device(), RunParts::default()).unwrap();
    train(&mut t, |_, _| {}).unwrap().unwrap().mean_return
}

#[test]
fn sac_learns_to_swing_up_the_pendulum_lower_bar() {
    let r = pendulum_eval(PENDULUM_FAST_STEPS, 1);
    assert!(r >= PENDULUM_FAST_BAR, "mean evaluation return {r:.1} after {PENDULUM_FAST_STEPS} steps, bar {PENDULUM_FAST_BAR}");
}

/// The fast tier's budget and bar (a random policy scores about −1200).
const PENDULUM_FAST_STEPS: u64 = 6_000;
const PENDULUM_FAST_BAR: f64 = -400.0;

#[test]
#[ignore = "known answer: cargo test --release --test train -- --ignored"]
fn sac_reaches_minus_200_on_pendulum_within_20k_steps_for_3_seeds() {
    for seed in 1..=3 {
        let r = pendulum_eval(20_000, seed);
        eprintln!("seed {seed}: mean evaluation return {r:.1} after 20k steps");
        assert!(r >= -200.0, "seed {seed}: mean evaluation return {r:.1}");
    }
}

#[test]
fn pendulum_has_the_dimensions_of_pendulum_v1() {
    let p = Pendulum::new();
    assert_eq!((p.observation_dim(), p.action_dim()), (3, 1));
}

/// Metrics rows without the wall-clock steps/s column.
fn metrics_rows(dir: &std::path::Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    text.lines().map(|l| l.rsplit_once(',').map_or(l, |(a, _)| a).to_owned()).collect()
}

#[test]
fn training_in_two_halves_with_a_resume_matches_one_go() {
    // 700 steps: the half (350) falls in the middle of an episode.
    let device = training_device();
    let mut cfg = config(700, 9, small_sac());
    cfg.eval_every = 175;
    let whole = tempfile::tempdir().unwrap();
    let mut t = Trainer::new(cfg.clone(), Pendulum::new(), "pendulum-v1", Some(whole.path()), &device, RunParts::default()).unwrap();
    let a = train(&mut t, |_, _| {}).unwrap().unwrap();

    let halves = tempfile::tempdir().unwrap();
    let mut first = cfg.clone();
    first.steps = 350;
    let mut t = Trainer::new(first, Pendulum::new(), "pendulum-v1", Some(halves.path()), &device, RunParts::default()).unwrap();
    train(&mut t, |_, _| {}).unwrap();
    assert_eq!(t.last_checkpoint(), Some(350));
    // While that run lives, nothing else trains its folder (another process,
    // or another run in this one): neither a resume nor a new run, and
    // neither writes there (the metrics compared below would show it).
    for refused in [
        Trainer::resume(cfg.clone(), Pendulum::new(), "pendulum-v1", halves.path(), &device, RunParts::default()).err(),
        Trainer::new(cfg.clone(), Pendulum::new(), "pendulum-v1", Some(halves.path()), &device, RunParts::default()).err(),
    ] {
        let e = refused.map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("another process is training this run") && e.contains(".lock"), "{e}");
    }
    drop(t);
    let mut t = Trainer::resume(cfg.clone(), Pendulum::new(), "pendulum-v1", halves.path(), &device, RunParts::default()).unwrap();
    assert_eq!(t.steps_done(), 350);
    let b = train(&mut t, |_, _| {}).unwrap().unwrap();
    assert_eq!(a.mean_return.to_bits(), b.mean_return.to_bits());
    assert_eq!(metrics_rows(whole.path()), metrics_rows(halves.path()));
    assert_eq!(
        std::fs::read_to_string(whole.path().join("eval.csv")).unwrap(),
        std::fs::read_to_string(halves.path().join("eval.csv")).unwrap()
    );
    assert_eq!(scalars(whole.path()), scalars(halves.path()), "TensorBoard's scalars too");
    let updates = |d: &std::path::Path| std::fs::read_to_string(d.join("updates.csv")).unwrap();
    assert_eq!(updates(whole.path()), updates(halves.path()), "and the rows of 100 updates");
}

/// A run's TensorBoard scalars without the wall-clock one.
fn scalars(dir: &std::path::Path) -> Vec<una::train::trainer::events::Scalar> {
    let bytes = std::fs::read(dir.join(una::train::trainer::events::EVENTS_FILE)).unwrap();
    let all = una::train::trainer::events::read_scalars(&bytes);
    assert!(all.len() > 20, "{} scalars", all.len());
    all.into_iter().filter(|s| s.tag != "train/steps_per_s").collect()
}

/// TensorBoard's own reader (its `EventAccumulator`, as `tensorboard
/// --logdir` uses it) finds a run's scalars: each episode's return, as in
/// `metrics.csv`, and each evaluation's.
#[test]
fn tensorboard_s_own_reader_shows_a_run_s_scalars() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(500, 3, small_sac());
    cfg.eval_every = 250;
    let mut t = Trainer::new(cfg, Pendulum::new(), "pendulum-v1", Some(dir.path()), &training_device(), RunParts::default()).unwrap();
    train(&mut t, |_, _| {}).unwrap();
    drop(t);
    let script = r#"
import json, sys
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
ea = EventAccumulator(sys.argv[1], size_guidance={"scalars": 0})
ea.Reload()
tags = ea.Tags()["scalars"]
print(json.dumps({"tags": tags, **{t: [[e.step, e.value] for e in ea.Scalars(t)] for t in ("train/return", "eval/mean_return", "loss/critic")}}))
"#;
    let o = std::process::Command::new(common::python()).arg("-c").arg(script).arg(dir.path()).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let metrics = std::fs::read_to_string(dir.path().join("metrics.csv")).unwrap();
    let rows: Vec<(u64, f64)> = metrics
        .lines()
        .skip(1)
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            (c[0].parse().unwrap(), c[2].parse().unwrap())
        })
        .collect();
    let returns: Vec<(u64, f64)> =
        v["train/return"].as_array().unwrap().iter().map(|p| (p[0].as_u64().unwrap(), p[1].as_f64().unwrap())).collect();
    assert_eq!(returns.len(), rows.len(), "one return per episode");
    for ((s, r), (ms, mr)) in returns.iter().zip(&rows) {
        assert!(s == ms && (r - mr).abs() < 1e-3 * mr.abs().max(1.0), "step {s}: {r} against {ms}: {mr}");
    }
    let evals: Vec<u64> = v["eval/mean_return"].as_array().unwrap().iter().map(|p| p[0].as_u64().unwrap()).collect();
    assert_eq!(evals, [250, 500]);
    assert!(!v["loss/critic"].as_array().unwrap().is_empty(), "losses once learning started");
    let tags: Vec<&str> = v["tags"].as_array().unwrap().iter().filter_map(|t| t.as_str()).collect();
    assert!(["policy/alpha", "policy/entropy", "loss/actor", "train/length"].iter().all(|t| tags.contains(t)), "{tags:?}");
    // A row of `updates.csv` every 100 updates (one a step from step 100 on).
    let updates = std::fs::read_to_string(dir.path().join("updates.csv")).unwrap();
    let mut lines = updates.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert!(rows.iter().all(|r| r.len() == header.len()), "{updates}");
    let counts: Vec<&str> = rows.iter().map(|r| r[1]).collect();
    assert_eq!(counts, ["100", "200", "300", "400"], "{updates}");
    let critic = header.iter().position(|h| *h == "critic_loss").unwrap();
    assert!(rows.iter().all(|r| r[critic].parse::<f64>().is_ok_and(f64::is_finite)), "{updates}");
    // sac has no σ_h: blank, not 0, and no such curve.
    let sigma = header.iter().position(|h| *h == "sigma_h").unwrap();
    assert!(rows.iter().all(|r| r[sigma].is_empty()), "{updates}");
    assert!(!tags.iter().any(|t| t.contains("sigma_h") || *t == "loss/variance"), "{tags:?}");
}

#[test]
fn a_checkpoint_is_refused_by_a_mismatching_run() {
    let device = training_device();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(250, 3, small_sac());
    let mut t = Trainer::new(cfg.clone(), Pendulum::new(), "pendulum-v1", Some(dir.path()), &device, RunParts::default()).unwrap();
    train(&mut t, |_, _| {}).unwrap();
    drop(t);
    let err = |r: Result<Trainer<Pendulum>, una::train::trainer::TrainError>| r.err().map(|e| e.to_string()).unwrap_or_default();
    let e = err(Trainer::resume(cfg.clone(), Pendulum::new(), "driving:t1", dir.path(), &device, RunParts::default()));
    assert!(e.contains("does not match") && e.contains("environment"), "{e}");
    let mut other = cfg.clone();
    other.seed = 4;
    let e = err(Trainer::resume(other, Pendulum::new(), "pendulum-v1", dir.path(), &device, RunParts::default()));
    assert!(e.contains("configuration differs: seed: 3 in the checkpoint, 4 here"), "{e}");
    // A nested field is named by its path in config.json.
    let mut other = cfg.clone();
    other.sac.hidden = 64;
    let e = err(Trainer::resume(other, Pendulum::new(), "pendulum-v1", dir.path(), &device, RunParts::default()));
    assert!(e.contains("does not match") && e.contains("sac.hidden: 32 in the checkpoint, 64 here"), "{e}");
    let empty = tempfile::tempdir().unwrap();
    assert!(
        err(Trainer::resume(cfg.clone(), Pendulum::new(), "pendulum-v1", empty.path(), &device, RunParts::default()))
            .contains("no checkpoint")
    );
    assert_eq!(std::fs::read_dir(empty.path()).unwrap().count(), 0, "a refused resume leaves nothing behind");
    // A newer format is refused.
    let meta = dir.path().join("checkpoint/meta.json");
    let text = std::fs::read_to_string(&meta).unwrap();
    std::fs::write(&meta, text.replace("\"format_version\": \"2.0\"", "\"format_version\": \"7.0\"")).unwrap();
    assert!(err(Trainer::resume(cfg, Pendulum::new(), "pendulum-v1", dir.path(), &device, RunParts::default())).contains("newer"));
}

/// Pendulum gone bad on purpose: its reward NaN from step `nan_reward_from`
/// of the run on, and (with `nan_in_evaluation`) its observations NaN in the
/// evaluation episodes only (their seeds), as a network gone bad in
/// evaluation would act.
#[derive(Clone)]
struct Faulty {
    inner: Pendulum,
    steps: u64,
    nan_reward_from: u64,
    nan_in_evaluation: bool,
    /// The episode under way is an evaluation episode.
    evaluating: bool,
}

impl Faulty {
    fn nan_reward_from(step: u64) -> Self {
        Self { inner: Pendulum::new(), steps: 0, nan_reward_from: step, nan_in_evaluation: false, evaluating: false }
    }

    fn nan_in_evaluation() -> Self {
        Self { nan_in_evaluation: true, ..Self::nan_reward_from(u64::MAX) }
    }
}

impl Env for Faulty {
    type Info = ();
    fn observation_dim(&self) -> usize {
        3
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn reset(&mut self, seed: u64) -> Vec<f32> {
        let base = una::train::trainer::EVAL_SEED_BASE;
        self.evaluating = (base..base + 100).contains(&seed);
        let obs = self.inner.reset(seed);
        if self.nan_in_evaluation && self.evaluating { vec![f32::NAN; obs.len()] } else { obs }
    }
    fn step(&mut self, action: &[f32]) -> una::env::Step<()> {
        self.steps += 1;
        let mut s = self.inner.step(action);
        if self.steps >= self.nan_reward_from {
            s.reward = f64::NAN;
        }
        if self.nan_in_evaluation && self.evaluating {
            s.obs.fill(f32::NAN);
        }
        s
    }
}

#[test]
fn an_evaluation_whose_action_turns_nan_stops_the_run_with_a_clear_error() {
    let device = training_device();
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(300, 2, small_sac());
    cfg.eval_every = 250;
    cfg.checkpoint_every = 200;
    let env = Faulty::nan_in_evaluation();
    let mut t = Trainer::new(cfg, env, "nan-eval", Some(dir.path()), &device, RunParts::default()).unwrap();
    let msg = train(&mut t, |_, _| {}).unwrap_err().to_string();
    assert!(msg.contains("at step 250") && msg.contains("NaN or infinite at step 0 of the evaluation episode with seed 1000000"), "{msg}");
    // The last checkpoint before it is kept.
    assert_eq!(una::train::trainer::checkpoint::read_meta(&dir.path().join("checkpoint")).unwrap().step, 200);
}

#[test]
fn a_diverging_run_stops_with_a_clear_error_and_keeps_its_last_good_checkpoint() {
    let device = training_device();
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(1000, 2, small_sac());
    cfg.checkpoint_every = 100;
    let env = Faulty::nan_reward_from(450);
    let mut t = Trainer::new(cfg.clone(), env, "nan", Some(dir.path()), &device, RunParts::default()).unwrap();
    let err = train(&mut t, |_, _| {}).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("critic") && msg.contains("NaN"), "{msg}");
    let kept = t.last_checkpoint().unwrap();
    assert!((400..=t.steps_done()).contains(&kept) && kept.is_multiple_of(100), "checkpoint at {kept}, stopped at {}", t.steps_done());
    let meta = una::train::trainer::checkpoint::read_meta(&dir.path().join("checkpoint")).unwrap();
    assert_eq!(meta.step, kept);
    // The kept checkpoint resumes (once the stopped run has let its folder go).
    drop(t);
    let env = Faulty::nan_reward_from(u64::MAX);
    let t = Trainer::resume(cfg, env, "nan", dir.path(), &device, RunParts::default()).unwrap();
    assert_eq!(t.steps_done(), kept);
}

/// The pendulum as an environment on its own clock: `start_step` takes the
/// action, `finish_step` steps with it.
#[derive(Clone)]
struct Clocked<E = Pendulum> {
    env: E,
    action: Option<Vec<f32>>,
    started: std::sync::Arc<std::sync::atomic::AtomicU64>,
    /// How long a step lasts on the clock.
    lasts: std::time::Duration,
}

impl<E: Env<Info = ()>> Env for Clocked<E> {
    type Info = ();
    fn observation_dim(&self) -> usize {
        self.env.observation_dim()
    }
    fn action_dim(&self) -> usize {
        self.env.action_dim()
    }
    fn reset(&mut self, seed: u64) -> Vec<f32> {
        self.env.reset(seed)
    }
    fn step(&mut self, action: &[f32]) -> una::env::Step<()> {
        self.env.step(action)
    }
    fn start_step(&mut self, action: &[f32]) -> bool {
        self.started.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        self.action = Some(action.to_vec());
        true
    }
    fn finish_step(&mut self) -> Option<una::env::Step<()>> {
        let a = self.action.take()?;
        std::thread::sleep(self.lasts);
        Some(self.env.step(&a))
    }
}

#[test]
fn an_environment_on_its_own_clock_gets_the_updates_while_it_steps() {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicU64, Ordering};
    let device = training_device();
    let cfg = config(400, 5, small_sac());
    let clocked = |started: &Arc<AtomicU64>| Clocked {
        env: Pendulum::new(),
        action: None,
        started: Arc::clone(started),
        lasts: std::time::Duration::ZERO,
    };
    let run = |env: Clocked| {
        let mut t = Trainer::new(cfg.clone(), env, "pendulum-v1", None, &device, RunParts::default()).unwrap();
        let e = train(&mut t, |_, _| {}).unwrap().unwrap();
        (t.updates_done(), e.mean_return)
    };
    let started = Arc::new(AtomicU64::new(0));
    let (updates, pipelined) = run(clocked(&started));
    // Every training step went through start/finish (the evaluation's
    // episodes step a copy of the environment with `step`).
    assert_eq!(started.load(Ordering::SeqCst), 400);
    assert_eq!(run(clocked(&Arc::new(AtomicU64::new(0)))), (updates, pipelined), "the same seed trains the same");
    let mut t = Trainer::new(cfg.clone(), Pendulum::new(), "pendulum-v1", None, &device, RunParts::default()).unwrap();
    let whole = train(&mut t, |_, _| {}).unwrap().unwrap().mean_return;
    assert_eq!(t.updates_done(), updates, "as many updates as stepping in turn");
    assert!(pipelined.is_finite());
    // The updates ran before the step's transition was stored, so they
    // sampled other batches than the in-turn trainer's.
    assert_ne!(pipelined, whole, "the updates did not run between start_step and finish_step");
}

#[test]
fn with_updates_in_the_background_the_trainer_acts_without_waiting_and_takes_every_update_in() {
    use std::sync::Arc;
    use std::sync::atomic::AtomicU64;
    let device = training_device();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(600, 5, SacConfig { hidden: 256, batch_size: 256, ..small_sac() });
    // A step lasts a millisecond: an update, many.
    let lasts = std::time::Duration::from_millis(1);
    let env = Clocked { env: Pendulum::new(), action: None, started: Arc::new(AtomicU64::new(0)), lasts };
    let mut t = Trainer::new(cfg.clone(), env, "pendulum-v1", Some(dir.path()), &device, RunParts::default()).unwrap();
    // At the caller's priority: under the idle policy the tests running
    // beside this one could leave the updates no CPU until the end.
    t.update_in_background(true, false);
    let e = train(&mut t, |_, _| {}).unwrap().unwrap();
    assert!(e.mean_return.is_finite());
    // In turn, the 501 steps from `learning_starts` on each take an update.
    // Here an update outlasts a step, so steps went on while one ran and
    // started none of their own.
    let updates = t.updates_done();
    assert!((1..500).contains(&updates), "{updates} updates in 501 steps with updates due");
    // Every finished update was taken in: the checkpoint at the end holds them
    // all, and the metrics their losses.
    let meta = una::train::trainer::checkpoint::read_meta(&dir.path().join("checkpoint")).unwrap();
    assert_eq!((meta.step, meta.agent.updates), (600, updates));
    let metrics = std::fs::read_to_string(dir.path().join("metrics.csv")).unwrap();
    let critic = metrics.lines().next().unwrap().split(',').position(|h| h == "critic_loss").unwrap();
    let losses: Vec<f64> = metrics.lines().skip(1).filter_map(|r| r.split(',').nth(critic)?.parse().ok()).collect();
    assert!(losses.iter().any(|l| l.is_finite()), "no episode's critic loss: {losses:?}");
}

#[test]
fn a_background_update_that_diverges_stops_the_run_with_a_clear_error() {
    use std::sync::Arc;
    use std::sync::atomic::AtomicU64;
    let device = training_device();
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(1000, 2, small_sac());
    cfg.checkpoint_every = 100;
    let env = Faulty::nan_reward_from(450);
    let lasts = std::time::Duration::from_millis(1);
    let env = Clocked { env, action: None, started: Arc::new(AtomicU64::new(0)), lasts };
    let mut t = Trainer::new(cfg, env, "nan", Some(dir.path()), &device, RunParts::default()).unwrap();
    t.update_in_background(true, false);
    let msg = train(&mut t, |_, _| {}).unwrap_err().to_string();
    assert!(msg.contains("critic") && msg.contains("NaN"), "{msg}");
    let kept = t.last_checkpoint().unwrap();
    assert!((400..=t.steps_done()).contains(&kept), "checkpoint at {kept}, stopped at {}", t.steps_done());
    assert_eq!(una::train::trainer::checkpoint::read_meta(&dir.path().join("checkpoint")).unwrap().step, kept);
}

#[test]
fn networks_built_on_two_threads_at_once_start_from_their_seeds_parameters() {
    use una::train::human::{HumanFitConfig, HumanModel};
    // burn draws initial parameters from one generator per process; an agent
    // and a human model built side by side (two tests, the app's trainer)
    // must each get the parameters their seed gives them alone.
    let device = training_device();
    let cfg = SacConfig { hidden: 128, ..SacConfig::default() };
    let names: Vec<String> = (0..24).map(|i| format!("o{i}")).collect();
    let (state, action) = (vec![0.1f32; 24], vec![0.2f32, -0.3]);
    let agent = || Agent::new(24, 2, cfg.clone(), 1, &device).q_value(&state, &action);
    let human = || {
        let fit = HumanFitConfig { hidden: 128, ..HumanFitConfig::default() };
        HumanModel::new(24, &names, "layout", fit, &device).predict(&state, 1)
    };
    let (agent_alone, human_alone) = (agent(), human());
    let start = std::sync::Barrier::new(2);
    let (agents, humans) = std::thread::scope(|s| {
        let a = s.spawn(|| {
            start.wait();
            (0..6).map(|_| agent()).collect::<Vec<_>>()
        });
        let h = s.spawn(|| {
            start.wait();
            (0..6).map(|_| human()).collect::<Vec<_>>()
        });
        (a.join().unwrap(), h.join().unwrap())
    });
    assert!(agents.iter().all(|q| q.to_bits() == agent_alone.to_bits()), "agents: {agents:?} vs {agent_alone}");
    assert!(humans.iter().all(|a| *a == human_alone), "human models: {humans:?} vs {human_alone:?}");
}
