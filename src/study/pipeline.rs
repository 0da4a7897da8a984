//! What a `una pipeline` folder was made with (`pipeline.json`), and what
//! it writes from its runs: the comparison's rows and the figures.

use std::path::{Path, PathBuf};

use super::{StudyError, io};
use crate::eval::Row;
use crate::eval::experiment::RunSpec;
use crate::eval::figures::{Fig4, Fig6, Fig7, Fig8, Fig9, save};
use crate::eval::runs::RunData;
use crate::eval::stats::eval_table;

/// The step a run's checkpoint is at; `None` when it has none yet (a run
/// that never reached its first checkpoint starts over). A checkpoint that
/// cannot be read is an error: the run is left as it is.
///
/// # Errors
/// When the checkpoint cannot be read.
pub fn trained_to(run: &Path) -> Result<Option<u64>, StudyError> {
    let dir = run.join("checkpoint");
    if !dir.exists() {
        return Ok(None);
    }
    let meta = crate::train::trainer::checkpoint::read_meta(&dir)
        .map_err(|e| StudyError::Checkpoint { run: run.to_owned(), message: e.to_string() })?;
    Ok(Some(meta.step))
}

/// What a pipeline folder's results were made with (`pipeline.json`). A
/// rerun must ask for the same study — scenario, demonstrations, seed,
/// learning start and corrector — or it would skip stages whose results
/// belong to another; `steps` may grow (training resumes) and
/// `eval_episodes` change (the evaluations are redone).
#[allow(missing_docs)] // the options of `una pipeline` of the same names
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct PipelineSettings {
    pub scenario: String,
    pub demos_per_driver: u32,
    /// The dataset given with `--demos` (its absolute path); absent when
    /// the scripted drivers were recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub demos: Option<PathBuf>,
    /// What that dataset held when the study first used it: one that has
    /// changed since (drivers recorded more) is another study.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub demos_version: Option<crate::dataset::DatasetVersion>,
    pub learning_starts: u64,
    pub seed: u64,
    pub corrector: String,
    pub steps: u64,
    pub eval_episodes: u32,
}

impl PipelineSettings {
    /// The first setting of the study that differs from `other`'s, as
    /// `(option, this, other)`.
    #[must_use]
    pub fn differs_from(&self, other: &Self) -> Option<(&'static str, String, String)> {
        let demos = |d: &Option<PathBuf>| d.as_ref().map_or("the scripted drivers' recording".to_owned(), |d| d.display().to_string());
        let pairs = [
            ("--scenario", self.scenario.clone(), other.scenario.clone()),
            ("--demos", demos(&self.demos), demos(&other.demos)),
            ("--demos-per-driver", self.demos_per_driver.to_string(), other.demos_per_driver.to_string()),
            ("--learning-starts", self.learning_starts.to_string(), other.learning_starts.to_string()),
            ("--seed", self.seed.to_string(), other.seed.to_string()),
            ("--corrector", self.corrector.clone(), other.corrector.clone()),
        ];
        pairs.into_iter().find(|(_, x, y)| x != y).or_else(|| match (&self.demos_version, &other.demos_version) {
            // The same dataset, since changed (a study of an older version
            // kept no version of it: taken to match).
            (Some(was), Some(now)) if was != now => {
                Some(("--demos", format!("{} as it was then ({was})", demos(&self.demos)), format!("as it is now ({now})")))
            }
            _ => None,
        })
    }
}

/// Whether any stage has left a result in `out` yet.
#[must_use]
pub fn holds_results(out: &Path) -> bool {
    ["demos", "models", "runs", "eval"].iter().any(|d| out.join(d).exists())
}

/// Checks that `out` holds no results or this study's (its
/// `pipeline.json`), and records the settings `now` there. Settings that no
/// stage got to use (a first invocation that failed at once, say on a
/// misspelt scenario) are simply replaced.
///
/// # Errors
/// When the folder holds another study's results, or the settings cannot
/// be read or written.
pub fn claim_folder(out: &Path, now: &PipelineSettings) -> Result<(), StudyError> {
    let path = out.join("pipeline.json");
    if path.is_file() && holds_results(out) {
        let text = std::fs::read_to_string(&path).map_err(io(&path))?;
        let before: PipelineSettings = serde_json::from_str(&text)
            .map_err(|e| StudyError::Io { what: format!("{}: not a pipeline's settings", path.display()), message: e.to_string() })?;
        if let Some((opt, was, asked)) = before.differs_from(now) {
            return Err(StudyError::OtherStudy(format!(
                "{} holds a study made with {opt} {was}, not {asked} ({}): pass --out to another folder, or remove this one to start over",
                out.display(),
                path.display()
            )));
        }
    }
    crate::dataset::store::write_atomic(&path, serde_json::to_string_pretty(now)?.as_bytes())?;
    Ok(())
}

