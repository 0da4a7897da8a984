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

impl ScenarioArgs {
    /// The scenarios asked for, each once (a name repeated in the list
    /// would run or record its episodes twice over).
    #[must_use]
    pub fn names(&self) -> Vec<String> {
        once_each(self.scenarios.iter().cloned())
    }
}

/// `names` in their order, each kept at its first place only.
fn once_each(names: impl IntoIterator<Item = String>) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for n in names {
        if !out.contains(&n) {
            out.push(n);
        }
    }
    out
}

/// `--driver a,b`: persona names or paths to persona files.
#[derive(Debug, Clone, Args)]
pub struct DriverArgs {
    /// Drivers, comma-separated: names in assets/drivers/, `all`, or paths to .toml files.
    #[arg(long = "driver", visible_alias = "drivers", value_delimiter = ',', default_values_t = PERSONA_NAMES.map(String::from))]
    pub drivers: Vec<String>,
}

impl DriverArgs {
    /// The names asked for, with `all` expanded to the five personas, each
    /// once.
    #[must_use]
    pub fn names(&self) -> Vec<String> {
        once_each(
            self.drivers
                .iter()
                .flat_map(|d| if d == "all" { PERSONA_NAMES.iter().map(|s| (*s).to_owned()).collect() } else { vec![d.clone()] }),
        )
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
    /// Output folder (by default runs/COMMAND, the command's name).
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
/// any `.tmp` suffix of a write cut short removed. A `.lock` is every
/// command's own (the lock [`lock_folder`] leaves). `what` names the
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
        .filter(|name| name != ".lock" && !own(name.strip_suffix(".tmp").unwrap_or(name)))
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
    std::fs::create_dir_all(dir).map_err(|e| anyhow::anyhow!("{}: cannot create the output folder: {e}", dir.display()))?;
    crate::dataset::store::try_lock_folder(dir)?.ok_or_else(|| {
        anyhow::anyhow!(
            "{}: another `una {command}` is running in this folder (it holds {}); wait for it to end or choose another --out",
            dir.display(),
            dir.join(".lock").display()
        )
    })
}

/// A results folder held by [`hold_results_folder`] while a command
/// computes what it will write there. Dropped, it lets the folder go; a
/// folder made for the command and left with nothing but its `.lock` (the
/// command failed before writing anything) is removed with it.
#[derive(Debug)]
pub struct HeldFolder {
    dir: PathBuf,
    made: bool,
    _lock: std::fs::File,
}

impl Drop for HeldFolder {
    fn drop(&mut self) {
        if !self.made {
            return;
        }
        let only_lock =
            std::fs::read_dir(&self.dir).map(|entries| entries.filter_map(Result::ok).all(|e| e.file_name() == ".lock")).unwrap_or(false);
        if only_lock {
            // Still held while its file goes, so no other process took it.
            let _ = std::fs::remove_file(self.dir.join(".lock"));
            let _ = std::fs::remove_dir(&self.dir);
        }
    }
}

/// [`lock_folder`] for a command that computes for a while and then writes
/// its results into `dir` (`una eval`, `una sim`, `una fit-human`): a
/// second one into the same folder meanwhile is refused at its start,
/// instead of the two writing their files over each other's (a table of
/// one beside the per-step logs of the other).
///
/// # Errors
/// When another process holds it, or the folder cannot be made.
pub fn hold_results_folder(dir: &Path, command: &str) -> anyhow::Result<HeldFolder> {
    let made = !dir.exists();
    let lock = lock_folder(dir, command)?;
    Ok(HeldFolder { dir: dir.to_owned(), made, _lock: lock })
}

/// Checks a dataset of demonstrations given to a study in place of the
/// scripted drivers' recording (`--demos DIR` of `una pipeline` and `una
/// experiment`), before any stage runs: a dataset, holding an episode; a
/// note on stderr for each of `scenarios` it holds no episode of (the human
/// model is then fitted on its other scenarios). `what` names it in the
/// messages. Only reads it. Returns what it holds.
///
/// # Errors
/// When it is not a dataset, cannot be read, or holds no episode.
pub fn check_demos_dataset(what: &str, dir: &Path, scenarios: &[String]) -> anyhow::Result<crate::dataset::DatasetVersion> {
    anyhow::ensure!(dir.join("meta/info.json").is_file(), "{what} {}: not a dataset (no meta/info.json)", dir.display());
    let store = crate::dataset::Store::open_read(dir)?;
    anyhow::ensure!(!store.episodes().is_empty(), "{what} {}: holds no episode to fit the human model on", dir.display());
    for scenario in scenarios {
        if !store.episodes().iter().any(|e| &e.scenario == scenario) {
            eprintln!("note: {what} {} holds no episode of {scenario}; the human model is fitted on its other scenarios", dir.display());
        }
    }
    Ok(store.version())
}

/// A dataset folder named as the positional `DATASET` or as `--dataset
/// DIR`, as `una render` and `una script` name it (`una dataset`, `una
/// replay`).
#[derive(Debug, Clone, Args)]
pub struct DatasetPathArgs {
    /// The dataset folder.
    #[arg(value_name = "DATASET", required_unless_present = "dataset_option", conflicts_with = "dataset_option")]
    dataset: Option<PathBuf>,
    /// The dataset folder, named as `una render` and `una script` name it (the same as DATASET).
    #[arg(long = "dataset", id = "dataset_option", value_name = "DIR")]
    dataset_option: Option<PathBuf>,
}

impl DatasetPathArgs {
    /// The dataset folder, given either way.
    ///
    /// # Errors
    /// When neither was given (clap requires one, so only when built by hand).
    pub fn path(&self) -> anyhow::Result<&Path> {
        self.dataset.as_deref().or(self.dataset_option.as_deref()).ok_or_else(|| anyhow::anyhow!("a dataset folder is needed"))
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_driver_or_scenario_named_twice_is_taken_once() {
        let d = DriverArgs { drivers: ["steady", "all", "novice", "steady"].map(String::from).to_vec() };
        assert_eq!(d.names(), ["steady", "cautious", "sporty", "novice", "distracted"]);
        let s = ScenarioArgs { scenarios: ["t2-curve", "t1-straight", "t2-curve"].map(String::from).to_vec() };
        assert_eq!(s.names(), ["t2-curve", "t1-straight"]);
    }
}
