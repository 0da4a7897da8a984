//! One agent for every method of the paper, all in the same SAC skeleton
//! (SPEC.md "Baselines"): twin critics with Polyak targets, a tanh-squashed
//! (mixture) actor, per-component temperatures, and — for the methods that
//! share control — the human's action, a return-variance estimator and σ_h.
//!
//! What differs between methods is the *executed-action rule* (how the
//! AI's and the human's actions become the action that drives), which is
//! used both when acting and at `s'` in the TD target, and the actor loss:
//! - `sac`: `a = tanh(u)`, `u ~ π_ai`.
//! - `una-sac` / `una-k1`: `u ~ π_NA`, the product of the AI's mixture and
//!   the human's Gaussian (Eq. 24–29, 39–41); per-component actor losses on
//!   `log π_NA` (Eq. 30–33) and the mixture-weight loss `J_w`.
//! - `ula-sac`: `a = λ ⊙ a_h + (1 − λ) ⊙ a_ai`, `λ_j = σ_ai,j² / (σ_ai,j² + σ_h²)`.
//! - `hil-sac`: the feasible candidate closest to `a_h` (Reddy et al. 2018);
//!   actor and critics see `(s, a_h)`.
//! - `rpl-sac`: `a = clip(a_h + δ)`, the actor outputs the residual `δ`
//!   and sees `(s, a_h)`; replay stores `δ` as the action.
//!
//! The human's action at `s'` is recomputed at update time from the current
//! human model for `una-*` and `ula-sac` (its state is the raw
//! observation). For `hil-sac` and `rpl-sac` `a_h` is part of the stored
//! state, taken when the transition was collected.

use burn::module::{Module, Param};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::device::seeded;
use super::method::{Method, SharedControlConfig, Uncertainty};
use super::mixture::{
    HumanGaussian, LOG_SQRT_2PI, Mixture, arbitration_log_prob, at_clamp, atanh_clipped, human_variance, tanh_correction,
};
use super::nets::{Critic, MixtureActor, Temperature, TwinCritic, non_finite_parameters};
use super::replay::Batch;
use super::sac::{SacConfig, UpdateError, UpdateStats};

/// A source of the human's action for a batch of raw observations (the
/// learned human model, or a synthetic controller in known-answer tests).
pub trait HumanSource {
    /// `[rows, act_dim]` actions in `[-1, 1]`, flat.
    fn actions(&self, obs: &[f32], rows: usize) -> Vec<f32>;

    /// A copy of it that another thread can own, giving the same actions
    /// (`None` where there is none): an update then computes the human's
    /// actions on its helper thread while its own builds the actor's pass.
    fn owned_copy(&self) -> Option<Box<dyn HumanSource + Send>> {
        None
    }
}

/// How to act.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActOptions {
    /// The method's deterministic action (evaluation) instead of a sample.
    pub deterministic: bool,
    /// Std of the zero-mean Gaussian AI-side noise (AN), where SPEC.md's
    /// evaluation protocol puts it for each method; 0 = none.
    pub ai_noise: f32,
    /// The trained actor alone (the AI-only reference row): `tanh(μ)` of
    /// its heaviest component (a sample of it unless `deterministic`).
    pub ai_only: bool,
}

/// What one act produced. Its default has no action and NaN statistics
/// (an act without σ_h, `V_ai`, `V_h` or a human weight).
#[derive(Debug, Clone, PartialEq)]
pub struct Acted {
    /// The action that drives.
    pub action: Vec<f32>,
    /// The action the replay buffer stores (the residual `δ` for `rpl-sac`).
    pub replay_action: Vec<f32>,
    /// The AI's own action `a_ai`.
    pub ai_action: Vec<f32>,
    /// `σ_h` (NaN where the method has none).
    pub sigma_h: f32,
    /// `V_ai = Var(s, a_ai)` (NaN where unused).
    pub v_ai: f32,
    /// `V_h = Var(s, a_h)` (NaN where unused).
    pub v_h: f32,
    /// ULA's `λ` per action dimension (empty for other methods).
    pub lambda: Vec<f32>,
    /// Mixture weights `w` (UNA).
    pub weights: Vec<f32>,
    /// Fused weights `w̃` (UNA).
    pub fused_weights: Vec<f32>,
    /// The human's weight in the executed action, averaged over action
    /// dimensions: ULA's `λ` (it blends actions); for UNA the executed fused
    /// component's `σ_k² / (σ_k² + σ_h²)` (it blends pre-squash means:
    /// `(σ_h²·μ_k + σ_k²·u_h) / (σ_k² + σ_h²)`). NaN where the method blends
    /// no Gaussians (`sac`, `hil-sac`, `rpl-sac`).
    pub human_weight: f32,
}

impl Default for Acted {
    fn default() -> Self {
        Self {
            action: Vec::new(),
            replay_action: Vec::new(),
            ai_action: Vec::new(),
            sigma_h: f32::NAN,
            v_ai: f32::NAN,
            v_h: f32::NAN,
            lambda: Vec::new(),
            weights: Vec::new(),
            fused_weights: Vec::new(),
            human_weight: f32::NAN,
        }
    }
}

/// The agent's state besides its networks and optimisers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentState {
    /// The agent's RNG (exploration noise, minibatch draws of the policy).
    pub rng: ChaCha8Rng,
    /// The RNG of evaluation noise.
    pub noise_rng: ChaCha8Rng,
    /// Updates done.
    pub updates: u64,
    /// `V̄_h`, the running mean of `V_h` over update batches.
    pub variance_scale: Option<f64>,
}

/// The networks of the return-variance estimator.
#[derive(Module, Debug)]
pub struct VarianceNets {
    /// The moment network `M` or the variance network `V_σ`.
    pub net: Option<Critic>,
    /// The critics of the ensemble estimator.
    pub ensemble: Vec<Critic>,
}

/// An agent of any method.
pub struct Agent {
    cfg: SacConfig,
    shared: SharedControlConfig,
    method: Method,
    device: Device,
    /// The device without autodiff: every pass that needs no gradient
    /// (acting, targets' inputs, σ_h, the human model) runs there on
    /// `valid()` copies of the networks, so no autodiff graph is recorded
    /// (untracked autodiff operations are still held until the next
    /// backward pass — unbounded during evaluation).
    plain: Device,
    obs_dim: usize,
    act_dim: usize,
    state_dim: usize,
    actor: MixtureActor,
    critic: TwinCritic,
    critic_target: TwinCritic,
    variance: VarianceNets,
    variance_target: Option<Critic>,
    temperature: Temperature,
    actor_opt: ModuleOptimizer,
    /// Adam of the first critic (`critic_opt.bpk`; checkpoints from before
    /// the critics were stepped on two cores hold both critics' states there).
    critic_opt: ModuleOptimizer,
    /// Adam of the second critic (`critic2_opt.bpk`).
    critic2_opt: ModuleOptimizer,
    temperature_opt: ModuleOptimizer,
    variance_opt: ModuleOptimizer,
    rng: ChaCha8Rng,
    noise_rng: ChaCha8Rng,
    updates: u64,
    variance_scale: Option<f64>,
    /// The update's helper thread (started by the first update).
    helper: Option<Helper>,
    /// Threads an update runs on: 2 (with the helper) or 1.
    update_threads: usize,
}

impl std::fmt::Debug for Agent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Agent")
            .field("method", &self.method)
            .field("obs_dim", &self.obs_dim)
            .field("act_dim", &self.act_dim)
            .field("updates", &self.updates)
            .finish_non_exhaustive()
    }
}

/// The return-variance estimator (SPEC.md "Critics and the moment
/// network") on gradient-free network copies; see [`Agent::estimator`].
struct Estimator {
    critic: TwinCritic,
    variance: VarianceNets,
    uncertainty: Uncertainty,
    plain: Device,
}

impl Estimator {
    /// `Var(s, a)` of the configured estimator, `[N, 1]`.
    fn variance_of(&self, state: Tensor<2>, action: Tensor<2>) -> Tensor<2> {
        let x = Tensor::cat(vec![state.inner(), action.inner()], 1);
        match self.uncertainty {
            Uncertainty::Moment => {
                let q = self.critic.q1.forward(x.clone()).add(self.critic.q2.forward(x.clone())).mul_scalar(0.5);
                match &self.variance.net {
                    Some(m) => m.forward(x).sub(q.square()).clamp_min(0.0).detach(),
                    None => q.zeros_like(),
                }
            }
            Uncertainty::DoubleQ => self.critic.q1.forward(x.clone()).sub(self.critic.q2.forward(x)).square().mul_scalar(0.5).detach(),
            Uncertainty::Ensemble => {
                let qs: Vec<Tensor<2>> = self.variance.ensemble.iter().map(|c| c.forward(x.clone())).collect();
                if qs.is_empty() {
                    return Tensor::zeros([x.dims()[0], 1], &self.plain);
                }
                Tensor::cat(qs, 1).var_bias(1).detach()
            }
            Uncertainty::VarianceTd => match &self.variance.net {
                Some(v) => burn::tensor::activation::softplus(v.forward(x), 1.0).detach(),
                None => Tensor::zeros([x.dims()[0], 1], &self.plain),
            },
        }
    }

    /// `(π_h, V_ai, V_h)` at `state` (Eq. 20–22) with the running scale `V̄_h`.
    fn human_gaussian(
        &self,
        state: &Tensor<2>,
        a_ai: Tensor<2>,
        a_h: Tensor<2>,
        scale: Option<f64>,
        cfg: &super::mixture::SigmaHConfig,
    ) -> (HumanGaussian, Tensor<2>, Tensor<2>) {
        let n = state.dims()[0];
        let v = self.variance_of(Tensor::cat(vec![state.clone(), state.clone()], 0), Tensor::cat(vec![a_ai, a_h.clone()], 0));
        let v_ai = v.clone().slice([0..n, 0..1]);
        let v_h = v.slice([n..2 * n, 0..1]);
        let var = human_variance(v_h.clone(), v_ai.clone(), scale, cfg);
        (HumanGaussian { u_h: atanh_clipped(a_h.inner()), var }, v_ai, v_h)
    }
}

/// A piece of an update for the helper thread; it sends its own result.
type Job = Box<dyn FnOnce() + Send>;

/// Where an update's jobs run: on the helper thread when there is one,
/// else at once on the calling thread.
struct Jobs(Option<std::sync::mpsc::Sender<Job>>);

