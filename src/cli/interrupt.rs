//! Ctrl-C (SIGINT) and SIGTERM while a run trains: the first asks the
//! training loop to stop after the step in progress, write a checkpoint and
//! end with an error that says how to resume (so nothing since the last
//! periodic checkpoint is lost); a second ends the process at once, with
//! exit status 130. Outside the loop the signals keep their default action.
//!
//! `una experiment` arms the same handlers around its grid and passes the
//! request on to its runs (SIGTERM), which then only ever checkpoint: a
//! second signal ends the experiment, and its runs end with it (they are
//! tied to it, [`super::experiment::PARENT_ENV`]), so that a run is never
//! killed halfway through the checkpoint the first signal asked for.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use signal_hook::SigId;
use signal_hook::consts::{SIGINT, SIGTERM};

/// The handlers while armed; dropping it restores the default action.
#[derive(Debug)]
pub struct Interrupt {
    flag: Arc<AtomicBool>,
    ids: Vec<SigId>,
}

impl Interrupt {
    /// Catches SIGINT and SIGTERM until dropped.
    ///
    /// # Errors
    /// When a handler cannot be installed.
    pub fn arm() -> std::io::Result<Self> {
        Self::arm_on(Arc::new(AtomicBool::new(false)))
    }

    /// Catches SIGINT and SIGTERM until dropped, setting `flag` on the
    /// first. A process started by `una experiment` leaves the second
    /// signal to the experiment (see the module's note).
    ///
    /// # Errors
    /// When a handler cannot be installed.
    pub fn arm_on(flag: Arc<AtomicBool>) -> std::io::Result<Self> {
        let under_experiment = std::env::var_os(super::experiment::PARENT_ENV).is_some();
        let mut ids = Vec::new();
        for sig in [SIGINT, SIGTERM] {
            // The shutdown first: it ends the process only once the flag is
            // set, which the next handler does on the first signal.
            if !under_experiment {
                ids.push(signal_hook::flag::register_conditional_shutdown(sig, 130, Arc::clone(&flag))?);
            }
            ids.push(signal_hook::flag::register(sig, Arc::clone(&flag))?);
        }
        Ok(Self { flag, ids })
    }

    /// Whether a signal has asked to stop.
    #[must_use]
    pub fn requested(&self) -> bool {
        self.flag.load(Ordering::SeqCst)
    }
}

impl Drop for Interrupt {
    fn drop(&mut self) {
        for id in self.ids.drain(..) {
            signal_hook::low_level::unregister(id);
        }
    }
}

/// Runs `f` with the handlers armed on `flag` ([`Interrupt::arm_on`]): the
/// app's windows.
///
/// # Errors
/// When a handler cannot be installed.
#[cfg(feature = "app")]
pub fn armed<T>(flag: &Arc<AtomicBool>, f: impl FnOnce() -> T) -> std::io::Result<T> {
    let _armed = Interrupt::arm_on(Arc::clone(flag))?;
    Ok(f())
}

/// What [`Interrupted`] advises, after its `; ` and before the run's folder
/// (a caller that resumes by itself, such as `una experiment`, leaves it out).
pub const RESUME_ADVICE: &str = "continue it with: una train --resume --out";

/// Training stopped by a signal after writing a checkpoint at `step`.
#[derive(Debug, thiserror::Error)]
#[error("interrupted at step {step}: a checkpoint is written in {}; {RESUME_ADVICE} {}", checkpoint.display(), shell_word(run))]
pub struct Interrupted {
    /// The step the checkpoint is at.
    pub step: u64,
    /// The run's folder.
    pub run: PathBuf,
    /// The checkpoint folder.
    pub checkpoint: PathBuf,
}

/// `path` as one word of a shell command: as it is, or in single quotes
/// where it holds anything but letters, digits and `/._-+,:@%=`.
fn shell_word(path: &Path) -> String {
    let s = path.display().to_string();
    if !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || "/._-+,:@%=".contains(c)) {
        s
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_advice_names_the_run_as_one_shell_word() {
        let e = |run: &str| Interrupted { step: 7, run: run.into(), checkpoint: Path::new(run).join("checkpoint") }.to_string();
        assert_eq!(
            e("runs/sac-t1-straight-s1"),
            "interrupted at step 7: a checkpoint is written in runs/sac-t1-straight-s1/checkpoint; \
             continue it with: una train --resume --out runs/sac-t1-straight-s1"
        );
        assert!(e("my runs/a").ends_with("--out 'my runs/a'"), "{}", e("my runs/a"));
        assert!(e("it's").ends_with(r"--out 'it'\''s'"), "{}", e("it's"));
    }
}
