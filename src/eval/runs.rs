//! Reading finished run folders: a run's training episodes
//! (`metrics.csv`), its evaluation rows (`eval/eval.json`), episodes
//! (`eval/episodes.csv`) and the steps of its noise-free test episodes
//! (`eval/steps.csv`), for the figures and the report.

use std::path::{Path, PathBuf};

use super::Row;
use super::experiment::{DoneMarker, Layout, RunSpec};

/// Why a run folder could not be read.
#[derive(Debug, thiserror::Error)]
pub enum RunReadError {
    /// A file is missing, unreadable or malformed.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A CSV file has no header.
    #[error("{0}: empty")]
    Empty(PathBuf),
    /// A CSV row has another number of fields than the header.
    #[error("{path}:{line}: {fields} fields, where the header has {header}")]
    Ragged {
        /// The file.
        path: PathBuf,
        /// The row's line number.
        line: usize,
        /// Its fields.
        fields: usize,
        /// The header's.
        header: usize,
    },
    /// Two finished runs of the same id (copies of one run).
    #[error("run {id} is in two folders, {} and {}: keep one", first.display(), second.display())]
    Duplicate {
        /// The run's id.
        id: String,
        /// One folder.
        first: PathBuf,
        /// The other.
        second: PathBuf,
    },
    /// A CSV file lacks a column.
    #[error("{path}: no column '{column}'")]
    NoColumn {
        /// The file.
        path: PathBuf,
        /// The column.
        column: String,
    },
}

/// The [`RunReadError::File`] of `path`.
fn bad(path: &Path) -> impl FnOnce(String) -> RunReadError + '_ {
    move |message| RunReadError::File { path: path.to_owned(), message }
}

/// One finished training episode of a run's `metrics.csv`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainEpisode {
    /// Environment step at its end.
    pub step: u64,
    /// Return.
    pub ret: f64,
    /// Distance driven, m.
    pub distance_m: f64,
    /// Share of its steps the corrector drove (NaN where the metrics lack
    /// the column).
    pub takeover: f64,
}

/// One evaluation episode of a run's `eval/episodes.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalEpisode {
    /// Method, `human-only` or `ai-only`.
    pub row: String,
    /// Noise setting (`none`, `hn`, `an`, `han`).
    pub noise: String,
    /// Return.
    pub ret: f64,
    /// Success.
    pub success: bool,
    /// Control steps.
    pub steps: u32,
    /// Smoothness.
    pub smoothness: f64,
}

/// One step of an evaluation episode (`eval/steps.csv`), for Fig. 6.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalStep {
    /// Episode index.
    pub episode: u32,
    /// Step in the episode.
    pub step: u32,
    /// V_ai, V_h, σ_h, S-Human, S-AI (NaN where absent).
    pub v_ai: f64,
    /// V_h.
    pub v_h: f64,
    /// σ_h.
    pub sigma_h: f64,
    /// S-Human.
    pub s_human: f64,
    /// S-AI.
    pub s_ai: f64,
}

/// Everything a finished run contributes to the figures and the report.
#[derive(Debug, Clone)]
pub struct RunData {
    /// The run.
    pub spec: RunSpec,
    /// Its folder.
    pub dir: PathBuf,
    /// Training steps.
    pub steps: u64,
    /// Training episodes.
    pub train: Vec<TrainEpisode>,
    /// Evaluation table rows.
    pub rows: Vec<Row>,
    /// Evaluation episodes.
    pub episodes: Vec<EvalEpisode>,
    /// The method's own noise-free evaluation steps (UNA methods only).
    pub steps_log: Vec<EvalStep>,
    /// Where the car went in the method's first noise-free evaluation episode, m.
    pub trajectory: Vec<[f64; 2]>,
}

fn read(path: &Path) -> Result<String, RunReadError> {
    std::fs::read_to_string(path).map_err(|e| bad(path)(e.to_string()))
}

/// Parses a header-keyed CSV (no quoted fields) into rows of named columns.
fn csv(path: &Path) -> Result<(Vec<String>, Vec<Vec<String>>), RunReadError> {
    let text = read(path)?;
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().ok_or_else(|| RunReadError::Empty(path.to_owned()))?.split(',').map(str::to_owned).collect();
    let mut rows = Vec::new();
    for (i, l) in lines.enumerate().filter(|(_, l)| !l.is_empty()) {
        let row: Vec<String> = l.split(',').map(str::to_owned).collect();
        if row.len() != header.len() {
            return Err(RunReadError::Ragged { path: path.to_owned(), line: i + 2, fields: row.len(), header: header.len() });
        }
        rows.push(row);
    }
    Ok((header, rows))
}

fn col(header: &[String], name: &str, path: &Path) -> Result<usize, RunReadError> {
    header.iter().position(|h| h == name).ok_or_else(|| RunReadError::NoColumn { path: path.to_owned(), column: name.to_owned() })
}

fn num(v: Option<&String>) -> f64 {
    v.and_then(|s| s.parse::<f64>().ok()).unwrap_or(f64::NAN)
}

impl RunData {
    /// Reads a finished run folder (one with `done.json`).
    ///
    /// # Errors
    /// The file that is missing or malformed.
    pub fn load(dir: &Path) -> Result<Self, RunReadError> {
        let marker_path = Layout::done_marker(dir);
        let marker: DoneMarker = serde_json::from_str(&read(&marker_path)?).map_err(|e| bad(&marker_path)(e.to_string()))?;
        Self::read(marker.spec, marker.steps, dir, &dir.join("eval"))
    }