impl Jobs {
    fn run(&self, job: Job) {
        match &self.0 {
            Some(tx) => {
                if let Err(std::sync::mpsc::SendError(job)) = tx.send(job) {
                    job();
                }
            }
            None => job(),
        }
    }

    /// Runs `f` as a job; [`Pending::wait_or`] gives its result.
    fn spawn<T: Send + 'static>(&self, f: impl FnOnce() -> T + Send + 'static) -> Pending<T> {
        let (tx, rx) = std::sync::mpsc::channel();
        self.run(Box::new(move || {
            let _ = tx.send(f());
        }));
        Pending(rx)
    }
}

/// The thread that runs an update's jobs in order, beside the updating
/// thread. Started by the agent's first update (so that it shares that
/// thread's priority), kept for the agent's life, stopped when the agent is
/// dropped. A job's panic is resumed on the updating thread.
struct Helper {
    tx: Option<std::sync::mpsc::Sender<Job>>,
    panic: std::sync::Arc<std::sync::Mutex<Option<Box<dyn std::any::Any + Send>>>>,
    /// Nanoseconds spent running jobs (not waiting for them), for
    /// [`Agent::update_clock`].
    busy_ns: std::sync::Arc<std::sync::atomic::AtomicU64>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Helper {
    fn start() -> std::io::Result<Self> {
        let (tx, rx) = std::sync::mpsc::channel::<Job>();
        let panic = std::sync::Arc::new(std::sync::Mutex::new(None));
        let slot = std::sync::Arc::clone(&panic);
        let busy_ns = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
        let busy = std::sync::Arc::clone(&busy_ns);
        let thread = std::thread::Builder::new().name("una-update".into()).spawn(move || {
            while let Some(job) = recv_spinning(&rx) {
                let start = std::time::Instant::now();
                let ran = std::panic::catch_unwind(std::panic::AssertUnwindSafe(job));
                busy.fetch_add(nanos(start.elapsed()), std::sync::atomic::Ordering::Relaxed);
                if let Err(payload) = ran
                    && let Ok(mut s) = slot.lock()
                {
                    s.get_or_insert(payload);
                }
            }
        })?;
        Ok(Self { tx: Some(tx), panic, busy_ns, thread: Some(thread) })
    }

    fn jobs(&self) -> Jobs {
        Jobs(self.tx.clone())
    }

    /// Waits until every job queued so far has run; resumes a job's panic.
    fn settle(&self, jobs: &Jobs) {
        jobs.spawn(|| ()).wait_or(|| ());
        if let Some(payload) = self.panic.lock().ok().and_then(|mut s| s.take()) {
            std::panic::resume_unwind(payload);
        }
    }
}

/// How long a waiting thread of an update keeps its core (spinning) before
/// it sleeps: an update hands work between its two threads every few
/// hundred microseconds, and a thread that sleeps each time is often woken
/// on its partner's core, so that both share one.
const SPIN: std::time::Duration = std::time::Duration::from_micros(1500);

/// The next message of `rx`, spinning for [`SPIN`] before sleeping; `None`
/// when every sender is gone.
fn recv_spinning<T>(rx: &std::sync::mpsc::Receiver<T>) -> Option<T> {
    let start = std::time::Instant::now();
    loop {
        match rx.try_recv() {
            Ok(v) => return Some(v),
            Err(std::sync::mpsc::TryRecvError::Disconnected) => return None,
            Err(std::sync::mpsc::TryRecvError::Empty) if start.elapsed() < SPIN => std::thread::yield_now(),
            Err(std::sync::mpsc::TryRecvError::Empty) => return rx.recv().ok(),
        }
    }
}

impl Drop for Helper {
    fn drop(&mut self) {
        self.tx.take();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The result of a job handed to [`Jobs::spawn`].
struct Pending<T>(std::sync::mpsc::Receiver<T>);

impl<T> Pending<T> {
    /// The job's result, or `fallback` when the job panicked before sending
    /// it (the update's [`Helper::settle`] then resumes that panic, so the
    /// fallback is never assigned).
    fn wait_or(self, fallback: impl FnOnce() -> T) -> T {
        let start = std::time::Instant::now();
        let got = recv_spinning(&self.0);
        WAITED_NS.with(|w| w.set(w.get().saturating_add(nanos(start.elapsed()))));
        got.unwrap_or_else(fallback)
    }
}

std::thread_local! {
    /// Nanoseconds this thread has spent waiting for its updates' helper
    /// jobs, for [`Agent::update_clock`].
    static WAITED_NS: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}

fn nanos(d: std::time::Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

/// Where an agent's updates have spent their time so far, for telling the
/// arithmetic of an update from its two threads waiting on each other
/// (`una bench methods`): take it before and after some updates on one
/// thread; the update's own thread worked `wall − waited`, the helper
/// `helper_busy`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct UpdateClock {
    /// Time the calling thread spent waiting for helper jobs (spinning or
    /// asleep).
    pub waited: std::time::Duration,
    /// Time the agent's helper thread spent running jobs.
    pub helper_busy: std::time::Duration,
}

/// Both critics' values for `x` (`[N, state + action]`): `Q2` computed by
/// `jobs` (the helper thread) while this thread computes `Q1`.
fn twin_forward_on(q1: &Critic, q2: &Critic, x: Tensor<2>, jobs: &Jobs) -> (Tensor<2>, Tensor<2>) {
    let (c2, x2) = (q2.clone(), x.clone());
    let second = jobs.spawn(move || c2.forward(x2));
    let first = q1.forward(x);
    let second = second.wait_or(|| first.zeros_like());
    (first, second)
}

/// One critic's squared TD error against `y` and its parameters' gradients
/// (none when the loss is not finite): `(loss, Q(s, a) detached, grads)`.
fn critic_step_grads(critic: &Critic, x: Tensor<2>, y: Tensor<2>) -> (f64, Tensor<2>, Option<GradientsParams>) {
    let q = critic.forward(x);
    let loss = q.clone().sub(y).square().mean();
    let value = scalar(&loss);
    let grads = value.is_finite().then(|| GradientsParams::from_grads(loss.backward(), critic));
    (value, q.detach(), grads)
}

/// `Q(s, a)` of a gradient-free critic and its gradient with respect to the
/// actions `a` (`[N, 1]` and `[N, d]`, both on the plain device).
fn q_and_action_grad(critic: &Critic, states: Tensor<2>, acts: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
    let leaf = acts.detach().require_grad();
    let q = critic.forward(Tensor::cat(vec![states, leaf.clone()], 1));
    let grads = q.clone().sum().backward();
    let q = q.detach().inner();
    let grad = leaf.grad(&grads).unwrap_or_else(|| leaf.detach().inner().zeros_like());
    (q, grad)
}

/// `min(Q1, Q2)(s, a)` `[N, 1]` of gradient-free critics, for an actor
/// loss: its value is the twin minimum and its gradient reaches the actions
/// `acts` (and through them the actor) exactly as backpropagating through
/// `min_pair` of both critics would. Each critic runs its own forward and
/// backward pass to the actions, `Q2`'s on `jobs` (the helper thread), so
/// the two cores share the actor loss's critic evaluation.
fn twin_min_for_actor(critic: &TwinCritic, states: &Tensor<2>, acts: Tensor<2>, jobs: &Jobs) -> Tensor<2> {
    let fixed = acts.clone().detach();
    let (c2, s2, a2) = (critic.q2.clone(), states.clone(), fixed.clone());
    let second = jobs.spawn(move || q_and_action_grad(&c2, s2, a2));
    let (q1, g1) = q_and_action_grad(&critic.q1, states.clone(), fixed.clone());
    let (q2, g2) = second.wait_or(|| (q1.zeros_like(), g1.zeros_like()));
    // min_pair's rule: Q2 where Q2 < Q1, else Q1.
    let take_second = q2.clone().lower(q1.clone());
    let d = g1.dims()[1];
    let q_min = q1.mask_where(take_second.clone(), q2);
    let grad = g1.mask_where(take_second.repeat_dim(1, d), g2);
    // Value q_min (acts − fixed is zero); gradient `grad` with respect to acts.
    Tensor::from_inner(q_min).add(acts.sub(fixed).mul(Tensor::from_inner(grad)).sum_dim(1))
}

/// What an update's own thread produced, before it is assigned.
struct Updated {
    critic: TwinCritic,
    /// The second critic's optimiser after its step.
    critic2_opt: ModuleOptimizer,
    /// The target critics moved toward `critic` (Polyak), on the helper.
    critic_target: Pending<TwinCritic>,
    actor: MixtureActor,
    temperature: Temperature,
    stats: UpdateStats,
}

/// The variance estimator's step, run on another core beside the critics'
/// (moment network, `variance-td` or the ensemble; SPEC.md Eq. 16–19).
struct VarianceJob {
    uncertainty: Uncertainty,
    nets: VarianceNets,
    target: Option<Critic>,
    opt: ModuleOptimizer,
    gamma: f32,
    /// `[s, a]`.
    x: Tensor<2>,
    /// `[s', a']`.
    next: Tensor<2>,
    reward: Tensor<2>,
    not_done: Tensor<2>,
    cost_next: Tensor<2>,
    q_next: Tensor<2>,
    soft: Tensor<2>,
    y: Tensor<2>,
    q_hat: Tensor<2>,
}

/// A [`VarianceJob`]'s result: the loss, the stepped networks (none when the
/// loss is not finite) and the optimiser.
struct VarianceStep {
    loss: f64,
    nets: Option<VarianceNets>,
    opt: ModuleOptimizer,
}

impl VarianceJob {
    fn run(mut self, lr: f64) -> VarianceStep {
        let (gamma, not_done, reward) = (self.gamma, self.not_done, self.reward);
        let loss = match self.uncertainty {
            Uncertainty::Moment => self.nets.net.as_ref().zip(self.target.as_ref()).map(|(m, mt)| {
                // Eq. 18 made consistent with Q (SPEC.md):
                // y_M = r² + 2γ(1−t)·r·(Q̄' − c') + γ²(1−t)·(M̄' − 2c'Q̄' + c'²).
                let m_next = mt.forward(self.next.clone());
                let second =
                    m_next.sub(self.cost_next.clone().mul(self.q_next.clone()).mul_scalar(2.0)).add(self.cost_next.clone().square());
                let y_m = reward
                    .clone()
                    .square()
                    .add(not_done.clone().mul(reward.clone()).mul(self.soft.clone()).mul_scalar(2.0 * gamma))
                    .add(not_done.clone().mul(second).mul_scalar(gamma * gamma))
                    .detach();
                m.forward(self.x.clone()).sub(y_m).square().mean()
            }),
            Uncertainty::VarianceTd => self.nets.net.as_ref().zip(self.target.as_ref()).map(|(v, vt)| {
                let delta = self.y.clone().sub(self.q_hat.clone());
                let v_next = burn::tensor::activation::softplus(vt.forward(self.next.clone()), 1.0);
                let target = delta.square().add(not_done.clone().mul(v_next).mul_scalar(gamma * gamma)).detach();
                burn::tensor::activation::softplus(v.forward(self.x.clone()), 1.0).sub(target).square().mean()
            }),
            Uncertainty::Ensemble => {
                let losses: Vec<Tensor<1>> =
                    self.nets.ensemble.iter().map(|c| c.forward(self.x.clone()).sub(self.y.clone()).square().mean()).collect();
                losses.into_iter().reduce(Tensor::add)
            }
            Uncertainty::DoubleQ => None,
        };
        let Some(loss) = loss else {
            return VarianceStep { loss: 0.0, nets: None, opt: self.opt };
        };
        let value = scalar(&loss);
        if !value.is_finite() {
            return VarianceStep { loss: value, nets: None, opt: self.opt };
        }
        let grads = GradientsParams::from_grads(loss.backward(), &self.nets);
        let nets = self.opt.step(lr, self.nets, grads);
        VarianceStep { loss: value, nets: Some(nets), opt: self.opt }
    }
}

/// σ_h at the batch states `s` for UNA's actor loss, from the pre-update
/// actor's own sample (with the uniform and normal draws the agent's RNG
/// gave, in its order) and the pre-update estimator: `V(s, a_ai)` on the
/// helper ([`SigmaJob::ai`]) while the update's thread computes `V(s, a_h)`.
struct SigmaJob {
    ai: SigmaAi,
    /// The human's actions at `s` (plain).
    a_h: Tensor<2>,
}

/// `V(s, a_ai)` of a [`SigmaJob`].
struct SigmaAi {
    /// The actor's mixture at `obs` (gradient-free), from the update's
    /// actor pass.
    mixture: std::sync::mpsc::Receiver<Mixture>,
    estimator: Estimator,
    obs: Tensor<2>,
    uniforms: Vec<f32>,
    normals: Vec<f32>,
}

impl SigmaAi {
    fn run(self) -> Tensor<2> {
        // Empty only if the actor pass panicked; the update's settle then
        // resumes that panic.
        let Ok(m) = self.mixture.recv() else {
            return self.obs.zeros_like().slice([0..self.obs.dims()[0], 0..1]);
        };
        let a_ai = sample_with(&m, &self.uniforms, self.normals).tanh();
        self.estimator.variance_of(self.obs, a_ai)
    }
}

/// The actor's forward passes at the batch states for its loss, built on
/// the helper while the update's thread computes the critic target.
#[allow(clippy::large_enum_variant, reason = "made and moved once per update")]
enum ActorPass {
    /// The whole batch on the actor itself (UNA's loss, or a batch of one row).
    Whole(Mixture),
    /// SAC's loss in two halves of the batch: the first on the actor itself
    /// (run backward on the update's thread), the second on a fork of it
    /// with its own autodiff leaves and the same parameter ids (run backward
    /// on the helper).
    Halves(Halves),
}

/// The two halves of [`ActorPass::Halves`].
struct Halves {
    first: Mixture,
    second: Mixture,
    fork: MixtureActor,
}

impl ActorPass {
    fn new(actor: &MixtureActor, obs: &Tensor<2>, halves: bool, device: &Device) -> Self {
        let [b, s] = obs.dims();
        if !halves || b < 2 {
            return Self::Whole(actor.forward(obs.clone()));
        }
        let fork = actor.clone().fork(device);
        let h = b / 2;
        let (first, second) = (actor.forward(obs.clone().slice([0..h, 0..s])), fork.forward(obs.clone().slice([h..b, 0..s])));
        Self::Halves(Halves { first, second, fork })
    }
}

/// SAC's actor loss `α·log π(a|s) − min Q(s, a)` over some rows of a batch
/// of `b` (`m` and `eps` are those rows'), summed and divided by `b` so
/// that the parts add up to the batch mean, and `Σ log π` over the rows.
/// `critic` is gradient-free: the gradient reaches the actor through the
/// actions only.
fn sac_actor_part(m: &Mixture, critic: &TwinCritic, obs: Tensor<2>, eps: Tensor<2>, alpha: Tensor<2>, b: usize) -> (Tensor<1>, f64) {
    let (mean, log_std) = (component(&m.mean, 0), component(&m.log_std, 0));
    let act = mean.add(log_std.clone().exp().mul(eps.clone())).tanh();
    let logp = squashed_log_prob(eps, log_std, act.clone());
    let (q1, q2) = critic.forward(obs, act);
    let loss = logp.clone().mul(alpha).sub(q1.min_pair(q2)).sum().div_scalar(b as f32);
    (loss, scalar(&logp.sum()))
}

/// A loss's value and the gradients of `module`'s parameters (none when the
/// loss is not finite: the update then stops before any step).
fn loss_and_grads<M: Module>(loss: Tensor<1>, module: &M) -> (f64, GradientsParams) {
    let value = scalar(&loss);
    let grads = if value.is_finite() { GradientsParams::from_grads(loss.backward(), module) } else { GradientsParams::new() };
    (value, grads)
}

/// Adds the gradients `from` into `into`, parameter by parameter (the two
/// halves of a batch's actor loss).
struct AddGradients<'a> {
    into: &'a mut GradientsParams,
    from: GradientsParams,
}

impl burn::module::ModuleVisitor for AddGradients<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.from.remove::<D>(param.id) {
            let sum = match self.into.remove::<D>(param.id) {
                Some(h) => h.add(g),
                None => g,
            };
            self.into.register(param.id, sum);
        }
    }
}

