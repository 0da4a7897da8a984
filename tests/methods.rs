//! Every method of the paper trains on `t1-straight` against a learned human
//! without NaN, and its checkpoint resumes; UNA-SAC with scripted online
//! corrections resumes exactly (the run's copy of the human model and the
//! corrections dataset included), and never touches the fitted model it
//! started from.

#![allow(clippy::expect_used, clippy::unwrap_used)] // test code: a failed expect is a failed test

mod common;

use std::path::{Path, PathBuf};

use una::dataset::Store;
use una::drivers::{ComfortEnvelope, ScriptedCorrector};
use una::env::{DrivingEnv, observation_layout_hash};
use una::session::corrections::DrivingCorrections;
use una::train::device::training_device;
use una::train::human::{HumanFitConfig, HumanModel, read_demonstrations};
use una::train::trainer::{RunParts, TrainConfig, TrainHuman, Trainer, train};
use una::train::{METHODS, Method, SacConfig};

fn sample_demos() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/demos-sample")
}

fn hash() -> String {
    format!("{:016x}", observation_layout_hash())
}

/// A small human model fitted on the shipped sample demonstrations.
fn fitted_human(dir: &Path) -> PathBuf {
    let demos = read_demonstrations(&sample_demos(), &[], 5).unwrap();
    let cfg = HumanFitConfig { hidden: 64, max_epochs: 15, ..HumanFitConfig::default() };
    let mut m = HumanModel::new(demos.obs_dim, &demos.observation_names, &hash(), cfg, &training_device());
    m.fit(&demos, |_, _, _| {}).unwrap();
    let out = dir.join("human");
    m.save(&out).unwrap();
    out
}

fn config(method: Method, steps: u64, human: &Path) -> TrainConfig {
    let mut c = TrainConfig::new("t1-straight", method, steps, 5);
    c.sac = SacConfig { hidden: 64, batch_size: 64, learning_starts: 200, replay_capacity: 5_000, ..SacConfig::default() };
    c.eval_episodes = 1;
    c.checkpoint_every = 0;
    if method.has_human() {
        c.human_model = Some(human.to_owned());
    }
    c
}

fn fingerprint() -> String {
    format!("driving-test:{:016x}", observation_layout_hash())
}

fn parts(cfg: &TrainConfig, run: &Path, resume: bool) -> RunParts<DrivingEnv> {
    let mut p = RunParts::default();
    if let Some(h) = &cfg.human_model {
        p.human = Some(TrainHuman::Model(Box::new(HumanModel::load(h, &hash(), &training_device()).unwrap())));
    }
    if cfg.corrections.corrector.is_some() {
        let task = common::task("t1-straight");
        let corrector = ScriptedCorrector::new(Box::new(common::driver(&task, "steady")), ComfortEnvelope::default());
        let keep = resume.then(|| una::train::trainer::checkpoint::corrections_in_checkpoint(run).unwrap());
        let hook = DrivingCorrections::open(&run.join("corrections"), &task, Box::new(corrector), "scripted:steady", keep).unwrap();
        p.corrections = Some(Box::new(hook));
        p.demos = read_demonstrations(&sample_demos(), &[], 0).unwrap().train;
    }
    p
}

fn run(cfg: &TrainConfig, dir: &Path, resume: bool) -> Trainer<DrivingEnv> {
    let env = DrivingEnv::new(common::task("t1-straight"));
    let p = parts(cfg, dir, resume);
    let mut t = if resume {
        Trainer::resume(cfg.clone(), env, &fingerprint(), dir, &training_device(), p).unwrap()
    } else {
        Trainer::new(cfg.clone(), env, &fingerprint(), Some(dir), &training_device(), p).unwrap()
    };
    train(&mut t, |_, _| {}).unwrap_or_else(|e| panic!("{}: {e}", cfg.method));
    t
}

/// metrics.csv without the wall-clock column.
fn metrics_rows(dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    text.lines().map(|l| l.rsplit_once(',').map_or(l, |(a, _)| a).to_owned()).collect()
}

/// The columns of a run's `metrics.csv`.
fn header(dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    text.lines().next().unwrap().split(',').map(str::to_owned).collect()
}

fn column(dir: &Path, name: &str) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let i = header.iter().position(|h| *h == name).unwrap();
    lines.map(|l| l.split(',').nth(i).unwrap_or("").to_owned()).collect()
}

