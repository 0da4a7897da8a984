//! Loading configs from `assets/`: scenarios, towns, vehicles and driver
//! personas, each a TOML file. Every failure is a [`ConfigError`] that names
//! the file and the problem on one line.
//!
//! A config is named either by a bare name (`t1-straight`, looked up as
//! `assets/scenarios/t1-straight.toml`) or by a path to a `.toml` file.
//! The assets folder is `--assets DIR`, else `$UNA_ASSETS`, else `./assets`,
//! else the one in the source tree the binary was built from.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::de::DeserializeOwned;

use crate::drivers::Persona;
use crate::sim::{Scenario, Task, Town, TownSpec, VehicleParams};

/// Why a config could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{path}: cannot read: {message}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error.
        message: String,
    },
    /// The file is not valid TOML or does not match the schema.
    #[error("{path}:{line}:{column}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line of the problem.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What is wrong.
        message: String,
    },
    /// The file parses but its values are unusable.
    #[error("{path}: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// No config of that name exists.
    #[error("unknown {kind} '{name}' (no {path}; known: {known})")]
    Unknown {
        /// Scenario, driver, town or vehicle.
        kind: &'static str,
        /// The name asked for.
        name: String,
        /// Where it was looked for.
        path: PathBuf,
        /// The names that exist.
        known: String,
    },
    /// No assets folder was found.
    #[error("assets folder not found: {0} (pass --assets DIR or set UNA_ASSETS)")]
    NoAssets(PathBuf),
}

/// Serialises an `f32` as the `f64` of its shortest decimal form: `0.05`,
/// not the `0.05000000074505806` its widening gives where a value goes
/// through `serde_json::Value` (an `eval.json`, an `experiment.json`).
///
/// # Errors
/// The serialiser's.
#[allow(clippy::trivially_copy_pass_by_ref, reason = "serde's serialize_with signature")]
pub fn f32_shortest<S: serde::Serializer>(v: &f32, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_f64(v.to_string().parse().unwrap_or(f64::from(*v)))
}

/// Whether `x` is 0: serde's `skip_serializing_if` for a setting whose
/// default (off) is left out of the files it is written to.
#[allow(clippy::trivially_copy_pass_by_ref, reason = "serde's skip_serializing_if passes a reference")]
#[must_use]
pub fn is_zero_f32(x: &f32) -> bool {
    *x == 0.0
}

/// [`is_zero_f32`] for an `f64`.
#[allow(clippy::trivially_copy_pass_by_ref, reason = "serde's skip_serializing_if passes a reference")]
#[must_use]
pub fn is_zero_f64(x: &f64) -> bool {
    *x == 0.0
}

/// Parses TOML text into `T`, reporting the line and column of any problem.
///
/// # Errors
/// [`ConfigError::Parse`] naming `path`.
pub fn parse_toml<T: DeserializeOwned>(path: &Path, text: &str) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| {
        let offset = e.span().map_or(0, |s| s.start).min(text.len());
        let before = &text[..offset];
        let line = before.matches('\n').count() + 1;
        let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
        let message = e.message().replace('\n', " ").trim().to_owned();
        ConfigError::Parse { path: path.to_owned(), line, column, message }
    })
}

/// Reads and parses a TOML file.
///
/// # Errors
/// [`ConfigError::Read`] or [`ConfigError::Parse`].
pub fn load_toml<T: DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
    let text = read_text_file(path).map_err(|e| ConfigError::Read { path: path.to_owned(), message: e.to_string() })?;
    parse_toml(path, &text)
}

/// The most a config, profile, script or metadata file may hold, bytes
/// (16 MiB: the largest `una` writes is well under 1 MiB).
pub const MAX_TEXT_FILE: u64 = 16 << 20;

/// Why [`read_text_file`] read no text (the caller names the file).
#[derive(Debug, thiserror::Error)]
pub enum TextFileError {
    /// The file could not be opened or read.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// A device, a FIFO or a folder.
    #[error("not a regular file (a device, a FIFO or a folder)")]
    NotAFile,
    /// More than [`MAX_TEXT_FILE`] bytes.
    #[error("{bytes} bytes, more than the {} MiB such a file may hold", MAX_TEXT_FILE >> 20)]
    TooBig {
        /// The file's length.
        bytes: u64,
    },
}

/// Reads a text file that a user may point anywhere: only a regular file
/// (a symbolic link to one is fine), of at most [`MAX_TEXT_FILE`] bytes. A
/// device (`/dev/zero`), a FIFO (which would block until written) or a
/// folder is refused before it is opened.
///
/// # Errors
/// [`TextFileError`]: what is wrong, in words (the caller names the file).
pub fn read_text_file(path: &Path) -> Result<String, TextFileError> {
    use std::io::Read as _;
    let m = std::fs::metadata(path)?;
    if !m.is_file() {
        return Err(TextFileError::NotAFile);
    }
    if m.len() > MAX_TEXT_FILE {
        return Err(TextFileError::TooBig { bytes: m.len() });
    }
    let mut text = String::new();
    let file = std::fs::File::open(path)?;
    file.take(MAX_TEXT_FILE + 1).read_to_string(&mut text)?;
    if text.len() as u64 > MAX_TEXT_FILE {
        return Err(TextFileError::TooBig { bytes: text.len() as u64 });
    }
    Ok(text)
}

