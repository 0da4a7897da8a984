//! Signals. Ctrl-C (SIGINT) and SIGTERM while a run trains: the first asks the
//! training loop to stop after the step in progress, write a checkpoint and
//! end with an error that says how to resume (so nothing since the last
//! periodic checkpoint is lost); a second ends the process at once, with
//! exit status 130. Outside the loop the signals keep their default action.
//!
//! `una experiment` arms the same handlers around its grid and passes the
//! request on to its runs (SIGTERM), which then only ever checkpoint: a
//! second signal ends the experiment, and its runs end with it (they are
//! tied to it, [`PARENT_ENV`]), so that a run is never
//! killed halfway through the checkpoint the first signal asked for, nor
//! after it, before it has said where the checkpoint is.
//!
//! Once a handler has been installed it stays installed (signal-hook cannot
//! give a signal its default action back), so each signal also gets, on the
//! first arming, an action that runs the default action (ending the
//! process) whenever nothing is armed: `una pipeline`'s stages after a
//! training or a recording (fitting, evaluating) still end on Ctrl-C or
//! SIGTERM. A signal the process started with ignored (a background job of
//! a non-interactive shell) stays ignored outside the loops.
//!
//! SIGPIPE: see [`end_quietly_on_closed_pipe`].

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

use crate::study::{PARENT_ENV, RESUME_ADVICE};

use signal_hook::SigId;
use signal_hook::consts::{SIGINT, SIGTERM};

/// The handlers while armed; dropping it restores the default action.
#[derive(Debug)]
pub struct Interrupt {
    flag: Arc<AtomicBool>,
    ids: Vec<SigId>,
    under_experiment: bool,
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
        let mut armed = ARMED.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        default_while_disarmed()?;
        *armed += 1;
        disarmed().store(false, Ordering::SeqCst);
        let under_experiment = std::env::var_os(PARENT_ENV).is_some();
        let mut ids = Vec::new();
        for sig in [SIGINT, SIGTERM] {
            // The shutdown first: it ends the process only once the flag is
            // set, which the next handler does on the first signal.
            if !under_experiment {
                ids.push(signal_hook::flag::register_conditional_shutdown(sig, 130, Arc::clone(&flag))?);
            }
            ids.push(signal_hook::flag::register(sig, Arc::clone(&flag))?);
        }
        Ok(Self { flag, ids, under_experiment })
    }

    /// Whether a signal has asked to stop.
    #[must_use]
    pub fn requested(&self) -> bool {
        self.flag.load(Ordering::SeqCst)
    }
}

impl Drop for Interrupt {
    fn drop(&mut self) {
        let mut armed = ARMED.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        *armed = armed.saturating_sub(1);
        // A run of an experiment that was asked to stop is on its way out
        // with its checkpoint written: the experiment passes the request
        // on as well, and that repeat must not kill the run before it has
        // said so (its last line is what the experiment reports).
        let leaving = self.under_experiment && self.flag.load(Ordering::SeqCst);
        if *armed == 0 && !leaving {
            // Before the actions go: a signal meanwhile ends the process
            // rather than being lost.
            disarmed().store(true, Ordering::SeqCst);
        }
        for id in self.ids.drain(..) {
            signal_hook::low_level::unregister(id);
        }
    }
}

/// How many [`Interrupt`]s are armed in this process.
static ARMED: Mutex<usize> = Mutex::new(0);

/// Whether none is: then a signal takes its default action.
fn disarmed() -> &'static Arc<AtomicBool> {
    static DISARMED: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    DISARMED.get_or_init(|| Arc::new(AtomicBool::new(true)))
}

/// Installs, once per process and before any other action, the action of
/// SIGINT and SIGTERM that runs the default action while nothing is armed
/// (for each signal the process did not start with ignored).
fn default_while_disarmed() -> std::io::Result<()> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    let done = DONE.get_or_init(|| {
        let ignored = ignored_at_start();
        for sig in [SIGINT, SIGTERM].into_iter().filter(|s| !ignored.contains(s)) {
            signal_hook::flag::register_conditional_default(sig, Arc::clone(disarmed())).map_err(|e| e.to_string())?;
        }
        Ok(())
    });
    done.clone().map_err(std::io::Error::other)
}

/// Which of SIGINT and SIGTERM this process ignores now (its `SigIgn` mask
/// in `/proc/self/status`; none where that cannot be read).
fn ignored_at_start() -> Vec<i32> {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let mask = status.lines().find_map(|l| l.strip_prefix("SigIgn:")).and_then(|m| u64::from_str_radix(m.trim(), 16).ok()).unwrap_or(0);
    [SIGINT, SIGTERM].into_iter().filter(|s| mask >> (s - 1) & 1 == 1).collect()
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

/// Makes a closed standard output or error (`una sim | head`) end the
/// process quietly, as SIGPIPE's default action does for any Unix tool,
/// instead of a panic at the next print: Rust starts programs with SIGPIPE
/// ignored, so a write to a closed pipe fails instead. For the commands
/// without a window (the app's display connection keeps SIGPIPE ignored,
/// as its libraries expect).
///
/// # Errors
/// When the handler cannot be installed.
pub fn end_quietly_on_closed_pipe() -> std::io::Result<()> {
    signal_hook::flag::register_conditional_default(signal_hook::consts::SIGPIPE, Arc::new(AtomicBool::new(true))).map(|_| ())
}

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