/// One sample of the mixture `m` per row, `[N, d]` (pre-squash), from the
/// draws of [`Agent::sample_draws`].
fn sample_with(m: &Mixture, uniforms: &[f32], normals: Vec<f32>) -> Tensor<2> {
    let [b, k, d] = m.mean.dims();
    let dev = m.mean.device();
    let choice = choose_components(&to_vec(m.log_w.clone().exp()), k, uniforms);
    let oh = Agent::one_hot(&choice, k, &dev);
    let mean = pick(m.mean.clone(), oh.clone());
    let std = pick(m.log_std.clone().exp(), oh);
    mean.add(std.mul(Tensor::from_data(TensorData::new(normals, [b, d]), &dev)))
}

/// A component per row from the weights `w` (`[B, K]` flat) and one uniform
/// draw per row.
fn choose_components(w: &[f32], k: usize, uniforms: &[f32]) -> Vec<usize> {
    uniforms
        .iter()
        .enumerate()
        .map(|(r, x)| {
            let mut acc = 0.0;
            for c in 0..k {
                acc += w[r * k + c];
                if *x < acc {
                    return c;
                }
            }
            k - 1
        })
        .collect()
}

/// `log N(u; μ, σ)` summed over actions minus the tanh correction, from the
/// standard-normal draw `eps` (`(u − μ)/σ = eps`). `[batch, 1]`.
fn squashed_log_prob(eps: Tensor<2>, log_std: Tensor<2>, action: Tensor<2>) -> Tensor<2> {
    let gauss = eps.square().mul_scalar(-0.5).sub(log_std).sub_scalar(LOG_SQRT_2PI);
    gauss.sum_dim(1).sub(tanh_correction(action))
}

fn scalar<const D: usize>(t: &Tensor<D>) -> f64 {
    let v = t.clone().detach().into_data().try_to_vec::<f32>().unwrap_or_default();
    f64::from(v.first().copied().unwrap_or(f32::NAN))
}

fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.detach().into_data().try_to_vec::<f32>().unwrap_or_default()
}

fn mean_of(v: &[f32]) -> f64 {
    if v.is_empty() { f64::NAN } else { v.iter().map(|x| f64::from(*x)).sum::<f64>() / v.len() as f64 }
}

fn check(what: &'static str, value: f64, update: u64) -> Result<(), UpdateError> {
    if value.is_finite() { Ok(()) } else { Err(UpdateError::NonFinite { what, value, update }) }
}

/// Rows `[B, K, d]` → the component chosen per row by a one-hot `[B, K, 1]`.
fn pick(t: Tensor<3>, one_hot: Tensor<3>) -> Tensor<2> {
    let [b, _, d] = t.dims();
    t.mul(one_hot).sum_dim(1).reshape([b, d])
}

/// Component `k` of `[B, K, d]` as `[B, d]`.
fn component(t: &Tensor<3>, k: usize) -> Tensor<2> {
    let [b, _, d] = t.dims();
    t.clone().slice([0..b, k..k + 1, 0..d]).reshape([b, d])
}

impl Agent {
    /// A SAC agent (no human); `seed` fixes the initialisation and every
    /// random draw.
    #[must_use]
    pub fn new(obs_dim: usize, act_dim: usize, cfg: SacConfig, seed: u64, device: &Device) -> Self {
        Self::with_method(Method::Sac, obs_dim, act_dim, cfg, SharedControlConfig::default(), seed, device)
    }

    /// An agent of `method` for raw observations of `obs_dim` entries.
    #[must_use]
    pub fn with_method(
        method: Method,
        obs_dim: usize,
        act_dim: usize,
        cfg: SacConfig,
        shared: SharedControlConfig,
        seed: u64,
        device: &Device,
    ) -> Self {
        let state_dim = if method.augments_state() { obs_dim + act_dim } else { obs_dim };
        let k = method.components(&shared);
        let (actor, critic, variance) = seeded(device, seed, || {
            let actor = MixtureActor::new(state_dim, act_dim, k, cfg.hidden, device);
            let critic = TwinCritic::new(state_dim, act_dim, cfg.hidden, device);
            let variance = if method.uses_uncertainty() {
                match shared.uncertainty {
                    Uncertainty::Moment | Uncertainty::VarianceTd => {
                        VarianceNets { net: Some(Critic::new(state_dim, act_dim, cfg.hidden, device)), ensemble: Vec::new() }
                    }
                    Uncertainty::Ensemble => VarianceNets {
                        net: None,
                        ensemble: (0..shared.ensemble_size.max(2)).map(|_| Critic::new(state_dim, act_dim, cfg.hidden, device)).collect(),
                    },
                    Uncertainty::DoubleQ => VarianceNets { net: None, ensemble: Vec::new() },
                }
            } else {
                VarianceNets { net: None, ensemble: Vec::new() }
            };
            (actor, critic, variance)
        });
        let critic_target = critic.clone().fork(device).no_grad();
        let variance_target = variance.net.as_ref().map(|n| n.clone().fork(device).no_grad());
        let temperature = Temperature::new(cfg.initial_alpha, k, device);
        let adam = AdamConfig::new().with_epsilon(1e-8);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(11);
        let mut noise_rng = ChaCha8Rng::seed_from_u64(seed);
        noise_rng.set_stream(13);
        Self {
            cfg,
            shared,
            method,
            device: device.clone(),
            plain: device.clone().inner(),
            obs_dim,
            act_dim,
            state_dim,
            actor,
            critic,
            critic_target,
            variance,
            variance_target,
            temperature,
            actor_opt: adam.init(),
            critic_opt: adam.init(),
            critic2_opt: adam.init(),
            temperature_opt: adam.init(),
            variance_opt: adam.init(),
            rng,
            noise_rng,
            updates: 0,
            variance_scale: None,
            helper: None,
            update_threads: 2,
        }
    }

