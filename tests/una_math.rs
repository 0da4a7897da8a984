//! UNA-SAC's math against brute force and known answers: the fused
//! mixture of Eq. 24–29/39–41 equals the normalised numeric product of the
//! AI's mixture and the human's Gaussian on a grid (1-D and 2-D), the fused
//! weights match the numeric `Z_k`, densities integrate to 1, K = 1 is the
//! precision-weighted linear arbitration (Remark 3), σ_h falls as `V_ai`
//! rises (Eq. 22); the actor loss's gradient matches finite differences;
//! an actor update leaves the human model untouched; the moment network and
//! `variance-td` recover a return variance known in closed form; and the
//! backend's matrix product, on whichever kernels the CPU gets, agrees with
//! an `f64` one at the networks' shapes.

#![allow(clippy::expect_used, clippy::unwrap_used)] // test code: a failed expect is a failed test

use burn::tensor::{Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use una::train::agent::{HumanSource, una_actor_objective};
use una::train::device::training_device;
use una::train::mixture::{HumanGaussian, Mixture, SigmaHConfig, arbitration_log_prob, human_variance};
use una::train::{Agent, Batch, Method, SacConfig, SharedControlConfig, Uncertainty};

fn t2(v: &[f64], rows: usize, cols: usize) -> Tensor<2> {
    let f: Vec<f32> = v.iter().map(|x| *x as f32).collect();
    Tensor::from_data(TensorData::new(f, [rows, cols]), &training_device())
}

fn t3(v: &[f64], k: usize, d: usize) -> Tensor<3> {
    let f: Vec<f32> = v.iter().map(|x| *x as f32).collect();
    Tensor::from_data(TensorData::new(f, [1, k, d]), &training_device())
}

fn vals<const D: usize>(t: Tensor<D>) -> Vec<f64> {
    t.into_data().try_to_vec::<f32>().unwrap().into_iter().map(f64::from).collect()
}

fn normal_pdf(x: f64, mu: f64, var: f64) -> f64 {
    (-(x - mu).powi(2) / (2.0 * var)).exp() / (2.0 * std::f64::consts::PI * var).sqrt()
}

/// A random mixture and human in `d` dimensions: (w, μ [k·d], σ² [k·d], u_h [d], σ_h²).
fn random_case(rng: &mut ChaCha8Rng, k: usize, d: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>, f64) {
    let logits: Vec<f64> = (0..k).map(|_| rng.random_range(-1.0..1.0)).collect();
    let z: f64 = logits.iter().map(|l| l.exp()).sum();
    let w = logits.iter().map(|l| l.exp() / z).collect();
    let mu = (0..k * d).map(|_| rng.random_range(-1.5..1.5)).collect();
    let var = (0..k * d).map(|_| rng.random_range(0.2f64..0.9).powi(2)).collect();
    let u_h = (0..d).map(|_| rng.random_range(-1.0..1.0)).collect();
    (w, mu, var, u_h, rng.random_range(0.3f64..1.0).powi(2))
}

fn tensors(w: &[f64], mu: &[f64], var: &[f64], u_h: &[f64], var_h: f64, k: usize, d: usize) -> (Mixture, HumanGaussian) {
    let log_w = t2(&w.iter().map(|x| x.ln()).collect::<Vec<_>>(), 1, k);
    let log_std = t3(&var.iter().map(|v| 0.5 * v.ln()).collect::<Vec<_>>(), k, d);
    (Mixture { log_w, mean: t3(mu, k, d), log_std }, HumanGaussian { u_h: t2(u_h, 1, d), var: t2(&[var_h], 1, 1) })
}

/// Brute force on a grid: per component, `Z_k = ∫ N_k p_h`, and the mean and
/// variance of `N_k p_h / Z_k`, per dimension (the grid is a product of
/// 1-D grids; with diagonal covariances each dimension factorises, but the
/// integral below is over the full d-dimensional grid).
fn brute_force(w: &[f64], mu: &[f64], var: &[f64], u_h: &[f64], var_h: f64, k: usize, d: usize) -> BruteForce {
    let (lo, hi) = (-7.0, 7.0);
    let n: usize = if d == 1 { 14_000 } else { 700 };
    let h = (hi - lo) / n as f64;
    let axis: Vec<f64> = (0..n).map(|i| lo + (i as f64 + 0.5) * h).collect();
    let cell = h.powi(d as i32);
    let mut z = vec![0.0; k];
    let mut m1 = vec![vec![0.0; d]; k];
    let mut m2 = vec![vec![0.0; d]; k];
    let total = n.pow(d as u32);
    let mut mixture_mass = 0.0;
    for idx in 0..total {
        let mut rem = idx;
        let u: Vec<f64> = (0..d)
            .map(|_| {
                let i = rem % n;
                rem /= n;
                axis[i]
            })
            .collect();
        let ph: f64 = (0..d).map(|j| normal_pdf(u[j], u_h[j], var_h)).product();
        for c in 0..k {
            let pk: f64 = (0..d).map(|j| normal_pdf(u[j], mu[c * d + j], var[c * d + j])).product();
            mixture_mass += w[c] * pk * cell;
            let p = pk * ph * cell;
            z[c] += p;
            for j in 0..d {
                m1[c][j] += p * u[j];
                m2[c][j] += p * u[j] * u[j];
            }
        }
    }
    let means: Vec<Vec<f64>> = (0..k).map(|c| (0..d).map(|j| m1[c][j] / z[c]).collect()).collect();
    let vars = (0..k).map(|c| (0..d).map(|j| m2[c][j] / z[c] - means[c][j].powi(2)).collect()).collect();
    (z, means, vars, mixture_mass)
}

/// Per component `Z_k`, fused means and variances `[k][d]`, and the mixture's mass.
type BruteForce = (Vec<f64>, Vec<Vec<f64>>, Vec<Vec<f64>>, f64);

fn check_fusion(k: usize, d: usize, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (w, mu, var, u_h, var_h) = random_case(&mut rng, k, d);
    let (m, hg) = tensors(&w, &mu, &var, &u_h, var_h, k, d);
    let fused = m.fuse(&hg);
    let (z, means, vars, mass) = brute_force(&w, &mu, &var, &u_h, var_h, k, d);
    assert!((mass - 1.0).abs() < 2e-3, "the mixture integrates to {mass}");
    let norm: f64 = (0..k).map(|c| w[c] * z[c]).sum();
    let log_norm = vals(fused.log_norm.clone())[0];
    assert!((log_norm - norm.ln()).abs() < 2e-3, "log Σ w Z: {log_norm} vs numeric {}", norm.ln());
    let w_fused: Vec<f64> = vals(fused.log_w.clone().exp());
    let f_mean = vals(fused.mean.clone());
    let f_var = vals(fused.var.clone());
    for c in 0..k {
        let expect = w[c] * z[c] / norm;
        assert!((w_fused[c] - expect).abs() < 2e-3, "w̃_{c}: {} vs numeric {expect}", w_fused[c]);
        for j in 0..d {
            assert!((f_mean[c * d + j] - means[c][j]).abs() < 3e-3, "μ_NA[{c}][{j}]: {} vs {}", f_mean[c * d + j], means[c][j]);
            assert!((f_var[c * d + j] - vars[c][j]).abs() < 3e-3, "σ²_NA[{c}][{j}]: {} vs {}", f_var[c * d + j], vars[c][j]);
        }
    }
    // The product rule the losses use equals Eq. 41's mixture, at random points.
    for _ in 0..5 {
        let u: Vec<f64> = (0..d).map(|_| rng.random_range(-2.0..2.0)).collect();
        let a = vals(fused.log_prob(t2(&u, 1, d)))[0];
        let b = vals(arbitration_log_prob(&m, &hg, fused.log_norm.clone(), t2(&u, 1, d)))[0];
        assert!((a - b).abs() < 1e-4, "Eq. 41 {a} vs product rule {b}");
        // And the normalised numeric product at that point.
        let ph: f64 = (0..d).map(|j| normal_pdf(u[j], u_h[j], var_h)).product();
        let pai: f64 = (0..k).map(|c| w[c] * (0..d).map(|j| normal_pdf(u[j], mu[c * d + j], var[c * d + j])).product::<f64>()).sum();
        assert!((a - (pai * ph / norm).ln()).abs() < 2e-3, "log π_NA {a} vs numeric {}", (pai * ph / norm).ln());
    }
}

#[test]
fn the_fused_mixture_is_the_normalised_product_in_one_dimension() {
    for seed in 0..4 {
        check_fusion(3, 1, seed);
    }
}

#[test]
fn the_fused_mixture_is_the_normalised_product_in_two_dimensions() {
    check_fusion(2, 2, 7);
}

#[test]
fn with_one_component_the_fused_mean_is_precision_weighted_linear_arbitration() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..10 {
        let (w, mu, var, u_h, var_h) = random_case(&mut rng, 1, 2);
        let (m, hg) = tensors(&w, &mu, &var, &u_h, var_h, 1, 2);
        let fused = m.fuse(&hg);
        let got = vals(fused.mean);
        for j in 0..2 {
            // Remark 3: λ = σ²/(σ² + σ_h²) on the human, 1 − λ on the AI.
            let lambda = var[j] / (var[j] + var_h);
            let expect = lambda * u_h[j] + (1.0 - lambda) * mu[j];
            assert!((got[j] - expect).abs() < 1e-5, "{} vs {expect}", got[j]);
        }
        assert!((vals(fused.log_w.exp())[0] - 1.0).abs() < 1e-6);
    }
}

