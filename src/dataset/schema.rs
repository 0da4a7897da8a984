//! What a dataset holds: frames, episode records, the `meta/info.json`
//! document, and the Arrow schema of the per-episode Parquet files.
//!
//! Conventions (LeRobot's): `observation.state` of frame t is what the driver
//! saw *before* acting; `action` is what was executed during the control step
//! that follows; `reward`, `terminated` and `truncated` are the outcome of that
//! step. The vehicle and traffic poses are those of the observation (before
//! the action), so frame t can be replayed exactly as it was seen.

use std::collections::BTreeMap;
use std::sync::Arc;

use arrow_schema::{DataType, Field, Schema};
use serde::{Deserialize, Serialize};

/// Name of this format, in `info.json`.
pub const FORMAT_NAME: &str = "una-dataset";
/// This build's format version: readers refuse a newer major version.
pub const FORMAT_VERSION: (u32, u32) = (1, 0);
/// The LeRobot layout followed.
pub const CODEBASE_VERSION: &str = "v2.1";
/// Episodes per `data/chunk-NNN/` folder.
pub const CHUNKS_SIZE: u64 = 1000;
/// Where episode files go, in LeRobot's template syntax.
pub const DATA_PATH: &str = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet";

/// Names of the `vehicle.state` entries.
pub const VEHICLE_STATE_NAMES: [&str; 7] = ["x_m", "y_m", "yaw_rad", "vx_mps", "vy_mps", "yaw_rate_radps", "wheel_angle_rad"];
/// Names of the `input.raw` entries, as the device gave them.
pub const RAW_INPUT_NAMES: [&str; 4] = ["steering", "throttle", "brake", "clutch"];
/// Names of the action entries.
pub const ACTION_NAMES: [&str; 2] = ["steer", "longitudinal"];
/// Names of a traffic pose's entries.
pub const TRAFFIC_POSE_NAMES: [&str; 3] = ["x_m", "y_m", "yaw_rad"];

/// One control step as recorded.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Frame {
    /// Time since the episode started, s.
    pub timestamp_s: f32,
    /// The observation before the action.
    pub observation: Vec<f32>,
    /// The executed action (mean over the physics sub-steps).
    pub action: [f32; 2],
    /// The human's action, where there was one.
    pub action_human: Option<[f32; 2]>,
    /// The AI's action, where there was one.
    pub action_ai: Option<[f32; 2]>,
    /// The human was in control at this frame.
    pub intervention: bool,
    /// Reward of the step.
    pub reward: f64,
    /// The step ended the episode in a terminal state.
    pub terminated: bool,
    /// The step ended the episode without a terminal state (time limit, interruption).
    pub truncated: bool,
    /// Ego state ([`VEHICLE_STATE_NAMES`]).
    pub vehicle: [f64; 7],
    /// Pose of every traffic car (x, y, yaw).
    pub traffic: Vec<[f64; 3]>,
    /// The raw input device values ([`RAW_INPUT_NAMES`]) at the frame's last
    /// physics step, where there was a device.
    pub raw_input: Option<[f32; 4]>,
}

/// Whether an episode is a demonstration or an online-correction session.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum EpisodeKind {
    /// The human drove alone.
    Demonstration,
    /// The AI co-drove and the human corrected it.
    Correction,
}

/// What a producer says when an episode starts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeStart {
    /// The driver's name.
    pub driver: String,
    /// The scenario's name.
    pub scenario: String,
    /// The environment seed.
    pub seed: u64,
    /// Demonstration or correction.
    pub kind: EpisodeKind,
}

/// One line of `meta/episodes.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMeta {
    /// Index of the episode (contiguous from 0).
    pub episode_index: u64,
    /// LeRobot's task list: the scenario's name.
    pub tasks: Vec<String>,
    /// Frames in the episode.
    pub length: u64,
    /// Driver's name.
    pub driver: String,
    /// Scenario's name.
    pub scenario: String,
    /// The scenario's task index.
    pub task_index: u64,
    /// Environment seed.
    pub seed: u64,
    /// `success`, `collision`, `off-road`, `timeout`, or `interrupted` for
    /// an episode recovered from a crash.
    pub outcome: String,
    /// Whether the outcome is a success.
    pub success: bool,
    /// Demonstration or correction.
    pub kind: EpisodeKind,
    /// Wall-clock start, RFC 3339 UTC.
    pub start_time: String,
    /// Simulated duration, s (length / fps).
    pub duration_s: f64,
    /// The episode was recovered from a journal after a crash.
    #[serde(default)]
    pub recovered: bool,
    /// CRC-32 of the episode's Parquet file as committed, hex; `una dataset
    /// validate` checks the file against it. Absent in datasets written
    /// before it was recorded (and in the record the file carries itself).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crc32: Option<String>,
}