    /// The SAC configuration.
    #[must_use]
    pub fn config(&self) -> &SacConfig {
        &self.cfg
    }

    /// The method.
    #[must_use]
    pub fn method(&self) -> Method {
        self.method
    }

    /// Runs the updates on `threads` threads: 2 (the default: the update's
    /// own and a helper) or 1 (every job in turn on the calling thread; the
    /// same numbers). A trainer beside a real-time loop on a two-core
    /// machine may leave the other core to it.
    pub fn set_update_threads(&mut self, threads: usize) {
        self.update_threads = threads.clamp(1, 2);
    }

    /// The update clock as it stands: the calling thread's waits and this
    /// agent's helper's work ([`UpdateClock`]).
    #[must_use]
    pub fn update_clock(&self) -> UpdateClock {
        let busy = self.helper.as_ref().map_or(0, |h| h.busy_ns.load(std::sync::atomic::Ordering::Relaxed));
        UpdateClock {
            waited: std::time::Duration::from_nanos(WAITED_NS.with(std::cell::Cell::get)),
            helper_busy: std::time::Duration::from_nanos(busy),
        }
    }

    /// A copy to update on another thread while this agent goes on acting
    /// (a co-driving session's background updates, see
    /// [`super::trainer::Trainer::update_in_background`]): the same
    /// networks, optimiser states and counters (cheap: tensors are shared
    /// until an update replaces them), the update's helper thread, and a
    /// random stream of its own, drawn from this agent's.
    #[must_use]
    pub fn learner_copy(&mut self) -> Self {
        let rng = ChaCha8Rng::seed_from_u64(self.rng.random::<u64>());
        Self {
            cfg: self.cfg.clone(),
            shared: self.shared.clone(),
            method: self.method,
            device: self.device.clone(),
            plain: self.plain.clone(),
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
            state_dim: self.state_dim,
            actor: self.actor.clone(),
            critic: self.critic.clone(),
            critic_target: self.critic_target.clone(),
            variance: self.variance.clone(),
            variance_target: self.variance_target.clone(),
            temperature: self.temperature.clone(),
            actor_opt: self.actor_opt.clone(),
            critic_opt: self.critic_opt.clone(),
            critic2_opt: self.critic2_opt.clone(),
            temperature_opt: self.temperature_opt.clone(),
            variance_opt: self.variance_opt.clone(),
            rng,
            noise_rng: self.noise_rng.clone(),
            updates: self.updates,
            variance_scale: self.variance_scale,
            helper: self.helper.take(),
            update_threads: self.update_threads,
        }
    }

    /// Takes everything a [`Self::learner_copy`] learned (networks,
    /// optimiser states, counters, the variance scale, the helper thread),
    /// keeping this agent's own random streams for acting.
    pub fn adopt(&mut self, mut learned: Self) {
        std::mem::swap(&mut learned.rng, &mut self.rng);
        std::mem::swap(&mut learned.noise_rng, &mut self.noise_rng);
        *self = learned;
    }

    /// The actor.
    #[must_use]
    pub fn actor(&self) -> &MixtureActor {
        &self.actor
    }

    /// Updates done.
    #[must_use]
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Length of the state the actor sees (`obs`, or `obs ++ a_h`).
    #[must_use]
    pub fn state_dim(&self) -> usize {
        self.state_dim
    }

    /// `V̄_h`, the scale of σ_h (None before the first update).
    #[must_use]
    pub fn variance_scale(&self) -> Option<f64> {
        self.variance_scale
    }

    /// Reseeds the RNG of evaluation noise (AN), so that every evaluation
    /// episode sees the same noise for every method.
    pub fn seed_noise(&mut self, seed: u64) {
        self.noise_rng = ChaCha8Rng::seed_from_u64(seed);
        self.noise_rng.set_stream(13);
    }

    /// The actor's input for `obs` and the human's action `a_h`.
    #[must_use]
    pub fn state(&self, obs: &[f32], human: Option<&[f32]>) -> Vec<f32> {
        let mut s = obs[..self.obs_dim.min(obs.len())].to_vec();
        if self.method.augments_state() {
            let h = human.unwrap_or(&[]);
            s.extend((0..self.act_dim).map(|j| h.get(j).copied().unwrap_or(0.0)));
        }
        s
    }

    /// The reward the agent trains on (RPL-SAC penalises its residual).
    #[must_use]
    pub fn training_reward(&self, reward: f32, replay_action: &[f32]) -> f32 {
        if self.method == Method::RplSac {
            reward - self.shared.residual_penalty * replay_action.iter().map(|d| d * d).sum::<f32>()
        } else {
            reward
        }
    }

    fn target_entropy(&self) -> f32 {
        self.cfg.target_entropy.unwrap_or(-(self.act_dim as f32))
    }

    fn normal_vec(rng: &mut ChaCha8Rng, n: usize) -> Vec<f32> {
        (0..n).map(|_| StandardNormal.sample(rng)).collect()
    }

    fn normal(&mut self, rows: usize) -> Tensor<2> {
        let dev = self.device.clone();
        self.normal_on(&dev, rows)
    }

    fn normal_on(&mut self, dev: &Device, rows: usize) -> Tensor<2> {
        let v = Self::normal_vec(&mut self.rng, rows * self.act_dim);
        Tensor::from_data(TensorData::new(v, [rows, self.act_dim]), dev)
    }

    fn normal3(&mut self, rows: usize, k: usize) -> Tensor<3> {
        let v = Self::normal_vec(&mut self.rng, rows * k * self.act_dim);
        Tensor::from_data(TensorData::new(v, [rows, k, self.act_dim]), &self.device)
    }

    fn matrix(&self, v: &[f32], rows: usize, cols: usize) -> Tensor<2> {
        Tensor::from_data(TensorData::new(v.to_vec(), [rows, cols]), &self.device)
    }

    fn plain_matrix(&self, v: &[f32], rows: usize, cols: usize) -> Tensor<2> {
        Tensor::from_data(TensorData::new(v.to_vec(), [rows, cols]), &self.plain)
    }

    fn one_hot(choice: &[usize], k: usize, dev: &Device) -> Tensor<3> {
        let mut v = vec![0.0f32; choice.len() * k];
        for (r, c) in choice.iter().enumerate() {
            v[r * k + c] = 1.0;
        }
        Tensor::from_data(TensorData::new(v, [choice.len(), k, 1]), dev)
    }

    /// Draws a component per row from log-weights `[B, K]`.
    fn draw_components(&mut self, log_w: Tensor<2>) -> Vec<usize> {
        let [b, k] = log_w.dims();
        let w = to_vec(log_w.exp());
        let uniforms: Vec<f32> = (0..b).map(|_| self.rng.random()).collect();
        choose_components(&w, k, &uniforms)
    }

    fn argmax_rows(log_w: Tensor<2>) -> Vec<usize> {
        let [b, k] = log_w.dims();
        let w = to_vec(log_w);
        (0..b)
            .map(|r| {
                let row = &w[r * k..(r + 1) * k];
                row.iter().enumerate().fold(0, |best, (c, v)| if *v > row[best] { c } else { best })
            })
            .collect()
    }

    /// `α_k`.
    #[must_use]
    pub fn alphas(&self) -> Vec<f32> {
        to_vec(self.temperature.log_alpha.val().exp())
    }

    /// `Var(s, a)` of the configured estimator, `[N, 1]`, on the plain
    /// device (no autodiff).
    /// Gradient-free copies of the critics and the variance estimator on
    /// the plain device: what `Var` and σ_h need, movable to another thread.
    fn estimator(&self) -> Estimator {
        Estimator {
            critic: self.critic.valid(),
            variance: self.variance.valid(),
            uncertainty: self.shared.uncertainty,
            plain: self.plain.clone(),
        }
    }

    fn variance_of(&self, state: Tensor<2>, action: Tensor<2>) -> Tensor<2> {
        self.estimator().variance_of(state, action)
    }

    /// The human's Gaussian at states whose AI actions are `a_ai` and human
    /// actions `a_h` (both `[N, d]`): `(π_h, V_ai, V_h)`.
    fn human_gaussian(&self, state: &Tensor<2>, a_ai: Tensor<2>, a_h: Tensor<2>) -> (HumanGaussian, Tensor<2>, Tensor<2>) {
        self.estimator().human_gaussian(state, a_ai, a_h, self.variance_scale, &self.shared.sigma_h)
    }

    /// [`Agent::human_gaussian`] with `V(s, a_h)` computed by `jobs` (the
    /// helper thread) while this thread computes `V(s, a_ai)`.
    fn human_gaussian_on(&self, state: &Tensor<2>, a_ai: Tensor<2>, a_h: Tensor<2>, jobs: &Jobs) -> (HumanGaussian, Tensor<2>, Tensor<2>) {
        let (estimator, s, h) = (self.estimator(), state.clone(), a_h.clone());
        let second = jobs.spawn(move || estimator.variance_of(s, h));
        let v_ai = self.variance_of(state.clone(), a_ai);
        let v_h = second.wait_or(|| v_ai.zeros_like());
        let var = human_variance(v_h.clone(), v_ai.clone(), self.variance_scale, &self.shared.sigma_h);
        (HumanGaussian { u_h: atanh_clipped(a_h.inner()), var }, v_ai, v_h)
    }

