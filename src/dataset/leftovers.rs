//! What a crash can leave in a dataset beside its logs, and which of it a
//! writer may remove. Only what `una` can prove its own goes:
//!
//! - the temporary file of one of its own atomic writes: `X.tmp` where `X`
//!   is a file `una` writes there (`meta/info.json`, `meta/episodes.jsonl`,
//!   …, `data/chunk-000/episode_000004.parquet`, a removal marker);
//! - the episode file of a commit that a crash cut short: the next episode's
//!   Parquet file while that episode's journal is still there (the journal
//!   goes only after the episode's line is written, and it recovers the
//!   episode), the journal named by that index or holding the episode the
//!   file's own record names;
//! - the episode file of a removal that a crash cut short: one whose removal
//!   marker (`.journal/episode_N.removing`, written before the removal
//!   starts) is still there.
//!
//! An episode file that the logs do not hold and nothing of the above
//! explains (its line was lost, the log emptied or cut by hand) is never
//! removed: opening the dataset to write is refused, naming it, and
//! `una dataset repair` rebuilds the logs from the files.

use std::path::{Path, PathBuf};

use super::journal::{JOURNAL_DIR, journal_name};
use super::schema::episode_path;

/// The files `una` writes atomically (as `X.tmp`, renamed) in `meta/`.
const META_FILES: [&str; 5] = ["info.json", "episodes.jsonl", "episodes_stats.jsonl", "tasks.jsonl", "recordings.jsonl"];

/// What a dataset holds that its logs do not account for.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Leftovers {
    /// Temporary files of interrupted atomic writes: removable.
    pub temporary: Vec<PathBuf>,
    /// Episode files of a commit or a removal a crash cut short: removable.
    pub unfinished: Vec<PathBuf>,
    /// Removal markers (each goes with its removal, finished or not).
    pub markers: Vec<PathBuf>,
    /// Episode files past the logs that nothing explains: never removed.
    pub unindexed: Vec<PathBuf>,
    /// Journals of episodes not yet committed (a writer recovers them).
    pub journals: usize,
}

impl Leftovers {
    /// Whether a writer has anything to recover or remove.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.temporary.is_empty()
            && self.unfinished.is_empty()
            && self.markers.is_empty()
            && self.unindexed.is_empty()
            && self.journals == 0
    }

    /// One line for a reader that leaves them be (`una dataset info`,
    /// `stats`), or `None` when there is nothing to say.
    #[must_use]
    pub fn note(&self, root: &Path) -> Option<String> {
        let mut parts = Vec::new();
        if !self.unindexed.is_empty() {
            parts.push(format!(
                "{} episode file(s) are not in meta/episodes.jsonl (`una dataset repair {}` rebuilds the index from them)",
                self.unindexed.len(),
                root.display()
            ));
        }
        if self.journals > 0 {
            parts.push(format!(
                "{} journal(s) a crash left wait to be recovered (by `una dataset validate` or the next recording)",
                self.journals
            ));
        }
        (!parts.is_empty()).then(|| format!("{}: {}", root.display(), parts.join("; ")))
    }
}

/// The file name of an episode's removal marker in `.journal/`.
#[must_use]
pub fn marker_name(episode_index: u64) -> String {
    format!("episode_{episode_index:06}.removing")
}

/// The index of the episode file at `path` when `path` is the very name
/// `una` gives that episode's file (its own chunk, six digits).
pub(super) fn episode_index(root: &Path, path: &Path) -> Option<u64> {
    let name = path.file_name()?.to_str()?;
    let i = name.strip_prefix("episode_")?.strip_suffix(".parquet")?.parse().ok()?;
    (root.join(episode_path(i)) == path).then_some(i)
}

fn names(dir: &Path) -> Vec<(String, PathBuf)> {
    let Ok(rd) = std::fs::read_dir(dir) else { return Vec::new() };
    let mut out: Vec<(String, PathBuf)> =
        rd.filter_map(Result::ok).filter_map(|e| Some((e.file_name().into_string().ok()?, e.path()))).collect();
    out.sort();
    out
}

/// Whether a journal holds the episode whose record the episode file at
/// `path` carries (its start time, seed and driver): the file of a commit
/// cut short, whatever index the journal was named by.
fn journal_holds(journals: &[(String, PathBuf)], path: &Path) -> bool {
    let Some(record) = super::parquet_io::read_parquet(path)
        .ok()
        .and_then(|d| d.record)
        .and_then(|r| serde_json::from_str::<super::schema::EpisodeMeta>(&r).ok())
    else {
        return false;
    };
    journals.iter().filter(|(n, _)| n.ends_with(".journal")).any(|(_, p)| {
        std::fs::read(p)
            .ok()
            .and_then(|b| super::journal::decode(&b).begin)
            .is_some_and(|b| b.start_time == record.start_time && b.start.seed == record.seed && b.start.driver == record.driver)
    })
}

/// Looks, without changing anything, for what `root` holds beside its
/// first `committed` episodes.
#[must_use]
pub fn find(root: &Path, committed: u64) -> Leftovers {
    let mut out = Leftovers::default();
    let journals = names(&root.join(JOURNAL_DIR));
    let journal_of = |i: u64| journals.iter().any(|(n, _)| *n == journal_name(i));
    let marked = |i: u64| journals.iter().any(|(n, _)| *n == marker_name(i));
    out.journals = journals.iter().filter(|(n, _)| n.ends_with(".journal")).count();
    out.markers = journals.iter().filter(|(n, _)| n.ends_with(".removing")).map(|(_, p)| p.clone()).collect();
    for (name, path) in names(&root.join("meta")) {
        if name.strip_suffix(".tmp").is_some_and(|f| META_FILES.contains(&f)) {
            out.temporary.push(path);
        }
    }
    // A removal marker's own write, cut short.
    for (name, path) in &journals {
        if name.strip_suffix(".tmp").is_some_and(|m| m.ends_with(".removing") && m.starts_with("episode_")) {
            out.temporary.push(path.clone());
        }
    }
    for (chunk, dir) in names(&root.join("data")) {
        if !chunk.starts_with("chunk-") {
            continue;
        }
        for (name, path) in names(&dir) {
            let ours = |file: &str| episode_index(root, &dir.join(file));
            if name.strip_suffix(".tmp").and_then(ours).is_some() {
                out.temporary.push(path);
            } else if let Some(i) = ours(&name).filter(|i| *i >= committed) {
                if (i == committed && (journal_of(i) || journal_holds(&journals, &path))) || marked(i) {
                    out.unfinished.push(path);
                } else {
                    out.unindexed.push(path);
                }
            }
        }
    }
    out
}
