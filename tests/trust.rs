//! Trust's known answer on a one-step bandit (SPEC.md "Beyond the paper:
//! quality-aware arbitration"): the human always pulls the wrong lever,
//! the AI learns the right one, and σ_h² grows by exactly `e^{κ·d*}`, with
//! `d*` computed from the bandit's own twin Q-values and `D̄`. And probe
//! episodes execute the AI's own sample.

#![allow(clippy::expect_used, clippy::unwrap_used)] // test code: a failed expect is a failed test

use std::sync::{Arc, Mutex};

use burn::tensor::Tensor;
use una::env::{Env, Step};
use una::train::device::training_device;
use una::train::mixture::{SigmaHConfig, human_variance};
use una::train::trainer::{RunParts, TrainConfig, TrainHuman, Trainer, train};
use una::train::{ActOptions, HumanSource, Method, SacConfig};

/// The best action.
const BEST: f32 = 0.6;
/// The human's action, always.
const HUMAN: f32 = -0.6;

/// One step from one state; reward `1 − (a − 0.6)²`. Every action it gets
/// is noted in `taken`.
#[derive(Clone, Default)]
struct Bandit {
    taken: Arc<Mutex<Vec<f32>>>,
}

impl Bandit {
    fn reward(a: f32) -> f64 {
        f64::from(1.0 - (a - BEST).powi(2))
    }
}

impl Env for Bandit {
    type Info = ();

    fn observation_dim(&self) -> usize {
        1
    }

    fn action_dim(&self) -> usize {
        1
    }

    fn reset(&mut self, _seed: u64) -> Vec<f32> {
        vec![1.0]
    }

    fn step(&mut self, action: &[f32]) -> Step<()> {
        let a = action[0].clamp(-1.0, 1.0);
        self.taken.lock().unwrap().push(a);
        Step { obs: vec![1.0], reward: Self::reward(a), terminated: true, truncated: false, info: () }
    }
}

struct WrongLever;

impl HumanSource for WrongLever {
    fn actions(&self, _obs: &[f32], rows: usize) -> Vec<f32> {
        vec![HUMAN; rows]
    }
}

fn trainer(method: Method, steps: u64, kappa: f32, probe_share: f64, env: Bandit) -> Trainer<Bandit> {
    let mut cfg = TrainConfig::new("bandit", method, steps, 4);
    cfg.sac = SacConfig { hidden: 32, batch_size: 64, learning_starts: 200, ..SacConfig::default() };
    cfg.eval_every = 0;
    cfg.eval_episodes = 1;
    cfg.checkpoint_every = 0;
    cfg.shared.trust = kappa;
    cfg.shared.probe_share = probe_share;
    let parts = RunParts { human: Some(TrainHuman::Source(Box::new(WrongLever))), ..RunParts::default() };
    Trainer::new(cfg, env, "bandit", None, &training_device(), parts).unwrap()
}

#[test]
fn on_a_bandit_sigma_h_grows_by_exactly_e_to_the_kappa_d_star() {
    let kappa = 1.0;
    for method in [Method::UnaSac, Method::UlaSac] {
        let mut t = trainer(method, 1500, kappa, 0.2, Bandit::default());
        train(&mut t, |_, _| {}).unwrap();
        let agent = t.agent_mut();
        let acted = agent.act(&[1.0], Some(&[HUMAN]), ActOptions { deterministic: true, ..ActOptions::default() });
        let a_ai = acted.ai_action[0];
        // The bandit's own twin Q-values at both actions, and D̄.
        let ((ai1, ai2), (h1, h2)) = (agent.twin_q_values(&[1.0], &[a_ai]), agent.twin_q_values(&[1.0], &[HUMAN]));
        let scale = agent.trust_scale().expect("D̄ after training");
        let delta = (ai1.min(ai2) - h1.max(h2)).max(0.0) - (h1.min(h2) - ai1.max(ai2)).max(0.0);
        let d_star = (delta / scale).clamp(-3.0, 3.0);
        let msg = format!(
            "{method}: a_ai {a_ai:.3} (Q {ai1:.3}/{ai2:.3}, reward {:.3}), a_h {HUMAN} (Q {h1:.3}/{h2:.3}, reward {:.3}), D̄ {scale:.4}, d* {d_star:.3}",
            Bandit::reward(a_ai),
            Bandit::reward(HUMAN)
        );
        // The critics learned the bandit, and rank the AI's lever higher.
        assert!(Bandit::reward(a_ai) > Bandit::reward(HUMAN) + 0.5, "{msg}");
        for (q, a) in [(ai1, a_ai), (ai2, a_ai), (h1, HUMAN), (h2, HUMAN)] {
            assert!((q - Bandit::reward(a)).abs() < 0.3, "{msg}");
        }
        assert!(d_star > 0.5, "{msg}");
        assert!((f64::from(acted.trust_d) - d_star).abs() < 1e-4, "{msg}: d acted {}", acted.trust_d);
        // σ_h²(κ) / σ_h²(0) = e^{κ·d*}, σ_h²(0) Eq. 22's clamped value.
        let cfg = SigmaHConfig::default();
        let device = training_device();
        let v = |x: f32| Tensor::<2>::from_floats([[x]], &device);
        let eq22 = human_variance(v(acted.v_h), v(acted.v_ai), agent.variance_scale(), &cfg).into_data().try_to_vec::<f32>().unwrap()[0];
        let trusted = f64::from(acted.sigma_h).powi(2);
        let expected = f64::from(eq22) * (f64::from(kappa) * d_star).exp();
        assert!(expected < f64::from(cfg.sigma_max).powi(2), "{msg}: the upper clamp binds ({expected})");
        assert!(
            (trusted / f64::from(eq22) - (f64::from(kappa) * d_star).exp()).abs() < 1e-3 * expected.max(1.0),
            "{msg}: σ_h² {trusted} from {eq22}"
        );
    }
}

