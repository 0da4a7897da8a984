//! The dataset on disk: opening (with crash recovery), committing and
//! removing episodes atomically, reading and validating.
//!
//! Crash safety rests on three rules. (1) Every file but the two per-episode
//! logs is written to a `.tmp` sibling, synced, renamed into place, and its
//! folder synced, so a reader never sees half a file. The logs,
//! `meta/episodes_stats.jsonl` and `meta/episodes.jsonl`, grow by one line
//! per episode, appended and synced, so that a commit costs the same however
//! large the dataset is; a line counts once it is a whole record. (2)
//! `meta/episodes.jsonl` is the commit point: an episode exists once its
//! whole line is there, and its Parquet file and stats line are in place
//! before that line is written. (3) The episode being recorded lives in
//! `.journal/`, which is removed only after its line is written; opening a
//! dataset turns a journal left by a crash into a finished episode (marked
//! `truncated`, outcome `interrupted`, unless its end record made it) or
//! deletes it when it holds no frame or its episode was already committed. A
//! line cut off by a crash (no newline, not a whole record) is the commit
//! that crash interrupted when its episode's journal is still there: it is
//! dropped and the journal recovers the episode; without the journal it is
//! reported as corrupt, never dropped. Everything else (`info.json` totals,
//! stats) is derived and repaired on open, which leaves the logs whole.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

pub use super::error::DatasetError;
use super::error::{corrupt, io_err};
use super::files::{folder_of, remove_if_there};
pub use super::files::{sync_dir, try_lock_folder, write_atomic, write_atomic_with};
pub use super::journal::JOURNAL_DIR;
use super::journal::{self, JournalBegin, journal_name};
use super::leftovers;
pub use super::parquet_io::read_parquet;
use super::parquet_io::{DecodedEpisode, EpisodeIndices, decode_parquet_file, encode_parquet};
use super::schema::{CODEBASE_VERSION, DatasetSpec, EpisodeMeta, FORMAT_NAME, FORMAT_VERSION, Frame, Info, TaskRecord, episode_path};
use super::stats::episode_stats;

/// Checks that `root` holds a dataset or can be made one: a dataset is made
/// only in a new or empty folder, or one that a creation cut short left (its
/// lock, `meta/` and the temporary info.json), not among other files
/// (`--out .`, a run's folder, a dataset whose info.json is gone).
///
/// # Errors
/// [`DatasetError::NotEmpty`].
pub fn check_can_hold(root: &Path) -> Result<(), DatasetError> {
    if root.exists() && !root.join("meta/info.json").is_file() && !only_a_start(root) {
        return Err(DatasetError::NotEmpty(root.to_owned()));
    }
    Ok(())
}

/// Whether `root` is a folder holding nothing but what the start of a
/// dataset's creation makes before `meta/info.json`.
fn only_a_start(root: &Path) -> bool {
    let names = |dir: &Path| -> Option<Vec<std::ffi::OsString>> {
        Some(std::fs::read_dir(dir).ok()?.filter_map(Result::ok).map(|e| e.file_name()).collect())
    };
    let (Some(top), meta) = (names(root), names(&root.join("meta"))) else { return false };
    top.iter().all(|n| n == ".lock" || n == "meta") && meta.unwrap_or_default().iter().all(|n| n == "info.json.tmp")
}

/// A JSON-lines file as read: its records and where each one's line ends.
struct Jsonl<T> {
    items: Vec<T>,
    /// Byte offset just past each record's line (its newline included).
    ends: Vec<u64>,
    /// What follows the last newline, when it is not blank.
    tail: Tail,
}

/// The text after a JSON-lines file's last newline.
enum Tail {
    /// Nothing but whitespace.
    None,
    /// A whole record without its newline (a hand-edited file, say): kept.
    Whole,
    /// Not a record: an append cut off, or a hand edit gone wrong. Holds the
    /// parse error, with its line number.
    Cut(String),
}

