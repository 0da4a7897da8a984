//! The replay buffer: a preallocated ring of transitions with seeded uniform
//! sampling. Only `terminated` (a terminal state) is stored as "done":
//! a time-limit truncation still bootstraps in the TD target.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// A sampled mini-batch, flat row-major.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Batch {
    /// Rows.
    pub size: usize,
    /// `[size, obs_dim]`.
    pub obs: Vec<f32>,
    /// `[size, act_dim]`.
    pub action: Vec<f32>,
    /// `[size]`.
    pub reward: Vec<f32>,
    /// `[size, obs_dim]`.
    pub next_obs: Vec<f32>,
    /// `[size]`: 1.0 where the transition ended in a terminal state.
    pub terminated: Vec<f32>,
    /// `[size, extra_dim]`: the optional per-step fields (empty when the
    /// buffer has none).
    pub extra: Vec<f32>,
}

impl Batch {
    /// A batch of `n` rows of uniform values in [−1, 1) (no terminal
    /// states): the fixed input of the update benchmarks and tests.
    #[must_use]
    pub fn uniform(rng: &mut ChaCha8Rng, n: usize, state_dim: usize, act_dim: usize) -> Self {
        let mut v = |len: usize| -> Vec<f32> { (0..len).map(|_| rng.random_range(-1.0f32..1.0)).collect() };
        Self {
            size: n,
            obs: v(n * state_dim),
            action: v(n * act_dim),
            reward: v(n),
            next_obs: v(n * state_dim),
            terminated: vec![0.0; n],
            extra: Vec::new(),
        }
    }
}

/// Why bytes are not a replay buffer this run can take
/// ([`ReplayBuffer::from_bytes`]; the checkpoint names the file).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ReplayFileError {
    /// No replay buffer's magic bytes.
    #[error("not a replay buffer")]
    NotAReplayBuffer,
    /// The header is cut short.
    #[error("truncated header")]
    TruncatedHeader,
    /// A header word is not a size, or the sizes overflow.
    #[error("bad header")]
    BadHeader,
    /// The header's capacity, length and next slot do not agree.
    #[error("inconsistent header")]
    InconsistentHeader,
    /// More transitions than the run keeps.
    #[error("a capacity of {capacity} transitions, more than the run's replay_capacity {max_capacity}")]
    Capacity {
        /// The file's capacity.
        capacity: usize,
        /// The run's.
        max_capacity: usize,
    },
    /// Transitions of other widths than the run's.
    #[error(
        "transitions of {} state, {} action and {} extra values, where the run's have {}, {} and {}",
        .found.0, .found.1, .found.2, .expected.0, .expected.1, .expected.2
    )]
    Widths {
        /// The file's `(state, action, extra)` widths.
        found: (usize, usize, usize),
        /// The run's.
        expected: (usize, usize, usize),
    },
    /// The data is shorter than the header says.
    #[error("truncated data")]
    TruncatedData,
    /// The data is longer than the header says.
    #[error("trailing bytes")]
    TrailingBytes,
}

/// A ring of `(s, a, r, s', terminated)` plus `extra_dim` optional floats
/// per step (a method's human action, uncertainty values, …).
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayBuffer {
    obs_dim: usize,
    act_dim: usize,
    extra_dim: usize,
    capacity: usize,
    len: usize,
    next: usize,
    obs: Vec<f32>,
    action: Vec<f32>,
    reward: Vec<f32>,
    next_obs: Vec<f32>,
    terminated: Vec<f32>,
    extra: Vec<f32>,
}

impl ReplayBuffer {
    /// An empty buffer holding up to `capacity` transitions (allocated now).
    #[must_use]
    pub fn new(obs_dim: usize, act_dim: usize, capacity: usize) -> Self {
        Self::with_extra(obs_dim, act_dim, 0, capacity)
    }