/// One line of `meta/tasks.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskRecord {
    /// Index of the task.
    pub task_index: u64,
    /// The task: the scenario's name.
    pub task: String,
}

/// A feature of `meta/info.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Feature {
    /// Element type.
    pub dtype: String,
    /// Shape (`-1`: variable length).
    pub shape: Vec<i64>,
    /// Per-dimension names.
    pub names: Option<Vec<String>>,
}

/// A scenario present in a dataset.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ScenarioEntry {
    /// Its task index.
    pub task_index: u64,
    /// Fingerprint of the scenario, its town and its vehicle (hex).
    pub fingerprint: String,
}

/// `una`'s own block of `meta/info.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UnaInfo {
    /// [`FORMAT_NAME`].
    pub format: String,
    /// `major.minor`.
    pub format_version: String,
    /// The tool and version that created the dataset.
    pub created_by: String,
    /// Hash of the observation layout (hex).
    pub observation_layout_hash: String,
    /// Physics rate the episodes were simulated at.
    pub physics_hz: u32,
    /// Scenarios present, by name.
    pub scenarios: BTreeMap<String, ScenarioEntry>,
    /// Drivers present.
    pub drivers: Vec<String>,
}

/// `meta/info.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Info {
    /// LeRobot layout version ([`CODEBASE_VERSION`]).
    pub codebase_version: String,
    /// What produced the frames.
    pub robot_type: String,
    /// Episodes.
    pub total_episodes: u64,
    /// Frames.
    pub total_frames: u64,
    /// Tasks.
    pub total_tasks: u64,
    /// Always 0: no videos.
    pub total_videos: u64,
    /// Chunk folders.
    pub total_chunks: u64,
    /// Episodes per chunk.
    pub chunks_size: u64,
    /// Frames per second (the control rate).
    pub fps: u32,
    /// `{"train": "0:N"}`.
    pub splits: BTreeMap<String, String>,
    /// [`DATA_PATH`].
    pub data_path: String,
    /// Always null: no videos.
    pub video_path: Option<String>,
    /// Every column.
    pub features: BTreeMap<String, Feature>,
    /// `una`'s metadata.
    pub una: UnaInfo,
}

/// What a recorder needs to know to create (or check) a dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetSpec {
    /// Frames per second (control rate).
    pub fps: u32,
    /// Physics rate.
    pub physics_hz: u32,
    /// Names of the observation entries.
    pub observation_names: Vec<String>,
    /// Hash of the observation layout.
    pub observation_layout_hash: u64,
    /// Scenarios that may be recorded: name → entry.
    pub scenarios: BTreeMap<String, ScenarioEntry>,
}

fn feature(dtype: &str, shape: &[i64], names: Option<&[&str]>) -> Feature {
    Feature { dtype: dtype.into(), shape: shape.to_vec(), names: names.map(|n| n.iter().map(|s| (*s).to_owned()).collect()) }
}

impl DatasetSpec {
    /// The features of a dataset with this spec.
    #[must_use]
    pub fn features(&self) -> BTreeMap<String, Feature> {
        let obs_names: Vec<&str> = self.observation_names.iter().map(String::as_str).collect();
        let mut f = BTreeMap::new();
        f.insert("index".into(), feature("int64", &[1], None));
        f.insert("episode_index".into(), feature("int64", &[1], None));
        f.insert("frame_index".into(), feature("int64", &[1], None));
        f.insert("task_index".into(), feature("int64", &[1], None));
        f.insert("timestamp".into(), feature("float32", &[1], None));
        f.insert("observation.state".into(), feature("float32", &[obs_names.len() as i64], Some(&obs_names)));
        f.insert("action".into(), feature("float32", &[2], Some(&ACTION_NAMES)));
        f.insert("action.human".into(), feature("float32", &[2], Some(&ACTION_NAMES)));
        f.insert("action.ai".into(), feature("float32", &[2], Some(&ACTION_NAMES)));
        f.insert("intervention".into(), feature("bool", &[1], None));
        f.insert("reward".into(), feature("float64", &[1], None));
        f.insert("terminated".into(), feature("bool", &[1], None));
        f.insert("truncated".into(), feature("bool", &[1], None));
        f.insert("vehicle.state".into(), feature("float64", &[7], Some(&VEHICLE_STATE_NAMES)));
        f.insert("traffic.pose".into(), feature("float64", &[-1, 3], Some(&TRAFFIC_POSE_NAMES)));
        f.insert("input.raw".into(), feature("float32", &[4], Some(&RAW_INPUT_NAMES)));
        f
    }