fn parse_jsonl<T: serde::de::DeserializeOwned>(path: &Path, text: &str) -> Result<Jsonl<T>, DatasetError> {
    let mut out = Jsonl { items: Vec::new(), ends: Vec::new(), tail: Tail::None };
    let mut offset = 0u64;
    for (i, line) in text.split_inclusive('\n').enumerate() {
        offset += line.len() as u64;
        if line.trim().is_empty() {
            continue;
        }
        let parsed = serde_json::from_str(line);
        if !line.ends_with('\n') {
            match parsed {
                Ok(item) => {
                    out.items.push(item);
                    out.ends.push(offset);
                    out.tail = Tail::Whole;
                }
                Err(e) => out.tail = Tail::Cut(format!("line {}: {e}", i + 1)),
            }
            break;
        }
        out.items.push(parsed.map_err(|e| corrupt(path, format!("line {}: {e}", i + 1)))?);
        out.ends.push(offset);
    }
    Ok(out)
}

fn read_jsonl<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Jsonl<T>, DatasetError> {
    match std::fs::read_to_string(path) {
        Ok(text) => parse_jsonl(path, &text),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Jsonl { items: Vec::new(), ends: Vec::new(), tail: Tail::None }),
        Err(e) => Err(io_err(path)(e)),
    }
}

/// [`read_jsonl`] for a file that is only ever replaced whole: any line that
/// is not a record is corrupt.
fn read_jsonl_whole<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Vec<T>, DatasetError> {
    let file = read_jsonl(path)?;
    match file.tail {
        Tail::Cut(message) => Err(corrupt(path, message)),
        Tail::None | Tail::Whole => Ok(file.items),
    }
}

/// Reads and checks the `meta/info.json` of the dataset at `root`.
///
/// # Errors
/// [`DatasetError::NotADataset`] where there is none; when it does not
/// read, is of a newer format or says fewer than 1 frame per second.
pub(super) fn read_info(root: &Path) -> Result<Info, DatasetError> {
    let info_path = root.join("meta/info.json");
    if !info_path.is_file() {
        return Err(DatasetError::NotADataset(root.to_owned()));
    }
    let text = std::fs::read_to_string(&info_path).map_err(io_err(&info_path))?;
    let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| corrupt(&info_path, e.to_string()))?;
    check_version(&info_path, &value)?;
    let info: Info = serde_json::from_value(value).map_err(|e| corrupt(&info_path, e.to_string()))?;
    if info.fps < 1 {
        return Err(corrupt(&info_path, format!("fps {}: a dataset runs at 1 frame per second or more", info.fps)));
    }
    Ok(info)
}

pub(super) fn jsonl<T: serde::Serialize>(items: &[T]) -> Vec<u8> {
    let mut out = Vec::new();
    for it in items {
        if let Ok(line) = serde_json::to_vec(it) {
            out.extend_from_slice(&line);
            out.push(b'\n');
        }
    }
    out
}

fn jsonl_line<T: serde::Serialize>(path: &Path, item: &T) -> Result<Vec<u8>, DatasetError> {
    let mut line = serde_json::to_vec(item).map_err(|e| corrupt(path, e.to_string()))?;
    line.push(b'\n');
    Ok(line)
}

/// Appends one line to a log whose first `committed` bytes are its whole
/// lines, and syncs it. Whatever lies past them (the rest of an append that
/// failed) is cut off first. Returns the log's new length.
fn append_line(path: &Path, committed: u64, line: &[u8]) -> Result<u64, DatasetError> {
    use std::io::{Seek as _, SeekFrom};
    let mut f = File::options().create(true).truncate(false).write(true).open(path).map_err(io_err(path))?;
    f.set_len(committed).map_err(io_err(path))?;
    f.seek(SeekFrom::Start(committed)).map_err(io_err(path))?;
    f.write_all(line).map_err(io_err(path))?;
    f.sync_data().map_err(io_err(path))?;
    if committed == 0 {
        sync_dir(folder_of(path))?;
    }
    Ok(committed + line.len() as u64)
}

/// The byte lengths of the two logs when they hold exactly the store's
/// episodes and stats, each a whole line.
#[derive(Debug, Clone, Copy)]
struct LogLengths {
    episodes: u64,
    stats: u64,
}

