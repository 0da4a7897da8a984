//! The losses of SAC and UNA-SAC as pure functions of tensors, each under
//! the paper's equation number: what a reader checks against the paper. The update's schedule on two threads
//! (`agent/update.rs`) and the methods (`agent/methods/`) call them; none of them
//! steps a network.
//!
//! Shapes: a batch of `B` states, `K` components, `d` action dimensions.

use burn::tensor::{Device, Tensor};

use super::mixture::{HumanGaussian, LOG_SQRT_2PI, Mixture, arbitration_log_prob, tanh_correction};
use super::nets::TwinCritic;
use super::ops::{component, scalar};

/// `log N(u; μ, σ)` summed over actions minus the tanh correction, from the
/// standard-normal draw `eps` (`(u − μ)/σ = eps`). `[batch, 1]`.
#[must_use]
pub fn squashed_log_prob(eps: Tensor<2>, log_std: Tensor<2>, action: Tensor<2>) -> Tensor<2> {
    let gauss = eps.square().mul_scalar(-0.5).sub(log_std).sub_scalar(LOG_SQRT_2PI);
    gauss.sum_dim(1).sub(tanh_correction(action))
}

/// SAC's actor loss (Eq. 4): `α·log π(a|s) − min Q(s, a)` on the
/// reparameterised sample `a = tanh(μ + σ ⊙ ε)` (Eq. 6) of the actor's one
/// component in `m`, over some rows of a batch of `b` (`m`, `obs` and `eps`
/// are those rows'), summed and divided by `b` so that the parts add up to
/// the batch mean; and `Σ log π` over the rows. `critic` is gradient-free:
/// the gradient reaches the actor through the actions only.
#[must_use]
pub fn sac_actor_loss(m: &Mixture, critic: &TwinCritic, obs: Tensor<2>, eps: Tensor<2>, alpha: Tensor<2>, b: usize) -> (Tensor<1>, f64) {
    let (mean, log_std) = (component(&m.mean, 0), component(&m.log_std, 0));
    let act = mean.add(log_std.clone().exp().mul(eps.clone())).tanh();
    let logp = squashed_log_prob(eps, log_std, act.clone());
    let (q1, q2) = critic.forward(obs, act);
    let loss = logp.clone().mul(alpha).sub(q1.min_pair(q2)).sum().div_scalar(b as f32);
    (loss, scalar(&logp.sum()))
}

/// The critic target and the soft value it is built on.
#[derive(Debug, Clone)]
pub struct CriticTarget {
    /// `Q̄' − c'`: the target critics' twin minimum at `(s', a')` less the
    /// entropy cost `c' = α·log π(a'|s')`, `[B, 1]`.
    pub soft_next: Tensor<2>,
    /// `y_Q`, `[B, 1]`, detached.
    pub y: Tensor<2>,
}

/// The critic target (Eq. 34; SAC's Eq. 11):
/// `y_Q = r + γ(1 − term)·(Q̄' − c')`, with `q_next = min(Q̄1, Q̄2)(s', a')`
/// and `cost_next = c'` for the action `a'` of the policy that drives.
#[must_use]
pub fn critic_target(reward: &Tensor<2>, not_done: &Tensor<2>, q_next: Tensor<2>, cost_next: &Tensor<2>, gamma: f32) -> CriticTarget {
    let soft_next = q_next.sub(cost_next.clone());
    let y = reward.clone().add(not_done.clone().mul(soft_next.clone()).mul_scalar(gamma)).detach();
    CriticTarget { soft_next, y }
}

/// The critic loss (Eq. 35; SAC's Eq. 12): the mean squared error of one
/// critic's `Q(s, a)` against its target `y`. The moment and variance
/// networks use it on their own targets, the ensemble's critics on `y_Q`.
#[must_use]
pub fn critic_loss(q: Tensor<2>, y: Tensor<2>) -> Tensor<1> {
    q.sub(y).square().mean()
}

/// The moment network's target (Eq. 18, made consistent with Q as SPEC.md
/// writes it): `y_M = r² + 2γ(1−t)·r·(Q̄' − c') + γ²(1−t)·(M̄' − 2c'Q̄' + c'²)`
/// with the target network's `M̄' = m_next`. Detached.
#[must_use]
pub fn moment_target(
    reward: &Tensor<2>,
    not_done: &Tensor<2>,
    target: &CriticTarget,
    m_next: Tensor<2>,
    q_next: &Tensor<2>,
    cost_next: &Tensor<2>,
    gamma: f32,
) -> Tensor<2> {
    let second = m_next.sub(cost_next.clone().mul(q_next.clone()).mul_scalar(2.0)).add(cost_next.clone().square());
    reward
        .clone()
        .square()
        .add(not_done.clone().mul(reward.clone()).mul(target.soft_next.clone()).mul_scalar(2.0 * gamma))
        .add(not_done.clone().mul(second).mul_scalar(gamma * gamma))
        .detach()
}