#[test]
fn sigma_h_falls_as_the_ai_variance_rises_and_respects_its_clamps() {
    let cfg = SigmaHConfig::default();
    let v_ai: Vec<f64> = (0..40).map(|i| 0.05 * f64::from(i)).collect();
    let n = v_ai.len();
    let out = vals(human_variance(t2(&vec![1.0; n], n, 1), t2(&v_ai, n, 1), Some(1.0), &cfg));
    for w in out.windows(2) {
        assert!(w[1] <= w[0], "σ_h² must not rise with V_ai: {} then {}", w[0], w[1]);
    }
    assert!(out[0] > out[n - 1] * 2.0, "σ_h² falls clearly: {} → {}", out[0], out[n - 1]);
    let lo = f64::from(cfg.sigma_min.powi(2));
    let hi = f64::from(cfg.sigma_max.powi(2));
    let extreme = vals(human_variance(t2(&[1e6, 1e-9], 2, 1), t2(&[0.0, 1e6], 2, 1), Some(1.0), &cfg));
    assert!((extreme[0] - hi).abs() < 1e-3 && (extreme[1] - lo).abs() < 1e-6, "{extreme:?}");
    // Scale-free: multiplying both variances and the scale changes nothing.
    let a = vals(human_variance(t2(&[0.7], 1, 1), t2(&[0.4], 1, 1), Some(0.5), &cfg));
    let b = vals(human_variance(t2(&[700.0], 1, 1), t2(&[400.0], 1, 1), Some(500.0), &cfg));
    assert!((a[0] - b[0]).abs() < 1e-6);
}