/// What opening a dataset did to recover from an earlier crash.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Recovery {
    /// Episodes rebuilt from journals.
    pub recovered: Vec<u64>,
    /// Journals deleted (empty, or already committed).
    pub discarded_journals: usize,
    /// Files of writes a crash cut short removed: temporary files and
    /// episode files of an unfinished commit or removal (only `una`'s own,
    /// see [`leftovers`]).
    pub removed_files: usize,
}

/// An open dataset. Holds the dataset's lock while it lives.
#[derive(Debug)]
pub struct Store {
    root: PathBuf,
    info: Info,
    episodes: Vec<EpisodeMeta>,
    stats: Vec<serde_json::Value>,
    tasks: Vec<TaskRecord>,
    recovery: Recovery,
    /// Where the logs end on disk, when they match `episodes` and `stats`
    /// line for line, so that a commit can append; `None` makes the next
    /// write rewrite them whole.
    logs: Option<LogLengths>,
    _lock: Option<File>,
}

/// A frame where the human drove: `(observation.state, action.human)`.
pub type HumanFrame = (Vec<f32>, [f32; 2]);

/// What a dataset holds at one moment: its episodes and frames, and a
/// digest of every episode's metadata (`meta/episodes.jsonl`: index,
/// driver, scenario, seed, length, outcome, start time), which changes
/// when an episode is added, removed or recorded again.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct DatasetVersion {
    /// Episodes.
    pub episodes: u64,
    /// Frames over every episode.
    pub frames: u64,
    /// CRC-32 of the episodes' metadata, hex.
    pub digest: String,
}

impl std::fmt::Display for DatasetVersion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} episodes, {} frames, digest {}", self.episodes, self.frames, self.digest)
    }
}

impl Store {
    pub(super) fn lock(root: &Path) -> Result<File, DatasetError> {
        try_lock_folder(root)?.ok_or_else(|| DatasetError::Locked(root.to_owned()))
    }

    /// Opens an existing dataset, recovering any episode a crash interrupted.
    ///
    /// # Errors
    /// When the folder is not a dataset, a meta file is corrupt, the format is
    /// newer than this build, or another process holds it.
    pub fn open(root: &Path) -> Result<Self, DatasetError> {
        if !root.join("meta/info.json").is_file() {
            return Err(DatasetError::NotADataset(root.to_owned()));
        }
        Self::open_locked(root, Self::lock(root)?)
    }

    /// [`Store::open`] under a lock already taken.
    pub(super) fn open_locked(root: &Path, lock: File) -> Result<Self, DatasetError> {
        let mut store = Self::read_meta(root, Some(lock))?;
        store.remove_leftovers()?;
        store.fill_stats()?;
        store.recover_journals()?;
        store.repair_derived()?;
        Ok(store)
    }

    /// Opens an existing dataset for reading only: no lock, no recovery.
    /// It sees the committed episodes (`meta/episodes.jsonl` is the commit
    /// point, every other file is replaced atomically, and a line still being
    /// appended is not yet an episode), so it can read a dataset another
    /// process is recording into; an episode in progress or interrupted is
    /// not among them.
    ///
    /// # Errors
    /// When the folder is not a dataset, a meta file is corrupt or the format
    /// is newer than this build.
    pub fn open_read(root: &Path) -> Result<Self, DatasetError> {
        Self::read_meta(root, None)
    }