/// The variance network's target (`variance-td`, Sherstan et al. 2018):
/// `δ² + γ²(1−t)·V̄_σ(s', a')` with `δ = y_Q − Q̂(s, a)` and the target
/// network's softplus output `v_next`. Detached.
#[must_use]
pub fn variance_td_target(y: &Tensor<2>, q_hat: &Tensor<2>, v_next: Tensor<2>, not_done: &Tensor<2>, gamma: f32) -> Tensor<2> {
    let delta = y.clone().sub(q_hat.clone());
    delta.square().add(not_done.clone().mul(v_next).mul_scalar(gamma * gamma)).detach()
}

/// The temperature loss's factor of one component (SAC's rule, SPEC.md
/// "Losses"): `−(mean log π_k(a_k|s) + H_target)`, a constant.
#[must_use]
pub fn temperature_factor(mean_log_prob: f64, target_entropy: f32) -> f32 {
    -(mean_log_prob as f32 + target_entropy)
}

/// The temperatures' loss `Σ_k −log α_k · sg(log π_k + H_target)`, i.e.
/// `Σ_k log α_k · factor_k` with [`temperature_factor`]s, on `device`.
#[must_use]
pub fn temperature_loss(log_alpha: Tensor<1>, factors: &[f32], device: &Device) -> Tensor<1> {
    let factor = Tensor::<1>::from_floats(factors, device);
    log_alpha.mul(factor).sum()
}

/// What [`una_actor_objective`] computes.
#[derive(Debug, Clone)]
pub struct UnaObjective {
    /// `Σ_k mean_s J_k + mean_s J_w`.
    pub loss: Tensor<1>,
    /// Per component, `−(mean log π_k(a_k) + H_target)` (the temperature losses' factors).
    pub temperature_factors: Vec<f32>,
    /// Mean over components of `mean log π_k(a_k)`.
    pub own_log_prob: f64,
    /// `mean_s J_k` per component.
    pub per_component: Vec<f64>,
    /// `mean_s α_k·log π_h(sg(u_k)|s)` per component: the human's term of
    /// `J_k`, which carries no gradient (Eq. 31).
    pub human_terms: Vec<f64>,
}

/// UNA-SAC's actor loss (Eq. 30–33 as SPEC.md writes them), on the AI's
/// mixture `m` (with gradient), the human's Gaussian `hg` (constant) and
/// standard-normal draws `eps` (`[B, K, d]`):
/// - per component, `J_k = α_k·log π_NA(a_k|s) − Q_min(s, a_k)` on the
///   reparameterised sample `a_k = tanh(μ_k + σ_k ⊙ ε_k)` of AI component
///   `k`, with the mixture weights held fixed (`J_k` trains the component);
/// - the weight loss `J_w = Σ_k w_k · sg(J_k)`, the exact expectation over
///   the discrete component, which alone trains the weight logits.
///
/// `q_of` maps the stacked actions `[K·B, d]` (component-major) to
/// `Q_min` `[K·B, 1]`.
pub fn una_actor_objective(
    m: &Mixture,
    hg: &HumanGaussian,
    eps: Tensor<3>,
    alphas: &[f32],
    target_entropy: f32,
    q_of: impl Fn(Tensor<2>) -> Tensor<2>,
) -> UnaObjective {
    let [b, k, _] = m.mean.dims();
    let hg = HumanGaussian { u_h: hg.u_h.clone().detach(), var: hg.var.clone().detach() };
    let m_k = Mixture { log_w: m.log_w.clone().detach(), mean: m.mean.clone(), log_std: m.log_std.clone() };
    let log_norm = m_k.fuse(&hg).log_norm;
    let u_all = m.component_samples(eps.clone());
    let a_all = u_all.clone().tanh();
    let acts: Vec<Tensor<2>> = (0..k).map(|c| component(&a_all, c)).collect();
    let q = q_of(Tensor::cat(acts.clone(), 0));
    let mut total: Option<Tensor<1>> = None;
    let mut per_k = Vec::with_capacity(k);
    let mut factors = Vec::with_capacity(k);
    let mut own_sum = 0.0;
    let mut per_component = Vec::with_capacity(k);
    let mut human_terms = Vec::with_capacity(k);
    for (c, a) in acts.iter().enumerate() {
        let a = a.clone();
        let lp = arbitration_log_prob(&m_k, &hg, log_norm.clone(), component(&u_all, c)).sub(tanh_correction(a.clone()));
        let j = lp.mul_scalar(alphas.get(c).copied().unwrap_or(1.0)).sub(q.clone().slice([c * b..(c + 1) * b, 0..1]));
        per_k.push(j.clone().detach());
        let lc = j.mean();
        per_component.push(scalar(&lc));
        let alpha_c = f64::from(alphas.get(c).copied().unwrap_or(1.0));
        human_terms.push(alpha_c * scalar(&hg.log_prob(component(&u_all, c).detach()).mean()));
        total = Some(match total {
            Some(t) => t.add(lc),
            None => lc,
        });
        let own = squashed_log_prob(component(&eps, c), component(&m.log_std, c), a).detach();
        let own_mean = scalar(&own.mean());
        own_sum += own_mean;
        factors.push(temperature_factor(own_mean, target_entropy));
    }
    let mut loss = total.unwrap_or_else(|| Tensor::zeros([1], &m.mean.device()));
    if k > 1 {
        let j_w = m.log_w.clone().exp().mul(Tensor::cat(per_k, 1)).sum_dim(1).mean();
        loss = loss.add(j_w);
    }
    UnaObjective { loss, temperature_factors: factors, own_log_prob: own_sum / k as f64, per_component, human_terms }
}

