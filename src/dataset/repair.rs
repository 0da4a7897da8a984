//! `una dataset repair`: rebuilds a dataset's episode log
//! (`meta/episodes.jsonl`) from its episode files when the log was lost,
//! emptied or cut short, so that no recorded episode is lost with it.
//!
//! Each episode's record comes from the log's own line where that line is
//! still there and fits the file, else from the record the file carries
//! (every episode file `una` writes holds its line in its Parquet key-value
//! metadata, under [`RECORD_KEY`]). A file with neither cannot be indexed:
//! the repair then changes nothing and names it.
//!
//! Every file is checked as a reader checks it (it decodes, its rows and
//! width fit, its CRC-32 is the one the old log recorded where it did)
//! before anything is written; then the stats log is emptied (it is
//! derived, and recomputed), the episode log replaced whole (the commit
//! point), and the dataset opened as a writer opens it, which recomputes
//! the stats and totals and recovers any journal. A crash at any point
//! leaves the episode files as they were, and a second repair finishes the
//! work.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::error::{DatasetError, corrupt, io_err};
use super::journal::JOURNAL_DIR;
use super::leftovers;
use super::parquet_io::RECORD_KEY;
use super::parquet_io::decode_parquet_file;
use super::schema::{EpisodeMeta, episode_path};
use super::store::{Store, crc_hex, jsonl, read_info, write_atomic};

/// What a repair did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RepairReport {
    /// Episodes in the rebuilt log.
    pub episodes: u64,
    /// Of them, records taken from the old log.
    pub from_log: u64,
    /// Of them, records taken from the episode files themselves.
    pub from_files: u64,
    /// Lines of the old log (whole records).
    pub old_lines: u64,
}

/// The episode files of `root`, by index, with the names `una` gives them.
fn episode_files(root: &Path) -> BTreeMap<u64, PathBuf> {
    let mut out = BTreeMap::new();
    let Ok(chunks) = std::fs::read_dir(root.join("data")) else { return out };
    for chunk in chunks.filter_map(Result::ok).map(|e| e.path()) {
        let Ok(files) = std::fs::read_dir(&chunk) else { continue };
        for path in files.filter_map(Result::ok).map(|e| e.path()) {
            if let Some(i) = leftovers::episode_index(root, &path) {
                out.insert(i, path);
            }
        }
    }
    out
}

/// The old log's whole records, by line (a line that does not read is `None`).
fn old_log(path: &Path) -> Result<Vec<Option<EpisodeMeta>>, DatasetError> {
    match std::fs::read_to_string(path) {
        Ok(text) => Ok(text.lines().map(|l| serde_json::from_str(l).ok()).collect()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
        Err(e) => Err(io_err(path)(e)),
    }
}

impl Store {
    /// Rebuilds the episode log of the dataset at `root` from its episode
    /// files, then opens it (recovering journals as a writer does).
    ///
    /// # Errors
    /// When `root` is not a dataset, another process holds it, the episode
    /// files do not run from 0 without a gap, a file does not decode, or a
    /// file has no record to index it by (nothing is changed then).
    pub fn repair(root: &Path) -> Result<(Self, RepairReport), DatasetError> {
        // A folder that is not a dataset gets no lock file.
        if !root.join("meta/info.json").is_file() {
            return Err(DatasetError::NotADataset(root.to_owned()));
        }
        let lock = Self::lock(root)?;
        let info = read_info(root)?;
        let log_path = root.join("meta/episodes.jsonl");
        let old = old_log(&log_path)?;
        let mut report = RepairReport { old_lines: old.iter().flatten().count() as u64, ..RepairReport::default() };
        let mut records = Vec::new();
        // A file whose removal a crash cut short is not indexed again: the
        // open below finishes its removal.
        let obs_width = info.features.get("observation.state").and_then(|f| f.shape.first().copied());
        let removing = |i: &u64| root.join(JOURNAL_DIR).join(leftovers::marker_name(*i)).is_file();
        let files = episode_files(root).into_iter().filter(|(i, _)| !removing(i));
        for (k, (i, path)) in files.enumerate() {
            if i != k as u64 {
                let missing = root.join(episode_path(k as u64));
                return Err(corrupt(
                    &missing,
                    format!("missing, with episode {i} after it: the episode files must run from 0 without a gap"),
                ));
            }
            // Everything a reader checks is checked before anything is
            // written: a file the rebuilt log could not be read by is named.
            let bytes = std::fs::read(&path).map_err(io_err(&path))?;
            let crc = crc_hex(&bytes);
            let d = decode_parquet_file(&path, bytes)?;
            let n = d.frames.len() as u64;
            if let (Some(f), Some(want)) = (d.frames.first(), obs_width)
                && i64::try_from(f.observation.len()).ok() != Some(want)
            {
                return Err(corrupt(
                    &path,
                    format!("{} observation entries, info.json says {want}; nothing was changed", f.observation.len()),
                ));
            }
            let fits = |m: &EpisodeMeta| m.episode_index == i && m.length == n && info.una.scenarios.contains_key(&m.scenario);
            let in_log = old.get(k).cloned().flatten().filter(fits);
            if let Some(want) = in_log.as_ref().and_then(|m| m.crc32.clone())
                && want != crc
            {
                return Err(corrupt(
                    &path,
                    format!(
                        "CRC-32 {crc}, but {want} when meta/episodes.jsonl's line was committed: the file changed since, and which is right cannot be told; nothing was changed"
                    ),
                ));
            }
            let in_file = d.record.as_deref().and_then(|r| serde_json::from_str::<EpisodeMeta>(r).ok()).filter(fits);
            let record = match (in_log, in_file) {
                (Some(m), _) => {
                    report.from_log += 1;
                    m
                }
                (None, Some(m)) => {
                    report.from_files += 1;
                    EpisodeMeta { crc32: Some(crc.clone()), ..m }
                }
                (None, None) => {
                    return Err(corrupt(
                        &path,
                        format!(
                            "meta/episodes.jsonl has no line for it and the file carries no record ({RECORD_KEY}: recorded by an older una): it cannot be indexed; nothing was changed"
                        ),
                    ));
                }
            };
            records.push(record);
        }
        report.episodes = records.len() as u64;
        // The open removes the leftovers of unfinished writes, as any open.
        write_atomic(&root.join("meta/episodes_stats.jsonl"), b"")?;
        write_atomic(&log_path, &jsonl(&records))?;
        Ok((Self::open_locked(root, lock)?, report))
    }
}
