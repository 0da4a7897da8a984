//! Learning: every method of the paper on burn. This is the only layer that
//! uses burn; the device is chosen in [`device`].
//!
//! - [`mixture`]: the densities of shared control (mixture, human Gaussian,
//!   their product, σ_h) on tensors;
//! - [`nets`]: actor, critics, temperatures;
//! - [`method`]: the methods and their settings;
//! - [`agent`]: one agent for every method (acting and updates);
//! - [`replay`], [`trainer`], [`checkpoint`]: the training run;
//! - [`rollout`]: one evaluation episode (training-time evaluation, `una eval`);
//! - [`human`]: the learned human model π_φ.

pub mod agent;
pub mod checkpoint;
pub mod codrive;
pub mod device;
pub mod human;
pub mod method;
pub mod mixture;
pub mod nets;
pub mod replay;
pub mod rollout;
pub mod sac;
pub mod trainer;

pub use agent::{ActOptions, Acted, Agent, HumanSource};
pub use method::{METHODS, Method, SharedControlConfig, Uncertainty};
pub use replay::{Batch, ReplayBuffer};
pub use sac::{SacConfig, UpdateError, UpdateStats};

/// The fingerprint of the driving task a run trains on: observation layout
/// and task (checkpoints refuse to load into another).
#[must_use]
pub fn driving_fingerprint(task: &crate::sim::Task) -> String {
    format!("driving:{}:obs-{:016x}:task-{:016x}", task.scenario.name, crate::env::observation_layout_hash(), task.fingerprint())
}

/// The nice increment of background trainers (`una codrive`'s, `una bench
/// input`'s): `UNA_TRAINER_NICE=0…19`, by default 0. Measured on lavapipe
/// (`docs/benchmarks.md`, "The app"): +10 barely shortens the window's frames
/// but makes the co-driver's actions up to three times later, so the trainer
/// keeps an equal share unless asked.
#[must_use]
pub fn background_nice() -> i32 {
    std::env::var("UNA_TRAINER_NICE").ok().and_then(|v| v.trim().parse::<i32>().ok()).map_or(0, |n| n.clamp(0, 19))
}

/// Threads of a background trainer's updates (`una codrive`'s, `una bench
/// input`'s): `UNA_TRAINER_THREADS=1|2`, by default 2 (see
/// [`agent::Agent::set_update_threads`]; measured in `docs/benchmarks.md`,
/// "The app").
#[must_use]
pub fn background_update_threads() -> usize {
    std::env::var("UNA_TRAINER_THREADS").ok().and_then(|v| v.trim().parse::<usize>().ok()).map_or(2, |n| n.clamp(1, 2))
}

/// Lowers the calling thread's scheduling priority by [`background_nice`].
pub fn run_in_background() -> Option<i32> {
    lower_thread_priority(background_nice())
}

/// Lowers the calling thread's scheduling priority by `by` nice levels
/// (capped at 19; on Linux a thread has its own nice value): a trainer in a
/// worker thread then takes only the CPU that the real-time control loop and
/// the window leave it. Returns the thread's new nice value, or `None` where
/// the platform has no per-thread priority or refuses.
pub fn lower_thread_priority(by: i32) -> Option<i32> {
    #[cfg(target_os = "linux")]
    {
        let tid = rustix::thread::gettid();
        let now = rustix::process::getpriority_process(Some(tid)).ok()?;
        let want = (now + by.max(0)).min(19);
        rustix::process::setpriority_process(Some(tid), want).ok()?;
        Some(want)
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = by;
        None
    }
}

#[cfg(test)]
mod tests {
    #[cfg(target_os = "linux")]
    #[test]
    fn a_background_thread_runs_at_a_lower_priority_than_its_parent() {
        let parent = rustix::process::getpriority_process(Some(rustix::thread::gettid())).unwrap_or(0);
        let (set, read) = std::thread::spawn(|| {
            let set = super::lower_thread_priority(5);
            (set, rustix::process::getpriority_process(Some(rustix::thread::gettid())).ok())
        })
        .join()
        .unwrap_or_default();
        assert_eq!(set, Some((parent + 5).min(19)));
        assert_eq!(read, set, "the thread's own nice value changed");
        let after = rustix::process::getpriority_process(Some(rustix::thread::gettid())).unwrap_or(0);
        assert_eq!(after, parent, "the calling thread's priority is untouched");
    }
}
