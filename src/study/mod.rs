//! Studies made of many `una` runs: the paper's experiment grid and its
//! report, and the settings of `una pipeline`.
//!
//! - [`grid`]: runs every run of an experiment file as its own `una train`
//!   and `una eval` processes, `jobs` at once. Finished runs are skipped,
//!   half-trained ones resume from their checkpoint, broken ones start
//!   over, so an interrupted experiment picks up where it stopped.
//! - [`timeline`]: the grid's `timeline.jsonl`, its running time (time
//!   stopped left out) and its ETA.
//! - [`slurm`]: the same grid as a Slurm job array.
//! - [`report`]: every figure, `report.md` and `claims.json` from finished
//!   run folders.
//! - [`pipeline`]: what a `una pipeline` folder was made with, and its
//!   comparison and figures.
//!
//! The command line (`una experiment`, `una pipeline`) parses and checks
//! the arguments, holds the folder's lock, catches the signals, runs the
//! pipeline's stages and prints; the grid, its record of time, its report
//! and the pipeline's settings are here.

pub mod grid;
pub mod pipeline;
pub mod report;
pub mod slurm;
pub mod timeline;

use std::path::{Path, PathBuf};

pub use grid::{Grid, GridEnd, Stopped};

/// How `una experiment` tells its `una train`, `una eval`, `una record` and
/// `una fit-human` processes its process id: a child started with it dies
/// with the experiment ([`die_with_experiment`]) — killed, crashed or
/// stopped — instead of training on unseen while a re-run of the experiment
/// starts the same run in the same folder.
pub const PARENT_ENV: &str = "UNA_EXPERIMENT_PID";

/// What an interrupted `una train` advises, after its `; ` and before the
/// run's folder. The grid resumes its runs by itself and leaves it out of
/// what it reports.
pub const RESUME_ADVICE: &str = "continue it with: una train --resume --out";

/// Why a study could not go on.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// A file, folder or process could not be used; `what` names it.
    #[error("{what}: {message}")]
    Io {
        /// The file or folder, or what was being done with it.
        what: String,
        /// The operating system's error.
        message: String,
    },
    /// A run's files could not be written.
    #[error(transparent)]
    Dataset(#[from] crate::dataset::DatasetError),
    /// A record could not be encoded.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
    /// Ctrl-C or SIGTERM stopped a step, or kept it from starting.
    #[error(transparent)]
    Stopped(#[from] Stopped),
    /// A `una` child process ended with an error.
    #[error("{what} failed ({status}): {last} (log: {})", log.display())]
    Failed {
        /// What it was doing.
        what: String,
        /// How it ended.
        status: std::process::ExitStatus,
        /// The last line of its log.
        last: String,
        /// Its log.
        log: PathBuf,
    },
    /// No run under a folder has finished.
    #[error("{0}: no finished runs (no done.json) to report on")]
    NoRuns(PathBuf),
    /// A finished run's folder could not be read.
    #[error(transparent)]
    Run(#[from] crate::eval::runs::RunReadError),
    /// A figure could not be drawn or written.
    #[error(transparent)]
    Figure(#[from] crate::eval::figures::FigureError),
    /// [`PARENT_ENV`] holds no process id.
    #[error("{PARENT_ENV}={0} is not a process id")]
    NotAProcessId(String),
    /// The experiment that started this process has ended.
    #[error("the experiment that started this process (process {0}, {PARENT_ENV}) has ended: not starting")]
    ExperimentEnded(i32),
    /// A run's checkpoint cannot be read.
    #[error("{message} (remove {} to train it afresh)", run.display())]
    Checkpoint {
        /// The run's folder.
        run: PathBuf,
        /// Why.
        message: String,
    },
    /// A folder holds what another study made.
    #[error("{0}")]
    OtherStudy(String),
}

/// The [`StudyError::Io`] of an error on `path`.
pub(crate) fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StudyError + '_ {
    move |e| StudyError::Io { what: path.display().to_string(), message: e.to_string() }
}

/// The [`StudyError::Io`] of an error while doing `what`.
pub(crate) fn io_doing(what: String) -> impl FnOnce(std::io::Error) -> StudyError {
    move |e| StudyError::Io { what, message: e.to_string() }
}

/// Ties this process to the experiment named by [`PARENT_ENV`], if any: on
/// Linux the kernel kills it when that process ends (the parent-death
/// signal), and a process whose experiment has already ended does not start.
///
/// # Errors
/// A [`PARENT_ENV`] that is not a process id, or names a process that is
/// not this one's parent (the experiment ended before the child started).
pub fn die_with_experiment() -> Result<(), StudyError> {
    let Some(value) = std::env::var_os(PARENT_ENV) else { return Ok(()) };
    let pid: i32 = value
        .to_str()
        .and_then(|v| v.trim().parse().ok())
        .filter(|p| *p > 0)
        .ok_or_else(|| StudyError::NotAProcessId(format!("{value:?}")))?;
    #[cfg(target_os = "linux")]
    {
        rustix::process::set_parent_process_death_signal(Some(rustix::process::Signal::Kill))
            .map_err(std::io::Error::from)
            .map_err(io_doing(format!("{PARENT_ENV}: cannot ask to end with the experiment (process {pid})")))?;
        // After the signal is set, so that an experiment ending in between is seen.
        let parent = rustix::process::getppid().map(|p| p.as_raw_nonzero().get());
        if parent != Some(pid) {
            return Err(StudyError::ExperimentEnded(pid));
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = pid;
    Ok(())
}