    fn read_meta(root: &Path, lock: Option<File>) -> Result<Self, DatasetError> {
        let info = read_info(root)?;
        let episodes_path = root.join("meta/episodes.jsonl");
        // A line cut off is a commit in progress, or one a crash interrupted,
        // when its episode's journal is there (the journal goes only after
        // the line is whole); otherwise it is corrupt. A reader without the
        // lock may see the journal go as that commit ends: it reads once more.
        let journal_there = |n: usize| root.join(JOURNAL_DIR).join(journal_name(n as u64)).is_file();
        let mut episodes: Jsonl<EpisodeMeta> = read_jsonl(&episodes_path)?;
        if lock.is_none() && matches!(episodes.tail, Tail::Cut(_)) && !journal_there(episodes.items.len()) {
            episodes = read_jsonl(&episodes_path)?;
        }
        if let Tail::Cut(message) = &episodes.tail
            && !journal_there(episodes.items.len())
        {
            return Err(corrupt(&episodes_path, message.clone()));
        }
        let mut whole = matches!(episodes.tail, Tail::None);
        for (i, e) in episodes.items.iter().enumerate() {
            if e.episode_index != i as u64 {
                return Err(corrupt(&episodes_path, format!("line {} has episode_index {}", i + 1, e.episode_index)));
            }
        }
        if episodes.items.iter().try_fold(0u64, |a, e| a.checked_add(e.length)).is_none() {
            return Err(corrupt(&episodes_path, "the episodes' lengths add up past 2^64: a length is corrupt"));
        }
        // Stats are derived: a line cut off or missing is recomputed, one
        // past the episodes (a commit cut off after it) dropped.
        let mut stats: Jsonl<serde_json::Value> = read_jsonl(&root.join("meta/episodes_stats.jsonl"))?;
        let n = episodes.items.len();
        whole &= matches!(stats.tail, Tail::None) && stats.items.len() == n;
        stats.items.truncate(n);
        let tasks: Vec<TaskRecord> = read_jsonl_whole(&root.join("meta/tasks.jsonl"))?;
        let logs = whole
            .then(|| LogLengths { episodes: episodes.ends.last().copied().unwrap_or(0), stats: stats.ends.last().copied().unwrap_or(0) });
        Ok(Self {
            root: root.to_owned(),
            info,
            episodes: episodes.items,
            stats: stats.items,
            tasks,
            recovery: Recovery::default(),
            logs,
            _lock: lock,
        })
    }

    /// Opens the dataset at `root` for appending, creating it if the folder
    /// has none, and checks that its features match `spec`.
    ///
    /// # Errors
    /// As [`Store::open`], plus [`DatasetError::Mismatch`] when the existing
    /// dataset was recorded with another observation, rate or scenario.
    pub fn create_or_open(root: &Path, spec: &DatasetSpec) -> Result<Self, DatasetError> {
        // One lock from creation to the open store: taking it a second time
        // could fail while a process forked meanwhile (by any thread) still
        // shares the first one until it execs.
        let lock = if root.join("meta/info.json").is_file() {
            Self::lock(root)?
        } else {
            check_can_hold(root)?;
            std::fs::create_dir_all(root.join("meta")).map_err(io_err(root))?;
            let lock = Self::lock(root)?;
            let info = spec.new_info();
            let bytes = serde_json::to_vec_pretty(&info).map_err(|e| corrupt(root, e.to_string()))?;
            write_atomic(&root.join("meta/info.json"), &bytes)?;
            lock
        };
        let mut store = Self::open_locked(root, lock)?;
        store.check_compatible(spec)?;
        if store.add_scenarios(spec) {
            // On disk before any journal exists: recovering an episode of a
            // scenario needs it registered.
            store.write_meta()?;
        }
        Ok(store)
    }

    fn check_compatible(&self, spec: &DatasetSpec) -> Result<(), DatasetError> {
        let path = self.root.join("meta/info.json");
        let mismatch = |message: String| DatasetError::Mismatch { path: path.clone(), message };
        let hash = format!("{:016x}", spec.observation_layout_hash);
        if self.info.una.observation_layout_hash != hash {
            return Err(mismatch(format!("observation layout {} here, {hash} being recorded", self.info.una.observation_layout_hash)));
        }
        if self.info.fps != spec.fps || self.info.una.physics_hz != spec.physics_hz {
            return Err(mismatch(format!(
                "rates {}/{} Hz here, {}/{} Hz being recorded",
                self.info.fps, self.info.una.physics_hz, spec.fps, spec.physics_hz
            )));
        }
        if self.info.features != spec.features() {
            return Err(mismatch("the features (columns, shapes or names) differ".into()));
        }
        for (name, entry) in &spec.scenarios {
            if let Some(have) = self.info.una.scenarios.get(name)
                && have != entry
            {
                return Err(mismatch(format!(
                    "scenario '{name}' was recorded as task {} with fingerprint {}, now task {} with {}",
                    have.task_index, have.fingerprint, entry.task_index, entry.fingerprint
                )));
            }
            if let Some((other, _)) = self.info.una.scenarios.iter().find(|(n, e)| *n != name && e.task_index == entry.task_index) {
                return Err(mismatch(format!("task index {} is '{other}' here, '{name}' being recorded", entry.task_index)));
            }
        }
        Ok(())
    }

