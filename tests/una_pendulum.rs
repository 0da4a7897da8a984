//! A known answer for the arbitration: UNA-SAC on Pendulum-v1 with a
//! synthetic controller as the "human". A good human (energy-pumping swing-up
//! and a PD controller near the top, −125 on its own) makes UNA-SAC learn far
//! faster than SAC. The paper's other half — a bad human (the same
//! controller with its sign flipped, −1,700 on its own) drives σ_h up, so
//! that arbitration leans on the AI and the result approaches SAC's — is the
//! ignored test below, which **fails today**: the bad human's σ_h comes out
//! lower than the good one's for the sign-flipped controller and an erratic
//! one, and only 1.27× higher for a passive one (no torque). The other
//! estimators raise it a little (1.1–1.5×), but under every one the result is
//! the bad human's own, at 3k steps and at 20k, where SAC alone has learned
//! the task: σ_h, scaled by the running mean of V_h, stays near σ_ref
//! whoever the human is (see docs/findings.md). That is the paper's Eq. 22
//! as written; trust (`--trust κ`, beyond the paper) is the project's answer.
//! With it on, the sign-flipped human's σ_h grows several-fold while the
//! good human still makes UNA-SAC beat SAC (the fast tier); the full check
//! with trust on, three seeds at 20k steps, is the second ignored test and
//! **fails too**: the AI's own components stay wide next to a bad human, so
//! the human keeps most of the weight (docs/findings.md, "Trust on Pendulum").

#![allow(clippy::expect_used, clippy::unwrap_used)] // test code: a failed expect is a failed test

use una::drivers::PendulumHuman;
use una::env::Pendulum;
use una::train::device::training_device;
use una::train::trainer::{RunParts, TrainConfig, TrainHuman, Trainer, train};
use una::train::{HumanSource, Method, SacConfig};

/// The fast tier's budget: UNA-SAC with the good human has learned, SAC not yet.
const STEPS: u64 = 3_000;
/// The bad-human test's budget: SAC alone has learned the task (−198 after
/// 20k steps, 2026-12-17), so "approaches SAC's" means reaching it.
const LONG_STEPS: u64 = 20_000;

struct Result {
    eval_return: f64,
    /// The human's mean weight in the executed action, final evaluation.
    human_weight: f64,
    mean_sigma_h: f64,
    /// Means over the episodes of V_ai and V_h (the ratio that sets σ_h).
    mean_v_ai: f64,
    mean_v_h: f64,
}

fn run(steps: u64, method: Method, human: Option<Box<dyn HumanSource + Send>>) -> Result {
    run_with(steps, method, human, Trust::OFF, 1)
}

/// Trust's setting: `κ` and the probe share `ε`.
#[derive(Debug, Clone, Copy)]
struct Trust {
    kappa: f32,
    probe_share: f64,
}

impl Trust {
    /// The paper's method.
    const OFF: Self = Self { kappa: 0.0, probe_share: 0.0 };
}

/// A run of `steps` steps with seed `seed`; the means over its training
/// episodes leave probe episodes out.
fn run_with(steps: u64, method: Method, human: Option<Box<dyn HumanSource + Send>>, trust: Trust, seed: u64) -> Result {
    let dir = tempfile::tempdir().unwrap();
    let sac = SacConfig { hidden: 64, batch_size: 64, learning_starts: 500, ..SacConfig::default() };
    let mut cfg = TrainConfig::new("pendulum", method, steps, seed);
    cfg.eval_episodes = 10;
    cfg.checkpoint_every = 0;
    cfg.sac = sac;
    cfg.shared.trust = trust.kappa;
    cfg.shared.probe_share = trust.probe_share;
    let parts = RunParts { human: human.map(TrainHuman::Source), ..RunParts::default() };
    let mut t = Trainer::new(cfg, Pendulum::new(), "pendulum-v1", Some(dir.path()), &training_device(), parts).unwrap();
    let last = train(&mut t, |_, _| {}).unwrap().unwrap();
    let (eval_return, human_weight) = (last.mean_return, last.human_weight.unwrap_or(f64::NAN));
    let metrics = std::fs::read_to_string(dir.path().join("metrics.csv")).unwrap();
    let mut lines = metrics.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let probe = header.iter().position(|h| *h == "probe").unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect::<Vec<_>>()).filter(|r| r[probe] != "1").collect();
    let mean_of = |name: &str| {
        let col = header.iter().position(|h| *h == name).unwrap();
        let v: Vec<f64> = rows.iter().filter_map(|r| r.get(col).and_then(|v| v.parse::<f64>().ok())).filter(|v| v.is_finite()).collect();
        if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 }
    };
    Result { eval_return, human_weight, mean_sigma_h: mean_of("sigma_h"), mean_v_ai: mean_of("v_ai"), mean_v_h: mean_of("v_h") }
}