/// The UNA actor objective for parameters `p` = means ++ log-stds ++
/// logits: the loss, its autodiff gradient (when asked), and `mean J_k` per
/// component.
fn objective(p: &[f64], k: usize, d: usize, with_grad: bool) -> (f64, Vec<f64>, Vec<f64>) {
    let device = training_device();
    let param = Tensor::<1>::from_data(TensorData::new(p.iter().map(|x| *x as f32).collect::<Vec<_>>(), [p.len()]), &device);
    let param = if with_grad { param.require_grad() } else { param };
    let mean = param.clone().narrow(0, 0, k * d).reshape([1, k, d]);
    let log_std = param.clone().narrow(0, k * d, k * d).reshape([1, k, d]);
    let logits = param.clone().narrow(0, 2 * k * d, k).reshape([1, k]);
    let m = Mixture { log_w: burn::tensor::activation::log_softmax(logits, 1), mean, log_std };
    let hg = HumanGaussian { u_h: t2(&[0.3, -0.4], 1, d), var: t2(&[0.25], 1, 1) };
    let eps = Tensor::<3>::from_data(TensorData::new(vec![0.5f32, -0.3, 1.1, 0.2, -0.7, 0.9], [1, k, d]), &device);
    let target = t2(&[0.2, 0.1], 1, d);
    let q_of = |a: Tensor<2>| a.sub(target.clone()).square().sum_dim(1).neg();
    let o = una_actor_objective(&m, &hg, eps, &[0.2, 0.5, 0.1], -2.0, q_of);
    let v = vals(o.loss.clone())[0];
    if !with_grad {
        return (v, Vec::new(), without_human(&o));
    }
    let grads = o.loss.backward();
    (v, vals(param.grad(&grads).unwrap()), o.per_component)
}