    /// An empty buffer with `extra_dim` extra floats per transition.
    #[must_use]
    pub fn with_extra(obs_dim: usize, act_dim: usize, extra_dim: usize, capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            obs_dim,
            act_dim,
            extra_dim,
            capacity,
            len: 0,
            next: 0,
            obs: vec![0.0; capacity * obs_dim],
            action: vec![0.0; capacity * act_dim],
            reward: vec![0.0; capacity],
            next_obs: vec![0.0; capacity * obs_dim],
            terminated: vec![0.0; capacity],
            extra: vec![0.0; capacity * extra_dim],
        }
    }

    /// Extra floats per transition.
    #[must_use]
    pub fn extra_dim(&self) -> usize {
        self.extra_dim
    }

    /// The widths of a transition: `(state, action, extra)`.
    #[must_use]
    pub fn dims(&self) -> (usize, usize, usize) {
        (self.obs_dim, self.act_dim, self.extra_dim)
    }

    /// Transitions stored.
    #[must_use]
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether nothing is stored.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Capacity.
    #[must_use]
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Stores a transition, overwriting the oldest when full (extra fields 0).
    pub fn push(&mut self, obs: &[f32], action: &[f32], reward: f32, next_obs: &[f32], terminated: bool) {
        self.push_with_extra(obs, action, reward, next_obs, terminated, &[]);
    }

    /// Stores a transition with its extra fields (missing entries are 0).
    pub fn push_with_extra(&mut self, obs: &[f32], action: &[f32], reward: f32, next_obs: &[f32], terminated: bool, extra: &[f32]) {
        let i = self.next;
        let e = self.extra_dim;
        for k in 0..e {
            self.extra[i * e + k] = extra.get(k).copied().unwrap_or(0.0);
        }
        let (o, a) = (self.obs_dim, self.act_dim);
        self.obs[i * o..(i + 1) * o].copy_from_slice(&obs[..o]);
        self.action[i * a..(i + 1) * a].copy_from_slice(&action[..a]);
        self.reward[i] = reward;
        self.next_obs[i * o..(i + 1) * o].copy_from_slice(&next_obs[..o]);
        self.terminated[i] = if terminated { 1.0 } else { 0.0 };
        self.next = (i + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Serialises the buffer (little-endian; magic `UNARPLY3`). Only the
    /// filled rows are written: the ring fills rows `0..len` before it wraps,
    /// so a checkpoint of a short run is small whatever the capacity.
    #[must_use]
    pub fn to_bytes(&self) -> Vec<u8> {
        let rows = self.len;
        let widths = [self.obs_dim, self.act_dim, 1, self.obs_dim, 1, self.extra_dim];
        let mut out = Vec::with_capacity(56 + 4 * rows * widths.iter().sum::<usize>());
        out.extend_from_slice(b"UNARPLY3");
        for v in [self.obs_dim, self.act_dim, self.capacity, self.len, self.next, self.extra_dim] {
            out.extend_from_slice(&(v as u64).to_le_bytes());
        }
        for (arr, w) in [&self.obs, &self.action, &self.reward, &self.next_obs, &self.terminated, &self.extra].into_iter().zip(widths) {
            for v in &arr[..rows * w] {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        out
    }

    /// Reads what [`ReplayBuffer::to_bytes`] wrote (and the older `UNARPLY2`
    /// layout, which held every row up to the capacity), for a run whose
    /// transitions are `(obs_dim, act_dim, extra_dim)` wide and whose
    /// capacity is at most `max_capacity`.
    ///
    /// # Errors
    /// When the bytes are not a replay buffer (or are truncated), or hold
    /// transitions of another width or more than `max_capacity` of them.
    pub fn from_bytes(bytes: &[u8], dims: (usize, usize, usize), max_capacity: usize) -> Result<Self, ReplayFileError> {
        let filled_only = match bytes.get(..8) {
            Some(b"UNARPLY3") => true,
            Some(b"UNARPLY2") => false,
            _ => return Err(ReplayFileError::NotAReplayBuffer),
        };
        let word = |i: usize| -> Result<usize, ReplayFileError> {
            let b = bytes.get(8 + 8 * i..16 + 8 * i).ok_or(ReplayFileError::TruncatedHeader)?;
            let v = u64::from_le_bytes(b.try_into().map_err(|_| ReplayFileError::TruncatedHeader)?);
            usize::try_from(v).map_err(|_| ReplayFileError::BadHeader)
        };
        let (obs_dim, act_dim, capacity, len, next, extra_dim) = (word(0)?, word(1)?, word(2)?, word(3)?, word(4)?, word(5)?);
        if capacity == 0 || len > capacity || next >= capacity || (len < capacity && next != len) {
            return Err(ReplayFileError::InconsistentHeader);
        }
        if capacity > max_capacity {
            return Err(ReplayFileError::Capacity { capacity, max_capacity });
        }
        if (obs_dim, act_dim, extra_dim) != dims {
            return Err(ReplayFileError::Widths { found: (obs_dim, act_dim, extra_dim), expected: dims });
        }
        let widths = [obs_dim, act_dim, 1, obs_dim, 1, extra_dim];
        let rows = if filled_only { len } else { capacity };
        // The file's length must be what its header says before anything
        // is allocated on the header's word.
        let expected = widths.iter().try_fold(56usize, |at, w| rows.checked_mul(*w)?.checked_mul(4)?.checked_add(at));
        match expected {
            Some(n) if n == bytes.len() => {}
            Some(n) if n > bytes.len() => return Err(ReplayFileError::TruncatedData),
            Some(_) => return Err(ReplayFileError::TrailingBytes),
            None => return Err(ReplayFileError::BadHeader),
        }
        // The widths are the run's and the capacity at most its own, and
        // the length is the header's: the slices below are in the file.
        let mut at = 56;
        let mut arrays = Vec::with_capacity(6);
        for w in widths {
            let raw = bytes.get(at..at + 4 * rows * w).ok_or(ReplayFileError::TruncatedData)?;
            let mut arr = vec![0.0_f32; capacity.checked_mul(w).ok_or(ReplayFileError::BadHeader)?];
            for (dst, c) in arr.iter_mut().zip(raw.chunks_exact(4)) {
                *dst = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
            }
            arrays.push(arr);
            at += raw.len();
        }
        let mut it = arrays.into_iter();
        let mut take = || it.next().unwrap_or_default();
        Ok(Self {
            obs_dim,
            act_dim,
            extra_dim,
            capacity,
            len,
            next,
            obs: take(),
            action: take(),
            reward: take(),
            next_obs: take(),
            terminated: take(),
            extra: take(),
        })
    }

    /// Samples `size` transitions uniformly (with replacement) into `out`.
    pub fn sample_into(&self, size: usize, rng: &mut ChaCha8Rng, out: &mut Batch) {
        let (o, a) = (self.obs_dim, self.act_dim);
        out.size = size;
        out.obs.clear();
        out.action.clear();
        out.reward.clear();
        out.next_obs.clear();
        out.terminated.clear();
        out.extra.clear();
        let e = self.extra_dim;
        if self.len == 0 {
            out.size = 0;
            return;
        }
        for _ in 0..size {
            let i = rng.random_range(0..self.len);
            out.obs.extend_from_slice(&self.obs[i * o..(i + 1) * o]);
            out.action.extend_from_slice(&self.action[i * a..(i + 1) * a]);
            out.reward.push(self.reward[i]);
            out.next_obs.extend_from_slice(&self.next_obs[i * o..(i + 1) * o]);
            out.terminated.push(self.terminated[i]);
            out.extra.extend_from_slice(&self.extra[i * e..(i + 1) * e]);
        }
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::*;

    #[test]
    fn serialises_exactly_and_refuses_garbage() {
        let mut b = ReplayBuffer::with_extra(3, 2, 2, 5);
        for k in 0..7 {
            let v = k as f32 * 0.37;
            b.push_with_extra(&[v, -v, v], &[v, 1.0], -v, &[v; 3], k % 3 == 0, &[v * 2.0, 7.0]);
        }
        let mut out = Batch::default();
        b.sample_into(20, &mut ChaCha8Rng::seed_from_u64(3), &mut out);
        assert_eq!(out.extra.len(), 40);
        assert!(out.extra.chunks(2).zip(&out.reward).all(|(e, r)| e[0] == -2.0 * r && e[1] == 7.0), "extras travel with their transition");
        let bytes = b.to_bytes();
        let dims = (3, 2, 2);
        assert_eq!(ReplayBuffer::from_bytes(&bytes, dims, usize::MAX).unwrap(), b);
        assert!(ReplayBuffer::from_bytes(&bytes[..bytes.len() - 1], dims, usize::MAX).is_err());
        assert!(ReplayBuffer::from_bytes(b"garbage", dims, usize::MAX).is_err());
        // A header that claims 2^40 transitions is refused before anything
        // is allocated on its word: more than the run's capacity.
        let mut part = ReplayBuffer::with_extra(3, 2, 2, 5);
        part.push_with_extra(&[1.0; 3], &[0.5, 0.5], 1.0, &[1.0; 3], false, &[0.0, 0.0]);
        let mut bytes = part.to_bytes();
        bytes[24..32].copy_from_slice(&(1u64 << 40).to_le_bytes());
        let e = ReplayBuffer::from_bytes(&bytes, dims, 100_000).expect_err("refused").to_string();
        assert!(e.contains("a capacity of 1099511627776 transitions, more than the run's replay_capacity 100000"), "{e}");
        assert!(ReplayBuffer::from_bytes(&part.to_bytes(), dims, 5).is_ok());
        assert!(ReplayBuffer::from_bytes(&part.to_bytes(), dims, 4).is_err());
        // Nor is an empty one whose transitions would be 2^40 values wide:
        // its length matches its header, but not the run's widths.
        let mut wide = ReplayBuffer::with_extra(3, 2, 2, 5).to_bytes();
        wide[8..16].copy_from_slice(&(1u64 << 40).to_le_bytes());
        let e = ReplayBuffer::from_bytes(&wide, dims, 100_000).expect_err("refused").to_string();
        assert!(e.contains("transitions of 1099511627776 state, 2 action and 2 extra values, where the run's have 3, 2 and 2"), "{e}");
    }

    #[test]
    fn a_partly_filled_buffer_is_saved_without_its_empty_rows() {
        let mut b = ReplayBuffer::with_extra(4, 2, 1, 100_000);
        for k in 0..10 {
            let v = k as f32;
            b.push_with_extra(&[v; 4], &[v, -v], v, &[v + 1.0; 4], k == 9, &[v]);
        }
        let bytes = b.to_bytes();
        assert_eq!(bytes.len(), 56 + 4 * 10 * (4 + 2 + 1 + 4 + 1 + 1), "ten rows, not the capacity");
        let back = ReplayBuffer::from_bytes(&bytes, (4, 2, 1), usize::MAX).unwrap();
        assert_eq!(back, b);
        assert_eq!(back.capacity(), 100_000);
        let mut c = back.clone();
        c.push_with_extra(&[10.0; 4], &[10.0, -10.0], 10.0, &[11.0; 4], false, &[10.0]);
        b.push_with_extra(&[10.0; 4], &[10.0, -10.0], 10.0, &[11.0; 4], false, &[10.0]);
        assert_eq!(c, b, "a loaded buffer goes on filling where it left off");
    }

    #[test]
    fn ring_overwrites_the_oldest_and_sampling_is_seeded() {
        let mut b = ReplayBuffer::new(2, 1, 3);
        for k in 0..5 {
            let v = k as f32;
            b.push(&[v, v], &[v], v, &[v + 1.0, v + 1.0], k == 4);
        }
        assert_eq!(b.len(), 3);
        let mut out = Batch::default();
        let mut r1 = ChaCha8Rng::seed_from_u64(1);
        b.sample_into(64, &mut r1, &mut out);
        assert!(out.reward.iter().all(|r| *r >= 2.0), "transitions 0 and 1 were overwritten");
        assert_eq!(out.obs.len(), 128);
        let term: f32 = out.terminated.iter().zip(&out.reward).filter(|(_, r)| **r == 4.0).map(|(t, _)| *t).sum();
        assert!(term > 0.0);
        let mut again = Batch::default();
        b.sample_into(64, &mut ChaCha8Rng::seed_from_u64(1), &mut again);
        assert_eq!(out, again);
    }
}
