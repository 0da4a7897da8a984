//! The agent's own tests: one thread gives the numbers of two, the split
//! SAC actor loss and twin minimum match their whole-batch forms, and
//! checkpoints refuse what they cannot load.

use burn::module::{Module, Param};
use burn::optim::GradientsParams;
use burn::tensor::Tensor;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::super::device::seeded;
use super::super::losses::sac_actor_loss;
use super::super::method::{Method, SharedControlConfig};
use super::super::nets::{MixtureActor, TwinCritic, non_finite_parameters};
use super::super::ops::{scalar, to_vec};
use super::super::replay::Batch;
use super::super::sac::{SacConfig, UpdateStats};
use super::super::threads::with_helper;
use super::grads::{ActorPass, AddGradients, Halves, twin_min_for_actor};
use super::{ActOptions, Agent, HumanSource};

/// Every float parameter's gradient in `grads`, in the module's order.
struct Collect<'a>(&'a GradientsParams, Vec<f32>);

impl burn::module::ModuleVisitor for Collect<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.0.get::<D>(param.id) {
            self.1.extend(to_vec(g));
        }
    }
}

#[test]
fn sac_actor_loss_in_two_halves_has_the_whole_batch_gradient() {
    let device = super::super::device::training_device();
    let (b, s, d) = (32, 6, 2);
    let (actor, critic, obs, eps) = seeded(&device, 11, || {
        (
            MixtureActor::new(s, d, 1, 32, &device),
            TwinCritic::new(s, d, 32, &device).no_grad(),
            Tensor::<2>::random([b, s], burn::tensor::Distribution::Normal(0.0, 1.0), &device),
            Tensor::<2>::random([b, d], burn::tensor::Distribution::Normal(0.0, 1.0), &device),
        )
    });
    let alpha = Tensor::<2>::from_floats([[0.3]], &device);

    let m = actor.forward(obs.clone());
    let (loss, logp) = sac_actor_loss(&m, &critic, obs.clone(), eps.clone(), alpha.clone(), b);
    let whole = GradientsParams::from_grads(loss.backward(), &actor);
    let mut expected = Collect(&whole, Vec::new());
    actor.visit(&mut expected);

    let ActorPass::Halves(Halves { first, second, fork }) = ActorPass::new(&actor, &obs, true, &device) else {
        panic!("a batch of 32 is split in halves");
    };
    let h = b / 2;
    let (l1, p1) = sac_actor_loss(&first, &critic, obs.clone().slice([0..h, 0..s]), eps.clone().slice([0..h, 0..d]), alpha.clone(), b);
    let (l2, p2) = sac_actor_loss(&second, &critic, obs.clone().slice([h..b, 0..s]), eps.clone().slice([h..b, 0..d]), alpha, b);
    let (v1, v2) = (scalar(&l1), scalar(&l2));
    let mut grads = GradientsParams::from_grads(l1.backward(), &actor);
    let g2 = GradientsParams::from_grads(l2.backward(), &fork);
    fork.visit(&mut AddGradients { into: &mut grads, from: g2 });
    let mut got = Collect(&grads, Vec::new());
    actor.visit(&mut got);

    assert!((v1 + v2 - scalar(&loss)).abs() < 1e-5, "the halves' losses add up to the batch mean");
    assert!((p1 + p2 - logp).abs() < 1e-3, "and their log-densities to the batch's");
    assert_eq!(got.1.len(), expected.1.len(), "every parameter has a gradient");
    let worst = got.1.iter().zip(&expected.1).map(|(a, e)| (a - e).abs()).fold(0.0f32, f32::max);
    let scale = expected.1.iter().map(|e| e.abs()).fold(0.0f32, f32::max);
    assert!(scale > 1e-4 && worst < 1e-5 * scale.max(1.0), "largest gradient difference {worst} (scale {scale})");
}

/// A fixed human for the update tests: a smooth function of the state.
/// It notes the name of each thread that asks it, and can be handed to
/// another thread (`ownable`) or not.
#[derive(Clone, Default)]
struct TestHuman {
    ownable: bool,
    asked_on: std::sync::Arc<std::sync::Mutex<Vec<String>>>,
}