/// `J_k` minus the human's (stop-gradient) term.
fn without_human(o: &una::train::agent::UnaObjective) -> Vec<f64> {
    o.per_component.iter().zip(&o.human_terms).map(|(j, h)| j - h).collect()
}

fn softmax(l: &[f64]) -> Vec<f64> {
    let z: f64 = l.iter().map(|x| x.exp()).sum();
    l.iter().map(|x| x.exp() / z).collect()
}

#[test]
fn the_actor_loss_gradient_matches_finite_differences() {
    // With the stop-gradients of SPEC.md: the component parameters (means,
    // log-stds) get the gradient of Σ_k J_k at fixed weights and with the
    // human's term α_k·log π_h(sg(u_k)) held at its value (Eq. 31); the weight
    // logits get the gradient of J_w = Σ_k w_k · J_k with the J_k held at
    // their values. Finite differences of exactly those.
    let (k, d) = (3, 2);
    let p: Vec<f64> = vec![0.1, -0.2, 0.4, 0.3, -0.5, 0.0, -0.7, -1.0, -0.4, -0.9, -0.6, -1.2, 0.3, -0.2, 0.1];
    let (_, g, base) = objective(&p, k, d, true);
    let h = 1e-2;
    let n_comp = 2 * k * d;
    for i in 0..p.len() {
        let mut plus = p.clone();
        plus[i] += h;
        let mut minus = p.clone();
        minus[i] -= h;
        let f = |q: &[f64]| -> f64 {
            if i < n_comp {
                objective(q, k, d, false).2.iter().sum()
            } else {
                softmax(&q[n_comp..]).iter().zip(&base).map(|(w, j)| w * j).sum()
            }
        };
        let fd = (f(&plus) - f(&minus)) / (2.0 * h);
        assert!((g[i] - fd).abs() < 2e-2 * (1.0 + fd.abs()), "parameter {i}: autodiff {} vs finite difference {fd}", g[i]);
    }
}

/// A human that always proposes the same action.
struct Constant(Vec<f32>);

impl HumanSource for Constant {
    fn actions(&self, _obs: &[f32], rows: usize) -> Vec<f32> {
        self.0.iter().copied().cycle().take(rows * self.0.len()).collect()
    }
}

fn small() -> SacConfig {
    SacConfig { hidden: 32, batch_size: 256, learning_rate: 1e-3, tau: 0.05, ..SacConfig::default() }
}

