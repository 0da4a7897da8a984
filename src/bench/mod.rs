//! The measurements behind `una bench`: the simulator's step rate
//! ([`sim`]), the recorder's cost in the control loop ([`record`]), SAC's
//! update rate against PyTorch's and the training loop's ([`update`]),
//! every method's training cost against `sac` ([`methods`]), the live
//! loop's wheel-to-physics latency ([`input`]) and the renderer's frame
//! time (`render`, feature `render`). Each measures a baseline in the same
//! run and returns rows that serialise to JSON; the command line checks
//! the arguments and prints. No test times anything: `docs/benchmarks.md`
//! keeps the results.

pub mod input;
pub mod methods;
pub mod record;
#[cfg(feature = "render")]
pub mod render;
pub mod sim;
pub mod update;

/// The median of a benchmark's repetitions (the upper one of an even
/// count; NaN when there are none).
#[must_use]
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Why a benchmark could not run.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// A scratch file or folder could not be written; `what` names it.
    #[error("{what}: {message}")]
    Io {
        /// The file or folder, or what was being done with it.
        what: String,
        /// The operating system's error.
        message: String,
    },
    /// A task or wheel profile could not be loaded.
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// The scratch dataset could not be written.
    #[error(transparent)]
    Dataset(#[from] crate::dataset::DatasetError),
    /// The dataset's features could not be made for the task.
    #[error(transparent)]
    Spec(#[from] crate::session::SpecError),
    /// The live session failed.
    #[error(transparent)]
    Session(#[from] crate::session::SessionError),
    /// A gradient update failed.
    #[error(transparent)]
    Update(#[from] crate::train::UpdateError),
    /// The training run failed.
    #[error(transparent)]
    Train(#[from] crate::train::trainer::TrainError),
    /// The training thread beside the live loop failed or panicked.
    #[error("the training thread {0}")]
    Trainer(String),
    /// The renderer failed.
    #[cfg(feature = "render")]
    #[error(transparent)]
    Render(#[from] crate::render::RenderError),
}

/// The [`BenchError::Io`] of an error on `path`.
pub(crate) fn io(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> BenchError + '_ {
    move |e| BenchError::Io { what: path.display().to_string(), message: e.to_string() }
}
