//! SAC: seeded determinism, NaN handling, truncation vs termination, and
//! learning on the known answer (Pendulum-v1).
//!
//! The fast tier checks a lower bar on one seed; the full check (mean
//! evaluation return ≥ −200 within 20k steps for 3 seeds) is
//! `cargo test --release --test train -- --ignored`.

#![allow(clippy::expect_used, clippy::unwrap_used)] // test code: a failed expect is a failed test

use una::env::{Env, Pendulum};
use una::train::device::training_device;
use una::train::trainer::{TrainConfig, Trainer, train};
use una::train::{Batch, Sac, SacConfig, UpdateError};

fn small_sac() -> SacConfig {
    SacConfig { hidden: 32, batch_size: 32, learning_starts: 100, replay_capacity: 10_000, ..SacConfig::default() }
}

fn config(steps: u64, seed: u64, sac: SacConfig) -> TrainConfig {
    TrainConfig { env: "pendulum".into(), method: "sac".into(), steps, seed, eval_every: 0, eval_episodes: 3, sac }
}

#[test]
fn the_same_seed_trains_identically_and_another_seed_does_not() {
    let run = |seed: u64| {
        let dir = tempfile::tempdir().unwrap();
        let mut t = Trainer::new(config(600, seed, small_sac()), Pendulum::new(), Some(dir.path()), &training_device()).unwrap();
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
    let mut sac = Sac::new(3, 1, small_sac(), 1, &training_device());
    let mut batch = Batch {
        size: 2,
        obs: vec![0.0; 6],
        action: vec![0.5, -0.5],
        reward: vec![1.0, f32::NAN],
        next_obs: vec![0.0; 6],
        terminated: vec![0.0, 0.0],
    };
    let err = sac.update(&batch).unwrap_err();
    assert!(matches!(err, UpdateError::NonFinite { what: "critic", .. }), "{err}");
    assert!(err.to_string().contains("critic"));
    batch.reward[1] = 1.0;
    assert!(sac.update(&batch).is_ok(), "the agent is intact after a refused update");
}

#[test]
fn terminated_stops_bootstrapping_but_truncated_does_not() {
    // One transition repeated: r = 1 from a state to itself. With
    // bootstrapping Q grows toward 1/(1−γ); without, it stays near 1.
    let learn = |terminated: f32| {
        let cfg = SacConfig { hidden: 16, batch_size: 8, learning_rate: 3e-3, initial_alpha: 1e-3, ..small_sac() };
        let mut sac = Sac::new(3, 1, cfg, 2, &training_device());
        let batch = Batch {
            size: 8,
            obs: vec![0.1; 24],
            action: vec![0.0; 8],
            reward: vec![1.0; 8],
            next_obs: vec![0.1; 24],
            terminated: vec![terminated; 8],
        };
        let mut loss = 0.0;
        for _ in 0..600 {
            loss = sac.update(&batch).unwrap().critic_loss;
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
    let mut t = Trainer::new(cfg, Pendulum::new(), None, &training_device()).unwrap();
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
        assert!(r >= -200.0, "seed {seed}: mean evaluation return {r:.1}");
    }
}

#[test]
fn pendulum_has_the_dimensions_of_pendulum_v1() {
    let p = Pendulum::new();
    assert_eq!((p.observation_dim(), p.action_dim()), (3, 1));
}