#[test]
fn an_actor_update_leaves_the_human_model_untouched() {
    use una::train::human::{HumanFitConfig, HumanModel};
    let device = training_device();
    let names: Vec<String> = (0..4).map(|i| format!("x{i}")).collect();
    let human = HumanModel::new(4, &names, "0", HumanFitConfig { hidden: 16, ..HumanFitConfig::default() }, &device);
    let probe = [0.1f32, -0.2, 0.3, 0.4, 0.5, 0.6, -0.7, 0.8];
    let before = human.predict(&probe, 2);
    let mut agent = Agent::with_method(Method::UnaSac, 4, 2, small(), SharedControlConfig::default(), 1, &device);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut v = |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-1.0..1.0)).collect() };
    let batch = Batch { size: 16, obs: v(64), action: v(32), reward: v(16), next_obs: v(64), terminated: vec![0.0; 16], extra: Vec::new() };
    for _ in 0..5 {
        agent.update(&batch, Some(&human)).unwrap();
    }
    assert_eq!(before, human.predict(&probe, 2));
}

/// A one-state Markov chain: reward ±1 with equal probability, termination
/// with probability p each step, discount γ. The return has mean 0 and
/// variance `1 / (1 − γ²(1 − p))` (here 3.69), whatever the action.
fn chain_variance(uncertainty: Uncertainty) -> f64 {
    chain(uncertainty, 3000).final_variance
}

/// What an estimator says about the one-state chain before and after training.
struct Chain {
    initial_variance: f64,
    final_variance: f64,
    q: f64,
}

const PROBES: [f32; 5] = [-0.8, -0.3, 0.0, 0.4, 0.9];

fn chain(uncertainty: Uncertainty, updates: usize) -> Chain {
    let device = training_device();
    let (gamma, p) = (0.9f32, 0.1f32);
    let cfg = SacConfig { gamma, initial_alpha: 1e-6, ..small() };
    let shared = SharedControlConfig { uncertainty, ..SharedControlConfig::default() };
    let mut agent = Agent::with_method(Method::UnaK1, 1, 1, cfg, shared, 3, &device);
    let human = Constant(vec![0.0]);
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let n = 256;
    let mean_over_probes = |agent: &Agent, f: fn(&Agent, &[f32], &[f32]) -> f64| {
        PROBES.iter().map(|a| f(agent, &[1.0], &[*a])).sum::<f64>() / PROBES.len() as f64
    };
    let initial_variance = mean_over_probes(&agent, Agent::variance);
    for _ in 0..updates {
        let batch = Batch {
            size: n,
            obs: vec![1.0; n],
            action: (0..n).map(|_| rng.random_range(-1.0..1.0)).collect(),
            reward: (0..n).map(|_| if rng.random::<bool>() { 1.0 } else { -1.0 }).collect(),
            next_obs: vec![1.0; n],
            terminated: (0..n).map(|_| if rng.random::<f32>() < p { 1.0 } else { 0.0 }).collect(),
            extra: Vec::new(),
        };
        agent.update(&batch, Some(&human)).unwrap();
    }
    Chain { initial_variance, final_variance: mean_over_probes(&agent, Agent::variance), q: mean_over_probes(&agent, Agent::q_value) }
}

const CHAIN_VARIANCE: f64 = 1.0 / (1.0 - 0.81 * 0.9);

#[test]
fn the_moment_network_recovers_a_known_return_variance() {
    let v = chain_variance(Uncertainty::Moment);
    assert!((v - CHAIN_VARIANCE).abs() < 0.2 * CHAIN_VARIANCE, "moment estimate {v:.3}, closed form {CHAIN_VARIANCE:.3} (±20%)");
}

#[test]
fn variance_td_recovers_a_known_return_variance() {
    let v = chain_variance(Uncertainty::VarianceTd);
    assert!((v - CHAIN_VARIANCE).abs() < 0.15 * CHAIN_VARIANCE, "variance-TD estimate {v:.3}, closed form {CHAIN_VARIANCE:.3} (±15%)");
}

