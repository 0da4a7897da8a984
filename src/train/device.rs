//! The one place the compute device is chosen. The default is burn's `flex`,
//! the fastest CPU backend measured on the project's machines (see
//! `docs/benchmarks.md`), with autodiff for training.

use burn::tensor::Device;

/// The training device: `flex` (CPU) with autodiff.
#[must_use]
pub fn training_device() -> Device {
    Device::flex().autodiff()
}

/// Parses a `--device` name.
///
/// # Errors
/// When the name is not a device this build supports.
pub fn parse_device(name: &str) -> Result<Device, String> {
    match name {
        "cpu" | "flex" => Ok(training_device()),
        other => Err(format!("unknown device '{other}' (this build supports: cpu)")),
    }
}
