//! The human model: fitted on the scripted drivers' demonstrations, it drives
//! `t1-straight` on its own; it saves, loads and refuses a foreign layout;
//! incremental updates learn new frames.

#![allow(clippy::expect_used, clippy::unwrap_used)] // test code: a failed expect is a failed test

mod common;

use std::sync::Arc;

use una::dataset::Recorder;
use una::drivers::{PERSONA_NAMES, run_episode};
use una::env::{DrivingEnv, Outcome, observation_layout_hash};
use una::session::{dataset_spec, record_demonstration};
use una::train::device::training_device;
use una::train::human::{HumanFitConfig, HumanFrames, HumanModel, read_demonstrations};
use una::train::trainer::checkpoint::reference_policy;

fn record(dir: &std::path::Path, episodes: u64) {
    let tasks = vec![common::task("t1-straight"), common::task("t2-curve")];
    let mut rec = Recorder::open(dir, &dataset_spec(&tasks).unwrap()).unwrap();
    for task in &tasks {
        let mut env = DrivingEnv::new(Arc::clone(task));
        for persona in PERSONA_NAMES {
            let mut driver = common::driver(task, persona);
            for k in 0..episodes {
                record_demonstration(&mut env, &mut driver, persona, &mut rec, 500 + k, None).unwrap();
            }
        }
    }
    rec.finish().unwrap();
}

#[test]
fn a_model_fitted_on_the_demonstrations_drives_t1_on_its_own() {
    let dir = tempfile::tempdir().unwrap();
    record(dir.path(), 4);
    let demos = read_demonstrations(dir.path(), &[], 5).unwrap();
    assert_eq!(demos.drivers.len(), 5);
    assert!(!demos.validation.is_empty());
    let hash = format!("{:016x}", observation_layout_hash());
    let device = training_device();
    let cfg = HumanFitConfig { max_epochs: 40, ..HumanFitConfig::default() };
    let mut model = HumanModel::new(demos.obs_dim, &demos.observation_names, &hash, cfg, &device);
    let untrained = model.evaluate(&demos.validation).0;
    model.fit(&demos, |_, _, _| {}).unwrap();
    let fitted = model.meta.validation_loss;
    assert!(fitted < 0.1 * untrained, "validation error {fitted} vs untrained {untrained}");
    assert_eq!(model.meta.validation_loss_per_driver.len(), 5);

    // Save, load, same predictions; a foreign layout is refused.
    let saved = tempfile::tempdir().unwrap();
    model.save(saved.path()).unwrap();
    let loaded = HumanModel::load(saved.path(), &hash, &device).unwrap();
    let probe = &demos.validation.obs[..demos.obs_dim * 3];
    assert_eq!(model.predict(probe, 3), loaded.predict(probe, 3));
    let err = HumanModel::load(saved.path(), "0000000000000000", &device).unwrap_err();
    assert!(err.to_string().contains("observation layout"), "{err}");

    // Eq. 46 with a given reference: a new model (another seed) initialised
    // from the saved one starts where it ended, not where a fresh actor does.
    let cfg = HumanFitConfig { seed: 77, ..HumanFitConfig::default() };
    let mut warm = HumanModel::new(demos.obs_dim, &demos.observation_names, &hash, cfg.clone(), &device);
    let fresh = warm.evaluate(&demos.validation).0;
    warm.init_from(reference_policy(saved.path(), &hash, &device).unwrap(), "saved").unwrap();
    assert_eq!(warm.predict(probe, 3), model.predict(probe, 3));
    assert!((warm.evaluate(&demos.validation).0 - fitted).abs() < 1e-6 && fitted < 0.1 * fresh);
    assert_eq!(warm.meta.reference.as_deref(), Some("saved"));
    let mut small = HumanModel::new(demos.obs_dim - 1, &demos.observation_names, &hash, cfg, &device);
    let err = small.init_from(warm.network().clone(), "saved").unwrap_err();
    assert!(err.to_string().contains("maps"), "{err}");
    let err = reference_policy(dir.path(), &hash, &device).unwrap_err();
    assert!(err.to_string().contains("neither a human model"), "{err}");

    // The model as the only driver.
    let task = common::task("t1-straight");
    let mut env = DrivingEnv::new(Arc::clone(&task));
    let mut model = loaded;
    let n = 20;
    let outcomes: Vec<_> = (0..n).map(|k| run_episode(&mut env, &mut model, 9000 + k, |_, _| {})).collect();
    let wins = outcomes.iter().filter(|s| s.outcome == Outcome::Success).count();
    assert!(wins as f64 >= 0.9 * n as f64, "the human model succeeded in {wins}/{n} episodes");
}

#[test]
fn incremental_updates_learn_new_frames() {
    let hash = format!("{:016x}", observation_layout_hash());
    let device = training_device();
    let cfg = HumanFitConfig { hidden: 32, batch_size: 16, ..HumanFitConfig::default() };
    let mut model = HumanModel::new(4, &[], &hash, cfg, &device);
    // A correction: in these states the human steers hard right.
    let frames = HumanFrames { obs: vec![0.5, -0.2, 0.1, 0.0, 0.1, 0.3, -0.4, 0.2], action: vec![0.8, 0.1, 0.7, 0.2], driver: vec![0, 0] };
    let before = model.evaluate(&frames).0;
    model.update(&frames, 200).unwrap();
    let after = model.evaluate(&frames).0;
    assert!(after < 0.05 * before, "error {before} → {after}");
    let mut all = HumanFrames::default();
    all.extend(&frames);
    all.extend(&frames);
    assert_eq!(all.len(), 4);
}