    /// A sample of the AI's mixture per row, `[N, d]` (pre-squash), or the
    /// mean of its heaviest component when `deterministic`.
    fn ai_sample(&mut self, m: &Mixture, deterministic: bool) -> Tensor<2> {
        if deterministic {
            let [_, k, _] = m.mean.dims();
            let oh = Self::one_hot(&Self::argmax_rows(m.log_w.clone()), k, &m.mean.device());
            return pick(m.mean.clone(), oh);
        }
        let (uniforms, normals) = self.sample_draws(m.mean.dims()[0]);
        sample_with(m, &uniforms, normals)
    }

    /// The draws of one mixture sample per row, in the RNG's order: a
    /// uniform per row (the component), then `d` normals per row.
    fn sample_draws(&mut self, rows: usize) -> (Vec<f32>, Vec<f32>) {
        let uniforms: Vec<f32> = (0..rows).map(|_| self.rng.random()).collect();
        let normals = Self::normal_vec(&mut self.rng, rows * self.act_dim);
        (uniforms, normals)
    }

    fn noise(&mut self, rows: usize, cols: usize, std: f32) -> Tensor<2> {
        let v: Vec<f32> = Self::normal_vec(&mut self.noise_rng, rows * cols).into_iter().map(|x| x * std).collect();
        Tensor::from_data(TensorData::new(v, [rows, cols]), &self.plain)
    }

    /// The action for one observation, with the human's action `a_h`
    /// (`None` for `sac`; methods with a human treat `None` as a zero action).
    pub fn act(&mut self, obs: &[f32], human: Option<&[f32]>, opts: ActOptions) -> Acted {
        let d = self.act_dim;
        let h: Vec<f32> = (0..d).map(|j| human.and_then(|h| h.get(j).copied()).unwrap_or(0.0)).collect();
        let state = self.plain_matrix(&self.state(obs, Some(&h)), 1, self.state_dim);
        let plain = self.plain.clone();
        let mut m = self.actor.valid().forward(state.clone());
        let mut out = Acted::default();
        let an = opts.ai_noise > 0.0;
        if opts.ai_only {
            let mut a = self.ai_sample(&m, opts.deterministic).tanh();
            if an {
                a = a.add(self.noise(1, d, opts.ai_noise)).clamp(-1.0, 1.0);
            }
            out.action = to_vec(a);
            out.ai_action.clone_from(&out.action);
            out.replay_action.clone_from(&out.action);
            return out;
        }
        match self.method {
            Method::Sac | Method::RplSac | Method::UlaSac => {
                let u = if opts.deterministic {
                    component(&m.mean, 0)
                } else {
                    component(&m.mean, 0).add(component(&m.log_std, 0).exp().mul(self.normal_on(&plain, 1)))
                };
                let mut a = u.tanh();
                if an {
                    a = a.add(self.noise(1, d, opts.ai_noise)).clamp(-1.0, 1.0);
                }
                let a_ai = to_vec(a.clone());
                out.ai_action.clone_from(&a_ai);
                match self.method {
                    Method::Sac => {
                        out.action.clone_from(&a_ai);
                        out.replay_action = a_ai;
                    }
                    Method::RplSac => {
                        out.action = a_ai.iter().zip(&h).map(|(delta, ah)| (ah + delta).clamp(-1.0, 1.0)).collect();
                        out.replay_action = a_ai;
                    }
                    _ => {
                        let (hg, v_ai, v_h) = self.human_gaussian(&state, a, self.plain_matrix(&h, 1, d));
                        let var_h = to_vec(hg.var)[0];
                        let var_ai = to_vec(component(&m.log_std, 0).mul_scalar(2.0).exp());
                        out.lambda = var_ai.iter().map(|v| v / (v + var_h)).collect();
                        out.action = (0..d).map(|j| out.lambda[j] * h[j] + (1.0 - out.lambda[j]) * a_ai[j]).collect();
                        out.human_weight = out.lambda.iter().sum::<f32>() / d as f32;
                        out.replay_action.clone_from(&out.action);
                        out.sigma_h = var_h.sqrt();
                        out.v_ai = to_vec(v_ai)[0];
                        out.v_h = to_vec(v_h)[0];
                    }
                }
            }
            Method::UnaSac | Method::UnaK1 => {
                let [_, k, _] = m.mean.dims();
                if an {
                    // AN on the component means, in action space.
                    let n = self.noise(k, d, opts.ai_noise).reshape([1, k, d]);
                    m.mean = atanh_clipped(m.mean.clone().tanh().add(n).reshape([k, d])).reshape([1, k, d]);
                }
                let mut a_ai = self.ai_sample(&m, opts.deterministic).tanh();
                if an {
                    a_ai = a_ai.add(self.noise(1, d, opts.ai_noise)).clamp(-1.0, 1.0);
                }
                out.ai_action = to_vec(a_ai.clone());
                let (hg, v_ai, v_h) = self.human_gaussian(&state, a_ai, self.plain_matrix(&h, 1, d));
                let fused = m.fuse(&hg);
                let choice =
                    if opts.deterministic { Self::argmax_rows(fused.log_w.clone()) } else { self.draw_components(fused.log_w.clone()) };
                let oh = Self::one_hot(&choice, k, &plain);
                let var_h = to_vec(hg.var)[0];
                let var_k = to_vec(pick(m.log_std.clone(), oh.clone()).mul_scalar(2.0).exp());
                out.human_weight = var_k.iter().map(|v| v / (v + var_h)).sum::<f32>() / d as f32;
                let mean = pick(fused.mean.clone(), oh.clone());
                let u = if opts.deterministic { mean } else { mean.add(pick(fused.var.clone().sqrt(), oh).mul(self.normal_on(&plain, 1))) };
                out.action = to_vec(u.tanh());
                out.replay_action.clone_from(&out.action);
                out.sigma_h = var_h.sqrt();
                out.v_ai = to_vec(v_ai)[0];
                out.v_h = to_vec(v_h)[0];
                out.weights = to_vec(m.log_w.exp());
                out.fused_weights = to_vec(fused.log_w.exp());
            }
            Method::HilSac => {
                let mut local;
                let det = opts.deterministic;
                // Fixed-seed candidates when deterministic (SPEC.md evaluation).
                let rng: &mut ChaCha8Rng = if det {
                    local = ChaCha8Rng::seed_from_u64(0x0048_494C);
                    &mut local
                } else {
                    &mut self.rng
                };
                let np = self.shared.hil_policy_samples;
                let nu = self.shared.hil_uniform_samples;
                let eps = Self::normal_vec(rng, np * d);
                let uni: Vec<f32> = (0..nu * d).map(|_| rng.random_range(-1.0f32..=1.0)).collect();
                let mean = component(&m.mean, 0).repeat_dim(0, np);
                let std = component(&m.log_std, 0).exp().repeat_dim(0, np);
                let mut from_pi = mean.add(std.mul(self.plain_matrix(&eps, np, d))).tanh();
                if an {
                    from_pi = from_pi.add(self.noise(np, d, opts.ai_noise)).clamp(-1.0, 1.0);
                }
                out.ai_action = to_vec(from_pi.clone().slice([0..1, 0..d]));
                let cands = Tensor::cat(vec![from_pi, self.plain_matrix(&uni, nu, d), self.plain_matrix(&h, 1, d)], 0);
                let n = np + nu + 1;
                let (q1, q2) = self.critic.valid().forward(state.repeat_dim(0, n), cands.clone());
                let q = to_vec(q1.min_pair(q2));
                let c = to_vec(cands);
                let idx = hil_select(&q, &c, &h, self.shared.hil_tolerance);
                out.action = c[idx * d..(idx + 1) * d].to_vec();
                out.replay_action.clone_from(&out.action);
            }
        }
        out
    }

    /// The executed-action rule at `s'` for a batch and its entropy cost
    /// `c' = α·log π(a'|s')`: `(a', c')`, both constants on the plain device. `human_next` is
    /// the human's action at `s'` (`[B, d]`) for `una-*` and `ula-sac`.
    fn next_action(
        &mut self,
        next: &Tensor<2>,
        human_next: Option<Tensor<2>>,
        stats: &mut UpdateStats,
        jobs: &Jobs,
    ) -> (Tensor<2>, Tensor<2>) {
        let b = next.dims()[0];
        let d = self.act_dim;
        let plain = self.plain.clone();
        let next = &next.clone().inner();
        let human_next = human_next.map(Tensor::inner);
        let m = self.actor.valid().forward(next.clone());
        let alphas = self.temperature.log_alpha.val().inner().exp();
        match self.method {
            Method::Sac | Method::RplSac | Method::UlaSac | Method::HilSac => {
                let eps = self.normal_on(&plain, b);
                let (mean, log_std) = (component(&m.mean, 0), component(&m.log_std, 0));
                let a_ai = mean.add(log_std.clone().exp().mul(eps.clone())).tanh();
                let logp = squashed_log_prob(eps, log_std.clone(), a_ai.clone());
                let cost = logp.mul(alphas.reshape([1, 1])).detach();
                let a = match (self.method, human_next) {
                    (Method::UlaSac, Some(a_h)) => {
                        // ULA's σ_h statistics and V̄_h come from this batch at s′
                        // (its actor trains with the plain SAC loss, no σ_h at s).
                        let (hg, v_ai, v_h) = self.human_gaussian_on(next, a_ai.clone(), a_h.clone(), jobs);
                        note_sigma(stats, &hg.var, &v_ai, &v_h, &self.shared.sigma_h);
                        self.note_scale(&v_h);
                        let var_ai = log_std.mul_scalar(2.0).exp();
                        let lambda = var_ai.clone().div(var_ai.add(hg.var));
                        lambda.clone().mul(a_h).add(lambda.neg().add_scalar(1.0).mul(a_ai))
                    }
                    (Method::HilSac, _) => self.hil_batch(next, a_ai, jobs),
                    _ => a_ai,
                };
                (a.detach(), cost)
            }
            Method::UnaSac | Method::UnaK1 => {
                let [_, k, _] = m.mean.dims();
                let a_h = human_next.unwrap_or_else(|| Tensor::zeros([b, d], &plain));
                let a_ai = self.ai_sample(&m, false).tanh();
                // σ_h statistics are taken at s, in the actor loss.
                let (hg, _, _) = self.human_gaussian_on(next, a_ai, a_h, jobs);
                let fused = m.fuse(&hg);
                let choice = self.draw_components(fused.log_w.clone());
                let oh = Self::one_hot(&choice, k, &plain);
                let u = pick(fused.mean.clone(), oh.clone()).add(pick(fused.var.clone().sqrt(), oh).mul(self.normal_on(&plain, b)));
                let a = u.clone().tanh();
                let logp = arbitration_log_prob(&m, &hg, fused.log_norm.clone(), u).sub(tanh_correction(a.clone()));
                // α(s') = Σ_k w_k α_k, w detached.
                let alpha = m.log_w.exp().mul(alphas.reshape([1, k])).sum_dim(1);
                (a.detach(), logp.mul(alpha).detach())
            }
        }
    }