/// The assets folder.
#[derive(Debug, Clone)]
pub struct Assets {
    root: PathBuf,
}

impl Assets {
    /// Finds the assets folder (see the module docs for the order).
    ///
    /// # Errors
    /// [`ConfigError::NoAssets`] when the chosen folder does not exist.
    pub fn locate(explicit: Option<&Path>) -> Result<Self, ConfigError> {
        let root = if let Some(p) = explicit {
            p.to_owned()
        } else if let Some(p) = std::env::var_os("UNA_ASSETS") {
            PathBuf::from(p)
        } else if Path::new("assets/scenarios").is_dir() {
            PathBuf::from("assets")
        } else {
            Path::new(env!("CARGO_MANIFEST_DIR")).join("assets")
        };
        if root.is_dir() { Ok(Self { root }) } else { Err(ConfigError::NoAssets(root)) }
    }

    /// The folder itself.
    #[must_use]
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Names of the configs of one kind (`scenarios`, `drivers`, …), sorted.
    #[must_use]
    pub fn names(&self, folder: &str) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(self.root.join(folder))
            .map(|rd| {
                rd.filter_map(Result::ok)
                    .filter_map(|e| {
                        let p = e.path();
                        (p.extension().is_some_and(|x| x == "toml")).then(|| p.file_stem().map(|s| s.to_string_lossy().into_owned()))?
                    })
                    .collect()
            })
            .unwrap_or_default();
        names.sort();
        names
    }

    /// Resolves a name or path to a file.
    fn resolve(&self, kind: &'static str, folder: &str, name: &str) -> Result<PathBuf, ConfigError> {
        let looks_like_path = name.ends_with(".toml") || name.contains('/') || name.contains(std::path::MAIN_SEPARATOR);
        if looks_like_path {
            return Ok(PathBuf::from(name));
        }
        let path = self.root.join(folder).join(format!("{name}.toml"));
        if path.is_file() {
            Ok(path)
        } else {
            Err(ConfigError::Unknown { kind, name: name.to_owned(), path, known: self.names(folder).join(", ") })
        }
    }

    /// Loads a scenario file.
    ///
    /// # Errors
    /// When the file is missing, malformed or invalid.
    pub fn scenario(&self, name: &str) -> Result<(PathBuf, Scenario), ConfigError> {
        let path = self.resolve("scenario", "scenarios", name)?;
        let sc: Scenario = load_toml(&path)?;
        Ok((path, sc))
    }

    /// Loads and builds a town.
    ///
    /// # Errors
    /// When the file is missing, malformed or describes a broken road.
    pub fn town(&self, name: &str) -> Result<Town, ConfigError> {
        let path = self.resolve("town", "towns", name)?;
        let spec: TownSpec = load_toml(&path)?;
        Town::build(&spec).map_err(|e| ConfigError::Invalid { path, message: e.to_string() })
    }

    /// Loads vehicle parameters.
    ///
    /// # Errors
    /// When the file is missing, malformed or physically meaningless.
    pub fn vehicle(&self, name: &str) -> Result<VehicleParams, ConfigError> {
        let path = self.resolve("vehicle", "vehicles", name)?;
        let v: VehicleParams = load_toml(&path)?;
        v.validate().map_err(|e| ConfigError::Invalid { path, message: e.to_string() })?;
        Ok(v)
    }

    /// Loads a driver persona.
    ///
    /// # Errors
    /// When the file is missing, malformed or has unusable traits.
    pub fn persona(&self, name: &str) -> Result<Persona, ConfigError> {
        let path = self.resolve("driver", "drivers", name)?;
        let p: Persona = load_toml(&path)?;
        p.validate().map_err(|e| ConfigError::Invalid { path, message: e.to_string() })?;
        Ok(p)
    }

    /// Loads a scenario with its town and vehicle, ready to spawn episodes.
    ///
    /// # Errors
    /// When any of the three files is missing, malformed or inconsistent.
    pub fn task(&self, name: &str) -> Result<Arc<Task>, ConfigError> {
        let (path, scenario) = self.scenario(name)?;
        let town = Arc::new(self.town(&scenario.town)?);
        let vehicle = self.vehicle(&scenario.vehicle)?;
        Task::new(scenario, town, vehicle).map(Arc::new).map_err(|e| ConfigError::Invalid { path, message: e.to_string() })
    }
}
