//! Argument groups shared by every subcommand, so that `--scenario`,
//! `--driver`, `--seed`, `--out` and `--json` mean the same everywhere.

use std::path::PathBuf;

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