/// The ensemble (5 critics) and double-Q estimators measure the critics'
/// disagreement — epistemic uncertainty — not the return's noise: on the
/// same chain, whose return variance is 3.69, they shrink toward 0 as the
/// critics agree on the value (mean 0), which the moment network does not.
#[test]
fn ensemble_and_double_q_measure_disagreement_not_return_noise() {
    for uncertainty in [Uncertainty::Ensemble, Uncertainty::DoubleQ] {
        let c = chain(uncertainty, 1500);
        assert!(c.q.abs() < 0.4, "{uncertainty:?}: Q {:.3}, closed form 0", c.q);
        assert!(
            c.final_variance < 0.05 * CHAIN_VARIANCE,
            "{uncertainty:?}: {:.4} after training is not small next to the return variance {CHAIN_VARIANCE:.2}",
            c.final_variance
        );
        assert!(c.final_variance < c.initial_variance, "{uncertainty:?}: {:.4} -> {:.4}", c.initial_variance, c.final_variance);
    }
}

/// The backend's matrix product (its AVX-512 kernels where the CPU has
/// them, else AVX2/FMA ones) against an `f64` product at the networks'
/// shapes — forward `[rows, in]·[in, out]` and the backward pass's
/// transposed operands — within the worst-case bound of `f32` summation.
#[test]
fn the_matrix_product_matches_an_f64_reference_at_the_networks_shapes() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    // (rows, inner, cols): the first layer (a 26- or 28-wide state and
    // action), the hidden layer, the heads, half batches, K = 3 stacked.
    let shapes = [(256, 28, 256), (128, 26, 256), (768, 256, 256), (256, 256, 1), (64, 256, 6), (256, 256, 64), (1, 28, 256), (3, 256, 2)];
    for (n, k, m) in shapes {
        let a: Vec<f64> = (0..n * k).map(|_| rng.random_range(-2.0..2.0f64) as f32 as f64).collect();
        let b: Vec<f64> = (0..k * m).map(|_| rng.random_range(-0.5..0.5f64) as f32 as f64).collect();
        // Forward, then as the backward pass has it: (Aᵀ)ᵀ·B and A·(Bᵀ)ᵀ
        // from transposed copies, so strided operands are exercised too.
        // The f64 product and, per element, the sum of its terms' sizes
        // (the scale of the f32 rounding bound), once per shape.
        let (exact, size): (Vec<f64>, Vec<f64>) = (0..n * m)
            .map(|idx| {
                let (i, j) = (idx / m, idx % m);
                (0..k).map(|l| a[i * k + l] * b[l * m + j]).fold((0.0, 0.0), |(e, s), t| (e + t, s + t.abs()))
            })
            .unzip();
        let products = [
            ("A·B", vals(t2(&a, n, k).matmul(t2(&b, k, m)))),
            ("(Aᵀ)ᵀ·B", vals(t2(&transpose(&a, n, k), k, n).transpose().matmul(t2(&b, k, m)))),
            ("A·(Bᵀ)ᵀ", vals(t2(&a, n, k).matmul(t2(&transpose(&b, k, m), m, k).transpose()))),
        ];
        for (what, got) in products {
            assert_eq!(got.len(), n * m);
            for idx in 0..n * m {
                let bound = (k as f64 + 1.0) * f64::from(f32::EPSILON) * size[idx] + 1e-30;
                let err = (got[idx] - exact[idx]).abs();
                assert!(
                    err <= bound,
                    "{what} at [{n}, {k}]·[{k}, {m}], element ({}, {}): {} against {} (error {err:e}, bound {bound:e})",
                    idx / m,
                    idx % m,
                    got[idx],
                    exact[idx]
                );
            }
        }
    }
}

fn transpose(v: &[f64], rows: usize, cols: usize) -> Vec<f64> {
    (0..cols * rows).map(|idx| v[(idx % rows) * cols + idx / rows]).collect()
}
