//! `una train`: train an agent of any method.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;

use super::args::{DeviceArgs, JsonArgs, OutArgs, SeedArgs};
use crate::config::Assets;
use crate::env::{DrivingEnv, Env, Pendulum};
use crate::train::trainer::checkpoint::{holds_a_checkpoint, is_run_file};
use crate::train::trainer::parts::driving_parts;
use crate::train::trainer::{EpisodeInfo, EvalRecord, RunParts, TrainConfig, TrainHuman, Trainer, train_until};
use crate::train::{Method, Uncertainty};

/// Arguments of `una train`.
#[derive(Debug, Clone, Args)]
pub struct TrainArgs {
    /// The environment: `driving` (the scenario of --scenario) or `pendulum`
    /// (Gymnasium's Pendulum-v1, the known-answer check).
    #[arg(long, default_value = "driving", value_parser = ["driving", "pendulum"])]
    env: String,
    /// The method: una-sac, una-k1, ula-sac, hil-sac, rpl-sac or sac.
    #[arg(long, default_value = "sac", value_parser = ["sac", "una-sac", "una-k1", "ula-sac", "hil-sac", "rpl-sac"])]
    method: String,
    /// The scenario: a name in assets/scenarios/ or a path to a .toml file.
    #[arg(long = "scenario", visible_alias = "scenarios", value_delimiter = ',', default_value = "t1-straight")]
    scenarios: Vec<String>,
    /// Environment steps.
    #[arg(long, default_value_t = 50_000)]
    steps: u64,
    #[command(flatten)]
    seed: SeedArgs,
    /// The fitted human model (a folder from `una fit-human`); needed by
    /// every method but sac. On pendulum, `scripted:NAME` names a synthetic
    /// human instead: good, sign-flipped, erratic or passive.
    #[arg(long, value_name = "DIR")]
    human: Option<PathBuf>,
    /// Demonstrations the human model's online updates sample from (with --corrections).
    #[arg(long, value_name = "DIR")]
    demos: Option<PathBuf>,
    /// Online corrections: `scripted:<persona>` (e.g. scripted:steady), or `none`.
    #[arg(long, default_value = "none")]
    corrections: String,
    /// Most takeover frames over the run (the correction budget) [default: unlimited].
    #[arg(long)]
    correction_budget: Option<u64>,
    /// The return-variance estimator of methods with σ_h.
    #[arg(long, default_value = "moment", value_parser = ["moment", "ensemble", "double-q", "variance-td"])]
    uncertainty: String,
    /// Mixture components of una-sac's actor.
    #[arg(long, default_value_t = 3)]
    components: usize,
    /// Trust's κ (una-sac, una-k1, ula-sac): the human's σ_h widens with
    /// the critics' evidence that the AI's action is better; 0 is the paper's σ_h.
    #[arg(long, default_value_t = 0.0, value_name = "KAPPA")]
    trust: f32,
    /// Share of training episodes in which the AI's own action drives, the
    /// corrector off (una-sac, una-k1, ula-sac; 0: none).
    #[arg(long, default_value_t = 0.0, value_name = "EPSILON")]
    probe_share: f64,
    /// Evaluate the deterministic policy every this many steps (0: at the end only).
    #[arg(long, default_value_t = 5_000)]
    eval_every: u64,
    /// Evaluation episodes (fixed seeds).
    #[arg(long, default_value_t = 10)]
    eval_episodes: u32,
    /// Write a checkpoint every this many steps, and always at the end (0: at the end only).
    #[arg(long, default_value_t = 5_000)]
    checkpoint_every: u64,
    /// Continue the run in --out from its last checkpoint, up to --steps; a
    /// setting left out is the run's own (--steps too: it finishes the run).
    #[arg(long)]
    resume: bool,
    /// Steps before learning starts [default: the SAC config's].
    #[arg(long)]
    learning_starts: Option<usize>,
    /// Hidden units of every network's two layers [default: the paper's 256].
    #[arg(long)]
    hidden: Option<usize>,
    /// Minibatch size [default: the paper's 256].
    #[arg(long)]
    batch_size: Option<usize>,
    #[command(flatten)]
    device: DeviceArgs,
    #[command(flatten)]
    out: OutArgs,
    #[command(flatten)]
    json: JsonArgs,
    /// The options named on the command line (their ids), filled by
    /// [`super::parse_from`]: with `--resume`, every other one is the run's.
    #[arg(skip)]
    pub(super) given: std::collections::BTreeSet<String>,
}

