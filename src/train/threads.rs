//! The two threads of an update: the update's own and a helper that runs
//! its jobs in order beside it ([`Helper`]), the queue between them
//! ([`Jobs`]) and the results it hands back ([`Pending`]). Nothing here
//! knows about networks; the update's schedule is in `agent/update.rs`.

/// A piece of an update for the helper thread; it sends its own result.
pub(super) type Job = Box<dyn FnOnce() + Send>;

/// Where an update's jobs run: on the helper thread when there is one,
/// else at once on the calling thread.
pub(super) struct Jobs(pub(super) Option<std::sync::mpsc::Sender<Job>>);

impl Jobs {
    pub(super) fn run(&self, job: Job) {
        match &self.0 {
            Some(tx) => {
                if let Err(std::sync::mpsc::SendError(job)) = tx.send(job) {
                    job();
                }
            }
            None => job(),
        }
    }

    /// Runs `f` as a job; [`Pending::wait_or`] gives its result.
    pub(super) fn spawn<T: Send + 'static>(&self, f: impl FnOnce() -> T + Send + 'static) -> Pending<T> {
        let (tx, rx) = std::sync::mpsc::channel();
        self.run(Box::new(move || {
            let _ = tx.send(f());
        }));
        Pending(rx)
    }
}

/// The thread that runs an update's jobs in order, beside the updating
/// thread. Started by the agent's first update (so that it shares that
/// thread's priority), kept for the agent's life, stopped when the agent is
/// dropped. A job's panic is resumed on the updating thread.
pub(super) struct Helper {
    tx: Option<std::sync::mpsc::Sender<Job>>,
    panic: std::sync::Arc<std::sync::Mutex<Option<Box<dyn std::any::Any + Send>>>>,
    /// Nanoseconds spent running jobs (not waiting for them), for
    /// [`super::agent::Agent::update_clock`].
    pub(super) busy_ns: std::sync::Arc<std::sync::atomic::AtomicU64>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Helper {
    pub(super) fn start() -> std::io::Result<Self> {
        let (tx, rx) = std::sync::mpsc::channel::<Job>();
        let panic = std::sync::Arc::new(std::sync::Mutex::new(None));
        let slot = std::sync::Arc::clone(&panic);
        let busy_ns = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
        let busy = std::sync::Arc::clone(&busy_ns);
        let thread = std::thread::Builder::new().name("una-update".into()).spawn(move || {
            while let Some(job) = recv_spinning(&rx) {
                let start = std::time::Instant::now();
                let ran = std::panic::catch_unwind(std::panic::AssertUnwindSafe(job));
                busy.fetch_add(nanos(start.elapsed()), std::sync::atomic::Ordering::Relaxed);
                if let Err(payload) = ran
                    && let Ok(mut s) = slot.lock()
                {
                    s.get_or_insert(payload);
                }
            }
        })?;
        Ok(Self { tx: Some(tx), panic, busy_ns, thread: Some(thread) })
    }

    pub(super) fn jobs(&self) -> Jobs {
        Jobs(self.tx.clone())
    }

    /// Waits until every job queued so far has run; resumes a job's panic.
    pub(super) fn settle(&self, jobs: &Jobs) {
        jobs.spawn(|| ()).wait_or(|| ());
        if let Some(payload) = self.panic.lock().ok().and_then(|mut s| s.take()) {
            std::panic::resume_unwind(payload);
        }
    }
}

/// How long a waiting thread of an update keeps its core (spinning) before
/// it sleeps: an update hands work between its two threads every few
/// hundred microseconds, and a thread that sleeps each time is often woken
/// on its partner's core, so that both share one.
const SPIN: std::time::Duration = std::time::Duration::from_micros(1500);

/// The next message of `rx`, spinning for [`SPIN`] before sleeping; `None`
/// when every sender is gone.
fn recv_spinning<T>(rx: &std::sync::mpsc::Receiver<T>) -> Option<T> {
    let start = std::time::Instant::now();
    loop {
        match rx.try_recv() {
            Ok(v) => return Some(v),
            Err(std::sync::mpsc::TryRecvError::Disconnected) => return None,
            Err(std::sync::mpsc::TryRecvError::Empty) if start.elapsed() < SPIN => std::thread::yield_now(),
            Err(std::sync::mpsc::TryRecvError::Empty) => return rx.recv().ok(),
        }
    }
}

impl Drop for Helper {
    fn drop(&mut self) {
        self.tx.take();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The result of a job handed to [`Jobs::spawn`].
pub(super) struct Pending<T>(std::sync::mpsc::Receiver<T>);

impl<T> Pending<T> {
    /// The job's result, or `fallback` when the job panicked before sending
    /// it (the update's [`Helper::settle`] then resumes that panic, so the
    /// fallback is never assigned).
    pub(super) fn wait_or(self, fallback: impl FnOnce() -> T) -> T {
        let start = std::time::Instant::now();
        let got = recv_spinning(&self.0);
        WAITED_NS.with(|w| w.set(w.get().saturating_add(nanos(start.elapsed()))));
        got.unwrap_or_else(fallback)
    }
}

std::thread_local! {
    /// Nanoseconds this thread has spent waiting for its updates' helper
    /// jobs, for [`super::agent::Agent::update_clock`].
    pub(super) static WAITED_NS: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}

fn nanos(d: std::time::Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

/// Where an agent's updates have spent their time so far, for telling the
/// arithmetic of an update from its two threads waiting on each other
/// (`una bench methods`): take it before and after some updates on one
/// thread; the update's own thread worked `wall − waited`, the helper
/// `helper_busy`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct UpdateClock {
    /// Time the calling thread spent waiting for helper jobs (spinning or
    /// asleep).
    pub waited: std::time::Duration,
    /// Time the agent's helper thread spent running jobs.
    pub helper_busy: std::time::Duration,
}

/// Runs `f` with a [`Jobs`] whose jobs run on a helper thread (tests).
#[cfg(test)]
pub(super) fn with_helper<T>(f: impl FnOnce(&Jobs) -> T) -> T {
    std::thread::scope(|scope| {
        let (tx, rx) = std::sync::mpsc::channel::<Job>();
        let helper = scope.spawn(move || {
            for job in rx {
                job();
            }
        });
        let out = f(&Jobs(Some(tx)));
        helper.join().expect("helper");
        out
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_helper_job_that_panics_resumes_its_panic_on_the_updating_thread() {
        let helper = Helper::start().expect("helper thread");
        let jobs = helper.jobs();
        let lost = jobs.spawn(|| -> u32 { panic!("a job's own panic") });
        let after = jobs.spawn(|| 7u32);
        assert_eq!(lost.wait_or(|| 0), 0, "the panicked job's result falls back");
        assert_eq!(after.wait_or(|| 0), 7, "later jobs still run");
        let settled = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| helper.settle(&jobs)));
        let payload = settled.expect_err("settle resumes the panic");
        assert_eq!(payload.downcast_ref::<&str>(), Some(&"a job's own panic"));
    }
}