    /// Registers the spec's scenarios; true when one was new.
    fn add_scenarios(&mut self, spec: &DatasetSpec) -> bool {
        let mut added = false;
        for (name, entry) in &spec.scenarios {
            if !self.info.una.scenarios.contains_key(name) {
                self.info.una.scenarios.insert(name.clone(), entry.clone());
                added = true;
            }
        }
        added
    }

    /// The dataset's folder.
    #[must_use]
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// `meta/info.json`.
    #[must_use]
    pub fn info(&self) -> &Info {
        &self.info
    }

    /// What the dataset holds now ([`DatasetVersion`]), for a study that
    /// reads it to tell later whether it has changed since.
    #[must_use]
    pub fn version(&self) -> DatasetVersion {
        let episodes = self.episodes();
        let listing = serde_json::to_vec(episodes).unwrap_or_default();
        DatasetVersion {
            episodes: episodes.len() as u64,
            frames: self.total_frames(),
            digest: format!("{:08x}", crc32fast::hash(&listing)),
        }
    }

    /// `meta/episodes.jsonl`.
    #[must_use]
    pub fn episodes(&self) -> &[EpisodeMeta] {
        &self.episodes
    }

    /// What opening recovered.
    #[must_use]
    pub fn recovery(&self) -> &Recovery {
        &self.recovery
    }

    /// What the folder holds beside the committed episodes, left as it is
    /// (journals, files of writes a crash cut short, unindexed episode
    /// files): what a writer's open would recover, or refuse.
    #[must_use]
    pub fn leftovers(&self) -> leftovers::Leftovers {
        leftovers::find(&self.root, self.episodes.len() as u64)
    }

    /// Total frames of the committed episodes.
    #[must_use]
    pub fn total_frames(&self) -> u64 {
        // Saturating: lengths from a file are not trusted to add up
        // (validate names a log whose lengths overflow).
        self.episodes.iter().fold(0u64, |a, e| a.saturating_add(e.length))
    }

    /// Path of the journal for an episode index.
    #[must_use]
    pub fn journal_path(&self, episode_index: u64) -> PathBuf {
        self.root.join(JOURNAL_DIR).join(journal_name(episode_index))
    }

    /// Reads one episode's Parquet file.
    ///
    /// # Errors
    /// When the index is out of range or the file is missing or corrupt.
    pub fn read_episode(&self, episode_index: u64) -> Result<DecodedEpisode, DatasetError> {
        let path = self.root.join(episode_path(episode_index));
        if episode_index >= self.episodes.len() as u64 {
            return Err(corrupt(&path, format!("no episode {episode_index} (the dataset has {})", self.episodes.len())));
        }
        // A file whose line holds its CRC-32 is read only as it was committed.
        let bytes = std::fs::read(&path).map_err(io_err(&path))?;
        if let Some(want) = &self.episodes[episode_index as usize].crc32 {
            let crc = crc_hex(&bytes);
            if crc != *want {
                return Err(corrupt(&path, format!("CRC-32 {crc}, but {want} when it was committed: the file changed since")));
            }
        }
        let d = decode_parquet_file(&path, bytes)?;
        let length = self.episodes[episode_index as usize].length;
        if d.frames.len() as u64 != length {
            return Err(corrupt(&path, format!("{} rows, meta/episodes.jsonl says {length}", d.frames.len())));
        }
        // Every row of a file has one width (a fixed-size list); it must be
        // the dataset's, or a reader would take the rows apart wrongly.
        let want = self.info.features.get("observation.state").and_then(|f| f.shape.first().copied());
        if let (Some(f), Some(want)) = (d.frames.first(), want)
            && i64::try_from(f.observation.len()).ok() != Some(want)
        {
            return Err(corrupt(&path, format!("row 0: {} observation entries, info.json says {want}", f.observation.len())));
        }
        Ok(d)
    }

