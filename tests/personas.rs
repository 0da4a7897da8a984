//! The scripted drivers can demonstrate both tasks, and drive like different people.
//!
//! The fast tier runs 60 seeded episodes per persona and task; the scale check
//! (`cargo test --release --test personas -- --ignored`) runs 500.

#![allow(clippy::expect_used, clippy::unwrap_used)] // test code: a failed expect is a failed test

mod common;

use std::collections::HashMap;

use una::drivers::{EpisodeSummary, PERSONA_NAMES, run_episode};
use una::env::{DrivingEnv, Outcome};

fn episodes(scenario: &str, persona: &str, n: u64) -> Vec<EpisodeSummary> {
    let task = common::task(scenario);
    let mut env = DrivingEnv::new(std::sync::Arc::clone(&task));
    let mut driver = common::driver(&task, persona);
    (0..n).map(|k| run_episode(&mut env, &mut driver, 1000 + k, |_, _| {})).collect()
}

fn success_rate(e: &[EpisodeSummary]) -> f64 {
    e.iter().filter(|s| s.outcome == Outcome::Success).count() as f64 / e.len() as f64
}

fn mean(e: &[EpisodeSummary], f: fn(&EpisodeSummary) -> f64) -> f64 {
    e.iter().map(f).sum::<f64>() / e.len() as f64
}

fn check_thresholds(n: u64) {
    for scenario in ["t1-straight", "t2-curve"] {
        for persona in PERSONA_NAMES {
            let rate = success_rate(&episodes(scenario, persona, n));
            let floor = if persona == "steady" { 0.95 } else { 0.70 };
            assert!(rate >= floor, "{persona} on {scenario}: success {rate:.2} < {floor}");
        }
    }
}

#[test]
fn every_persona_demonstrates_both_tasks() {
    check_thresholds(60);
}

#[test]
#[ignore = "scale check: cargo test --release --test personas -- --ignored"]
fn every_persona_demonstrates_both_tasks_over_500_seeds() {
    check_thresholds(500);
}

#[test]
fn personas_drive_measurably_differently() {
    for scenario in ["t1-straight", "t2-curve"] {
        let stats: HashMap<&str, (f64, f64)> = PERSONA_NAMES
            .iter()
            .map(|p| {
                let e = episodes(scenario, p, 30);
                (*p, (mean(&e, |s| s.mean_speed_mps), mean(&e, |s| s.lateral_offset_std_m)))
            })
            .collect();
        let speed = |p: &str| stats[p].0;
        let weave = |p: &str| stats[p].1;
        assert!(speed("sporty") > speed("steady") + 1.0, "{scenario}: {stats:?}");
        assert!(speed("steady") > speed("cautious") + 1.0, "{scenario}: {stats:?}");
        assert!(speed("novice") < speed("steady") - 0.5, "{scenario}: {stats:?}");
        assert!(weave("distracted") > 1.15 * weave("steady"), "{scenario}: {stats:?}");
        assert!(weave("novice") > 1.05 * weave("steady"), "{scenario}: {stats:?}");
    }
}
