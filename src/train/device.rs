//! The one place the compute device is chosen. The default is burn's `flex`,
//! the fastest CPU backend measured on the project's machines (see
//! `docs/benchmarks.md`), with autodiff for training. A build with the `gpu`
//! feature also offers burn's `wgpu` backend (Vulkan, Metal or DirectX 12:
//! `--device wgpu`), for machines with a GPU.

use std::sync::{Mutex, PoisonError};

use burn::module::{Module, ModuleVisitor, Param};
use burn::tensor::{Device, Tensor};

/// Held while a network's parameters are drawn (see [`seeded`]).
static INIT: Mutex<()> = Mutex::new(());

/// Seeds the device's random generator with `seed` and runs `init` (which
/// creates networks, whose parameters burn draws from that generator: the
/// layers of `train::nets` are [`materialize`]d as they are built) while no
/// other thread of the process can draw from it.
///
/// burn's generator is one per process: two threads that seed it and build
/// their networks at the same moment (two tests, an app's trainer beside its
/// human model) would interleave their draws and start from parameters that
/// differ from run to run.
pub fn seeded<T>(device: &Device, seed: u64, init: impl FnOnce() -> T) -> T {
    let _drawing = INIT.lock().unwrap_or_else(PoisonError::into_inner);
    device.seed(seed);
    init()
}

/// Draws `module`'s parameters now. burn initialises a parameter lazily, on
/// its first use, which for a network built inside [`seeded`] would be after
/// the generator has been handed on.
pub fn materialize<M: Module>(module: M) -> M {
    struct Draw;
    impl ModuleVisitor for Draw {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            drop(param.val());
        }
    }
    module.visit(&mut Draw);
    module
}

/// The devices `--device` accepts in this build.
#[cfg(feature = "gpu")]
pub const DEVICES: &str = "cpu, wgpu";
/// The devices `--device` accepts in this build.
#[cfg(not(feature = "gpu"))]
pub const DEVICES: &str = "cpu";

/// The training device: `flex` (CPU) with autodiff.
#[must_use]
pub fn training_device() -> Device {
    Device::flex().autodiff()
}

/// Why a `--device` cannot be trained on.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DeviceError {
    /// Not a device name.
    #[error("unknown device '{0}' (this build supports: {DEVICES})")]
    Unknown(String),
    /// The adapter's first tensor came out wrong.
    #[error("device 'wgpu': the adapter computed a wrong test value")]
    WrongValue,
    /// The device panicked on its first tensor (no adapter, say).
    #[error("device 'wgpu' did not start: {0}")]
    DidNotStart(String),
    /// This build has no GPU backend.
    #[error("device 'wgpu' needs a build with the `gpu` feature (cargo build --release --features gpu)")]
    NoGpuFeature,
}

/// Parses a `--device` name.
///
/// # Errors
/// When the name is not a device this build supports, or (`wgpu`) when no
/// adapter comes up.
pub fn parse_device(name: &str) -> Result<Device, DeviceError> {
    match name {
        "cpu" | "flex" => Ok(training_device()),
        "wgpu" | "gpu" => gpu_device(),
        other => Err(DeviceError::Unknown(other.to_owned())),
    }
}

/// burn's `wgpu` device on the best adapter wgpu finds (a high-power GPU
/// first; `CUBECL_WGPU_DEFAULT_DEVICE` overrides it), with autodiff. The
/// device starts lazily and panics where no adapter exists, so a first
/// tensor is made here, under a quiet panic hook, to turn that into an error.
#[cfg(feature = "gpu")]
fn gpu_device() -> Result<Device, DeviceError> {
    let device = Device::wgpu(burn::tensor::DeviceKind::DefaultDevice).autodiff();
    let probe = device.clone();
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let ok = std::panic::catch_unwind(move || {
        let t = burn::tensor::Tensor::<1>::from_floats([1.0f32, 2.0], &probe).mul_scalar(2.0);
        t.into_data().try_to_vec::<f32>().ok()
    });
    std::panic::set_hook(hook);
    match ok {
        Ok(Some(v)) if v == [2.0, 4.0] => Ok(device),
        Ok(_) => Err(DeviceError::WrongValue),
        Err(e) => {
            let why = e
                .downcast_ref::<String>()
                .map(String::as_str)
                .or_else(|| e.downcast_ref::<&str>().copied())
                .unwrap_or("no adapter")
                .lines()
                .next()
                .unwrap_or("no adapter")
                .to_owned();
            Err(DeviceError::DidNotStart(why))
        }
    }
}

#[cfg(not(feature = "gpu"))]
fn gpu_device() -> Result<Device, DeviceError> {
    Err(DeviceError::NoGpuFeature)
}

#[cfg(test)]
mod tests {
    #[test]
    fn an_unknown_device_is_refused_with_the_names_this_build_knows() {
        let e = super::parse_device("tpu").err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("'tpu'") && e.contains(super::DEVICES), "{e}");
    }

    #[cfg(not(feature = "gpu"))]
    #[test]
    fn wgpu_without_the_gpu_feature_says_how_to_build_it() {
        let e = super::parse_device("wgpu").err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("--features gpu"), "{e}");
    }
}