#[test]
fn every_method_trains_on_t1_without_nan_and_its_checkpoint_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let human = fitted_human(tmp.path());
    for method in METHODS {
        let dir = tmp.path().join(method.as_str());
        let cfg = config(method, 500, &human);
        let mut t = run(&cfg, &dir, false);
        assert_eq!(t.steps_done(), 500);
        assert!(t.updates_done() > 0, "{method} updated");
        assert!(t.last_eval().is_some_and(|e| e.mean_return.is_finite()), "{method}: evaluated");
        // The checkpoint's portable actor, read by numpy alone, acts as
        // the agent does (its AI alone, deterministic).
        let obs: Vec<f32> = (0..una::env::OBS_DIM).map(|i| (i as f32 * 0.37).sin() * 0.5).collect();
        let a_h = [0.2f32, -0.1];
        let opts = una::train::ActOptions { deterministic: true, ai_only: true, ..una::train::ActOptions::default() };
        let ours = t.agent_mut().act(&obs, Some(&a_h), opts).action;
        let state = t.agent_mut().state(&obs, Some(&a_h));
        let (q1, q2) = t.agent_mut().twin_q_values(&state, &ours);
        drop(t);
        // Every network is in networks.safetensors: the critics' Q(s, a) from it.
        let critic = r#"
import json, sys
import numpy as np
from safetensors.numpy import load_file
w = load_file(sys.argv[1])
x = np.asarray(json.loads(sys.argv[2]), dtype=np.float32)
def layer(n, x): return x @ w[n + ".weight"] + w[n + ".bias"]
def q(p): return float(layer(p + ".out", np.maximum(layer(p + ".trunk.l2", np.maximum(layer(p + ".trunk.l1", x), 0)), 0))[0])
print(json.dumps([q("critic.q1"), q("critic.q2"), "temperature.log_alpha" in w, "critic_target.q2.out.bias" in w]))
"#;
        let input: Vec<f32> = state.iter().chain(&ours).copied().collect();
        let o = std::process::Command::new(common::python())
            .arg("-c")
            .arg(critic)
            .arg(dir.join("checkpoint/networks.safetensors"))
            .arg(serde_json::to_string(&input).unwrap())
            .output()
            .unwrap();
        assert!(o.status.success(), "{method}: {}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let (n1, n2) = (v[0].as_f64().unwrap(), v[1].as_f64().unwrap());
        assert!(
            (n1 - q1).abs() < 1e-4 * q1.abs().max(1.0) && (n2 - q2).abs() < 1e-4 * q2.abs().max(1.0),
            "{method}: {v} against {q1}, {q2}"
        );
        assert!(v[2] == true && v[3] == true, "{method}: {v}");
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/python/actor_action.py");
        let mut example = std::process::Command::new(common::python());
        example.arg(&script).arg(&dir).arg(serde_json::to_string(&obs).unwrap());
        // The human's action, for the actors that read it (hil-sac, rpl-sac).
        if state.len() > obs.len() {
            example.arg(serde_json::to_string(&a_h).unwrap());
        }
        let o = example.output().unwrap();
        assert!(o.status.success(), "{method}: {}", String::from_utf8_lossy(&o.stderr));
        let theirs: Vec<f32> = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(theirs.len(), ours.len(), "{method}");
        for (x, y) in theirs.iter().zip(&ours) {
            assert!((x - y).abs() < 1e-5, "{method}: numpy {theirs:?}, una {ours:?}");
        }
        // Blank for an episode that ended before learning started (no
        // update, no loss), finite for every episode with updates.
        for (step, l) in column(&dir, "step").iter().zip(column(&dir, "critic_loss")) {
            let step: u64 = step.parse().unwrap();
            if step < 200 {
                assert!(l.is_empty(), "{method}: an episode ending at step {step} has no updates, yet critic loss {l}");
            } else {
                assert!(l.parse::<f64>().is_ok_and(f64::is_finite), "{method}: critic loss {l} at step {step}");
            }
        }
        if method.uses_uncertainty() {
            let sigma = column(&dir, "sigma_h");
            assert!(sigma.iter().all(|s| s.parse::<f64>().is_ok_and(|v| v > 0.0)), "{method}: σ_h logged: {sigma:?}");
        }
        // Over each episode's updates: the share of the batch with Var
        // clamped at 0 (methods with σ_h only), σ_k of every component.
        let k = method.components(&cfg.shared);
        let steps = column(&dir, "step");
        let (zero_ai, zero_h) = (column(&dir, "v_ai_zero"), column(&dir, "v_h_zero"));
        // One column per component, and no more.
        let sigma_k: Vec<Vec<String>> = (0..k).map(|c| column(&dir, &format!("sigma_k_{c}"))).collect();
        assert!(!header(&dir).contains(&format!("sigma_k_{k}")), "{method}: {k} σ_k columns");
        for (i, step) in steps.iter().enumerate() {
            if step.parse::<u64>().unwrap() < 200 {
                continue;
            }
            let share = |v: &str| v.parse::<f64>().is_ok_and(|x| (0.0..=1.0).contains(&x));
            if method.uses_uncertainty() {
                assert!(share(&zero_ai[i]) && share(&zero_h[i]), "{method}: Var-at-0 shares {} {} at step {step}", zero_ai[i], zero_h[i]);
            } else {
                assert!(zero_ai[i].is_empty() && zero_h[i].is_empty(), "{method} has no Var, yet {} {}", zero_ai[i], zero_h[i]);
            }
            let s: Vec<f64> = sigma_k.iter().map(|c| c[i].parse().unwrap()).collect();
            assert!(s.len() == k && s.iter().all(|x| *x > 0.0 && x.is_finite()), "{method}: σ_k {s:?} for {k} components");
        }
        let mut longer = cfg.clone();
        longer.steps = 650;
        let t = run(&longer, &dir, true);
        assert_eq!(t.steps_done(), 650, "{method} resumed to the end");
    }
}

