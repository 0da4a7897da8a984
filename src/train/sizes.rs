//! The network sizes a run may ask for, from the command line or from a
//! file (a checkpoint's or a human model's `meta.json`): at least one unit,
//! one sample and one component each, and no more than the machine's memory
//! can hold. An allocation that fails aborts the process with no message
//! worth reading, so sizes are checked before anything is allocated.

/// This machine's memory (`MemTotal` of `/proc/meminfo`), where it says.
#[must_use]
pub fn memory_total_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let kib: u64 = text.lines().find_map(|l| l.strip_prefix("MemTotal:"))?.trim().strip_suffix("kB")?.trim().parse().ok()?;
    kib.checked_mul(1024)
}

/// A floor of the bytes a run with these sizes holds, so that it never
/// refuses a run that fits: ten `hidden × hidden` matrices (the second
/// layers of the actor and the twin critics, each with Adam's two moments,
/// and of the critics' targets: eleven); per sample of a batch and per
/// mixture component, `100 + 8 × hidden` floats of the update's inputs,
/// activations and their gradients; and the replay buffer's `capacity`
/// transitions of at least 2 × 24 + 4 floats. Measured peaks are 1.7–2.1×
/// it where the batch dominates, more where the process's own 100 MB does
/// (`docs/benchmarks.md`, "Memory").
#[must_use]
pub fn memory_floor_bytes(hidden: usize, batch: usize, components: usize, replay_capacity: usize) -> f64 {
    let (h, b, k, r) = (hidden as f64, batch as f64, components as f64, replay_capacity as f64);
    4.0 * (10.0 * h * h + b * k * (100.0 + 8.0 * h) + 52.0 * r)
}

/// Bytes as GiB.
#[must_use]
pub fn gib(bytes: f64) -> f64 {
    bytes / f64::from(1u32 << 30)
}

/// Checks sizes read from a file, naming each as the file does
/// (`hidden`, `batch_size`, `components`, `replay_capacity`).
///
/// # Errors
/// The first size of 0, or sizes that cannot fit in `total` bytes.
pub fn check_saved_sizes(
    hidden: usize,
    batch: usize,
    components: usize,
    replay_capacity: usize,
    total: Option<u64>,
) -> Result<(), SizeError> {
    for (name, v) in [("hidden", hidden), ("batch_size", batch), ("components", components), ("replay_capacity", replay_capacity)] {
        if v == 0 {
            return Err(SizeError::Zero(name));
        }
    }
    match over_memory(hidden, batch, components, replay_capacity, total) {
        Some((floor, t)) => {
            Err(SizeError::OverMemory { hidden, batch, components, replay_capacity, floor_gib: gib(floor), total_gib: gib(t) })
        }
        None => Ok(()),
    }
}

/// Sizes read from a file that cannot be trained with
/// ([`check_saved_sizes`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SizeError {
    /// A size is 0.
    #[error("{0} = 0: it must be at least 1")]
    Zero(&'static str),
    /// The networks would not fit in the machine's memory.
    #[error(
        "hidden {hidden}, batch_size {batch}, components {components}, replay_capacity {replay_capacity}: the networks need at least {floor_gib:.0} GiB, more than this machine's {total_gib:.0} GiB of memory"
    )]
    OverMemory {
        /// Hidden width.
        hidden: usize,
        /// Batch size.
        batch: usize,
        /// Mixture components.
        components: usize,
        /// Replay capacity.
        replay_capacity: usize,
        /// The networks' memory floor, GiB.
        floor_gib: f64,
        /// The machine's memory, GiB.
        total_gib: f64,
    },
}

/// `(floor, total)` in bytes where these sizes' [`memory_floor_bytes`] is
/// more than the machine's `total` bytes of memory; `None` where it fits
/// or the machine does not say.
#[must_use]
pub fn over_memory(hidden: usize, batch: usize, components: usize, replay_capacity: usize, total: Option<u64>) -> Option<(f64, f64)> {
    let total = total? as f64;
    let floor = memory_floor_bytes(hidden, batch, components, replay_capacity);
    (floor > total).then_some((floor, total))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_from_a_file_are_at_least_one_and_fit_in_memory() {
        let gib24 = Some(24u64 << 30);
        assert!(check_saved_sizes(256, 256, 3, 100_000, gib24).is_ok());
        for (sizes, name) in
            [((0, 1, 1, 1), "hidden"), ((1, 0, 1, 1), "batch_size"), ((1, 1, 0, 1), "components"), ((1, 1, 1, 0), "replay_capacity")]
        {
            let e = check_saved_sizes(sizes.0, sizes.1, sizes.2, sizes.3, gib24).expect_err(name).to_string();
            assert_eq!(e, format!("{name} = 0: it must be at least 1"));
        }
        let e = check_saved_sizes(1 << 20, 256, 1, 1, gib24).expect_err("huge").to_string();
        assert!(e.contains("hidden 1048576") && e.contains("more than this machine's 24 GiB"), "{e}");
        let e = check_saved_sizes(16, 16, 1, 1 << 40, gib24).expect_err("a replay of 2^40 transitions").to_string();
        assert!(e.contains("replay_capacity 1099511627776"), "{e}");
        // Where the machine does not say, only zeros are refused.
        assert!(check_saved_sizes(1 << 20, 256, 1, 1, None).is_ok());
    }
}
