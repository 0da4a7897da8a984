//! Learning: every method of the paper on burn. This is the only layer that
//! uses burn; the device is chosen in [`device`].
//!
//! - [`mixture`]: the densities of shared control (mixture, human Gaussian,
//!   their product, σ_h) on tensors;
//! - [`nets`]: actor, critics, temperatures;
//! - [`method`]: the methods' names and settings;
//! - [`losses`]: SAC's and UNA-SAC's losses as pure functions, by equation;
//! - [`estimator`]: the return-variance estimators, σ_h and `V̄_h`;
//! - [`trust`]: quality-aware arbitration (trust), an opt-in on σ_h;
//! - [`agent`]: one agent for every method (acting, the update's schedule),
//!   and in [`agent::methods`] what each method changes in the SAC core, one
//!   module each;
//! - `threads`, `ops`: the update's helper thread, small tensor helpers;
//! - [`replay`], [`trainer`] (with its [`trainer::checkpoint`]): the training run;
//! - [`rollout`]: one evaluation episode (training-time evaluation, `una eval`);
//! - [`human`]: the learned human model π_φ;
//! - [`sizes`]: the network sizes a run or a model file may ask for.

pub mod agent;
pub mod codrive;
pub mod device;
pub mod estimator;
pub mod human;
pub mod losses;
pub mod method;
pub mod mixture;
pub mod nets;
mod ops;
pub mod replay;
pub mod rollout;
pub mod sac;
pub mod safetensors;
pub mod sizes;
mod threads;
pub mod trainer;
pub mod trust;

pub use agent::{ActOptions, Acted, Agent, AgentFileError, HumanSource};
pub use method::{METHODS, Method, NameError, SharedControlConfig, Uncertainty};
pub use replay::{Batch, ReplayBuffer, ReplayFileError};
pub use sac::{SacConfig, UpdateError, UpdateStats};

/// The fingerprint of the driving task a run trains on: observation layout
/// and task (checkpoints refuse to load into another).
#[must_use]
pub fn driving_fingerprint(task: &crate::sim::Task) -> String {
    format!("driving:{}:obs-{:016x}:task-{:016x}", task.scenario.name, crate::env::observation_layout_hash(), task.fingerprint())
}

/// How a background trainer (`una codrive`'s, `una bench input`'s) is
/// scheduled: `UNA_TRAINER_SCHED=idle|normal`, by default `idle`. On Linux
/// `idle` is the `SCHED_IDLE` policy: the trainer's threads run on the CPU
/// time that nothing else wants, and the control loop, the window and the
/// software rasteriser's threads take a core from them the moment they wake
/// (a nice value only shares it out in proportion). Measured on lavapipe
/// (`docs/benchmarks.md`, "The app"): with the window's frame-rate cap it
/// takes a co-driving session's frames over 33 ms from 3–30% to 0–2.4%, and
/// leaves a co-driving session fewer gradient updates when the machine is
/// busy (the co-driver acts at normal priority and does not wait for them:
/// [`trainer::Trainer::update_in_background`]).
#[must_use]
pub fn background_idle() -> bool {
    std::env::var("UNA_TRAINER_SCHED").map_or(true, |v| v.trim() != "normal")
}

/// The nice increment of background trainers under `UNA_TRAINER_SCHED=normal`:
/// `UNA_TRAINER_NICE=0…19`, by default 0. Measured on lavapipe
/// (`docs/benchmarks.md`, "The app"): +10 barely shortens the window's frames
/// but makes the co-driver's actions up to three times later.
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

/// How [`run_in_background`] left the calling thread.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Background {
    /// `SCHED_IDLE` (Linux).
    Idle,
    /// The normal policy at this nice value.
    Nice(i32),
    /// Unchanged: the platform has no per-thread priority, or refused.
    Unchanged,
}

/// Moves the calling thread into the background as [`background_idle`] and
/// [`background_nice`] say. Threads it starts afterwards inherit it (the
/// agent's update helper is started by its first update for that reason).
pub fn run_in_background() -> Background {
    if background_idle() && set_idle_policy() {
        return Background::Idle;
    }
    lower_thread_priority(background_nice()).map_or(Background::Unchanged, Background::Nice)
}

/// Runs `f` on a thread of its own moved into the background
/// ([`run_in_background`]) and waits for it: heavy work of a thread that
/// must itself stay at normal priority (a co-driving trainer's thread acts
/// on time; its human-model updates and evaluations run here). A panic in
/// `f` goes on in the caller.
///
/// # Errors
/// When no thread can be started.
pub fn in_background<T: Send>(f: impl FnOnce() -> T + Send) -> std::io::Result<T> {
    std::thread::scope(|s| {
        let h = std::thread::Builder::new().name("una-background".into()).spawn_scoped(s, || {
            let _ = run_in_background();
            f()
        })?;
        Ok(h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
    })
}

/// Puts the calling thread under the `SCHED_IDLE` policy (Linux; it cannot
/// come back without privileges, so only a thread that stays in the
/// background calls this). Returns whether the thread is now under it.
pub fn set_idle_policy() -> bool {
    #[cfg(target_os = "linux")]
    {
        use thread_priority::{NormalThreadSchedulePolicy, ThreadPriority, ThreadSchedulePolicy, unix};
        let idle = ThreadSchedulePolicy::Normal(NormalThreadSchedulePolicy::Idle);
        // The crate then resets the nice value to 0, which fails (and does not
        // matter) for a thread that already runs at a higher one: the policy
        // read back is what counts.
        let _ = unix::set_thread_priority_and_policy(unix::thread_native_id(), ThreadPriority::Min, idle);
        unix::thread_schedule_policy().is_ok_and(|p| p == idle)
    }
    #[cfg(not(target_os = "linux"))]
    {
        false
    }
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
    fn an_idle_thread_and_the_threads_it_starts_run_under_sched_idle_and_its_parent_does_not() {
        use thread_priority::{NormalThreadSchedulePolicy, ThreadSchedulePolicy, unix};
        let idle = ThreadSchedulePolicy::Normal(NormalThreadSchedulePolicy::Idle);
        let parent = unix::thread_schedule_policy().ok();
        let (set, own, child) = std::thread::spawn(|| {
            let set = super::set_idle_policy();
            let own = unix::thread_schedule_policy().ok();
            let child = std::thread::spawn(|| unix::thread_schedule_policy().ok()).join().ok().flatten();
            (set, own, child)
        })
        .join()
        .unwrap_or_default();
        assert!(set, "SCHED_IDLE was refused");
        assert_eq!(own, Some(idle));
        assert_eq!(child, Some(idle), "a thread started by an idle thread inherits the policy");
        assert_eq!(unix::thread_schedule_policy().ok(), parent, "the calling thread's policy is untouched");
        assert_ne!(parent, Some(idle));
    }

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