#[test]
fn una_sac_with_corrections_resumes_exactly_and_keeps_the_fitted_model() {
    let tmp = tempfile::tempdir().unwrap();
    let human = fitted_human(tmp.path());
    let original = std::fs::read(human.join("model.bpk")).unwrap();
    let mut cfg = config(Method::UnaSac, 800, &human);
    cfg.corrections.corrector = Some("scripted:steady".into());
    cfg.corrections.human_updates = 5;
    cfg.eval_every = 400;

    let whole = tmp.path().join("whole");
    let t = run(&cfg, &whole, false);
    assert!(t.human().is_some());
    drop(t);

    let halves = tmp.path().join("halves");
    let mut first = cfg.clone();
    first.steps = 400;
    drop(run(&first, &halves, false));
    drop(run(&cfg, &halves, true));

    assert_eq!(metrics_rows(&whole), metrics_rows(&halves));
    assert_eq!(std::fs::read_to_string(whole.join("eval.csv")).unwrap(), std::fs::read_to_string(halves.join("eval.csv")).unwrap());
    // Corrections happened, were recorded, and updated the run's copy.
    let rates: Vec<f64> = column(&whole, "intervention_rate").iter().map(|r| r.parse().unwrap()).collect();
    assert!(rates.iter().any(|r| *r > 0.0), "the corrector took over at some point: {rates:?}");
    assert!(column(&whole, "human_loss").iter().any(|l| l.parse::<f64>().is_ok_and(f64::is_finite)), "the human model learned");
    let a = Store::open(&whole.join("corrections")).unwrap();
    let b = Store::open(&halves.join("corrections")).unwrap();
    assert_eq!(a.episodes().len(), b.episodes().len());
    assert_eq!(a.total_frames(), b.total_frames());
    let frames = a.read_episode(0).unwrap().frames;
    assert!(frames.iter().any(|f| f.intervention) || a.episodes().len() > 1);
    assert_eq!(std::fs::read(human.join("model.bpk")).unwrap(), original, "the fitted model is never modified");
    assert_ne!(std::fs::read(whole.join("checkpoint/human/model.bpk")).unwrap(), original, "the run's copy learned");
}

#[test]
fn probe_episodes_drive_the_ai_alone_uncorrected_and_resume_exactly_mid_probe() {
    let tmp = tempfile::tempdir().unwrap();
    let human = fitted_human(tmp.path());
    let mut cfg = config(Method::UnaSac, 2000, &human);
    cfg.corrections.corrector = Some("scripted:steady".into());
    cfg.corrections.human_updates = 5;
    cfg.shared.probe_share = 0.5;
    cfg.shared.trust = 1.0;
    cfg.eval_every = 1000;
    let whole = tmp.path().join("whole");
    drop(run(&cfg, &whole, false));
    let (steps, probes, rates) = (column(&whole, "step"), column(&whole, "probe"), column(&whole, "intervention_rate"));
    assert!(probes.iter().any(|p| p == "1") && probes.iter().any(|p| p == "0"), "a share of the episodes probes: {probes:?}");
    for (p, r) in probes.iter().zip(&rates) {
        assert!(p == "0" || r.parse::<f64>().unwrap() == 0.0, "the corrector is off in a probe, yet took over at rate {r}");
    }
    // Only the shared-control episodes are corrections (the one in
    // progress at the end is not yet an episode to a reader).
    let recorded = Store::open_read(&whole.join("corrections")).unwrap().episodes().len();
    assert_eq!(recorded, probes.iter().filter(|p| *p == "0").count(), "corrections/ holds the episodes that were not probes");
    // Stopped in the middle of a probe episode after learning started and
    // resumed: the same run.
    let ends: Vec<u64> = steps.iter().map(|s| s.parse().unwrap()).collect();
    let i =
        (1..ends.len()).find(|&i| probes[i] == "1" && ends[i - 1] > 250 && ends[i] - ends[i - 1] > 2).expect("a probe episode to stop in");
    let halves = tmp.path().join("halves");
    let mut first = cfg.clone();
    first.steps = (ends[i - 1] + ends[i]) / 2;
    drop(run(&first, &halves, false));
    drop(run(&cfg, &halves, true));
    assert_eq!(metrics_rows(&whole), metrics_rows(&halves), "stopped at step {} of a probe", first.steps);
    assert_eq!(Store::open_read(&halves.join("corrections")).unwrap().episodes().len(), recorded);
}
