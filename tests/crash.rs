//! Crash safety: a child `una record` is killed with SIGKILL at random
//! moments; afterwards every episode it reported saved is intact and the
//! dataset validates. The moment is drawn relative to the child's progress
//! (after 0–2 saved episodes, then 0–1.2 s more), so that kills land in
//! every phase of recording however fast the machine is. The fast tier runs
//! 20 trials; the scale check (`cargo test --release --test crash --
//! --ignored`) runs 200.

#![allow(clippy::expect_used, clippy::unwrap_used)] // test code: a failed expect is a failed test

use std::io::BufRead as _;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use una::dataset::Store;

#[derive(Debug, Clone, PartialEq)]
struct Saved {
    index: u64,
    driver: String,
    scenario: String,
    seed: u64,
    outcome: String,
    frames: u64,
}

fn parse_saved(stdout: &str) -> Vec<Saved> {
    stdout
        .lines()
        .filter_map(|l| {
            let w: Vec<&str> = l.split_whitespace().collect();
            // saved episode N driver scenario seed S outcome F frames
            if w.len() == 10 && w[0] == "saved" && w[9] == "frames" {
                Some(Saved {
                    index: w[2].parse().ok()?,
                    driver: w[3].into(),
                    scenario: w[4].into(),
                    seed: w[6].parse().ok()?,
                    outcome: w[7].into(),
                    frames: w[8].parse().ok()?,
                })
            } else {
                None
            }
        })
        .collect()
}

fn trials(n: u32) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demos");
    let assets = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets");
    let mut rng = ChaCha8Rng::seed_from_u64(2026);
    let mut reported: Vec<Saved> = Vec::new();
    let mut killed_mid_episode = 0;
    for trial in 0..n {
        let wait_saves = rng.random_range(0..3usize);
        let extra_ms = rng.random_range(0..1200u64);
        let mut child = Command::new(env!("CARGO_BIN_EXE_una"))
            .args(["record", "--headless", "--drivers", "steady,novice", "--scenario", "t1-straight,t2-curve", "--episodes", "1"])
            .args(["--seed", &trial.to_string(), "--speed", "20", "--out"])
            .arg(&out)
            .env("UNA_ASSETS", &assets)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let stdout = child.stdout.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        let reader = std::thread::spawn(move || {
            for line in std::io::BufReader::new(stdout).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        let mut lines = Vec::new();
        let mut saves = 0;
        while saves < wait_saves {
            match rx.recv_timeout(Duration::from_secs(60)) {
                Ok(line) => {
                    saves += usize::from(line.starts_with("saved episode"));
                    lines.push(line);
                }
                Err(_) => break,
            }
        }
        std::thread::sleep(Duration::from_millis(extra_ms));
        let _ = child.kill();
        let status = child.wait().unwrap();
        reader.join().unwrap();
        lines.extend(rx.try_iter());
        reported.extend(parse_saved(&lines.join("\n")));
        let store = Store::open(&out).unwrap_or_else(|e| panic!("trial {trial}: open failed: {e}"));
        killed_mid_episode += store.recovery().recovered.len();
        let report = store.validate().unwrap_or_else(|e| panic!("trial {trial} (exit {status}): {e}"));
        for s in &reported {
            let e = store
                .episodes()
                .get(usize::try_from(s.index).unwrap())
                .unwrap_or_else(|| panic!("trial {trial}: episode {} lost", s.index));
            assert_eq!(
                (&e.driver, &e.scenario, e.seed, &e.outcome, e.length),
                (&s.driver, &s.scenario, s.seed, &s.outcome, s.frames),
                "trial {trial}"
            );
            let d = store.read_episode(s.index).unwrap();
            assert_eq!(d.frames.len() as u64, s.frames);
        }
        assert!(report.episodes as usize >= reported.len());
    }
    assert!(!reported.is_empty(), "no trial got as far as saving an episode");
    // How many kills interrupted an episode depends on timing; the recovery
    // itself is tested deterministically in tests/dataset.rs.
    eprintln!("{n} trials: {} episodes reported saved, {killed_mid_episode} interrupted episodes recovered", reported.len());
}

#[test]
fn sigkill_at_random_moments_loses_no_finished_episode() {
    trials(20);
}

#[test]
#[ignore = "scale check: cargo test --release --test crash -- --ignored"]
fn sigkill_at_random_moments_200_trials() {
    trials(200);
}