/// Builds the run's configuration from the arguments.
fn config(a: &TrainArgs, env_name: &str) -> anyhow::Result<TrainConfig> {
    let method = Method::parse(&a.method).map_err(anyhow::Error::msg)?;
    let mut cfg = TrainConfig::new(env_name, method, a.steps, a.seed.seed);
    cfg.eval_every = a.eval_every;
    anyhow::ensure!(a.eval_episodes >= 1, "--eval-episodes must be at least 1");
    cfg.eval_episodes = a.eval_episodes;
    cfg.checkpoint_every = a.checkpoint_every;
    if let Some(n) = a.learning_starts {
        cfg.sac.learning_starts = n;
    }
    if let Some(n) = a.hidden {
        anyhow::ensure!(n >= 1, "--hidden must be at least 1");
        cfg.sac.hidden = n;
    }
    if let Some(n) = a.batch_size {
        anyhow::ensure!(n >= 1, "--batch-size must be at least 1");
        cfg.sac.batch_size = n;
    }
    cfg.shared.uncertainty = Uncertainty::parse(&a.uncertainty).map_err(anyhow::Error::msg)?;
    anyhow::ensure!(a.components >= 1, "--components must be at least 1");
    anyhow::ensure!(
        method == Method::UnaSac || !a.given.contains("components"),
        "--components is una-sac's number of mixture components; {method}'s actor is one Gaussian"
    );
    cfg.shared.components = a.components;
    cfg.shared.trust = a.trust;
    cfg.shared.probe_share = a.probe_share;
    cfg.shared.check_trust(method).map_err(|e| anyhow::anyhow!("--trust / --probe-share: {e}"))?;
    check_memory(cfg.sac.hidden, cfg.sac.batch_size, method.components(&cfg.shared), crate::train::sizes::memory_total_bytes())?;
    match a.human.as_ref().and_then(|p| p.to_str()).and_then(|p| p.strip_prefix("scripted:")) {
        Some(name) => {
            anyhow::ensure!(
                env_name == "pendulum",
                "--human scripted:{name}: scripted humans are Pendulum's; on the road, pass a fitted model"
            );
            crate::drivers::PendulumHuman::parse(name).map_err(|e| anyhow::anyhow!("--human scripted:{name}: {e}"))?;
            cfg.scripted_human = Some(name.to_owned());
        }
        None => cfg.human_model.clone_from(&a.human),
    }
    cfg.demos.clone_from(&a.demos);
    cfg.corrections.corrector = (a.corrections != "none").then(|| a.corrections.clone());
    cfg.corrections.budget_frames = a.correction_budget;
    Ok(cfg)
}

/// Refuses network sizes whose run could not fit in `total` bytes of memory
/// (an allocation that fails aborts the process, with no message worth
/// reading): [`crate::train::sizes::memory_floor_bytes`], a floor of what a
/// run holds, so it never refuses a run that fits.
fn check_memory(hidden: usize, batch: usize, components: usize, total: Option<u64>) -> anyhow::Result<()> {
    let Some((floor, total)) = crate::train::sizes::over_memory(hidden, batch, components, 0, total) else { return Ok(()) };
    let gib = crate::train::sizes::gib;
    anyhow::bail!(
        "--hidden {hidden}, --batch-size {batch}{}: the networks and one batch's activations need at least {:.0} GiB, more than this machine's {:.0} GiB of memory",
        if components > 1 { format!(", --components {components}") } else { String::new() },
        gib(floor),
        gib(total)
    )
}

/// The one environment the arguments name: `pendulum`, or the one scenario.
fn env_name(a: &TrainArgs) -> anyhow::Result<String> {
    if a.env == "pendulum" {
        return Ok("pendulum".to_owned());
    }
    anyhow::ensure!(
        a.scenarios.len() == 1,
        "train takes one --scenario, not {} ({}); e.g. --scenario t1-straight",
        a.scenarios.len(),
        a.scenarios.join(", ")
    );
    Ok(a.scenarios[0].clone())
}

