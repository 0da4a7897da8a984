//! Ctrl-C (SIGINT) and SIGTERM while a run trains: the first asks the
//! training loop to stop after the step in progress, write a checkpoint and
//! end with an error that says how to resume (so nothing since the last
//! periodic checkpoint is lost); a second ends the process at once, with
//! exit status 130. Outside the loop the signals keep their default action.

use std::path::PathBuf;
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
        let flag = Arc::new(AtomicBool::new(false));
        let mut ids = Vec::new();
        for sig in [SIGINT, SIGTERM] {
            // The shutdown first: it ends the process only once the flag is
            // set, which the next handler does on the first signal.
            ids.push(signal_hook::flag::register_conditional_shutdown(sig, 130, Arc::clone(&flag))?);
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

/// Training stopped by a signal after writing a checkpoint at `step`.
#[derive(Debug, thiserror::Error)]
#[error("interrupted at step {step}: a checkpoint is written in {}; run the same command with --resume to continue", checkpoint.display())]
pub struct Interrupted {
    /// The step the checkpoint is at.
    pub step: u64,
    /// The checkpoint folder.
    pub checkpoint: PathBuf,
}