    /// The frames of episode `episode_index` where the human drove
    /// (`intervention`), as `(observation.state, action.human)`: what a
    /// human model learns from (demonstrations, and the takeovers of a
    /// corrections dataset).
    ///
    /// # Errors
    /// As [`Store::read_episode`], and [`DatasetError::Corrupt`] naming the
    /// file and row where such a frame holds NaN or infinity (a model fitted
    /// on it would be NaN throughout).
    pub fn human_frames(&self, episode_index: u64) -> Result<Vec<HumanFrame>, DatasetError> {
        let d = self.read_episode(episode_index)?;
        let mut out = Vec::new();
        for (k, f) in d.frames.into_iter().enumerate().filter(|(_, f)| f.intervention) {
            let Some(a) = f.action_human else { continue };
            if !f.observation.iter().chain(&a).all(|v| v.is_finite()) {
                let path = self.root.join(episode_path(episode_index));
                return Err(corrupt(&path, format!("row {k}: NaN or infinity in observation.state or action.human")));
            }
            out.push((f.observation, a));
        }
        Ok(out)
    }

    /// Commits a finished episode: Parquet file, stats, info, then the
    /// episode line (the commit point). Returns its record.
    ///
    /// # Errors
    /// On I/O failure or when the frames cannot be encoded; nothing is
    /// committed then.
    pub fn commit_episode(
        &mut self,
        begin: &JournalBegin,
        frames: &[Frame],
        outcome: &str,
        recovered: bool,
    ) -> Result<EpisodeMeta, DatasetError> {
        let index = self.episodes.len() as u64;
        let scenario = &begin.start.scenario;
        let task_index = self.info.una.scenarios.get(scenario).map(|s| s.task_index).ok_or_else(|| DatasetError::Mismatch {
            path: self.root.join("meta/info.json"),
            message: format!("scenario '{scenario}' is not registered in this dataset"),
        })?;
        let ix = EpisodeIndices { episode_index: index, first_index: self.total_frames(), task_index };
        let path = self.root.join(episode_path(index));
        let meta = EpisodeMeta {
            episode_index: index,
            tasks: vec![scenario.clone()],
            length: frames.len() as u64,
            driver: begin.start.driver.clone(),
            scenario: scenario.clone(),
            task_index,
            seed: begin.start.seed,
            outcome: outcome.to_owned(),
            success: outcome == "success",
            kind: begin.start.kind,
            start_time: begin.start_time.clone(),
            duration_s: frames.len() as f64 / f64::from(self.info.fps.max(1)),
            recovered,
            crc32: None,
        };
        // The file carries its own record, so that `una dataset repair`
        // can rebuild the logs from the files; the log's line adds the
        // file's CRC-32.
        let record = serde_json::to_string(&meta).map_err(|e| corrupt(&path, e.to_string()))?;
        let bytes = encode_parquet(frames, ix, Some(&record)).map_err(|e| corrupt(&path, e.to_string()))?;
        let meta = EpisodeMeta { crc32: Some(crc_hex(&bytes)), ..meta };
        write_atomic(&path, &bytes)?;
        self.stats.truncate(self.episodes.len());
        self.stats.push(episode_stats(index, frames, ix));
        self.episodes.push(meta.clone());
        let written = match self.logs {
            Some(logs) => self.append_meta(logs),
            None => self.write_meta(),
        };
        if let Err(e) = written {
            // Nothing is committed: the episode's line is not (whole) on
            // disk, and the next write rewrites the logs whole.
            self.episodes.pop();
            self.stats.truncate(self.episodes.len());
            self.logs = None;
            return Err(e);
        }
        Ok(meta)
    }

    /// Removes the last episode (to re-record it). Returns its record.
    ///
    /// # Errors
    /// On I/O failure.
    pub fn remove_last(&mut self) -> Result<Option<EpisodeMeta>, DatasetError> {
        let Some(index) = self.episodes.last().map(|e| e.episode_index) else { return Ok(None) };
        // The marker says, should a crash cut the removal short, that the
        // episode file left behind is being removed (see `leftovers`).
        let marker = self.root.join(JOURNAL_DIR).join(leftovers::marker_name(index));
        write_atomic(&marker, b"")?;
        let Some(last) = self.episodes.pop() else { return Ok(None) };
        let stats = self.stats.split_off(self.episodes.len().min(self.stats.len()));
        if let Err(e) = self.write_meta() {
            self.episodes.push(last);
            self.stats.extend(stats);
            self.logs = None;
            return Err(e);
        }
        remove_if_there(&self.root.join(episode_path(last.episode_index)))?;
        remove_if_there(&marker)?;
        Ok(Some(last))
    }