impl TestHuman {
    fn ownable() -> Self {
        Self { ownable: true, ..Self::default() }
    }

    fn threads(&self) -> Vec<String> {
        self.asked_on.lock().map(|v| v.clone()).unwrap_or_default()
    }
}

impl HumanSource for TestHuman {
    fn actions(&self, obs: &[f32], rows: usize) -> Vec<f32> {
        if let Ok(mut v) = self.asked_on.lock() {
            v.push(std::thread::current().name().unwrap_or("unnamed").to_owned());
        }
        let cols = obs.len() / rows.max(1);
        (0..rows).flat_map(|r| [(obs[r * cols] * 0.7).tanh(), (obs[r * cols + 1] - 0.2).tanh()]).collect()
    }

    fn owned_copy(&self) -> Option<Box<dyn HumanSource + Send>> {
        self.ownable.then(|| Box::new(self.clone()) as Box<dyn HumanSource + Send>)
    }
}

#[test]
fn una_hands_the_human_to_the_helper_where_it_can_with_the_same_numbers() {
    let device = super::super::device::training_device();
    let (obs_dim, d, n) = (6, 2, 32);
    let cfg = SacConfig { hidden: 32, batch_size: n, ..SacConfig::default() };
    let make = || Agent::with_method(Method::UnaSac, obs_dim, d, cfg.clone(), SharedControlConfig::default(), 4, &device);
    let first = make();
    let dir = tempfile::tempdir().expect("temp dir");
    let state = first.save(dir.path()).expect("save");
    // Two threads with a human that can be handed over, two threads
    // with one that cannot, and one thread.
    let (handed, kept, single) = (TestHuman::ownable(), TestHuman::default(), TestHuman::ownable());
    let mut runs = Vec::new();
    for (human, threads) in [(&handed, 2), (&kept, 2), (&single, 1)] {
        let mut agent = make();
        agent.load(dir.path(), state.clone()).expect("load");
        agent.set_update_threads(threads);
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let stats: Vec<String> = (0..3)
            .map(|_| {
                let batch = Batch::uniform(&mut rng, n, agent.state_dim(), d);
                serde_json::to_string(&agent.update(&batch, Some(human as &dyn HumanSource)).expect("update")).unwrap_or_default()
            })
            .collect();
        runs.push(stats);
    }
    assert_eq!(runs[0], runs[1], "handing the human over changes no number");
    assert_eq!(runs[0], runs[2], "nor does one thread");
    let here = std::thread::current().name().unwrap_or("unnamed").to_owned();
    assert_eq!(handed.threads(), vec!["una-update".to_owned(); 3], "the helper asked the handed-over human");
    assert_eq!(kept.threads(), vec![here.clone(); 3], "the update's own thread asked the other");
    assert_eq!(single.threads(), vec![here; 3], "one thread asks it itself");
}

#[test]
fn an_update_on_one_thread_gives_the_same_numbers_as_on_two() {
    let device = super::super::device::training_device();
    let (obs_dim, d, n) = (6, 2, 32);
    let cfg = SacConfig { hidden: 32, batch_size: n, ..SacConfig::default() };
    for method in [Method::Sac, Method::UnaSac, Method::UlaSac, Method::HilSac] {
        let make = || Agent::with_method(method, obs_dim, d, cfg.clone(), SharedControlConfig::default(), 3, &device);
        // The same agent twice (through a checkpoint: other tests draw
        // from the device's RNG at the same time).
        let (mut two, mut one) = (make(), make());
        let dir = tempfile::tempdir().expect("temp dir");
        let state = two.save(dir.path()).expect("save");
        one.load(dir.path(), state).expect("load");
        one.set_update_threads(1);
        let sd = two.state_dim();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let human = TestHuman::ownable();
        for _ in 0..3 {
            let batch = Batch::uniform(&mut rng, n, sd, d);
            let human = method.has_human().then_some(&human as &dyn HumanSource);
            let a = two.update(&batch, human).expect("two threads");
            let b = one.update(&batch, human).expect("one thread");
            let json = |s: &UpdateStats| serde_json::to_string(s).unwrap_or_default();
            assert_eq!(json(&a), json(&b), "{method:?}: the same update statistics");
        }
        let (state, action) = (vec![0.1f32; sd], vec![0.2f32, -0.3]);
        assert_eq!(two.q_value(&state, &action), one.q_value(&state, &action), "{method:?}: the same critics");
        assert!(two.helper.is_some() && one.helper.is_none(), "the two-thread agent has its helper, the other none");
    }
}

