//! Learning: SAC and its building blocks on burn. This is the only layer
//! that uses burn; the device is chosen in [`device`].

pub mod checkpoint;
pub mod device;
pub mod human;
pub mod nets;
pub mod replay;
pub mod sac;
pub mod trainer;

pub use replay::{Batch, ReplayBuffer};
pub use sac::{Sac, SacConfig, UpdateError, UpdateStats};