    /// Brings `info.json`'s totals to the store's episodes.
    fn refresh_info(&mut self) {
        let n = self.episodes.len() as u64;
        let mut drivers: Vec<String> = self.episodes.iter().map(|e| e.driver.clone()).collect();
        drivers.sort();
        drivers.dedup();
        self.info.total_episodes = n;
        self.info.total_frames = self.total_frames();
        self.info.total_tasks = self.tasks.len() as u64;
        self.info.total_chunks = n.div_ceil(self.info.chunks_size.max(1));
        self.info.splits = BTreeMap::from([("train".to_owned(), format!("0:{n}"))]);
        self.info.una.drivers = drivers;
    }

    fn write_info(&mut self) -> Result<(), DatasetError> {
        self.refresh_info();
        let path = self.root.join("meta/info.json");
        let info = serde_json::to_vec_pretty(&self.info).map_err(|e| corrupt(&path, e.to_string()))?;
        write_atomic(&path, &info)
    }

    /// Writes the whole meta: stats, tasks, info, then episodes (the commit
    /// point), each replaced atomically.
    fn write_meta(&mut self) -> Result<(), DatasetError> {
        let meta = self.root.join("meta");
        self.logs = None;
        self.tasks = self.info.una.scenarios.iter().map(|(name, e)| TaskRecord { task_index: e.task_index, task: name.clone() }).collect();
        self.tasks.sort_by_key(|t| t.task_index);
        let stats = jsonl(&self.stats[..self.episodes.len().min(self.stats.len())]);
        write_atomic(&meta.join("episodes_stats.jsonl"), &stats)?;
        write_atomic(&meta.join("tasks.jsonl"), &jsonl(&self.tasks))?;
        self.write_info()?;
        let episodes = jsonl(&self.episodes);
        write_atomic(&meta.join("episodes.jsonl"), &episodes)?;
        if self.stats.len() == self.episodes.len() {
            self.logs = Some(LogLengths { episodes: episodes.len() as u64, stats: stats.len() as u64 });
        }
        Ok(())
    }

    /// Commits the last episode by appending its stats line, replacing
    /// `info.json`, then appending its episode line (the commit point).
    fn append_meta(&mut self, logs: LogLengths) -> Result<(), DatasetError> {
        let meta = self.root.join("meta");
        let stats_path = meta.join("episodes_stats.jsonl");
        let episodes_path = meta.join("episodes.jsonl");
        let (Some(stats), Some(episode)) = (self.stats.last(), self.episodes.last()) else { return Ok(()) };
        let stats_line = jsonl_line(&stats_path, stats)?;
        let episode_line = jsonl_line(&episodes_path, episode)?;
        let stats_len = append_line(&stats_path, logs.stats, &stats_line)?;
        self.write_info()?;
        let episodes_len = append_line(&episodes_path, logs.episodes, &episode_line)?;
        self.logs = Some(LogLengths { episodes: episodes_len, stats: stats_len });
        Ok(())
    }

    /// Removes what a crash left that is provably `una`'s own
    /// ([`leftovers`]); refuses, changing nothing, when an episode file is
    /// there that the logs do not hold and no crash explains.
    fn remove_leftovers(&mut self) -> Result<(), DatasetError> {
        let left = leftovers::find(&self.root, self.episodes.len() as u64);
        if let Some(first) = left.unindexed.first() {
            return Err(DatasetError::Unindexed { root: self.root.clone(), count: left.unindexed.len(), first: first.clone() });
        }
        for p in left.temporary.iter().chain(&left.unfinished) {
            remove_if_there(p)?;
            self.recovery.removed_files += 1;
        }
        for p in &left.markers {
            remove_if_there(p)?;
        }
        Ok(())
    }