#[test]
fn the_human_weight_is_the_humans_share_of_the_executed_mean() {
    let device = super::super::device::training_device();
    let cfg = SacConfig { hidden: 16, batch_size: 8, ..SacConfig::default() };
    let obs = [0.3f32, -0.2, 0.1, 0.5, -0.4, 0.2];
    let h = [0.6f32, -0.5];
    let det = ActOptions { deterministic: true, ..ActOptions::default() };
    for (method, u_space) in [(Method::UnaK1, true), (Method::UlaSac, false)] {
        let mut agent = Agent::with_method(method, obs.len(), 2, cfg.clone(), SharedControlConfig::default(), 7, &device);
        let acted = agent.act(&obs, Some(&h), det);
        // Each dimension's weight on the human, read back from the
        // executed action: UNA blends pre-squash means, ULA actions.
        let space = |x: f32| if u_space { x.atanh() } else { x };
        let weights: Vec<f32> =
            (0..2).map(|j| (space(acted.action[j]) - space(acted.ai_action[j])) / (space(h[j]) - space(acted.ai_action[j]))).collect();
        let mean = weights.iter().sum::<f32>() / 2.0;
        assert!(
            acted.human_weight > 0.0 && acted.human_weight < 1.0 && (acted.human_weight - mean).abs() < 1e-3,
            "{method:?}: human weight {} against {weights:?} read back from the action",
            acted.human_weight
        );
    }
    let mut una = Agent::with_method(Method::UnaSac, obs.len(), 2, cfg.clone(), SharedControlConfig::default(), 7, &device);
    let w = una.act(&obs, Some(&h), det).human_weight;
    assert!(w > 0.0 && w < 1.0, "una-sac: {w}");
    for method in [Method::Sac, Method::HilSac, Method::RplSac] {
        let mut agent = Agent::with_method(method, obs.len(), 2, cfg.clone(), SharedControlConfig::default(), 7, &device);
        assert!(agent.act(&obs, Some(&h), det).human_weight.is_nan(), "{method:?} blends no Gaussians");
    }
}

#[test]
fn the_update_clock_counts_the_helpers_work_only_where_there_is_a_helper() {
    let device = super::super::device::training_device();
    let cfg = SacConfig { hidden: 16, batch_size: 8, ..SacConfig::default() };
    let batch = Batch::uniform(&mut ChaCha8Rng::seed_from_u64(2), 8, 4, 2);
    let mut two = Agent::new(4, 2, cfg.clone(), 1, &device);
    let before = two.update_clock();
    two.update(&batch, None).expect("update");
    let after = two.update_clock();
    assert!(after.helper_busy > before.helper_busy, "{before:?} → {after:?}");
    assert!(after.waited >= before.waited);
    let mut one = Agent::new(4, 2, cfg, 1, &device);
    one.set_update_threads(1);
    one.update(&batch, None).expect("update");
    assert_eq!(one.update_clock().helper_busy, std::time::Duration::ZERO);
}

/// Multiplies every float parameter by NaN.
struct Poison;

impl burn::module::ModuleMapper for Poison {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        param.map(|t| t.mul_scalar(f32::NAN))
    }
}

#[test]
fn a_checkpoint_whose_network_holds_nan_is_refused_naming_the_file() {
    let device = super::super::device::training_device();
    let cfg = SacConfig { hidden: 16, batch_size: 8, ..SacConfig::default() };
    let agent = Agent::new(4, 2, cfg.clone(), 1, &device);
    let dir = tempfile::tempdir().expect("temp dir");
    let state = agent.save(dir.path()).expect("save");
    assert_eq!(non_finite_parameters(&agent.critic), 0);
    Agent::new(4, 2, cfg.clone(), 1, &device).load(dir.path(), state.clone()).expect("a sound checkpoint loads");
    // The critics' file of a checkpoint gone bad (NaN values where the
    // weights were: the evaluation would drive on NaN actions).
    let poisoned = agent.critic.clone().map(&mut Poison);
    assert_eq!(non_finite_parameters(&poisoned), poisoned.num_params());
    poisoned.save_file(dir.path().join("critic.bpk")).expect("save");
    let e = Agent::new(4, 2, cfg, 1, &device).load(dir.path(), state).expect_err("refused").to_string();
    assert!(e.contains("critic.bpk") && e.contains("NaN"), "{e}");
}