    /// Reads the run `spec` trained to `steps` in `dir` (its metrics) and
    /// evaluated into `eval_dir` (a run folder's `eval/`; `una pipeline`
    /// keeps its evaluations apart from its runs).
    ///
    /// # Errors
    /// The file that is missing or malformed.
    pub fn read(spec: RunSpec, steps: u64, dir: &Path, eval_dir: &Path) -> Result<Self, RunReadError> {
        let metrics = dir.join("metrics.csv");
        let (h, rows) = csv(&metrics)?;
        let (cs, cr, cd) = (col(&h, "step", &metrics)?, col(&h, "return", &metrics)?, col(&h, "distance_m", &metrics)?);
        let ci = h.iter().position(|c| c == "intervention_rate");
        // Probe episodes (the AI alone) are no training return of the method.
        let probe = h.iter().position(|c| c == "probe");
        let train = rows
            .iter()
            .filter(|r| probe.and_then(|c| r.get(c)).is_none_or(|p| p != "1"))
            .map(|r| TrainEpisode {
                step: r.get(cs).and_then(|s| s.parse().ok()).unwrap_or(0),
                ret: num(r.get(cr)),
                distance_m: num(r.get(cd)),
                takeover: num(ci.and_then(|c| r.get(c))),
            })
            .collect();
        let eval_json = eval_dir.join("eval.json");
        let v: serde_json::Value = serde_json::from_str(&read(&eval_json)?).map_err(|e| bad(&eval_json)(e.to_string()))?;
        let eval_rows: Vec<Row> = serde_json::from_value(v["rows"].clone()).map_err(|e| bad(&eval_json)(e.to_string()))?;
        let ep_path = eval_dir.join("episodes.csv");
        let (h, rows) = csv(&ep_path)?;
        let idx = |n| col(&h, n, &ep_path);
        let (ir, inn, iret, isu, ist, ism) =
            (idx("row")?, idx("noise")?, idx("return")?, idx("success")?, idx("steps")?, idx("smoothness")?);
        let episodes = rows
            .iter()
            .map(|r| EvalEpisode {
                row: r.get(ir).cloned().unwrap_or_default(),
                noise: r.get(inn).map(|n| n.to_lowercase()).unwrap_or_default(),
                ret: num(r.get(iret)),
                success: r.get(isu).is_some_and(|s| s == "1"),
                steps: r.get(ist).and_then(|s| s.parse().ok()).unwrap_or(0),
                smoothness: num(r.get(ism)),
            })
            .collect();
        let mut steps_log = Vec::new();
        let mut trajectory = Vec::new();
        let sp = eval_dir.join("steps.csv");
        let text = read(&sp)?;
        let mut lines = text.lines();
        let h: Vec<String> = lines.next().unwrap_or("").split(',').map(str::to_owned).collect();
        let idx = |n| col(&h, n, &sp);
        let (ie, is) = (idx("episode")?, idx("step")?);
        let (iva, ivh, isg, ish, isa, ix, iy) =
            (idx("v_ai")?, idx("v_h")?, idx("sigma_h")?, idx("s_human")?, idx("s_ai")?, idx("x_m")?, idx("y_m")?);
        // Only the method's own noise-free rows (a cheap prefix test: the file is large).
        let prefix = format!("{},none,", spec.method);
        let una = spec.method.starts_with("una");
        for line in lines.filter(|l| l.starts_with(&prefix)) {
            let r: Vec<String> = line.split(',').map(str::to_owned).collect();
            let episode = r.get(ie).and_then(|s| s.parse().ok()).unwrap_or(0);
            if episode == 0 {
                let (x, y) = (num(r.get(ix)), num(r.get(iy)));
                if x.is_finite() && y.is_finite() {
                    trajectory.push([x, y]);
                }
            }
            if una {
                steps_log.push(EvalStep {
                    episode,
                    step: r.get(is).and_then(|s| s.parse().ok()).unwrap_or(0),
                    v_ai: num(r.get(iva)),
                    v_h: num(r.get(ivh)),
                    sigma_h: num(r.get(isg)),
                    s_human: num(r.get(ish)),
                    s_ai: num(r.get(isa)),
                });
            }
        }
        Ok(Self { spec, dir: dir.to_path_buf(), steps, train, rows: eval_rows, episodes, steps_log, trajectory })
    }
}

/// Every finished run under `root` (found by their `done.json`), sorted by
/// id. Runs an experiment set aside (`replaced/`, trained with other
/// settings) are not its runs and are left out.
///
/// # Errors
/// When a finished run cannot be read, or two folders hold the same run.
pub fn collect_runs(root: &Path) -> Result<Vec<RunData>, RunReadError> {
    let mut dirs = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else { continue };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                if p.file_name().is_none_or(|n| n != "replaced") {
                    stack.push(p);
                }
            } else if p.file_name().is_some_and(|n| n == "done.json") {
                dirs.push(d.clone());
            }
        }
    }
    let mut runs = dirs.iter().map(|d| RunData::load(d)).collect::<Result<Vec<_>, _>>()?;
    runs.sort_by(|a, b| a.spec.id.cmp(&b.spec.id).then_with(|| a.dir.cmp(&b.dir)));
    if let Some(w) = runs.windows(2).find(|w| w[0].spec.id == w[1].spec.id) {
        return Err(RunReadError::Duplicate { id: w[0].spec.id.clone(), first: w[0].dir.clone(), second: w[1].dir.clone() });
    }
    Ok(runs)
}