    fn recover_journals(&mut self) -> Result<(), DatasetError> {
        let dir = self.root.join(JOURNAL_DIR);
        let Ok(rd) = std::fs::read_dir(&dir) else { return Ok(()) };
        let mut paths: Vec<PathBuf> =
            rd.filter_map(Result::ok).map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x == "journal")).collect();
        paths.sort();
        for path in paths {
            let bytes = std::fs::read(&path).map_err(io_err(&path))?;
            let c = journal::decode(&bytes);
            // Its episode was committed (under whatever index: a recorder
            // that numbered it ahead of the log, a repair that indexed its
            // file): the same start, seed and driver.
            let committed = c.begin.as_ref().is_some_and(|b| {
                self.episodes.iter().any(|e| e.start_time == b.start_time && e.seed == b.start.seed && e.driver == b.start.driver)
            });
            match c.begin {
                Some(begin) if !committed && !c.frames.is_empty() => {
                    let mut frames = c.frames;
                    let (outcome, recovered) = match c.end {
                        Some(end) => (end.outcome, false),
                        None => ("interrupted".to_owned(), true),
                    };
                    if let Some(last) = frames.last_mut()
                        && !last.terminated
                    {
                        last.truncated = true;
                    }
                    let meta = self.commit_episode(&begin, &frames, &outcome, recovered)?;
                    self.recovery.recovered.push(meta.episode_index);
                }
                _ => self.recovery.discarded_journals += 1,
            }
            std::fs::remove_file(&path).map_err(io_err(&path))?;
        }
        sync_dir(&dir)
    }

    /// Recomputes the stats a crash (or a hand) took from the stats log, so
    /// that a recovered episode's stats line lands in its place.
    fn fill_stats(&mut self) -> Result<(), DatasetError> {
        for i in self.stats.len()..self.episodes.len() {
            let e = self.read_episode(i as u64)?;
            let first = e.index.first().copied().unwrap_or(0);
            let ix = EpisodeIndices { episode_index: i as u64, first_index: first.max(0) as u64, task_index: self.episodes[i].task_index };
            self.stats.push(episode_stats(i as u64, &e.frames, ix));
            self.logs = None;
        }
        Ok(())
    }

    /// Rewrites the meta when a crash left a derived part stale or a log
    /// not whole.
    fn repair_derived(&mut self) -> Result<(), DatasetError> {
        let stale =
            self.logs.is_none() || self.info.total_episodes != self.episodes.len() as u64 || self.info.total_frames != self.total_frames();
        if stale {
            self.write_meta()?;
        }
        Ok(())
    }
}

/// CRC-32 of a file's bytes, as the log records it (8 hex digits).
#[must_use]
pub fn crc_hex(bytes: &[u8]) -> String {
    format!("{:08x}", crc32fast::hash(bytes))
}

fn check_version(path: &Path, info: &serde_json::Value) -> Result<(), DatasetError> {
    let cv = info.get("codebase_version").and_then(|v| v.as_str()).unwrap_or("");
    if cv != CODEBASE_VERSION {
        return Err(corrupt(path, format!("codebase_version '{cv}', expected '{CODEBASE_VERSION}'")));
    }
    let una = info.get("una").ok_or_else(|| corrupt(path, "no 'una' block: not written by una"))?;
    let format = una.get("format").and_then(|v| v.as_str()).unwrap_or("");
    if format != FORMAT_NAME {
        return Err(corrupt(path, format!("format '{format}', expected '{FORMAT_NAME}'")));
    }
    let version = una.get("format_version").and_then(|v| v.as_str()).unwrap_or("");
    let major = version
        .split('.')
        .next()
        .and_then(|m| m.parse::<u32>().ok())
        .ok_or_else(|| corrupt(path, format!("format_version '{version}'")))?;
    if major > FORMAT_VERSION.0 {
        return Err(DatasetError::NewerVersion {
            path: path.to_owned(),
            found: version.to_owned(),
            supported: format!("{}.{}", FORMAT_VERSION.0, FORMAT_VERSION.1),
        });
    }
    Ok(())
}
