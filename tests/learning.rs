//! Learning: seeded, UNA-SAC with the learned human beats SAC alone and the
//! human-only row at the same small budget under HN noise, with σ_h at a
//! clamp in under half of the steps.
//!
//! Fast tier: `t2-curve` at reduced scale (2×64 networks, 9,500 steps: at
//! 8,500–9,500 una-sac succeeds in 80–95% of the test episodes and SAC alone
//! in none; from 10,000 SAC gets there too) and `t1-straight` (2×64, 4,500
//! steps). The full check on `t2-curve` (2×256, 15,000 steps: una-sac has
//! converged there while SAC alone has not; at 20,000 SAC reaches the target
//! too) is `cargo test --test learning -- --ignored` (about 8 min on an idle
//! 2-core machine).

#![allow(clippy::expect_used, clippy::unwrap_used)] // test code: a failed expect is a failed test

mod common;

use std::path::Path;
use std::sync::Arc;

use una::dataset::Recorder;
use una::drivers::PERSONA_NAMES;
use una::env::{DrivingEnv, observation_layout_hash};
use una::eval::{EvalSpec, Noise, Row, evaluate};
use una::session::{dataset_spec, record_demonstration};
use una::train::device::training_device;
use una::train::human::{HumanFitConfig, HumanModel, read_demonstrations};
use una::train::mixture::{SigmaHConfig, at_clamp};
use una::train::trainer::{RunParts, TrainConfig, TrainHuman, Trainer, train};
use una::train::{Method, SacConfig};

struct Budget {
    scenario: &'static str,
    demos_per_driver: u64,
    hidden: usize,
    steps: u64,
    eval_episodes: u32,
}

fn human_model(dir: &Path, b: &Budget) -> HumanModel {
    let task = common::task(b.scenario);
    let demos = dir.join("demos");
    let mut rec = Recorder::open(&demos, &dataset_spec(std::slice::from_ref(&task)).unwrap()).unwrap();
    let mut env = DrivingEnv::new(Arc::clone(&task));
    for persona in PERSONA_NAMES {
        let mut driver = common::driver(&task, persona);
        for k in 0..b.demos_per_driver {
            record_demonstration(&mut env, &mut driver, persona, &mut rec, 1 + k, None).unwrap();
        }
    }
    rec.finish().unwrap();
    let d = read_demonstrations(&demos, &[], 5).unwrap();
    let cfg = HumanFitConfig { hidden: b.hidden, max_epochs: 40, ..HumanFitConfig::default() };
    let mut m = HumanModel::new(d.obs_dim, &d.observation_names, &format!("{:016x}", observation_layout_hash()), cfg, &training_device());
    m.fit(&d, |_, _, _| {}).unwrap();
    m.save(&dir.join("human")).unwrap();
    m
}

fn trained(method: Method, b: &Budget, human: Option<HumanModel>) -> una::train::Agent {
    let mut cfg = TrainConfig::new(b.scenario, method, b.steps, 1);
    cfg.sac = SacConfig { hidden: b.hidden, batch_size: 128, learning_starts: 500, ..SacConfig::default() };
    cfg.eval_episodes = 1;
    let parts = RunParts { human: human.map(|h| TrainHuman::Model(Box::new(h))), ..RunParts::default() };
    let env = DrivingEnv::new(common::task(b.scenario));
    let mut t = Trainer::new(cfg, env, "learning", None, &training_device(), parts).unwrap();
    train(&mut t, |_, _| {}).unwrap();
    t.into_agent()
}

fn share_at_clamp(row: &Row) -> f64 {
    let cfg = SigmaHConfig::default();
    let (mut n, mut at) = (0usize, 0usize);
    for s in row.results.iter().flat_map(|r| r.log.iter()).filter(|s| s.sigma_h.is_finite()) {
        let (lo, hi) = at_clamp(s.sigma_h * s.sigma_h, &cfg);
        n += 1;
        at += usize::from(lo || hi);
    }
    at as f64 / n.max(1) as f64
}

fn check(b: &Budget) {
    let tmp = tempfile::tempdir().unwrap();
    let human = human_model(tmp.path(), b);
    let load = || HumanModel::load(&tmp.path().join("human"), &format!("{:016x}", observation_layout_hash()), &training_device()).unwrap();
    let mut una = trained(Method::UnaSac, b, Some(load()));
    let mut sac = trained(Method::Sac, b, None);
    let spec = EvalSpec { episodes: b.eval_episodes, ..EvalSpec::default() };
    let mut env = DrivingEnv::new(common::task(b.scenario));
    let mut h = human;
    let una_rows = evaluate(&mut env, &mut una, Some(&mut h), "una-sac", Noise::Hn, &spec);
    let sac_rows = evaluate(&mut env, &mut sac, None, "sac", Noise::Hn, &spec);
    let row = |rows: &[Row], name: &str| rows.iter().find(|r| r.row == name).cloned().unwrap();
    let (u, hu, s) = (row(&una_rows, "una-sac"), row(&una_rows, "human-only"), row(&sac_rows, "sac"));
    let rate = |r: &Row| r.success_rate.unwrap_or(0.0);
    let report = format!(
        "{} after {} steps, HN, {} episodes: una-sac {:.0}% ({:.1}), human-only {:.0}% ({:.1}), sac {:.0}% ({:.1})",
        b.scenario,
        b.steps,
        b.eval_episodes,
        100.0 * rate(&u),
        u.return_mean,
        100.0 * rate(&hu),
        hu.return_mean,
        100.0 * rate(&s),
        s.return_mean
    );
    eprintln!("{report}");
    // Margins: at least 30 points of success over SAC, at least the human's
    // success rate and 10% more return than the human alone.
    assert!(rate(&u) >= rate(&s) + 0.3, "{report}");
    assert!(rate(&u) >= rate(&hu) && u.return_mean > 1.1 * hu.return_mean, "{report}");
    let clamped = share_at_clamp(&u);
    assert!(clamped < 0.5, "σ_h at a clamp in {:.0}% of the steps; {report}", 100.0 * clamped);
}

#[test]
fn una_sac_beats_sac_and_the_human_on_t2_at_reduced_scale_under_human_noise() {
    // Measured 2026-12-15 (Intel Xeon, parameters drawn under `seeded`):
    // una-sac 80% (return 303.2), human-only 60% (221.9), sac 0% (47.5) of 20
    // episodes; before, on an AMD EPYC, una-sac 95% (304.0), sac 0% (48.4).
    check(&Budget { scenario: "t2-curve", demos_per_driver: 3, hidden: 64, steps: 9_500, eval_episodes: 20 });
}

#[test]
fn una_sac_beats_sac_and_the_human_on_t1_under_human_noise() {
    // Measured 2026-12-15 (Intel Xeon) for training seeds 1, 2, 3: una-sac
    // 100%, 100%, 60% (returns 404.5, 435.4, 314.4), human-only 50% (207.3),
    // sac 0%, 0%, 0% of 10 episodes. At 3,000 steps una-sac had converged
    // for one seed of three; at 6,000 SAC alone got there for one.
    check(&Budget { scenario: "t1-straight", demos_per_driver: 3, hidden: 64, steps: 4_500, eval_episodes: 10 });
}

#[test]
#[ignore = "full scale: cargo test --test learning -- --ignored"]
fn una_sac_beats_sac_and_the_human_on_t2_under_human_noise() {
    check(&Budget { scenario: "t2-curve", demos_per_driver: 8, hidden: 256, steps: 15_000, eval_episodes: 50 });
}