    /// A fresh `info.json` for an empty dataset.
    #[must_use]
    pub fn new_info(&self) -> Info {
        Info {
            codebase_version: CODEBASE_VERSION.into(),
            robot_type: "una-car".into(),
            total_episodes: 0,
            total_frames: 0,
            total_tasks: 0,
            total_videos: 0,
            total_chunks: 0,
            chunks_size: CHUNKS_SIZE,
            fps: self.fps,
            splits: BTreeMap::from([("train".to_owned(), "0:0".to_owned())]),
            data_path: DATA_PATH.into(),
            video_path: None,
            features: self.features(),
            una: UnaInfo {
                format: FORMAT_NAME.into(),
                format_version: format!("{}.{}", FORMAT_VERSION.0, FORMAT_VERSION.1),
                created_by: format!("una {}", env!("CARGO_PKG_VERSION")),
                observation_layout_hash: format!("{:016x}", self.observation_layout_hash),
                physics_hz: self.physics_hz,
                scenarios: BTreeMap::new(),
                drivers: Vec::new(),
            },
        }
    }
}

/// The Arrow schema of an episode file with `obs_dim` observation entries.
#[must_use]
pub fn arrow_schema(obs_dim: i32) -> Arc<Schema> {
    let list = |dt: DataType, n: i32| DataType::FixedSizeList(Arc::new(Field::new("item", dt, false)), n);
    let traffic = DataType::List(Arc::new(Field::new("item", list(DataType::Float64, 3), false)));
    Arc::new(Schema::new(vec![
        Field::new("index", DataType::Int64, false),
        Field::new("episode_index", DataType::Int64, false),
        Field::new("frame_index", DataType::Int64, false),
        Field::new("timestamp", DataType::Float32, false),
        Field::new("observation.state", list(DataType::Float32, obs_dim), false),
        Field::new("action", list(DataType::Float32, 2), false),
        Field::new("action.human", list(DataType::Float32, 2), true),
        Field::new("action.ai", list(DataType::Float32, 2), true),
        Field::new("intervention", DataType::Boolean, false),
        Field::new("reward", DataType::Float64, false),
        Field::new("terminated", DataType::Boolean, false),
        Field::new("truncated", DataType::Boolean, false),
        Field::new("task_index", DataType::Int64, false),
        Field::new("vehicle.state", list(DataType::Float64, 7), false),
        Field::new("traffic.pose", traffic, false),
        Field::new("input.raw", list(DataType::Float32, 4), true),
    ]))
}

/// Relative path of an episode's Parquet file.
#[must_use]
pub fn episode_path(episode_index: u64) -> String {
    format!("data/chunk-{:03}/episode_{:06}.parquet", episode_index / CHUNKS_SIZE, episode_index)
}

/// Formats a UNIX time as RFC 3339 UTC (`2026-12-14T01:45:00Z`).
#[must_use]
pub fn rfc3339_utc(unix_s: u64) -> String {
    let days = (unix_s / 86_400) as i64;
    let secs = unix_s % 86_400;
    // Civil-from-days (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = if m <= 2 { y + 1 } else { y };
    format!("{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z", secs / 3600, (secs / 60) % 60, secs % 60)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rfc3339_known_dates() {
        assert_eq!(rfc3339_utc(0), "1970-01-01T00:00:00Z");
        assert_eq!(rfc3339_utc(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(rfc3339_utc(1_796_000_000), "2026-11-30T00:53:20Z");
    }

    #[test]
    fn episode_paths_follow_the_template() {
        assert_eq!(episode_path(0), "data/chunk-000/episode_000000.parquet");
        assert_eq!(episode_path(1234), "data/chunk-001/episode_001234.parquet");
    }
}
