//! Networks: the tanh-squashed Gaussian actor and the twin critics, both
//! 2×256 ReLU MLPs by default (the paper's Section VII).

use burn::module::{Module, Param};
use burn::nn::{Linear, LinearConfig};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};

/// A linear layer whose parameters are drawn now, not on first use (see
/// [`super::device::seeded`]).
use crate::train::safetensors::NamedTensor;

/// Adds a layer's weight (`[inputs, outputs]`) and bias as `{name}.weight`
/// and `{name}.bias`.
fn add_linear(out: &mut Vec<NamedTensor>, name: &str, l: &Linear) {
    let w = l.weight.val();
    out.push((format!("{name}.weight"), w.dims().to_vec(), w.into_data().try_to_vec::<f32>().unwrap_or_default()));
    if let Some(b) = &l.bias {
        let b = b.val();
        out.push((format!("{name}.bias"), b.dims().to_vec(), b.into_data().try_to_vec::<f32>().unwrap_or_default()));
    }
}

fn linear(inputs: usize, outputs: usize, device: &Device) -> Linear {
    super::device::materialize(LinearConfig::new(inputs, outputs).init(device))
}

/// How many of `module`'s parameter values are not finite (NaN or ±∞):
/// a network loaded from a file holding any is unusable (its actions and
/// values would be NaN, which the simulator would take as no input), so
/// loads refuse it ([`super::agent::Agent::load`], the human model's).
#[must_use]
pub fn non_finite_parameters<M: Module>(module: &M) -> usize {
    struct Count(usize);
    impl burn::module::ModuleVisitor for Count {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let values = param.val().into_data();
            self.0 += values.iter::<f32>().filter(|v| !v.is_finite()).count();
        }
    }
    let mut count = Count(0);
    module.visit(&mut count);
    count.0
}

/// Log-std bounds of the actor (SPEC.md).
pub const LOG_STD_MIN: f32 = -5.0;
/// Upper log-std bound.
pub const LOG_STD_MAX: f32 = 2.0;

/// Two hidden ReLU layers.
#[derive(Module, Debug)]
pub struct Trunk {
    l1: Linear,
    l2: Linear,
}

impl Trunk {
    /// A trunk from `input` to `hidden` features.
    #[must_use]
    pub fn new(input: usize, hidden: usize, device: &Device) -> Self {
        Self { l1: linear(input, hidden, device), l2: linear(hidden, hidden, device) }
    }

    /// Input features.
    #[must_use]
    pub fn inputs(&self) -> usize {
        self.l1.weight.val().dims()[0]
    }

    /// Forward.
    #[must_use]
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        relu(self.l2.forward(relu(self.l1.forward(x))))
    }

    fn polyak(&self, online: &Self, tau: f32) -> Self {
        Self { l1: polyak_linear(&self.l1, &online.l1, tau), l2: polyak_linear(&self.l2, &online.l2, tau) }
    }
}

/// `target ← (1 − τ)·target + τ·online`, keeping the target's parameter ids.
fn polyak_linear(target: &Linear, online: &Linear, tau: f32) -> Linear {
    let mix = |t: Tensor<2>, o: Tensor<2>| t.mul_scalar(1.0 - tau).add(o.mul_scalar(tau)).detach();
    let weight = Param::initialized(target.weight.id, mix(target.weight.val(), online.weight.val()));
    let bias = match (&target.bias, &online.bias) {
        (Some(t), Some(o)) => {
            let v = t.val().mul_scalar(1.0 - tau).add(o.val().mul_scalar(tau)).detach();
            Some(Param::initialized(t.id, v))
        }
        _ => None,
    };
    Linear { weight, bias }
}

/// The Gaussian actor: mean and log-std heads on a shared trunk.
#[derive(Module, Debug)]
pub struct GaussianActor {
    trunk: Trunk,
    mean: Linear,
    log_std: Linear,
}

impl GaussianActor {
    /// An actor from `obs_dim` to `act_dim`.
    #[must_use]
    pub fn new(obs_dim: usize, act_dim: usize, hidden: usize, device: &Device) -> Self {
        Self { trunk: Trunk::new(obs_dim, hidden, device), mean: linear(hidden, act_dim, device), log_std: linear(hidden, act_dim, device) }
    }

    /// `(inputs, hidden units, actions)` of this actor.
    #[must_use]
    pub fn shape(&self) -> (usize, usize, usize) {
        let [hidden, act_dim] = self.mean.weight.val().dims();
        (self.trunk.inputs(), hidden, act_dim)
    }

    /// Pre-squash mean and clamped log-std, each `[batch, act_dim]`.
    #[must_use]
    pub fn forward(&self, obs: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let h = self.trunk.forward(obs);
        (self.mean.forward(h.clone()), self.log_std.forward(h).clamp(LOG_STD_MIN, LOG_STD_MAX))
    }
}

/// The AI's actor: a Gaussian mixture of `K` components on one trunk
/// (SPEC.md "AI policy", Eq. 26–27). With `K = 1` it has no weight head and
/// is exactly SAC's Gaussian actor (same parameters, same initialisation).
#[derive(Module, Debug)]
pub struct MixtureActor {
    trunk: Trunk,
    mean: Linear,
    log_std: Linear,
    logits: Option<Linear>,
    components: usize,
    act_dim: usize,
}

impl MixtureActor {
    /// An actor from `input` features to `components` Gaussians over `act_dim` actions.
    #[must_use]
    pub fn new(input: usize, act_dim: usize, components: usize, hidden: usize, device: &Device) -> Self {
        let k = components.max(1);
        Self {
            trunk: Trunk::new(input, hidden, device),
            mean: linear(hidden, k * act_dim, device),
            log_std: linear(hidden, k * act_dim, device),
            logits: (k > 1).then(|| linear(hidden, k, device)),
            components: k,
            act_dim,
        }
    }