#[test]
fn a_probe_episode_executes_the_ais_own_sample_and_the_others_the_arbitrated_action() {
    let env = Bandit::default();
    let taken = env.taken.clone();
    // (Stopped before the final evaluation, whose episodes this env would note too.)
    let mut t = trainer(Method::UnaSac, 1000, 0.0, 0.5, env);
    let mut kinds = (0, 0);
    for _ in 0..400 {
        let report = t.step().unwrap();
        let acted = t.last_acted().unwrap().clone();
        let executed = *taken.lock().unwrap().last().unwrap();
        let e = report.episode.expect("every step ends an episode");
        let want = if e.probe { acted.ai_action[0] } else { acted.action[0] };
        assert_eq!(
            executed,
            want,
            "step {}: probe {}: executed {executed}, AI {:?}, arbitrated {:?}",
            t.steps_done(),
            e.probe,
            acted.ai_action,
            acted.action
        );
        if e.probe {
            kinds.0 += 1
        } else {
            kinds.1 += 1
        }
        // UNA's arbitration moves the AI's sample toward the human's lever.
        assert!(acted.action[0] != acted.ai_action[0]);
    }
    assert!(kinds.0 > 150 && kinds.1 > 150, "about half the episodes probe: {kinds:?}");
}

#[test]
fn a_run_at_kappa_zero_writes_no_trust_field_and_resumes_only_as_kappa_zero() {
    let dir = tempfile::tempdir().unwrap();
    let run = |kappa: f32, resume: bool| {
        let mut cfg = TrainConfig::new("bandit", Method::UnaSac, if resume { 400 } else { 300 }, 4);
        cfg.sac = SacConfig { hidden: 16, batch_size: 32, learning_starts: 100, ..SacConfig::default() };
        cfg.eval_episodes = 1;
        cfg.shared.trust = kappa;
        let parts = RunParts { human: Some(TrainHuman::Source(Box::new(WrongLever))), ..RunParts::default() };
        if resume {
            Trainer::resume(cfg, Bandit::default(), "bandit", dir.path(), &training_device(), parts)
        } else {
            Trainer::new(cfg, Bandit::default(), "bandit", Some(dir.path()), &training_device(), parts)
        }
    };
    let mut t = run(0.0, false).unwrap();
    train(&mut t, |_, _| {}).unwrap();
    drop(t);
    // The files of a run from before trust: no trust, probe or D̄ anywhere.
    for file in ["config.json", "checkpoint/meta.json", "metrics.jsonl"] {
        let text = std::fs::read_to_string(dir.path().join(file)).unwrap();
        assert!(!text.contains("trust") && !text.contains("probe"), "{file} names trust or probes at κ = 0");
    }
    let e = run(2.0, true).err().expect("a κ = 0 run does not resume with trust on").to_string();
    assert!(e.contains("trust"), "{e}");
    let mut t = run(0.0, true).expect("it resumes as κ = 0");
    train(&mut t, |_, _| {}).unwrap();
    assert_eq!(t.steps_done(), 400);
    drop(t);
    // A checkpoint edited to a κ out of range is refused where it loads.
    let meta = dir.path().join("checkpoint/meta.json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&meta).unwrap()).unwrap();
    v["config"]["shared"]["trust"] = serde_json::json!(-1.0);
    std::fs::write(&meta, v.to_string()).unwrap();
    let e =
        una::train::trainer::checkpoint::load_agent(dir.path(), "bandit", &training_device()).expect_err("κ = −1 is refused").to_string();
    assert!(e.contains("meta.json") && e.contains("trust κ = -1 must be a finite number ≥ 0"), "{e}");
}
