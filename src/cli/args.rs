//! Argument groups shared by every subcommand, so that `--scenario`,
//! `--driver`, `--seed`, `--out` and `--json` mean the same everywhere.

use std::path::{Path, PathBuf};

use clap::Args;

use crate::drivers::PERSONA_NAMES;

/// The two tasks of the paper, the default wherever scenarios are taken.
pub const DEFAULT_SCENARIOS: [&str; 2] = ["t1-straight", "t2-curve"];

/// `--scenario a,b`: scenario names or paths to scenario files.
#[derive(Debug, Clone, Args)]
pub struct ScenarioArgs {
    /// Scenarios, comma-separated: names in assets/scenarios/ or paths to .toml files.
    #[arg(long = "scenario", visible_alias = "scenarios", value_delimiter = ',', default_values_t = DEFAULT_SCENARIOS.map(String::from))]
    pub scenarios: Vec<String>,
}

/// `--driver a,b`: persona names or paths to persona files.
#[derive(Debug, Clone, Args)]
pub struct DriverArgs {
    /// Drivers, comma-separated: names in assets/drivers/, `all`, or paths to .toml files.
    #[arg(long = "driver", visible_alias = "drivers", value_delimiter = ',', default_values_t = PERSONA_NAMES.map(String::from))]
    pub drivers: Vec<String>,
}

impl DriverArgs {
    /// The names asked for, with `all` expanded to the five personas.
    #[must_use]
    pub fn names(&self) -> Vec<String> {
        let mut out = Vec::new();
        for d in &self.drivers {
            if d == "all" {
                out.extend(PERSONA_NAMES.iter().map(|s| (*s).to_owned()));
            } else {
                out.push(d.clone());
            }
        }
        out
    }
}

/// `--seed N`: the root seed of everything random in a command.
#[derive(Debug, Clone, Copy, Args)]
pub struct SeedArgs {
    /// Root seed; episode k of a run uses seed + k.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// `--out DIR`: where a command writes its results (default: a folder under runs/).
#[derive(Debug, Clone, Args)]
pub struct OutArgs {
    /// Output folder [default: runs/<command>].
    #[arg(long)]
    pub out: Option<PathBuf>,
}

impl OutArgs {
    /// The chosen folder, or `runs/<default_name>`.
    #[must_use]
    pub fn dir(&self, default_name: &str) -> PathBuf {
        self.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(default_name))
    }
}

/// Checks, before anything is written, that `dir` may take a command's
/// results without losing what is there: a folder that does not exist yet,
/// an empty one, or one whose every entry `own` takes for this command's
/// (its earlier results, or what a start cut short left), each name with
/// any `.tmp` suffix of a write cut short removed. `what` names the
/// command's results in the message.
///
/// # Errors
/// When `dir` is a file, cannot be listed, or holds anything else.
pub fn check_results_folder(dir: &Path, what: &str, own: impl Fn(&str) -> bool) -> anyhow::Result<()> {
    let entries = match std::fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(_) if !dir.exists() => return Ok(()),
        Err(_) if !dir.is_dir() => anyhow::bail!("{}: not a folder", dir.display()),
        Err(e) => anyhow::bail!("{}: {e}", dir.display()),
    };
    let mut other: Vec<String> = entries
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|name| !own(name.strip_suffix(".tmp").unwrap_or(name)))
        .collect();
    other.sort();
    if let Some(first) = other.first() {
        let more = match other.len() - 1 {
            0 => String::new(),
            n => format!(" and {n} more"),
        };
        anyhow::bail!(
            "{}: holds {first}{more}, which is not {what}: pass --out a new or empty folder (nothing there was changed)",
            dir.display()
        );
    }
    Ok(())
}

/// Takes `dir`'s `.lock` for a command that works in that folder for its
/// whole run (made first), so that a second invocation on the same folder
/// is refused instead of writing the same files at the same time.
///
/// # Errors
/// When another process holds it, or the folder cannot be made.
pub fn lock_folder(dir: &Path, command: &str) -> anyhow::Result<std::fs::File> {
    std::fs::create_dir_all(dir).map_err(|e| anyhow::anyhow!("{}: {e}", dir.display()))?;
    crate::dataset::store::try_lock_folder(dir)?.ok_or_else(|| {
        anyhow::anyhow!(
            "{}: another `una {command}` is running in this folder (it holds {}); wait for it to end or choose another --out",
            dir.display(),
            dir.join(".lock").display()
        )
    })
}

/// `--json`: print one JSON document on stdout instead of tables.
#[derive(Debug, Clone, Copy, Args)]
pub struct JsonArgs {
    /// Print one JSON document on stdout instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// `--device NAME`: where tensors are computed.
#[derive(Debug, Clone, Args)]
pub struct DeviceArgs {
    /// Compute device: cpu, or wgpu in a build with the `gpu` feature.
    #[arg(long, default_value = "cpu")]
    pub device: String,
}

impl DeviceArgs {
    /// The device.
    ///
    /// # Errors
    /// When the name is not a device this build supports.
    pub fn device(&self) -> anyhow::Result<burn::tensor::Device> {
        crate::train::device::parse_device(&self.device).map_err(anyhow::Error::msg)
    }
}