/// How a resume takes each setting of the run that the command line names
/// (by its option's id) from the configuration the arguments make; `--env`
/// and `--scenario`, which name the environment, `resumed_config` handles.
type Take = fn(&mut TrainConfig, &TrainConfig);
const TAKE: [(&str, Take); 17] = [
    ("method", |c, m| c.method = m.method),
    ("steps", |c, m| c.steps = m.steps),
    ("seed", |c, m| c.seed = m.seed),
    ("human", |c, m| {
        c.human_model.clone_from(&m.human_model);
        c.scripted_human.clone_from(&m.scripted_human);
    }),
    ("demos", |c, m| c.demos.clone_from(&m.demos)),
    ("corrections", |c, m| c.corrections.corrector.clone_from(&m.corrections.corrector)),
    ("correction_budget", |c, m| c.corrections.budget_frames = m.corrections.budget_frames),
    ("uncertainty", |c, m| c.shared.uncertainty = m.shared.uncertainty),
    ("components", |c, m| c.shared.components = m.shared.components),
    ("trust", |c, m| c.shared.trust = m.shared.trust),
    ("probe_share", |c, m| c.shared.probe_share = m.shared.probe_share),
    ("eval_every", |c, m| c.eval_every = m.eval_every),
    ("eval_episodes", |c, m| c.eval_episodes = m.eval_episodes),
    ("checkpoint_every", |c, m| c.checkpoint_every = m.checkpoint_every),
    ("learning_starts", |c, m| c.sac.learning_starts = m.sac.learning_starts),
    ("hidden", |c, m| c.sac.hidden = m.sac.hidden),
    ("batch_size", |c, m| c.sac.batch_size = m.sac.batch_size),
];

/// The configuration of a resumed run: the checkpoint's (`saved`), with
/// each setting the command line names taken from it instead. Left out,
/// `--steps` is the run's own, so a bare `--resume` finishes the run; a
/// setting named that differs from the checkpoint's is refused when the
/// checkpoint loads, as before.
fn resumed_config(a: &TrainArgs, saved: TrainConfig) -> anyhow::Result<TrainConfig> {
    let given = |id: &str| a.given.contains(id);
    let env = if given("env") || given("scenarios") { env_name(a)? } else { saved.env.clone() };
    let mine = config(a, &env)?;
    let mut cfg = saved;
    cfg.env = env;
    for (id, take) in TAKE {
        if given(id) {
            take(&mut cfg, &mine);
        }
    }
    Ok(cfg)
}

/// The run's folder and configuration: from the arguments for a new run;
/// for `--resume`, from the checkpoint in `--out` (or in the default folder
/// of the `--method`, `--scenario` and `--seed` given), overridden by the
/// settings the command line names.
fn plan(a: &TrainArgs) -> anyhow::Result<(PathBuf, TrainConfig)> {
    let default_out = |env: &str| format!("{}-{}-s{}", a.method, env, a.seed.seed);
    if !a.resume {
        let env = env_name(a)?;
        let cfg = config(a, &env)?;
        let out = a.out.dir(&default_out(&env));
        anyhow::ensure!(
            !holds_a_checkpoint(&out),
            "{}: a run is already there; pass --resume to continue it or choose another --out",
            out.display()
        );
        super::args::check_results_folder(&out, "a training run's", is_run_file)?;
        return Ok((out, cfg));
    }
    let out = match &a.out.out {
        Some(out) => out.clone(),
        None if a.given.contains("scenarios") || a.given.contains("env") => a.out.dir(&default_out(&env_name(a)?)),
        None => anyhow::bail!("--resume continues the run in --out DIR: name that folder"),
    };
    let mut cfg = resumed_config(a, crate::train::trainer::checkpoint::saved_config(&out)?)?;
    // The run's own paths (those the command line does not name) where its
    // checkpoint places them beside the run folder, else as they were named
    // where it started. The demonstrations are read only for online
    // corrections (`driving_parts`).
    let mut found = cfg.clone();
    crate::train::trainer::checkpoint::locate_inputs(&out, &mut found);
    if !a.given.contains("human") {
        cfg.human_model = found.human_model;
    }
    if !a.given.contains("demos") {
        cfg.demos = found.demos;
    }
    let demos = cfg.demos.as_ref().filter(|_| cfg.corrections.corrector.is_some());
    for (id, path) in [("human", cfg.human_model.as_ref()), ("demos", demos)] {
        if let Some(p) = path.filter(|p| !a.given.contains(id) && !p.exists()) {
            anyhow::bail!(
                "{}: no such folder (the run's --{id}, not found beside the run nor as named where it started; pass --{id} DIR)",
                p.display()
            );
        }
    }
    Ok((out, cfg))
}