    /// HIL's selection rule for a batch whose states end in `a_h`, with
    /// the actor's samples `a_pi` (`[B, d]`) as the first of the policy
    /// candidates. `[B, d]`, detached.
    fn hil_batch(&mut self, state: &Tensor<2>, a_pi: Tensor<2>, jobs: &Jobs) -> Tensor<2> {
        let plain = self.plain.clone();
        let [b, s] = state.dims();
        let d = self.act_dim;
        let np = self.shared.hil_policy_samples.max(1);
        let nu = self.shared.hil_uniform_samples;
        let m = self.actor.valid().forward(state.clone());
        let (mean, std) = (component(&m.mean, 0), component(&m.log_std, 0).exp());
        let a_h = state.clone().slice([0..b, s - d..s]);
        let mut cands = vec![a_pi];
        for _ in 1..np {
            cands.push(mean.clone().add(std.clone().mul(self.normal_on(&plain, b))).tanh());
        }
        for _ in 0..nu {
            let v: Vec<f32> = (0..b * d).map(|_| self.rng.random_range(-1.0f32..=1.0)).collect();
            cands.push(self.plain_matrix(&v, b, d));
        }
        cands.push(a_h.clone());
        let n = cands.len();
        let all = Tensor::cat(cands, 0);
        let critic = self.critic.valid();
        let x = Tensor::cat(vec![state.clone().repeat_dim(0, n), all.clone()], 1);
        let (q1, q2) = twin_forward_on(&critic.q1, &critic.q2, x, jobs);
        let q = to_vec(q1.min_pair(q2));
        let c = to_vec(all);
        let h = to_vec(a_h);
        let mut chosen = Vec::with_capacity(b * d);
        for r in 0..b {
            let qr: Vec<f32> = (0..n).map(|j| q[j * b + r]).collect();
            let cr: Vec<f32> = (0..n).flat_map(|j| c[(j * b + r) * d..(j * b + r + 1) * d].to_vec()).collect();
            let idx = hil_select(&qr, &cr, &h[r * d..(r + 1) * d], self.shared.hil_tolerance);
            chosen.extend_from_slice(&cr[idx * d..(idx + 1) * d]);
        }
        self.plain_matrix(&chosen, b, d)
    }

    /// One gradient update on `batch`: critics, the variance estimator,
    /// actor, temperatures, targets. `human` gives `a_h` at `s` and `s'`
    /// for `una-*` and `ula-sac` (stop-gradient).
    ///
    /// # Errors
    /// [`UpdateError::NonFinite`] when a loss is NaN or infinite; the
    /// networks are then left as they were before this update.
    pub fn update(&mut self, batch: &Batch, human: Option<&dyn HumanSource>) -> Result<UpdateStats, UpdateError> {
        let b = batch.size;
        let (sd, d) = (self.state_dim, self.act_dim);
        let obs = self.matrix(&batch.obs, b, sd);
        let action = self.matrix(&batch.action, b, d);
        let reward = self.matrix(&batch.reward, b, 1);
        let next_obs = self.matrix(&batch.next_obs, b, sd);
        let not_done = self.matrix(&batch.terminated, b, 1).neg().add_scalar(1.0);
        self.updates += 1;
        let mut stats = UpdateStats::default();

        let variance_wanted = self.method.uses_uncertainty() && self.shared.uncertainty != Uncertainty::DoubleQ;
        let lr = self.cfg.learning_rate;
        // The other core: the second critic's passes (its target, its
        // step's forward and backward), half of the actor loss, the
        // targets' Polyak step, and for the methods with σ_h half of σ_h
        // at s′, V(s, a_ai) and the variance estimator's step (its
        // gradient touches nothing else; SPEC.md lets it run beside the
        // critics'), each handed over as soon as its inputs exist.
        if self.update_threads < 2 {
            self.helper = None;
        } else if self.helper.is_none() {
            self.helper = Helper::start().ok();
        }
        let jobs = self.helper.as_ref().map_or(Jobs(None), Helper::jobs);

        // The human's action at s (una-*: the actor loss's π_h) and at s'
        // (una-*, ula-sac: the executed-action rule in the TD target). For
        // una-*, s and s′ in one pass, on the helper when the human can be
        // handed over (while this thread builds the actor's pass below).
        let una_human = (self.method.uses_uncertainty() && self.method.is_una()).then_some(human).flatten();
        let both_obs = || {
            let mut both = batch.obs.clone();
            both.extend_from_slice(&batch.next_obs);
            both
        };
        let handed = match (una_human, &jobs.0) {
            (Some(h), Some(_)) => h.owned_copy().map(|h| {
                let both = both_obs();
                jobs.spawn(move || h.actions(&both, 2 * b))
            }),
            _ => None,
        };

        // The actor's pass at s for its loss (the autodiff graphs are
        // built there); una-* also takes its values for σ_h at s. On the
        // helper unless the helper computes the human's actions.
        let (mixture_tx, mixture_rx) = std::sync::mpsc::channel();
        let (actor, o, una, dev) = (self.actor.clone(), obs.clone(), self.method.is_una(), self.device.clone());
        let actor_job = move || {
            let pass = ActorPass::new(&actor, &o, !una, &dev);
            if let ActorPass::Whole(m) = &pass {
                let plain = Mixture { log_w: m.log_w.clone().inner(), mean: m.mean.clone().inner(), log_std: m.log_std.clone().inner() };
                let _ = mixture_tx.send(plain);
            }
            pass
        };
        let actor_pass = if handed.is_some() { Jobs(None).spawn(actor_job) } else { jobs.spawn(actor_job) };

        let (human_now, human_next) = match (self.method.uses_uncertainty(), una_human, human) {
            (true, Some(h), _) => {
                let a = match handed {
                    Some(pending) => pending.wait_or(|| h.actions(&both_obs(), 2 * b)),
                    None => h.actions(&both_obs(), 2 * b),
                };
                (Some(self.matrix(&a[..b * d], b, d)), Some(self.matrix(&a[b * d..], b, d)))
            }
            (true, None, Some(h)) => (None, Some(self.matrix(&h.actions(&batch.next_obs, b), b, d))),
            (true, None, None) => (None, Some(Tensor::zeros([b, d], &self.device))),
            _ => (None, None),
        };

        // Critic target (Eq. 34): y = r + γ(1 − term)(min Q̄(s', a') − c').
        let (a_next, cost_next) = self.next_action(&next_obs, human_next, &mut stats, &jobs);
        let (a_next, cost_next) = (a_next.autodiff(), cost_next.autodiff());
        // una-*: σ_h at s, from the networks as they are now (its draws
        // taken here, where the RNG always gave them).
        let sigma = self.method.is_una().then(|| {
            let a_h = human_now.clone().unwrap_or_else(|| Tensor::zeros([b, d], &self.device));
            self.sigma_job(&obs, a_h, mixture_rx)
        });
        let (variance_tx, variance_rx) = std::sync::mpsc::channel();
        let main = self.update_main(
            &obs,
            &action,
            &reward,
            &next_obs,
            &not_done,
            a_next,
            cost_next,
            &jobs,
            actor_pass,
            variance_wanted.then_some((variance_tx, lr)),
            sigma,
            stats,
        );
        if let Some(h) = &self.helper {
            h.settle(&jobs);
        }
        self.finish_update(main, variance_rx.try_recv().ok())
    }

    /// An owned σ_h-at-s job for the batch states `obs` and human actions `a_h`.
    fn sigma_job(&mut self, obs: &Tensor<2>, a_h: Tensor<2>, mixture: std::sync::mpsc::Receiver<Mixture>) -> SigmaJob {
        let (uniforms, normals) = self.sample_draws(obs.dims()[0]);
        let ai = SigmaAi { mixture, estimator: self.estimator(), obs: obs.clone().inner(), uniforms, normals };
        SigmaJob { ai, a_h: a_h.inner() }
    }

