//! `una fit-human`: fit the human model on demonstrations.

use std::path::PathBuf;

use clap::Args;

use super::args::{DeviceArgs, JsonArgs, OutArgs, SeedArgs};
use crate::env::observation_layout_hash;
use crate::train::human::{HumanFitConfig, HumanModel, read_demonstrations};
use crate::train::trainer::checkpoint::reference_policy;

/// Arguments of `una fit-human`.
#[derive(Debug, Clone, Args)]
pub struct FitHumanArgs {
    /// The demonstrations dataset.
    #[arg(long, value_name = "DIR")]
    demos: PathBuf,
    /// Drivers to fit on, comma-separated [default: every driver in the dataset].
    #[arg(long = "drivers", visible_alias = "driver", value_delimiter = ',')]
    drivers: Vec<String>,
    #[command(flatten)]
    seed: SeedArgs,
    /// Start from this reference policy (Eq. 46) instead of a fresh actor: a
    /// human model folder, or a training run whose actor is one Gaussian on
    /// the observation (sac, una-k1, ula-sac).
    #[arg(long, value_name = "DIR")]
    init: Option<PathBuf>,
    /// Most epochs (early stopping usually ends sooner).
    #[arg(long, default_value_t = 60)]
    max_epochs: usize,
    #[command(flatten)]
    device: DeviceArgs,
    #[command(flatten)]
    out: OutArgs,
    #[command(flatten)]
    json: JsonArgs,
}

/// Runs `una fit-human`.
pub fn run(a: &FitHumanArgs) -> anyhow::Result<()> {
    anyhow::ensure!(a.max_epochs > 0, "--max-epochs must be at least 1");
    let device = a.device.device()?;
    let here = format!("{:016x}", observation_layout_hash());
    let demos = read_demonstrations(&a.demos, &a.drivers, HumanFitConfig::default().validation_every)?;
    anyhow::ensure!(
        demos.observation_layout_hash == here,
        "{}: recorded with observation layout {}, this build uses {here}",
        a.demos.display(),
        demos.observation_layout_hash
    );
    let cfg = HumanFitConfig { seed: a.seed.seed, max_epochs: a.max_epochs, ..HumanFitConfig::default() };
    let out = a.out.dir("human");
    let mut model = HumanModel::new(demos.obs_dim, &demos.observation_names, &here, cfg, &device);
    if let Some(init) = &a.init {
        let reference = reference_policy(init, &here, &device)?;
        model.init_from(reference, &init.display().to_string())?;
    }
    check_model_folder(&out)?;
    // Before the fit, not after it: an output that cannot be written fails
    // at once (and after the options are checked: a bad one leaves no folder).
    // Held to the save: two fits into one folder would mix their files (a
    // fit that fails leaves no folder it made).
    let _held = super::args::hold_results_folder(&out, "fit-human")?;
    let quiet = a.json.json;
    // Without a validation split the fit measures itself on the training frames.
    let measured = if demos.validation.is_empty() { "training frames after the epoch" } else { "validation" };
    model.fit(&demos, |epoch, train, val| {
        if !quiet {
            eprintln!("epoch {epoch:>3}: train {train:.5}  {measured} {val:.5}");
        }
    })?;
    model.save(&out)?;
    if quiet {
        println!("{}", serde_json::to_string(&serde_json::json!({ "out": out, "meta": model.meta }))?);
    } else {
        // With fewer than `validation_every` episodes per driver there is no
        // validation split, and the fit measures itself on the training frames.
        let on = if demos.validation.is_empty() {
            format!(
                "no validation split (under {} episodes per driver), so the training frames'",
                HumanFitConfig::default().validation_every
            )
        } else {
            "validation".to_owned()
        };
        println!(
            "{} training and {} validation frames of {} driver(s); {on} error (mean squared action error):",
            demos.train.len(),
            demos.validation.len(),
            demos.drivers.len()
        );
        for (driver, loss) in &model.meta.validation_loss_per_driver {
            println!("  {driver:<11} {loss:.5}");
        }
        println!("  {:<11} {:.5}\nsaved to {}", "all", model.meta.validation_loss, out.display());
    }
    Ok(())
}

/// A model is saved into a new or empty folder, over a human model, or over
/// what a save cut short left (only its own files): never among other files
/// (a dataset, a run, a checkpoint, `.`), whose own `meta.json` it would
/// replace.
fn check_model_folder(out: &std::path::Path) -> anyhow::Result<()> {
    let Ok(entries) = std::fs::read_dir(out) else {
        anyhow::ensure!(!out.exists(), "{}: not a folder", out.display());
        return Ok(());
    };
    let own = |name: &std::ffi::OsStr| {
        name.to_str()
            .is_some_and(|n| n == ".lock" || n.starts_with("model.bpk") || n.starts_with("model.next.bpk") || n.starts_with("meta.json"))
    };
    if entries.filter_map(Result::ok).all(|e| own(&e.file_name())) && !out.join("meta.json").exists() {
        return Ok(());
    }
    let meta = std::fs::read_to_string(out.join("meta.json")).ok().and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
    anyhow::ensure!(
        meta.is_some_and(|m| m["format"].as_str() == Some(crate::train::human::HUMAN_MODEL_FORMAT)),
        "{}: neither a human model nor an empty folder: fit into a new or empty --out (or over a human model)",
        out.display()
    );
    Ok(())
}