#[cfg(test)]
mod tests {
    use burn::module::Module;
    use burn::tensor::{Distribution, Tensor};

    use super::*;
    use crate::train::device::{seeded, training_device};
    use crate::train::mixture::HumanGaussian;
    use crate::train::nets::{MixtureActor, TwinCritic};
    use crate::train::ops::to_vec;

    fn column(v: &[f32], device: &Device) -> Tensor<2> {
        Tensor::<1>::from_floats(v, device).reshape([v.len(), 1])
    }

    fn close(got: &[f32], want: &[f32]) -> bool {
        got.len() == want.len() && got.iter().zip(want).all(|(g, w)| (g - w).abs() <= 1e-5 * w.abs().max(1.0))
    }

    #[test]
    fn the_critic_target_discounts_the_soft_value_and_stops_at_a_terminal_step() {
        let device = training_device();
        let (r, not_done) = (column(&[1.0, 2.0, -0.5], &device), column(&[1.0, 0.0, 1.0], &device));
        let (q_next, cost) = (column(&[3.0, 5.0, -1.0], &device), column(&[0.5, 1.0, -0.2], &device));
        let t = critic_target(&r, &not_done, q_next, &cost, 0.9);
        assert!(close(&to_vec(t.soft_next), &[2.5, 4.0, -0.8]));
        // y = r + γ(1 − term)(Q̄' − c'); the terminal row keeps r alone.
        assert!(close(&to_vec(t.y), &[1.0 + 0.9 * 2.5, 2.0, -0.5 + 0.9 * -0.8]));
    }

    #[test]
    fn the_critic_loss_is_the_mean_squared_error() {
        let device = training_device();
        let loss = critic_loss(column(&[1.0, 3.0, 0.0], &device), column(&[0.0, 1.0, 0.5], &device));
        assert!(close(&to_vec(loss), &[(1.0 + 4.0 + 0.25) / 3.0]));
    }

    #[test]
    fn the_moment_target_is_the_second_moment_of_the_same_soft_return() {
        let device = training_device();
        let (gamma, r, q, c, m) = (0.9f32, [1.0f32, -2.0], [3.0f32, 0.5], [0.4f32, -0.1], [10.0f32, 2.0]);
        let (rt, not_done) = (column(&r, &device), column(&[1.0, 1.0], &device));
        let (qt, ct) = (column(&q, &device), column(&c, &device));
        let target = critic_target(&rt, &not_done, qt.clone(), &ct, gamma);
        let got = to_vec(moment_target(&rt, &not_done, &target, column(&m, &device), &qt, &ct, gamma));
        // E[(r + γG')²] with E[G'] = Q̄' − c' and E[G'²] = M̄' − 2c'Q̄' + c'².
        let want: Vec<f32> = (0..2)
            .map(|i| r[i] * r[i] + 2.0 * gamma * r[i] * (q[i] - c[i]) + gamma * gamma * (m[i] - 2.0 * c[i] * q[i] + c[i] * c[i]))
            .collect();
        assert!(close(&got, &want), "{got:?} against {want:?}");
        // A terminal step's second moment is r².
        let done = column(&[0.0, 0.0], &device);
        let target = critic_target(&rt, &done, qt.clone(), &ct, gamma);
        assert!(close(&to_vec(moment_target(&rt, &done, &target, column(&m, &device), &qt, &ct, gamma)), &[1.0, 4.0]));
    }

    #[test]
    fn the_variance_td_target_is_the_squared_td_error_plus_the_discounted_next_variance() {
        let device = training_device();
        let got = variance_td_target(
            &column(&[2.0, 1.0], &device),
            &column(&[1.5, 3.0], &device),
            column(&[0.4, 0.4], &device),
            &column(&[1.0, 0.0], &device),
            0.5,
        );
        assert!(close(&to_vec(got), &[0.25 + 0.25 * 0.4, 4.0]));
    }

