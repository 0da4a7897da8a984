//! `Store::validate`: every check a reader relies on, failing on the first
//! problem with an error that names the file.

use serde::Serialize;

use super::schema::{EpisodeKind, episode_path};
use super::store::{DatasetError, JOURNAL_DIR, Store};

/// What a successful validation covered.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ValidationReport {
    /// Episodes checked.
    pub episodes: u64,
    /// Frames checked.
    pub frames: u64,
    /// Demonstration episodes.
    pub demonstrations: u64,
    /// Correction episodes.
    pub corrections: u64,
}

const OUTCOMES: [&str; 5] = ["success", "collision", "off-road", "timeout", "interrupted"];

impl Store {
    /// Checks meta against itself and every episode file against meta (the
    /// open already refused `fps` 0 and lengths that wrap the totals):
    /// versions (checked on open), contiguous indices, counts, schema, task
    /// indices, no NaN or infinity, a terminal flag on each last frame.
    ///
    /// # Errors
    /// [`DatasetError::Corrupt`] naming the first bad file.
    pub fn validate(&self) -> Result<ValidationReport, DatasetError> {
        if std::fs::read_dir(self.root().join(JOURNAL_DIR)).is_ok_and(|mut rd| rd.next().is_some()) {
            return Err(DatasetError::Corrupt { path: self.root().join(JOURNAL_DIR), message: "an unrecovered journal is present".into() });
        }
        self.validate_committed()
    }

    /// [`Store::validate`] of the committed episodes alone, whatever a
    /// crash left beside them (for a dataset that cannot be recovered
    /// first, on a read-only file system).
    ///
    /// # Errors
    /// [`DatasetError::Corrupt`] naming the first bad file.
    pub fn validate_committed(&self) -> Result<ValidationReport, DatasetError> {
        let root = self.root();
        let info = self.info();
        let meta_path = root.join("meta/episodes.jsonl");
        let info_path = root.join("meta/info.json");
        let bad = |path: &std::path::Path, message: String| DatasetError::Corrupt { path: path.to_owned(), message };
        let episodes = self.episodes();
        if info.total_episodes != episodes.len() as u64 {
            return Err(bad(&info_path, format!("total_episodes {} but {} episodes", info.total_episodes, episodes.len())));
        }
        if info.total_frames != self.total_frames() {
            return Err(bad(&info_path, format!("total_frames {} but episodes hold {}", info.total_frames, self.total_frames())));
        }
        let obs_dim = info
            .features
            .get("observation.state")
            .and_then(|f| f.shape.first().copied())
            .and_then(|d| usize::try_from(d).ok())
            .ok_or_else(|| bad(&info_path, "no observation.state feature".into()))?;
        let mut expected_index: i64 = 0;
        let mut report = ValidationReport { episodes: 0, frames: 0, demonstrations: 0, corrections: 0 };
        for (i, e) in episodes.iter().enumerate() {
            let i = i as u64;
            if e.episode_index != i {
                return Err(bad(&meta_path, format!("episode {i} has episode_index {}", e.episode_index)));
            }
            if !OUTCOMES.contains(&e.outcome.as_str()) || e.success != (e.outcome == "success") {
                return Err(bad(&meta_path, format!("episode {i}: outcome '{}' / success {}", e.outcome, e.success)));
            }
            match info.una.scenarios.get(&e.scenario) {
                Some(s) if s.task_index == e.task_index => {}
                _ => {
                    return Err(bad(
                        &meta_path,
                        format!("episode {i}: scenario '{}' task {} is not in info.json", e.scenario, e.task_index),
                    ));
                }
            }
            let path = root.join(episode_path(i));
            // Checked against its CRC-32 where the line holds one.
            let d = self.read_episode(i)?;
            let n = d.frames.len();
            if n as u64 != e.length || n == 0 {
                return Err(bad(&path, format!("{n} rows, meta says {}", e.length)));
            }
            for k in 0..n {
                let fi = k as i64;
                if d.index[k] != expected_index + fi
                    || d.frame_index[k] != fi
                    || d.episode_index[k] != i as i64
                    || d.task_index[k] != e.task_index as i64
                {
                    return Err(bad(
                        &path,
                        format!(
                            "row {k}: indices (index {}, frame {}, episode {}, task {}) are not contiguous",
                            d.index[k], d.frame_index[k], d.episode_index[k], d.task_index[k]
                        ),
                    ));
                }
                let f = &d.frames[k];
                if f.observation.len() != obs_dim {
                    return Err(bad(&path, format!("row {k}: {} observation entries, info.json says {obs_dim}", f.observation.len())));
                }
                let finite32 = |v: &[f32]| v.iter().all(|x| x.is_finite());
                let finite64 = |v: &[f64]| v.iter().all(|x| x.is_finite());
                let ok = f.timestamp_s.is_finite()
                    && finite32(&f.observation)
                    && finite32(&f.action)
                    && f.action_human.is_none_or(|a| finite32(&a))
                    && f.action_ai.is_none_or(|a| finite32(&a))
                    && f.reward.is_finite()
                    && finite64(&f.vehicle)
                    && f.traffic.iter().all(|p| finite64(p))
                    && f.raw_input.is_none_or(|r| finite32(&r));
                if !ok {
                    return Err(bad(&path, format!("row {k}: NaN or infinity")));
                }
                let last = k + 1 == n;
                if !last && (f.terminated || f.truncated) {
                    return Err(bad(&path, format!("row {k}: terminated/truncated before the last frame")));
                }
                if last && !(f.terminated || f.truncated) {
                    return Err(bad(&path, "the last frame is neither terminated nor truncated".into()));
                }
            }
            expected_index += n as i64;
            report.episodes += 1;
            report.frames += n as u64;
            match e.kind {
                EpisodeKind::Demonstration => report.demonstrations += 1,
                EpisodeKind::Correction => report.corrections += 1,
            }
        }
        Ok(report)
    }
}