    /// The actor's parameters by name (`trunk.l1.weight`, `trunk.l1.bias`,
    /// …, `mean.*`, `log_std.*`, `logits.*` with `K > 1`), for a portable
    /// copy ([`crate::train::safetensors`]). A weight is `[inputs,
    /// outputs]`: a layer is `x @ weight + bias`.
    #[must_use]
    pub fn named_tensors(&self) -> Vec<NamedTensor> {
        let mut out = Vec::new();
        add_linear(&mut out, "trunk.l1", &self.trunk.l1);
        add_linear(&mut out, "trunk.l2", &self.trunk.l2);
        add_linear(&mut out, "mean", &self.mean);
        add_linear(&mut out, "log_std", &self.log_std);
        if let Some(l) = &self.logits {
            add_linear(&mut out, "logits", l);
        }
        out
    }

    /// Components `K`.
    #[must_use]
    pub fn components(&self) -> usize {
        self.components
    }

    /// This actor as a plain Gaussian actor (the same parameters), when it
    /// has one component: a reference policy for the human model (Eq. 46).
    #[must_use]
    pub fn to_gaussian(&self) -> Option<GaussianActor> {
        (self.components == 1).then(|| GaussianActor { trunk: self.trunk.clone(), mean: self.mean.clone(), log_std: self.log_std.clone() })
    }

    /// The mixture for a batch of inputs; log-stds clamped to `[−5, 2]`.
    #[must_use]
    pub fn forward(&self, x: Tensor<2>) -> super::mixture::Mixture {
        let b = x.dims()[0];
        let (k, d) = (self.components, self.act_dim);
        let h = self.trunk.forward(x);
        let mean = self.mean.forward(h.clone()).reshape([b, k, d]);
        let log_std = self.log_std.forward(h.clone()).clamp(LOG_STD_MIN, LOG_STD_MAX).reshape([b, k, d]);
        let log_w = match &self.logits {
            Some(l) => burn::tensor::activation::log_softmax(l.forward(h), 1),
            None => Tensor::zeros([b, 1], &mean.device()),
        };
        super::mixture::Mixture { log_w, mean, log_std }
    }
}

/// One Q-network on `[obs, action]`.
#[derive(Module, Debug)]
pub struct Critic {
    trunk: Trunk,
    out: Linear,
}

impl Critic {
    /// The critic's parameters by name under `prefix` (`{prefix}.trunk.l1.weight`,
    /// …, `{prefix}.out.bias`): `Q(s, a)` is `out` of the trunk of `[s, a]`.
    pub fn add_named_tensors(&self, prefix: &str, out: &mut Vec<NamedTensor>) {
        add_linear(out, &format!("{prefix}.trunk.l1"), &self.trunk.l1);
        add_linear(out, &format!("{prefix}.trunk.l2"), &self.trunk.l2);
        add_linear(out, &format!("{prefix}.out"), &self.out);
    }

    /// A critic for the given sizes.
    #[must_use]
    pub fn new(obs_dim: usize, act_dim: usize, hidden: usize, device: &Device) -> Self {
        Self { trunk: Trunk::new(obs_dim + act_dim, hidden, device), out: linear(hidden, 1, device) }
    }

    /// `Q(s, a)`, `[batch, 1]`.
    #[must_use]
    pub fn forward(&self, obs_action: Tensor<2>) -> Tensor<2> {
        self.out.forward(self.trunk.forward(obs_action))
    }

    /// Polyak-averages `online` into this target.
    #[must_use]
    pub fn polyak(&self, online: &Self, tau: f32) -> Self {
        Self { trunk: self.trunk.polyak(&online.trunk, tau), out: polyak_linear(&self.out, &online.out, tau) }
    }
}

/// The twin critics, optimised together.
#[derive(Module, Debug)]
pub struct TwinCritic {
    /// First critic.
    pub q1: Critic,
    /// Second critic.
    pub q2: Critic,
}

impl TwinCritic {
    /// Twin critics for the given sizes.
    #[must_use]
    pub fn new(obs_dim: usize, act_dim: usize, hidden: usize, device: &Device) -> Self {
        Self { q1: Critic::new(obs_dim, act_dim, hidden, device), q2: Critic::new(obs_dim, act_dim, hidden, device) }
    }

    /// Both Q-values for `[obs, action]`.
    #[must_use]
    pub fn forward(&self, obs: Tensor<2>, action: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let x = Tensor::cat(vec![obs, action], 1);
        (self.q1.forward(x.clone()), self.q2.forward(x))
    }

    /// Polyak-averages `online` into this target.
    #[must_use]
    pub fn polyak(&self, online: &Self, tau: f32) -> Self {
        Self { q1: self.q1.polyak(&online.q1, tau), q2: self.q2.polyak(&online.q2, tau) }
    }
}

/// Learnable log-temperatures, one per mixture component (SAC: one).
#[derive(Module, Debug)]
pub struct Temperature {
    /// `log α_k`, `[K]`.
    pub log_alpha: Param<Tensor<1>>,
}

impl Temperature {
    /// `α_k = initial` for `components` components.
    #[must_use]
    pub fn new(initial: f32, components: usize, device: &Device) -> Self {
        let v = vec![initial.ln(); components.max(1)];
        Self { log_alpha: Param::from_tensor(Tensor::<1>::from_floats(v.as_slice(), device)) }
    }
}