/// Runs `una train`.
pub fn run(assets: &Assets, a: &TrainArgs) -> anyhow::Result<()> {
    anyhow::ensure!(a.steps > 0, "--steps must be at least 1");
    let device = a.device.device()?;
    let (out, mut cfg) = plan(a)?;
    let last = if cfg.env == "pendulum" {
        let human = match (&cfg.scripted_human, cfg.method.has_human()) {
            (Some(name), true) => {
                let h = crate::drivers::PendulumHuman::parse(name).map_err(anyhow::Error::msg)?;
                Some(TrainHuman::Source(Box::new(h)))
            }
            (None, true) => anyhow::bail!(
                "{} on pendulum needs a scripted human: --human scripted:good (or sign-flipped, erratic, passive)",
                cfg.method
            ),
            (_, false) => None,
        };
        run_with(cfg, Pendulum::new(), "pendulum-v1", &out, &device, a.resume, a.json.json, RunParts { human, ..RunParts::default() })?
    } else {
        let task = assets.task(&cfg.env)?;
        let parts = driving_parts(assets, &mut cfg, &out, a.resume, &device)?;
        run_with(cfg, DrivingEnv::new(task.clone()), &driving_fingerprint(&task), &out, &device, a.resume, a.json.json, parts)?
    };
    if a.json.json {
        println!("{}", serde_json::to_string(&serde_json::json!({ "out": out, "final_eval": last }))?);
    } else if let Some(e) = last {
        let success = e.success_rate.map_or(String::new(), |s| format!(", success {:.0}%", 100.0 * s));
        println!("final evaluation: return {:.1} ± {:.1}{success}; written to {}", e.mean_return, e.std_return, out.display());
    }
    Ok(())
}

/// The environment fingerprint of a driving task in checkpoints.
#[must_use]
pub fn driving_fingerprint(task: &crate::sim::Task) -> String {
    crate::train::driving_fingerprint(task)
}