    /// The update's own thread: critic target and step, the variance
    /// estimator's job handed to `jobs`, actor and temperature steps. Nothing
    /// is assigned to `self` yet but `V̄_h` (see [`Agent::finish_update`]).
    #[allow(clippy::too_many_arguments)]
    fn update_main(
        &mut self,
        obs: &Tensor<2>,
        action: &Tensor<2>,
        reward: &Tensor<2>,
        next_obs: &Tensor<2>,
        not_done: &Tensor<2>,
        a_next: Tensor<2>,
        cost_next: Tensor<2>,
        jobs: &Jobs,
        actor_pass: Pending<ActorPass>,
        variance: Option<(std::sync::mpsc::Sender<VarianceStep>, f64)>,
        sigma: Option<SigmaJob>,
        mut stats: UpdateStats,
    ) -> Result<Updated, UpdateError> {
        let b = obs.dims()[0];
        let gamma = self.cfg.gamma;
        let next = Tensor::cat(vec![next_obs.clone(), a_next], 1);
        let (tq1, tq2) = twin_forward_on(&self.critic_target.q1, &self.critic_target.q2, next.clone(), jobs);
        let q_next = tq1.min_pair(tq2);
        let soft = q_next.clone().sub(cost_next.clone());
        let y = reward.clone().add(not_done.clone().mul(soft.clone()).mul_scalar(gamma)).detach();
        // Each critic's loss, forward and backward on its own core.
        let x = Tensor::cat(vec![obs.clone(), action.clone()], 1);
        // The second critic steps a copy of its optimiser: it is kept only
        // when every loss of the update is finite.
        let (c2, x2, y2, mut opt2, lr) = (self.critic.q2.clone(), x.clone(), y.clone(), self.critic2_opt.clone(), self.cfg.learning_rate);
        let second = jobs.spawn(move || {
            let (loss, q, grads) = critic_step_grads(&c2, x2, y2);
            let stepped = grads.map(|g| opt2.step(lr, c2, g));
            (loss, q, stepped, opt2)
        });
        // una-*: V(s, a_ai) for σ_h at s, queued behind the second critic's step.
        let sigma = sigma.map(|SigmaJob { ai, a_h }| (jobs.spawn(move || ai.run()), a_h));
        let (loss1, q1, grads1) = critic_step_grads(&self.critic.q1, x.clone(), y.clone());
        let (loss2, q2, stepped2, critic2_opt) = second.wait_or(|| (f64::NAN, q1.clone(), None, self.critic2_opt.clone()));
        let q_hat = q1.add(q2).mul_scalar(0.5);
        stats.critic_loss = loss1 + loss2;
        check("critic", stats.critic_loss, self.updates)?;

        let (Some(grads1), Some(q2_new)) = (grads1, stepped2) else {
            return Err(UpdateError::NonFinite { what: "critic", value: f64::NAN, update: self.updates });
        };
        let critic = TwinCritic { q1: self.critic_opt.step(self.cfg.learning_rate, self.critic.q1.clone(), grads1), q2: q2_new };

        // Actor and temperatures. The actor's loss goes through a
        // gradient-free copy of the updated critics: the gradient reaches the
        // actions (and the actor) without computing the critics' weight
        // gradients, which nothing would use.
        let alphas = self.temperature.log_alpha.val().exp().detach();
        let critic_fixed = critic.clone().no_grad();
        // The variance estimator's step (its optimiser moves in when it is
        // queued, behind the actor loss's work on the helper; it is needed
        // only when the update is assigned).
        let mut variance = variance.map(|(result, lr)| {
            let job = VarianceJob {
                uncertainty: self.shared.uncertainty,
                nets: self.variance.clone(),
                target: self.variance_target.clone(),
                opt: AdamConfig::new().init(),
                gamma,
                x,
                next,
                reward: reward.clone(),
                not_done: not_done.clone(),
                cost_next,
                q_next,
                soft,
                y: y.clone(),
                q_hat,
            };
            (job, result, lr)
        });
        let pass = actor_pass.wait_or(|| ActorPass::new(&self.actor, obs, !self.method.is_una(), &self.device));
        let (actor_value, actor_grads, temp_factor, critic_target) = match pass {
            ActorPass::Whole(m) if self.method.is_una() => {
                // σ_h at s from the networks as they were before this update
                // (none of them is assigned before finish_update).
                let (v_ai, a_h) = sigma.ok_or(UpdateError::NonFinite { what: "σ_h", value: f64::NAN, update: self.updates })?;
                let v_h = self.variance_of(obs.clone().inner(), a_h.clone());
                let v_ai = v_ai.wait_or(|| v_h.zeros_like());
                let var = human_variance(v_h.clone(), v_ai.clone(), self.variance_scale, &self.shared.sigma_h);
                let hg = HumanGaussian { u_h: atanh_clipped(a_h), var };
                note_sigma(&mut stats, &hg.var, &v_ai, &v_h, &self.shared.sigma_h);
                self.note_scale(&v_h);
                let (loss, factors) = self.una_actor_loss(obs, m, &critic_fixed, &hg, jobs, &mut stats);
                let critic_target = self.queue_after_actor(jobs, &critic, variance.take());
                let (value, grads) = loss_and_grads(loss, &self.actor);
                (value, grads, factors, critic_target)
            }
            ActorPass::Whole(m) => {
                // SAC's loss on the whole batch (a batch of one row).
                let eps = self.normal(b);
                let alpha = alphas.clone().reshape([1, 1]);
                let (loss, logp_sum) = sac_actor_part(&m, &critic_fixed, obs.clone(), eps, alpha, b);
                let critic_target = self.queue_after_actor(jobs, &critic, variance.take());
                let (value, grads) = loss_and_grads(loss, &self.actor);
                (value, grads, self.sac_entropy(&mut stats, logp_sum / b as f64), critic_target)
            }
            ActorPass::Halves(halves) => {
                let Halves { first, second, fork } = halves;
                // SAC's actor loss on two cores: each half of the batch runs
                // its forward pass (built on the helper at the start), both
                // critics and its backward pass on its own core, and the
                // gradients add up to the whole batch's.
                let eps = self.normal(b);
                let alpha = alphas.clone().reshape([1, 1]);
                let (h, sd, d) = (b / 2, obs.dims()[1], self.act_dim);
                let (c2, o2, e2, a2) =
                    (critic_fixed.clone(), obs.clone().slice([h..b, 0..sd]), eps.clone().slice([h..b, 0..d]), alpha.clone());
                let second_half = jobs.spawn(move || {
                    let (loss, logp_sum) = sac_actor_part(&second, &c2, o2, e2, a2, b);
                    let (value, grads) = loss_and_grads(loss, &fork);
                    (value, logp_sum, grads, fork)
                });
                let critic_target = self.queue_after_actor(jobs, &critic, variance.take());
                let (loss, logp_sum) =
                    sac_actor_part(&first, &critic_fixed, obs.clone().slice([0..h, 0..sd]), eps.slice([0..h, 0..d]), alpha, b);
                let (value, mut grads) = loss_and_grads(loss, &self.actor);
                let (value2, logp_sum2, grads2, fork) =
                    second_half.wait_or(|| (f64::NAN, f64::NAN, GradientsParams::new(), self.actor.clone()));
                fork.visit(&mut AddGradients { into: &mut grads, from: grads2 });
                (value + value2, grads, self.sac_entropy(&mut stats, (logp_sum + logp_sum2) / b as f64), critic_target)
            }
        };
        stats.actor_loss = actor_value;
        check("actor", stats.actor_loss, self.updates)?;
        let actor = self.actor_opt.step(self.cfg.learning_rate, self.actor.clone(), actor_grads);

        // Temperatures: L(log α_k) = −log α_k · sg(log π_k + H_target).
        let factor = Tensor::<1>::from_floats(temp_factor.as_slice(), &self.device);
        let alpha_loss = self.temperature.log_alpha.val().mul(factor).sum();
        stats.alpha_loss = scalar(&alpha_loss);
        check("temperature", stats.alpha_loss, self.updates)?;
        let grads = GradientsParams::from_grads(alpha_loss.backward(), &self.temperature);
        let mut temperature = self.temperature_opt.step(self.cfg.learning_rate, self.temperature.clone(), grads);
        // Keep log α in [−10, 2] (SPEC.md).
        let clamped = temperature.log_alpha.val().clamp(-10.0, 2.0).detach().require_grad();
        temperature.log_alpha = Param::initialized(temperature.log_alpha.id, clamped);
        Ok(Updated { critic, critic2_opt, critic_target, actor, temperature, stats })
    }

    /// Takes the variance estimator's result back and, when every loss was
    /// finite, assigns the updated networks and targets.
    fn finish_update(&mut self, main: Result<Updated, UpdateError>, variance: Option<VarianceStep>) -> Result<UpdateStats, UpdateError> {
        let mut new_variance = None;
        let mut variance_loss = None;
        if let Some(v) = variance {
            self.variance_opt = v.opt;
            variance_loss = Some(v.loss);
            new_variance = v.nets;
        }
        let Updated { critic, critic2_opt, critic_target, actor, temperature, mut stats } = main?;
        if let Some(l) = variance_loss {
            stats.variance_loss = l;
            check("variance", l, self.updates)?;
        }
        self.critic_target = critic_target.wait_or(|| self.critic_target.polyak(&critic, self.cfg.tau));
        self.critic = critic;
        self.critic2_opt = critic2_opt;
        if let Some(v) = new_variance {
            if let (Some(t), Some(n)) = (&self.variance_target, &v.net) {
                self.variance_target = Some(t.polyak(n, self.cfg.tau));
            }
            self.variance = v;
        }
        self.actor = actor;
        self.temperature = temperature;
        let alphas = self.alphas();
        stats.alpha = mean_of(&alphas);
        stats.alphas = alphas.iter().map(|a| f64::from(*a)).collect();
        Ok(stats)
    }

    /// Queues, behind the actor loss's work on the helper, the targets'
    /// Polyak step toward the stepped `critic` and the variance estimator's
    /// step (its optimiser moves in now and comes back in finish_update).
    fn queue_after_actor(
        &mut self,
        jobs: &Jobs,
        critic: &TwinCritic,
        variance: Option<(VarianceJob, std::sync::mpsc::Sender<VarianceStep>, f64)>,
    ) -> Pending<TwinCritic> {
        let (target, online, tau) = (self.critic_target.clone(), critic.clone(), self.cfg.tau);
        let polyak = jobs.spawn(move || target.polyak(&online, tau));
        if let Some((mut job, result, lr)) = variance {
            job.opt = std::mem::replace(&mut self.variance_opt, AdamConfig::new().with_epsilon(1e-8).init());
            jobs.run(Box::new(move || {
                let _ = result.send(job.run(lr));
            }));
        }
        polyak
    }

    /// SAC's entropy statistic and temperature factor from the batch's mean
    /// `log π`.
    fn sac_entropy(&self, stats: &mut UpdateStats, logp_mean: f64) -> Vec<f32> {
        stats.entropy = -logp_mean;
        vec![-(logp_mean as f32 + self.target_entropy())]
    }

    fn note_scale(&mut self, v_h: &Tensor<2>) {
        let m = scalar(&v_h.clone().mean());
        if m.is_finite() {
            let rate = self.shared.sigma_h.variance_ema;
            self.variance_scale = Some(match self.variance_scale {
                Some(s) => (1.0 - rate) * s + rate * m,
                None => m,
            });
        }
    }

    /// UNA's actor loss at the batch states `obs` (see [`una_actor_objective`])
    /// on the actor's mixture `m` there, with the human's Gaussian `hg` at `s`
    /// (σ_h from the AI's own detached sample, computed beforehand).
    fn una_actor_loss(
        &mut self,
        obs: &Tensor<2>,
        m: Mixture,
        critic: &TwinCritic,
        hg: &HumanGaussian,
        jobs: &Jobs,
        stats: &mut UpdateStats,
    ) -> (Tensor<1>, Vec<f32>) {
        let b = obs.dims()[0];
        let k = m.mean.dims()[1];
        let hg = HumanGaussian { u_h: hg.u_h.clone().autodiff(), var: hg.var.clone().autodiff() };
        let eps = self.normal3(b, k);
        let states = obs.clone().repeat_dim(0, k);
        let q_of = |acts: Tensor<2>| twin_min_for_actor(critic, &states, acts, jobs);
        let o = una_actor_objective(&m, &hg, eps, &self.alphas(), self.target_entropy(), q_of);
        stats.entropy = -o.own_log_prob;
        if k > 1 {
            stats.weights = to_vec(m.log_w.detach().exp().mean_dim(0)).into_iter().map(f64::from).collect();
        }
        (o.loss, o.temperature_factors)
    }

