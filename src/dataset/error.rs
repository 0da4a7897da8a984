//! Why a dataset could not be opened, written or trusted, and the two
//! helpers that name the file at fault.

use std::path::{Path, PathBuf};

/// Why a dataset could not be opened, written or trusted.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// An I/O operation failed.
    #[error("{path}: {message}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The OS error.
        message: String,
    },
    /// The folder has no `meta/info.json`.
    #[error("{0}: not a dataset (no meta/info.json)")]
    NotADataset(PathBuf),
    /// A new dataset was to be made in a folder that holds other things
    /// (or in a file).
    #[error("{0}: not a dataset, and not an empty folder to make one in: record into a new or empty folder")]
    NotEmpty(PathBuf),
    /// A file is not what it should be.
    #[error("{path}: corrupt: {message}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The dataset was written by a newer format.
    #[error("{path}: format {found} is newer than this build reads ({supported}); upgrade una")]
    NewerVersion {
        /// The file.
        path: PathBuf,
        /// Version found.
        found: String,
        /// Version supported.
        supported: String,
    },
    /// The dataset's features or scenarios differ from what is being added.
    #[error("{path}: does not match: {message}")]
    Mismatch {
        /// The file.
        path: PathBuf,
        /// What differs.
        message: String,
    },
    /// Another process holds the dataset.
    #[error("{0}: the dataset is in use by another process")]
    Locked(PathBuf),
    /// Episode files that the logs do not hold and no crash explains: a
    /// writer leaves them and the dataset be.
    #[error(
        "{root}: {count} episode file(s) are not in meta/episodes.jsonl (first {first}); nothing was changed; `una dataset repair {root}` rebuilds the index from them"
    )]
    Unindexed {
        /// The dataset.
        root: PathBuf,
        /// How many such files.
        count: usize,
        /// The first of them.
        first: PathBuf,
    },
    /// The recorder was used out of order or its writer stopped.
    #[error("recorder: {0}")]
    Recorder(String),
}

pub(super) fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> DatasetError + '_ {
    move |e| DatasetError::Io { path: path.to_owned(), message: e.to_string() }
}

pub(super) fn corrupt(path: &Path, message: impl Into<String>) -> DatasetError {
    DatasetError::Corrupt { path: path.to_owned(), message: message.into() }
}