    #[test]
    fn the_temperature_loss_pulls_each_alpha_toward_the_target_entropy() {
        let device = training_device();
        // Entropy −log π = 1 above the target −2: the factor is positive,
        // so descending the loss lowers log α; entropy −3 below it: the
        // factor is negative and descending raises log α.
        assert!((temperature_factor(-1.0, -2.0) - 3.0).abs() < 1e-6);
        assert!((temperature_factor(3.0, -2.0) + 1.0).abs() < 1e-6);
        let log_alpha = Tensor::<1>::from_floats([0.5f32, -1.0], &device).require_grad();
        let loss = temperature_loss(log_alpha.clone(), &[3.0, -1.0], &device);
        assert!(close(&to_vec(loss.clone()), &[0.5 * 3.0 + 1.0]));
        let grads = loss.backward();
        assert!(close(&to_vec(log_alpha.grad(&grads).expect("gradient")), &[3.0, -1.0]));
    }

    #[test]
    fn the_squashed_log_prob_is_the_gaussians_less_the_tanh_jacobian() {
        let device = training_device();
        let (eps, log_std) = ([0.3f32, -1.2], [-0.5f32, 0.2]);
        let mean = [0.1f32, -0.4];
        let a: Vec<f32> = (0..2).map(|j| (mean[j] + log_std[j].exp() * eps[j]).tanh()).collect();
        let row = |v: &[f32]| Tensor::<1>::from_floats(v, &device).reshape([1, v.len()]);
        let got = to_vec(squashed_log_prob(row(&eps), row(&log_std), row(&a)))[0];
        let want: f32 = (0..2).map(|j| -0.5 * eps[j] * eps[j] - log_std[j] - LOG_SQRT_2PI - (1.0 - a[j] * a[j] + 1e-6).ln()).sum();
        assert!((got - want).abs() < 1e-5, "{got} against {want}");
    }

    #[test]
    fn each_components_sample_is_its_mean_plus_its_std_times_the_draw() {
        // Eq. 30, the sample every component's actor loss is taken on.
        let device = training_device();
        let t3 = |v: &[f32]| Tensor::<1>::from_floats(v, &device).reshape([1, 2, 2]);
        let (mean, log_std, eps) = ([0.1f32, -0.2, 0.5, 1.0], [0.0f32, -1.0, 0.5, -0.3], [1.0f32, -0.5, 0.25, 2.0]);
        let m = Mixture { log_w: Tensor::<2>::from_floats([[-0.7f32, -0.7]], &device), mean: t3(&mean), log_std: t3(&log_std) };
        let want: Vec<f32> = (0..4).map(|i| mean[i] + log_std[i].exp() * eps[i]).collect();
        assert!(close(&to_vec(m.component_samples(t3(&eps))), &want));
    }

    #[test]
    fn with_a_human_of_no_confidence_unas_actor_loss_is_sacs() {
        // π_NA = π_ai · π_h / Z: with σ_h → ∞ the human's density is flat
        // and cancels against Z, so UNA's objective with one component is
        // SAC's actor loss on the same draws (Eq. 32 against Eq. 4).
        let device = training_device();
        let (b, s, d) = (16, 5, 2);
        let (actor, critic, obs, eps) = seeded(&device, 21, || {
            (
                MixtureActor::new(s, d, 1, 32, &device),
                TwinCritic::new(s, d, 32, &device).no_grad(),
                Tensor::<2>::random([b, s], Distribution::Normal(0.0, 1.0), &device),
                Tensor::<2>::random([b, d], Distribution::Normal(0.0, 1.0), &device),
            )
        });
        let m = actor.forward(obs.clone());
        let alpha = 0.3f32;
        let (sac, _) = sac_actor_loss(&m, &critic, obs.clone(), eps.clone(), Tensor::from_floats([[alpha]], &device), b);
        let hg = HumanGaussian {
            u_h: Tensor::<2>::random([b, d], Distribution::Uniform(-0.5, 0.5), &device),
            var: Tensor::<2>::ones([b, 1], &device).mul_scalar(1e8),
        };
        let q_of = |acts: Tensor<2>| {
            let (q1, q2) = critic.forward(obs.clone(), acts);
            q1.min_pair(q2)
        };
        let una = una_actor_objective(&m, &hg, eps.reshape([b, 1, d]), &[alpha], -2.0, q_of);
        let (got, want) = (scalar(&una.loss), scalar(&sac));
        assert!((got - want).abs() < 1e-3 * want.abs().max(1.0), "UNA {got} against SAC {want}");
    }
}