#[test]
fn a_checkpoint_from_before_the_second_critics_optimiser_still_loads() {
    let device = super::super::device::training_device();
    let cfg = SacConfig { hidden: 16, batch_size: 8, ..SacConfig::default() };
    let mut agent = Agent::new(4, 2, cfg.clone(), 1, &device);
    let batch = Batch::uniform(&mut ChaCha8Rng::seed_from_u64(2), 8, 4, 2);
    agent.update(&batch, None).expect("update");
    let dir = tempfile::tempdir().expect("temp dir");
    let state = agent.save(dir.path()).expect("save");
    assert!(dir.path().join("critic2_opt.bpk").is_file());
    // An older checkpoint: both critics' Adam states in critic_opt.bpk only.
    std::fs::remove_file(dir.path().join("critic2_opt.bpk")).expect("remove");
    let mut old = Agent::new(4, 2, cfg, 1, &device);
    old.load(dir.path(), state).expect("an older checkpoint loads");
    assert!(old.update(&batch, None).is_ok(), "and trains on");
    let missing = tempfile::tempdir().expect("temp dir");
    let e = Agent::new(4, 2, SacConfig { hidden: 16, ..SacConfig::default() }, 1, &device)
        .load(missing.path(), agent.save(dir.path()).expect("save"))
        .expect_err("an empty folder is refused")
        .to_string();
    assert!(e.contains("actor.bpk"), "{e}");
}

#[test]
fn the_split_twin_minimum_has_the_value_and_action_gradient_of_min_pair() {
    let device = super::super::device::training_device();
    let (n, s, d) = (64, 5, 2);
    let (critic, states, raw, weights) = seeded(&device, 7, || {
        (
            TwinCritic::new(s, d, 32, &device).no_grad(),
            Tensor::<2>::random([n, s], burn::tensor::Distribution::Normal(0.0, 1.0), &device),
            Tensor::<2>::random([n, d], burn::tensor::Distribution::Uniform(-1.0, 1.0), &device),
            Tensor::<2>::random([n, 1], burn::tensor::Distribution::Uniform(0.5, 1.5), &device),
        )
    });

    // Reference: backpropagation through min_pair of both critics.
    let leaf = raw.clone().require_grad();
    let acts = leaf.clone().tanh();
    let (q1, q2) = critic.forward(states.clone(), acts);
    let reference = q1.min_pair(q2);
    let grads = reference.clone().mul(weights.clone()).sum().backward();
    let expected = to_vec(leaf.grad(&grads).expect("gradient"));

    let (value, got) = with_helper(|jobs| {
        let leaf = raw.clone().require_grad();
        let q = twin_min_for_actor(&critic, &states, leaf.clone().tanh(), jobs);
        let grads = q.clone().mul(weights.clone()).sum().backward();
        (to_vec(q), to_vec(leaf.grad(&grads).expect("gradient")))
    });
    assert_eq!(value, to_vec(reference), "the value is the twin minimum, bit for bit");
    assert_eq!(got.len(), expected.len());
    let worst = got.iter().zip(&expected).map(|(a, b)| (a - b).abs() / b.abs().max(1e-3)).fold(0.0f32, f32::max);
    assert!(worst < 1e-4, "largest relative gradient difference {worst}");
    assert!(expected.iter().any(|g| g.abs() > 1e-4), "the test's gradient is not trivially zero");
}

