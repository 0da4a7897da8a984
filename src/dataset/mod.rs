//! Datasets of driving episodes: demonstrations and online corrections.
//!
//! A dataset is a folder in Hugging Face LeRobot's v2.1 layout, so that
//! pandas, pyarrow, polars and LeRobot read it directly:
//!
//! ```text
//! meta/info.json             format, fps, features, scenarios, drivers, totals
//! meta/episodes.jsonl        one line per episode (driver, scenario, seed, outcome, kind, …)
//! meta/tasks.jsonl           one line per scenario (task_index)
//! meta/episodes_stats.jsonl  per-episode min/max/mean/std of every numeric feature
//! data/chunk-000/episode_000000.parquet   one Parquet file per episode
//! .journal/                  the episode being recorded (crash recovery)
//! ```
//!
//! [`Recorder`] writes datasets (never blocking its caller on disk), [`Store`]
//! opens, recovers, reads and validates them. See [`schema`] for the columns;
//! [`files`] holds the crash-safe writes and folder locks that datasets,
//! training runs and experiments share.

mod error;
pub mod files;
pub mod journal;
pub mod leftovers;
pub mod parquet_io;
pub mod recorder;
mod repair;
pub mod schema;
mod stats;
pub mod store;
mod validate;

pub use recorder::{Recorder, RecorderEvent};
pub use repair::RepairReport;
pub use schema::{DatasetSpec, EpisodeKind, EpisodeMeta, EpisodeStart, Frame, Info, ScenarioEntry};
pub use store::{DatasetError, DatasetVersion, Store};
pub use validate::ValidationReport;