    /// `min(Q1, Q2)(s, a)` for one state and action.
    pub fn q_value(&self, state: &[f32], action: &[f32]) -> f64 {
        let (q1, q2) = self.critic.valid().forward(self.plain_matrix(state, 1, self.state_dim), self.plain_matrix(action, 1, self.act_dim));
        scalar(&q1.min_pair(q2))
    }

    /// `Var(s, a)` of the configured estimator for one state and action.
    pub fn variance(&self, state: &[f32], action: &[f32]) -> f64 {
        scalar(&self.variance_of(self.plain_matrix(state, 1, self.state_dim), self.plain_matrix(action, 1, self.act_dim)))
    }

    /// Writes every learnable piece (networks, target networks,
    /// temperatures, optimiser states) into `dir`, and returns the agent's
    /// small state for the checkpoint's metadata.
    ///
    /// # Errors
    /// When a file cannot be written.
    pub fn save(&self, dir: &std::path::Path) -> Result<AgentState, String> {
        let err = |what: &str, e: &dyn std::fmt::Display| format!("{}: {e}", dir.join(what).display());
        self.actor.clone().save_file(dir.join("actor.bpk")).map_err(|e| err("actor.bpk", &e))?;
        self.critic.clone().save_file(dir.join("critic.bpk")).map_err(|e| err("critic.bpk", &e))?;
        self.critic_target.clone().save_file(dir.join("critic_target.bpk")).map_err(|e| err("critic_target.bpk", &e))?;
        self.temperature.clone().save_file(dir.join("temperature.bpk")).map_err(|e| err("temperature.bpk", &e))?;
        self.variance.clone().save_file(dir.join("variance.bpk")).map_err(|e| err("variance.bpk", &e))?;
        if let Some(t) = &self.variance_target {
            t.clone().save_file(dir.join("variance_target.bpk")).map_err(|e| err("variance_target.bpk", &e))?;
        }
        self.actor_opt.save(dir.join("actor_opt.bpk")).map_err(|e| err("actor_opt.bpk", &e))?;
        self.critic_opt.save(dir.join("critic_opt.bpk")).map_err(|e| err("critic_opt.bpk", &e))?;
        self.critic2_opt.save(dir.join("critic2_opt.bpk")).map_err(|e| err("critic2_opt.bpk", &e))?;
        self.temperature_opt.save(dir.join("temperature_opt.bpk")).map_err(|e| err("temperature_opt.bpk", &e))?;
        self.variance_opt.save(dir.join("variance_opt.bpk")).map_err(|e| err("variance_opt.bpk", &e))?;
        Ok(AgentState {
            rng: self.rng.clone(),
            noise_rng: self.noise_rng.clone(),
            updates: self.updates,
            variance_scale: self.variance_scale,
        })
    }

    /// Loads what [`Agent::save`] wrote into this (freshly built) agent.
    ///
    /// # Errors
    /// When a file is missing or does not fit the networks.
    pub fn load(&mut self, dir: &std::path::Path, state: AgentState) -> Result<(), String> {
        let err = |what: &str, e: &dyn std::fmt::Display| format!("{}: {e}", dir.join(what).display());
        self.actor = self.actor.clone().try_load_file(dir.join("actor.bpk")).map_err(|e| err("actor.bpk", &e))?;
        self.critic = self.critic.clone().try_load_file(dir.join("critic.bpk")).map_err(|e| err("critic.bpk", &e))?;
        self.critic_target =
            self.critic_target.clone().try_load_file(dir.join("critic_target.bpk")).map_err(|e| err("critic_target.bpk", &e))?.no_grad();
        self.temperature = self.temperature.clone().try_load_file(dir.join("temperature.bpk")).map_err(|e| err("temperature.bpk", &e))?;
        self.variance = self.variance.clone().try_load_file(dir.join("variance.bpk")).map_err(|e| err("variance.bpk", &e))?;
        if let Some(t) = &self.variance_target {
            self.variance_target =
                Some(t.clone().try_load_file(dir.join("variance_target.bpk")).map_err(|e| err("variance_target.bpk", &e))?.no_grad());
        }
        let adam = AdamConfig::new().with_epsilon(1e-8);
        self.actor_opt = adam.init().load(dir.join("actor_opt.bpk")).map_err(|e| err("actor_opt.bpk", &e))?;
        self.critic_opt = adam.init().load(dir.join("critic_opt.bpk")).map_err(|e| err("critic_opt.bpk", &e))?;
        // An older checkpoint keeps both critics' Adam states in critic_opt.bpk.
        let second = ["critic2_opt.bpk", "critic_opt.bpk"].into_iter().find(|f| dir.join(f).is_file()).unwrap_or("critic2_opt.bpk");
        self.critic2_opt = adam.init().load(dir.join(second)).map_err(|e| err(second, &e))?;
        self.temperature_opt = adam.init().load(dir.join("temperature_opt.bpk")).map_err(|e| err("temperature_opt.bpk", &e))?;
        self.variance_opt = adam.init().load(dir.join("variance_opt.bpk")).map_err(|e| err("variance_opt.bpk", &e))?;
        let finite =
            |what: &str, n: usize| if n == 0 { Ok(()) } else { Err(err(what, &format!("holds {n} NaN or infinite parameter value(s)"))) };
        finite("actor.bpk", non_finite_parameters(&self.actor))?;
        finite("critic.bpk", non_finite_parameters(&self.critic))?;
        finite("critic_target.bpk", non_finite_parameters(&self.critic_target))?;
        finite("temperature.bpk", non_finite_parameters(&self.temperature))?;
        finite("variance.bpk", non_finite_parameters(&self.variance))?;
        if let Some(t) = &self.variance_target {
            finite("variance_target.bpk", non_finite_parameters(t))?;
        }
        self.rng = state.rng;
        self.noise_rng = state.noise_rng;
        self.updates = state.updates;
        self.variance_scale = state.variance_scale;
        Ok(())
    }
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
        factors.push(-(own_mean as f32 + target_entropy));
    }
    let mut loss = total.unwrap_or_else(|| Tensor::zeros([1], &m.mean.device()));
    if k > 1 {
        let j_w = m.log_w.clone().exp().mul(Tensor::cat(per_k, 1)).sum_dim(1).mean();
        loss = loss.add(j_w);
    }
    UnaObjective { loss, temperature_factors: factors, own_log_prob: own_sum / k as f64, per_component, human_terms }
}

/// Adds σ_h, V_ai, V_h and the clamp shares of a batch to `stats`.
fn note_sigma(stats: &mut UpdateStats, var: &Tensor<2>, v_ai: &Tensor<2>, v_h: &Tensor<2>, cfg: &super::mixture::SigmaHConfig) {
    let v = to_vec(var.clone());
    let n = v.len().max(1) as f64;
    stats.sigma_h = v.iter().map(|x| f64::from(x.sqrt())).sum::<f64>() / n;
    let (mut lo, mut hi) = (0usize, 0usize);
    for x in &v {
        let (l, h) = at_clamp(*x, cfg);
        lo += usize::from(l);
        hi += usize::from(h);
    }
    stats.sigma_h_at_min = lo as f64 / n;
    stats.sigma_h_at_max = hi as f64 / n;
    stats.v_ai = mean_of(&to_vec(v_ai.clone()));
    stats.v_h = mean_of(&to_vec(v_h.clone()));
}

/// HIL-SAC's rule: with `Q' = Q − min Q` over the candidates, the feasible
/// set is `{a : Q'(a) ≥ (1 − α_tol)·max Q'}`; returns the index of the
/// feasible candidate closest (L2) to `a_h`. `q` per candidate, `cands`
/// flat `[n, d]`.
#[must_use]
pub fn hil_select(q: &[f32], cands: &[f32], a_h: &[f32], tolerance: f32) -> usize {
    let d = a_h.len().max(1);
    let min = q.iter().copied().fold(f32::INFINITY, f32::min);
    let max = q.iter().map(|v| v - min).fold(0.0f32, f32::max);
    let mut best = (0, f32::INFINITY);
    for (i, qi) in q.iter().enumerate() {
        if qi - min >= (1.0 - tolerance) * max {
            let dist: f32 = (0..d).map(|j| (cands[i * d + j] - a_h[j]).powi(2)).sum();
            if dist < best.1 {
                best = (i, dist);
            }
        }
    }
    best.0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs `f` with a [`Jobs`] whose jobs run on a helper thread.
    fn with_helper<T>(f: impl FnOnce(&Jobs) -> T) -> T {
        std::thread::scope(|scope| {
            let (tx, rx) = std::sync::mpsc::channel::<Job>();
            let helper = scope.spawn(move || {
                for job in rx {
                    job();
                }
            });
            let out = f(&Jobs(Some(tx)));
            helper.join().expect("helper");
            out
        })
    }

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
        let (loss, logp) = sac_actor_part(&m, &critic, obs.clone(), eps.clone(), alpha.clone(), b);
        let whole = GradientsParams::from_grads(loss.backward(), &actor);
        let mut expected = Collect(&whole, Vec::new());
        actor.visit(&mut expected);

        let ActorPass::Halves(Halves { first, second, fork }) = ActorPass::new(&actor, &obs, true, &device) else {
            panic!("a batch of 32 is split in halves");
        };
        let h = b / 2;
        let (l1, p1) = sac_actor_part(&first, &critic, obs.clone().slice([0..h, 0..s]), eps.clone().slice([0..h, 0..d]), alpha.clone(), b);
        let (l2, p2) = sac_actor_part(&second, &critic, obs.clone().slice([h..b, 0..s]), eps.clone().slice([h..b, 0..d]), alpha, b);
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
        let e = Agent::new(4, 2, cfg, 1, &device).load(dir.path(), state).expect_err("refused");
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
            .expect_err("an empty folder is refused");
        assert!(e.contains("actor.bpk"), "{e}");
    }

    #[test]
    fn a_helper_job_that_panics_resumes_its_panic_on_the_updating_thread() {
        let helper = Helper::start().expect("helper thread");
        let jobs = helper.jobs();
        let lost = jobs.spawn(|| -> u32 { panic!("a job's own panic") });
        let after = jobs.spawn(|| 7u32);
        assert_eq!(lost.wait_or(|| 0), 0, "the panicked job's result falls back");
        assert_eq!(after.wait_or(|| 0), 7, "later jobs still run");
        let settled = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| helper.settle(&jobs)));
        let payload = settled.expect_err("settle resumes the panic");
        assert_eq!(payload.downcast_ref::<&str>(), Some(&"a job's own panic"));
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
}