fn summary(steps: u64, sac: &Result, good: Option<&Result>, bad: Option<&Result>) -> String {
    let mut s = format!("after {steps} steps: sac {:.0}", sac.eval_return);
    if let Some(g) = good {
        s += &format!(
            "; una-sac with the good human {:.0} (σ_h {:.3}, V_ai {:.3}, V_h {:.3}, the human's weight {:.2})",
            g.eval_return, g.mean_sigma_h, g.mean_v_ai, g.mean_v_h, g.human_weight
        );
    }
    if let Some(b) = bad {
        s += &format!(
            "; with the bad human {:.0} (σ_h {:.3}, V_ai {:.3}, V_h {:.3}, the human's weight {:.2})",
            b.eval_return, b.mean_sigma_h, b.mean_v_ai, b.mean_v_h, b.human_weight
        );
    }
    s
}

#[test]
fn a_good_human_makes_una_sac_learn_faster_than_sac() {
    let sac = run(STEPS, Method::Sac, None);
    let good = run(STEPS, Method::UnaSac, Some(Box::new(PendulumHuman::Good)));
    let s = summary(STEPS, &sac, Some(&good), None);
    // Measured 2026-12-14: sac −1059, una-sac with the good human −198.
    assert!(good.eval_return > sac.eval_return + 300.0 && good.eval_return > -400.0, "{s}");
    // The final evaluation says how much the human drove (a weight of the
    // blend: strictly between 0 and 1), and nothing for SAC, which blends none.
    assert!(good.human_weight > 0.0 && good.human_weight < 1.0 && sac.human_weight.is_nan(), "{s}");
}

#[test]
#[ignore = "fails today (σ_h does not rise for a bad human, consistently wrong, erratic or passive): cargo test --release --test una_pendulum -- --ignored"]
fn a_bad_human_raises_sigma_h_and_una_sac_approaches_sac() {
    let sac = run(LONG_STEPS, Method::Sac, None);
    let good = run(LONG_STEPS, Method::UnaSac, Some(Box::new(PendulumHuman::Good)));
    // Measured 2026-12-17 after 20k steps: sac −198, una-sac with the good
    // human −197; with the sign-flipped human −1767, the erratic one −1231,
    // the passive one −1339.
    let bad_humans: [Box<dyn HumanSource + Send>; 3] =
        [Box::new(PendulumHuman::SignFlipped), Box::new(PendulumHuman::Erratic), Box::new(PendulumHuman::Passive)];
    for human in bad_humans {
        let bad = run(LONG_STEPS, Method::UnaSac, Some(human));
        let s = summary(LONG_STEPS, &sac, Some(&good), Some(&bad));
        // A bad human is trusted less …
        assert!(bad.mean_sigma_h > 1.5 * good.mean_sigma_h, "{s}");
        // … and the result is SAC's, not the bad human's.
        assert!(bad.eval_return > sac.eval_return - 300.0, "{s}");
    }
}

/// Trust as chosen from the Pendulum grid (docs/findings.md, "Trust on
/// Pendulum"): `κ = 2` with probes in a tenth of the episodes.
const TRUST: Trust = Trust { kappa: 2.0, probe_share: 0.1 };