#[test]
fn trust_changes_nothing_before_the_first_update_and_then_scales_sigma_h_by_its_evidence() {
    let device = super::super::device::training_device();
    let (obs_dim, d, n) = (6, 2, 32);
    let cfg = SacConfig { hidden: 32, batch_size: n, ..SacConfig::default() };
    let obs = [0.3f32, -0.2, 0.1, 0.5, -0.4, 0.2];
    let h = [0.6f32, -0.5];
    let det = ActOptions { deterministic: true, ..ActOptions::default() };
    for method in [Method::UnaSac, Method::UnaK1, Method::UlaSac] {
        let kappa = 2.0;
        let trusting = SharedControlConfig { trust: kappa, ..SharedControlConfig::default() };
        let mut plain = Agent::with_method(method, obs_dim, d, cfg.clone(), SharedControlConfig::default(), 3, &device);
        let dir = tempfile::tempdir().expect("temp dir");
        let state = plain.save(dir.path()).expect("save");
        let mut trust = Agent::with_method(method, obs_dim, d, cfg.clone(), trusting.clone(), 3, &device);
        trust.load(dir.path(), state.clone()).expect("load");
        let mut one = Agent::with_method(method, obs_dim, d, cfg.clone(), trusting, 3, &device);
        one.load(dir.path(), state).expect("load");
        one.set_update_threads(1);
        // Before any update d = 0: the same action and σ_h, Δ reported.
        let (a, b) = (plain.act(&obs, Some(&h), det), trust.act(&obs, Some(&h), det));
        assert_eq!((a.action.clone(), a.sigma_h.to_bits()), (b.action.clone(), b.sigma_h.to_bits()), "{method:?}: no D̄, no change");
        assert!(a.trust_d.is_nan() && a.trust_delta.is_nan() && b.trust_d == 0.0 && b.trust_delta.is_finite(), "{method:?}: {a:?} / {b:?}");
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let human = TestHuman::ownable();
        for i in 0..3 {
            let batch = Batch::uniform(&mut rng, n, obs_dim, d);
            let (p, t) = (plain.update(&batch, Some(&human)).expect("update"), trust.update(&batch, Some(&human)).expect("update"));
            let t1 = one.update(&batch, Some(&human)).expect("one thread");
            assert_eq!(serde_json::to_string(&t).ok(), serde_json::to_string(&t1).ok(), "{method:?}: one thread, the same numbers");
            assert!(p.trust_d.is_none() && t.trust_d.is_some_and(f64::is_finite) && t.trust_delta.is_some(), "{method:?}: {t:?}");
            if i == 0 {
                // The first update's d is 0 (no D̄ before it): the same numbers.
                let strip = |s: &UpdateStats| UpdateStats { trust_d: None, trust_delta: None, ..s.clone() };
                assert_eq!(serde_json::to_string(&strip(&p)).ok(), serde_json::to_string(&strip(&t)).ok(), "{method:?}: first update");
            }
        }
        let scale = trust.trust_scale().expect("D̄ after an update");
        assert!(plain.trust_scale().is_none() && scale > 0.0, "{method:?}: D̄ {scale}");
        // σ_h² = clamp(Eq. 22's σ_h² · exp(κ·d)), with d from the twins.
        let acted = trust.act(&obs, Some(&h), det);
        let twins = |a: &[f32]| trust.twin_q_values(&obs, a);
        let ((ai1, ai2), (h1, h2)) = (twins(&acted.ai_action), twins(&h));
        let delta = (ai1.min(ai2) - h1.max(h2)).max(0.0) - (h1.min(h2) - ai1.max(ai2)).max(0.0);
        let want_d = (delta / scale).clamp(-3.0, 3.0);
        assert!((f64::from(acted.trust_d) - want_d).abs() < 1e-4, "{method:?}: d {} against {want_d}", acted.trust_d);
        let cfg_h = &trust.shared.sigma_h;
        let v = |x: f32| Tensor::<2>::from_floats([[x]], &device);
        let eq22 = to_vec(super::super::mixture::human_variance(v(acted.v_h), v(acted.v_ai), trust.variance_scale(), cfg_h))[0];
        let (lo, hi) = (cfg_h.sigma_min.powi(2), cfg_h.sigma_max.powi(2));
        let want = (f64::from(eq22) * (f64::from(kappa) * want_d).exp()).clamp(f64::from(lo), f64::from(hi));
        let got = f64::from(acted.sigma_h).powi(2);
        assert!((got - want).abs() < 1e-4 * want, "{method:?}: σ_h² {got} against {want}");
    }
}