/// Trains (or resumes) a run with a progress bar unless `quiet`.
///
/// # Errors
/// When the run cannot start or training fails; the message says which
/// checkpoint is kept.
#[allow(clippy::too_many_arguments)] // the pieces of one run, each needed
pub fn run_with<E: Env + Clone>(
    cfg: TrainConfig,
    env: E,
    fingerprint: &str,
    out: &Path,
    device: &burn::tensor::Device,
    resume: bool,
    quiet: bool,
    parts: RunParts<E>,
) -> anyhow::Result<Option<EvalRecord>>
where
    E::Info: EpisodeInfo,
{
    let steps = cfg.steps;
    let mut trainer = if resume {
        Trainer::resume(cfg, env, fingerprint, out, device, parts)?
    } else {
        Trainer::new(cfg, env, fingerprint, Some(out), device, parts)?
    };
    let bar = if quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(steps) };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} steps  {per_sec}  eta {eta}  {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut recent: std::collections::VecDeque<f64> = std::collections::VecDeque::new();
    bar.set_position(trainer.steps_done());
    let interrupt = super::interrupt::Interrupt::arm().context("catching Ctrl-C")?;
    let result = train_until(
        &mut trainer,
        || interrupt.requested(),
        |step, r| {
            if let Some(e) = r.episode.as_ref().filter(|e| !e.probe) {
                recent.push_back(e.episode_return);
                if recent.len() > 10 {
                    recent.pop_front();
                }
                let mean = recent.iter().sum::<f64>() / recent.len() as f64;
                bar.set_message(format!("return {mean:.1} (last 10)"));
            }
            if let Some(e) = &r.eval {
                bar.println(format!("step {step}: eval return {:.1} ± {:.1}", e.mean_return, e.std_return));
            }
            bar.set_position(step);
        },
    );
    bar.finish_and_clear();
    match result {
        Ok(_) if trainer.steps_done() < steps => {
            // Stopped by Ctrl-C or SIGTERM (a second one ends the process at once).
            let step = trainer.steps_done();
            trainer.save_checkpoint().map_err(|e| anyhow::anyhow!("interrupted at step {step}, and the checkpoint failed: {e}"))?;
            drop(interrupt);
            Err(super::interrupt::Interrupted { step, run: out.to_path_buf(), checkpoint: out.join("checkpoint") }.into())
        }
        Ok(last) => Ok(last),
        Err(e) => {
            let kept = trainer
                .last_checkpoint()
                .map_or("no checkpoint was written".to_owned(), |s| format!("the last good checkpoint (step {s}) is kept"));
            Err(anyhow::anyhow!("{e}; {kept}"))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::{Cli, Command, parse_from};

    /// Each setting of a run that `resumed_config` takes from the command
    /// line when it is named there, with a value unlike its default and
    /// the checkpoint's in the test below.
    const RUN_SETTINGS: [(&str, &str, &str); 19] = [
        ("env", "--env", "driving"),
        ("method", "--method", "una-sac"),
        ("scenarios", "--scenario", "t2-curve"),
        ("steps", "--steps", "777"),
        ("seed", "--seed", "9"),
        ("human", "--human", "h"),
        ("demos", "--demos", "d"),
        ("corrections", "--corrections", "scripted:steady"),
        ("correction_budget", "--correction-budget", "50"),
        ("uncertainty", "--uncertainty", "variance-td"),
        ("components", "--components", "2"),
        ("trust", "--trust", "2"),
        ("probe_share", "--probe-share", "0.1"),
        ("eval_every", "--eval-every", "7"),
        ("eval_episodes", "--eval-episodes", "3"),
        ("checkpoint_every", "--checkpoint-every", "11"),
        ("learning_starts", "--learning-starts", "13"),
        ("hidden", "--hidden", "17"),
        ("batch_size", "--batch-size", "19"),
    ];

    /// `una train`'s options that are not settings of the run.
    const NOT_SETTINGS: [&str; 4] = ["resume", "device", "out", "json"];

    /// `una train` with these options.
    fn parse_train(options: &[&str]) -> TrainArgs {
        match parse_from([&["una", "train"], options].concat()).expect("parses").command {
            Command::Train(a) => a,
            other => panic!("not train: {other:?}"),
        }
    }

    /// A resume of `run` with these options.
    fn train_args(extra: &[&str]) -> TrainArgs {
        parse_train(&[&["--resume", "--out", "run"], extra].concat())
    }

    #[test]
    fn every_option_of_train_is_a_setting_a_resume_handles_or_none() {
        let cmd = <Cli as clap::CommandFactory>::command();
        let train = cmd.find_subcommand("train").expect("train");
        for arg in train.get_arguments() {
            let id = arg.get_id().as_str();
            if ["assets", "verbose", "help", "version"].contains(&id) {
                continue;
            }
            let taken = TAKE.iter().any(|(s, _)| *s == id) || ["env", "scenarios"].contains(&id);
            assert!(taken || NOT_SETTINGS.contains(&id), "--{id}: add it to TAKE (and RUN_SETTINGS), or to NOT_SETTINGS");
            assert_eq!(taken, RUN_SETTINGS.iter().any(|(s, _, _)| *s == id), "--{id}: RUN_SETTINGS needs a value for it");
        }
    }

    #[test]
    fn a_resume_keeps_the_runs_settings_but_those_the_command_line_names() {
        let mut saved = TrainConfig::new("t1-straight", Method::Sac, 300, 5);
        saved.eval_every = 0;
        saved.sac.hidden = 8;
        saved.human_model = Some(PathBuf::from("elsewhere"));
        let bare = train_args(&[]);
        assert!(bare.given.iter().all(|id| NOT_SETTINGS.contains(&id.as_str())), "{:?}", bare.given);
        assert_eq!(resumed_config(&bare, saved.clone()).expect("config"), saved);
        let named: Vec<&str> = RUN_SETTINGS.iter().flat_map(|(_, opt, value)| [*opt, *value]).collect();
        let all = train_args(&named);
        assert_eq!(resumed_config(&all, saved.clone()).expect("config"), config(&all, "t2-curve").expect("config"));
        // One at a time: that one changes, nothing else.
        let one = train_args(&["--hidden", "17"]);
        let mut want = saved.clone();
        want.sac.hidden = 17;
        assert_eq!(resumed_config(&one, saved).expect("config"), want);
    }

    #[test]
    fn a_run_without_a_scenario_named_trains_on_t1_straight_and_two_are_refused() {
        let args = parse_train;
        assert_eq!(env_name(&args(&[])).expect("the default"), "t1-straight");
        assert_eq!(env_name(&args(&["--scenario", "t2-curve"])).expect("named"), "t2-curve");
        let two = env_name(&args(&["--scenario", "t1-straight,t2-curve"])).expect_err("two");
        assert!(two.to_string().contains("train takes one --scenario, not 2"), "{two}");
    }

    #[test]
    fn components_are_refused_for_a_method_without_a_mixture() {
        let cfg = |options: &[&str]| config(&parse_train(options), "t1-straight");
        assert_eq!(cfg(&["--method", "una-sac", "--components", "2"]).expect("una-sac's").shared.components, 2);
        for method in ["sac", "una-k1", "ula-sac", "hil-sac", "rpl-sac"] {
            let e = cfg(&["--method", method, "--components", "3"]).expect_err(method);
            assert!(e.to_string().contains(&format!("{method}'s actor is one Gaussian")), "{e}");
            assert!(cfg(&["--method", method]).is_ok(), "{method} without --components");
        }
    }

    #[test]
    fn trust_and_probes_are_refused_out_of_range_or_for_a_method_without_sigma_h() {
        let cfg = |options: &[&str]| config(&parse_train(options), "t1-straight");
        for method in ["una-sac", "una-k1", "ula-sac"] {
            let c = cfg(&["--method", method, "--trust", "2", "--probe-share", "0.1"]).expect(method);
            assert_eq!((c.shared.trust, c.shared.probe_share), (2.0, 0.1));
        }
        for (options, says) in [
            (&["--method", "una-sac", "--trust=-1"][..], "trust κ = -1 must be a finite number ≥ 0"),
            (&["--method", "una-sac", "--trust", "NaN"][..], "trust κ = NaN must be"),
            (&["--method", "ula-sac", "--probe-share", "1.5"][..], "probe share ε = 1.5 must be between 0 and 1"),
            (&["--method", "hil-sac", "--trust", "1"][..], "not of hil-sac"),
            (&["--method", "sac", "--probe-share", "0.1"][..], "not of sac"),
        ] {
            let e = cfg(options).expect_err(says).to_string();
            assert!(e.starts_with("--trust / --probe-share: ") && e.contains(says), "{options:?}: {e}");
        }
    }

    #[test]
    fn a_scripted_human_is_a_pendulum_controller_and_nothing_else() {
        let cfg = |options: &[&str], env: &str| config(&parse_train(options), env);
        let c = cfg(&["--env", "pendulum", "--method", "una-sac", "--human", "scripted:sign-flipped"], "pendulum").expect("pendulum");
        assert_eq!((c.scripted_human.as_deref(), c.human_model), (Some("sign-flipped"), None));
        let e = cfg(&["--method", "una-sac", "--human", "scripted:good"], "t1-straight").expect_err("road").to_string();
        assert!(e.contains("scripted humans are Pendulum's"), "{e}");
        let e = cfg(&["--env", "pendulum", "--method", "una-sac", "--human", "scripted:kind"], "pendulum").expect_err("name").to_string();
        assert!(e.contains("unknown Pendulum human 'kind' (one of good, sign-flipped, erratic, passive)"), "{e}");
    }

    #[test]
    fn network_sizes_that_cannot_fit_in_memory_are_refused_before_anything_is_allocated() {
        let gib = 1u64 << 30;
        // The paper's sizes, and far larger ones, fit in 24 GiB; 100,000
        // hidden units (a typo for 1,000?) need 373 GiB for ten of their
        // hidden-by-hidden matrices.
        for (h, b, k) in [(256, 256, 3), (4096, 4096, 8)] {
            check_memory(h, b, k, Some(24 * gib)).expect("fits");
        }
        let e = check_memory(100_000, 256, 1, Some(24 * gib)).expect_err("does not fit").to_string();
        assert!(e.contains("--hidden 100000, --batch-size 256: the networks and one batch's activations need at least 373 GiB"), "{e}");
        let e = check_memory(256, 256, 100_000, Some(24 * gib)).expect_err("does not fit").to_string();
        assert!(e.contains("--components 100000") && e.contains("more than this machine's 24 GiB"), "{e}");
        // Where the machine does not say, nothing is refused.
        check_memory(100_000, 256, 1, None).expect("unknown memory");
    }
}