/// The means over seeds 1–3 of a setting's runs.
fn mean_over_seeds(steps: u64, human: PendulumHuman, trust: Trust) -> Result {
    let runs: Vec<Result> = (1..=3).map(|seed| run_with(steps, Method::UnaSac, Some(Box::new(human)), trust, seed)).collect();
    let mean = |f: fn(&Result) -> f64| runs.iter().map(f).sum::<f64>() / runs.len() as f64;
    Result {
        eval_return: mean(|r| r.eval_return),
        human_weight: mean(|r| r.human_weight),
        mean_sigma_h: mean(|r| r.mean_sigma_h),
        mean_v_ai: mean(|r| r.mean_v_ai),
        mean_v_h: mean(|r| r.mean_v_h),
    }
}

#[test]
fn with_trust_on_a_sign_flipped_human_is_trusted_less_and_a_good_one_still_helps() {
    let sac = run(STEPS, Method::Sac, None);
    let good = run_with(STEPS, Method::UnaSac, Some(Box::new(PendulumHuman::Good)), TRUST, 1);
    let flipped_paper = run(STEPS, Method::UnaSac, Some(Box::new(PendulumHuman::SignFlipped)));
    let flipped = run_with(STEPS, Method::UnaSac, Some(Box::new(PendulumHuman::SignFlipped)), TRUST, 1);
    let s = format!(
        "{}; the sign-flipped human's σ_h {:.3} with trust, {:.3} without",
        summary(STEPS, &sac, Some(&good), Some(&flipped)),
        flipped.mean_sigma_h,
        flipped_paper.mean_sigma_h
    );
    // Measured 2026-12-24: sac −1071, una-sac with the good human and trust
    // −207 (σ_h 0.251); the sign-flipped human's σ_h 0.402 with trust, 0.083
    // without (the good human's 0.191 without).
    assert!(good.eval_return > sac.eval_return + 300.0, "{s}");
    assert!(flipped.mean_sigma_h > 3.0 * flipped_paper.mean_sigma_h, "{s}");
    assert!(flipped.mean_sigma_h > 1.2 * good.mean_sigma_h, "{s}");
}

#[test]
#[ignore = "fails today (trust widens a bad human's σ_h, but the AI's own wide components keep the human in charge): cargo test --release --test una_pendulum -- --ignored"]
fn with_trust_on_a_bad_human_loses_authority_and_a_good_one_keeps_it() {
    // The paper's method and SAC alone, as the grid's baselines.
    let sac_runs: Vec<Result> = (1..=3).map(|seed| run_with(LONG_STEPS, Method::Sac, None, Trust::OFF, seed)).collect();
    let sac = sac_runs.iter().map(|r| r.eval_return).sum::<f64>() / 3.0;
    let paper_good = mean_over_seeds(LONG_STEPS, PendulumHuman::Good, Trust { kappa: 0.0, ..TRUST });
    let good = mean_over_seeds(LONG_STEPS, PendulumHuman::Good, TRUST);
    let g = format!(
        "sac {sac:.0}; the good human: return {:.0} with trust against {:.0}, weight {:.2} against {:.2}",
        good.eval_return, paper_good.eval_return, good.human_weight, paper_good.human_weight
    );
    // Measured 2026-12-24 (scripts/trust-grid): sac −194; the good human
    // −197 and −197, weight 0.39 against 0.47.
    assert!(good.eval_return >= paper_good.eval_return - 50.0, "{g}");
    assert!(good.human_weight >= paper_good.human_weight - 0.05, "{g}");
    // Measured: the sign-flipped human −1767 (σ_h 0.239 against the good
    // human's 0.200), the erratic one −1298 (0.221), the passive one −316 (0.286).
    for human in [PendulumHuman::SignFlipped, PendulumHuman::Erratic, PendulumHuman::Passive] {
        let bad = mean_over_seeds(LONG_STEPS, human, TRUST);
        let s =
            format!("{g}; {}: return {:.0}, σ_h {:.3} against {:.3}", human.as_str(), bad.eval_return, bad.mean_sigma_h, good.mean_sigma_h);
        assert!(bad.mean_sigma_h > 1.5 * good.mean_sigma_h, "{s}");
        assert!(bad.eval_return > sac - 300.0, "{s}");
    }
}