/// An evaluation's `eval.json`.
///
/// # Errors
/// When it cannot be read or is not JSON.
pub fn read_eval(json: &Path) -> Result<serde_json::Value, StudyError> {
    let text = std::fs::read_to_string(json).map_err(io(json))?;
    serde_json::from_str(&text).map_err(|e| StudyError::Io { what: json.display().to_string(), message: e.to_string() })
}

/// Whether an `eval.json` is of a run at `step` with `episodes` episodes a row.
#[must_use]
pub fn evaluates(v: &serde_json::Value, step: u64, episodes: u32) -> bool {
    v["step"].as_u64() == Some(step) && v["spec"]["episodes"].as_u64() == Some(u64::from(episodes))
}

/// The experiment's figures for the pipeline's two runs, into `figures/`:
/// training curves (Fig. 4), UNA-SAC's σ_h, V_ai, V_h and similarities
/// over a test episode (Fig. 6), success rates (Fig. 7), returns (Fig. 8),
/// and survival steps and smoothness (Fig. 9) under each noise setting.
/// Returns the PNGs (each has an SVG beside it).
///
/// # Errors
/// When a run cannot be read or a figure cannot be written.
pub fn write_figures(out: &Path, settings: &PipelineSettings, runs: &[(&str, PathBuf)]) -> Result<Vec<PathBuf>, StudyError> {
    let data = runs
        .iter()
        .map(|(method, run)| {
            let spec = RunSpec {
                id: format!("{}/{method}/s{}", settings.scenario, settings.seed),
                scenario: settings.scenario.clone(),
                method: (*method).to_owned(),
                uncertainty: "moment".into(),
                seed: settings.seed,
                estimator_study: false,
            };
            RunData::read(spec, settings.steps, run, &out.join("eval").join(method))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let runs: Vec<&RunData> = data.iter().collect();
    let dir = out.join("figures");
    std::fs::create_dir_all(&dir).map_err(io(&dir))?;
    let methods: Vec<String> = data.iter().map(|r| r.spec.method.clone()).collect();
    let scenarios = vec![settings.scenario.clone()];
    // `una eval`'s default settings, which the evaluation stage runs.
    let noises: Vec<String> = ["none", "hn", "an", "han"].map(String::from).to_vec();
    let table = eval_table(&runs);
    let una: Vec<&RunData> = runs.iter().copied().filter(|r| r.spec.method == "una-sac").collect();
    let mut files = Vec::new();
    files.extend(save(&Fig4 { runs: runs.clone(), methods: methods.clone(), scenarios: scenarios.clone() }, &dir)?);
    files.extend(save(&Fig6 { runs: una }, &dir)?);
    let (m, sc, n) = (&methods, &scenarios, &noises);
    files.extend(save(&Fig7 { table: &table, methods: m.clone(), scenarios: sc.clone(), noises: n.clone() }, &dir)?);
    files.extend(save(&Fig8 { table: &table, methods: m.clone(), scenarios: sc.clone(), noises: n.clone() }, &dir)?);
    files.extend(save(&Fig9 { runs, methods: m.clone(), scenarios: sc.clone(), noises: n.clone() }, &dir)?);
    Ok(files.into_iter().filter(|f| f.extension().is_some_and(|e| e == "png")).collect())
}

/// One method's evaluation rows as the comparison shows them: the
/// human-only row is the same for every method (the same frozen human and
/// seeds) and is kept with `una-sac`'s only; the AI-only row is named after
/// its method (`ai-only (una-sac)`: the method's actor driving alone), and
/// left out for a method without a human, where it is the method's own row.
#[must_use]
pub fn comparison_rows(method: &str, rows: Vec<Row>) -> Vec<Row> {
    let has_human = crate::train::Method::parse(method).is_ok_and(crate::train::Method::has_human);
    rows.into_iter()
        .filter(|r| method == "una-sac" || r.row != "human-only")
        .filter(|r| has_human || r.row != "ai-only")
        .map(|mut r| {
            if r.row == "ai-only" {
                r.row = format!("ai-only ({method})");
            }
            r
        })
        .collect()
}
