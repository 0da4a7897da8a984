//! The paper's study as a grid of runs: the experiment file
//! (`assets/experiments/*.toml`), the runs it expands to, where each run
//! lives, and whether it has finished. Running them is the CLI's job (each
//! run is its own `una train` and `una eval` process); reading the finished
//! runs back is [`super::figures`] and [`super::report`].

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The smaller settings of `--quick`: the same grid, CI-sized.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuickSettings {
    /// Training seeds.
    pub seeds: Vec<u64>,
    /// Training steps per run.
    pub steps: u64,
    /// Steps before learning starts.
    pub learning_starts: u64,
    /// Test episodes per row and noise setting.
    pub eval_episodes: u32,
    /// Demonstrations per scripted driver and task.
    pub demos_per_driver: u32,
    /// Hidden units of the networks (smaller is faster).
    #[serde(default)]
    pub hidden: Option<usize>,
    /// Minibatch size.
    #[serde(default)]
    pub batch_size: Option<usize>,
}

/// An experiment file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    /// Name (the report's title).
    pub name: String,
    /// Methods of the main grid (Fig. 4, 7–9).
    pub methods: Vec<String>,
    /// Tasks.
    pub scenarios: Vec<String>,
    /// Training seeds.
    pub seeds: Vec<u64>,
    /// Training steps per run.
    pub steps: u64,
    /// Steps before learning starts.
    pub learning_starts: u64,
    /// Checkpoint period, steps (an interrupted run resumes from its last).
    pub checkpoint_every: u64,
    /// The uncertainty estimator of the main grid.
    #[serde(default = "default_estimator")]
    pub uncertainty: String,
    /// Fig. 5: these methods again under each of `estimators`.
    #[serde(default)]
    pub estimator_methods: Vec<String>,
    /// Fig. 5's estimators.
    #[serde(default)]
    pub estimators: Vec<String>,
    /// The scripted driver who corrects every method with a human online
    /// (`none` for no corrections).
    pub corrector: String,
    /// Demonstrations per scripted driver and task (the human model is fitted on them).
    pub demos_per_driver: u32,
    /// Test episodes per row and noise setting.
    pub eval_episodes: u32,
    /// Seed of the first test episode (the same for every method).
    pub eval_seed: u64,
    /// Noise settings of the evaluation.
    pub noise: Vec<String>,
    /// Noise standard deviation.
    pub noise_std: f32,
    /// Hidden units of the networks [default: the paper's 256].
    #[serde(default)]
    pub hidden: Option<usize>,
    /// Minibatch size [default: the paper's 256].
    #[serde(default)]
    pub batch_size: Option<usize>,
    /// The `--quick` settings.
    pub quick: QuickSettings,
}

fn default_estimator() -> String {
    "moment".into()
}

/// Why an experiment file is unusable.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ExperimentError {
    /// A value is out of range or unknown.
    #[error("{path}: {what}")]
    Invalid {
        /// The experiment file.
        path: String,
        /// What is wrong.
        what: String,
    },
}

/// One training run of the grid.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunSpec {
    /// Unique id, also its folder under `runs/`: `TASK/METHOD-ESTIMATOR/sSEED`.
    pub id: String,
    /// Task.
    pub scenario: String,
    /// Method.
    pub method: String,
    /// Uncertainty estimator.
    pub uncertainty: String,
    /// Training seed.
    pub seed: u64,
    /// Whether it belongs to the Fig. 5 estimator study rather than the main grid.
    pub estimator_study: bool,
}

impl ExperimentConfig {
    /// The configuration with `--quick`'s settings applied.
    #[must_use]
    pub fn quick(&self) -> Self {
        let q = &self.quick;
        Self {
            seeds: q.seeds.clone(),
            steps: q.steps,
            learning_starts: q.learning_starts,
            checkpoint_every: self.checkpoint_every.min(q.steps.div_ceil(2).max(1)),
            eval_episodes: q.eval_episodes,
            demos_per_driver: q.demos_per_driver,
            hidden: q.hidden.or(self.hidden),
            batch_size: q.batch_size.or(self.batch_size),
            ..self.clone()
        }
    }

    /// Checks names and ranges.
    ///
    /// # Errors
    /// [`ExperimentError::Invalid`] naming the file and the value.
    pub fn validate(&self, path: &Path) -> Result<(), ExperimentError> {
        let bad = |what: String| Err(ExperimentError::Invalid { path: path.display().to_string(), what });
        for m in self.methods.iter().chain(&self.estimator_methods) {
            if let Err(e) = crate::train::Method::parse(m) {
                return bad(e);
            }
        }
        for e in self.estimators.iter().chain(std::iter::once(&self.uncertainty)) {
            if let Err(e) = crate::train::method::Uncertainty::parse(e) {
                return bad(e);
            }
        }
        for n in &self.noise {
            if let Err(e) = super::Noise::parse(n) {
                return bad(e);
            }
        }
        if self.methods.is_empty() || self.scenarios.is_empty() || self.seeds.is_empty() {
            return bad("methods, scenarios and seeds must not be empty".into());
        }
        if self.steps <= self.learning_starts || self.quick.steps <= self.quick.learning_starts {
            return bad("steps must exceed learning_starts (also in [quick])".into());
        }
        if self.eval_episodes == 0 || self.quick.eval_episodes == 0 || self.demos_per_driver == 0 || self.quick.seeds.is_empty() {
            return bad("eval_episodes, demos_per_driver and the quick seeds must be at least 1".into());
        }
        Ok(())
    }

    /// Every run of the grid, main grid first, in a fixed order.
    #[must_use]
    pub fn runs(&self) -> Vec<RunSpec> {
        let mut out = Vec::new();
        let mut push = |scenario: &str, method: &str, uncertainty: &str, seed: u64, estimator_study: bool| {
            let id = format!("{scenario}/{method}-{uncertainty}/s{seed}");
            if out.iter().all(|r: &RunSpec| r.id != id) {
                out.push(RunSpec {
                    id,
                    scenario: scenario.into(),
                    method: method.into(),
                    uncertainty: uncertainty.into(),
                    seed,
                    estimator_study,
                });
            }
        };
        for scenario in &self.scenarios {
            for method in &self.methods {
                for &seed in &self.seeds {
                    push(scenario, method, &self.uncertainty, seed, false);
                }
            }
        }
        for scenario in &self.scenarios {
            for method in &self.estimator_methods {
                for estimator in &self.estimators {
                    for &seed in &self.seeds {
                        push(scenario, method, estimator, seed, true);
                    }
                }
            }
        }
        out
    }
}

/// Where an experiment keeps everything.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Layout {
    /// The experiment folder.
    pub root: PathBuf,
}

impl Layout {
    /// The demonstrations of a task.
    #[must_use]
    pub fn demos(&self, scenario: &str) -> PathBuf {
        self.root.join("prep").join(scenario).join("demos")
    }

    /// The human model fitted for a task.
    #[must_use]
    pub fn human(&self, scenario: &str) -> PathBuf {
        self.root.join("prep").join(scenario).join("human")
    }

    /// A run's folder.
    #[must_use]
    pub fn run(&self, spec: &RunSpec) -> PathBuf {
        self.root.join("runs").join(&spec.id)
    }

    /// The file that marks a finished run (written last).
    #[must_use]
    pub fn done_marker(run: &Path) -> PathBuf {
        run.join("done.json")
    }
}

/// How far a run got.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunStatus {
    /// Nothing there.
    Missing,
    /// Training stopped at this step (a checkpoint exists), or finished
    /// there for a smaller `steps` than the experiment's now: resume it.
    Partial(u64),
    /// Trained to the end; the evaluation is missing or incomplete.
    Trained,
    /// Trained and evaluated, with the marker that says so for this spec.
    Done,
    /// Something is there that cannot be continued: start it over.
    Broken,
}

/// What a finished run's marker holds: the spec and the settings it was run
/// with, so that a changed experiment file re-runs it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DoneMarker {
    /// The run.
    pub spec: RunSpec,
    /// Training steps.
    pub steps: u64,
    /// Test episodes.
    pub eval_episodes: u32,
    /// Seconds the training and evaluation took.
    pub seconds: f64,
}

/// The status of the run `spec` in `dir`, trained to `steps` with `eval_episodes`.
#[must_use]
pub fn status(dir: &Path, spec: &RunSpec, steps: u64, eval_episodes: u32) -> RunStatus {
    if !dir.exists() {
        return RunStatus::Missing;
    }
    if let Ok(text) = std::fs::read_to_string(Layout::done_marker(dir)) {
        match serde_json::from_str::<DoneMarker>(&text) {
            Ok(m) if m.spec == *spec && m.steps == steps && m.eval_episodes == eval_episodes => return RunStatus::Done,
            // A finished run of a smaller budget is a half-trained one of
            // this budget: it continues from its last checkpoint (the
            // trainer has no schedule tied to the total).
            Ok(m) if m.spec == *spec && m.steps < steps => {}
            _ => return RunStatus::Broken,
        }
    }
    match crate::train::checkpoint::read_meta(&dir.join("checkpoint")) {
        Ok(meta) if meta.step == steps => RunStatus::Trained,
        Ok(meta) if meta.step < steps => RunStatus::Partial(meta.step),
        _ => RunStatus::Broken,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> ExperimentConfig {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/experiments/paper.toml");
        crate::config::load_toml(&path).unwrap()
    }

    #[test]
    fn the_paper_grid_has_every_method_task_seed_and_estimator_variant() {
        let c = cfg();
        c.validate(Path::new("paper.toml")).unwrap();
        let runs = c.runs();
        // 6 methods × 2 tasks × 5 seeds, plus 3 methods × 2 estimators × 2 tasks × 5 seeds.
        assert_eq!(runs.len(), 6 * 2 * 5 + 3 * 2 * 2 * 5);
        let ids: std::collections::BTreeSet<_> = runs.iter().map(|r| r.id.clone()).collect();
        assert_eq!(ids.len(), runs.len(), "ids are unique");
        let q = c.quick();
        assert!(q.runs().len() < runs.len() && q.steps < c.steps);
        q.validate(Path::new("paper.toml")).unwrap();
    }

    #[test]
    fn bad_names_are_refused_with_the_file() {
        let mut c = cfg();
        c.methods.push("td3".into());
        let e = c.validate(Path::new("x.toml")).unwrap_err().to_string();
        assert!(e.starts_with("x.toml:") && e.contains("td3"), "{e}");
        let mut c = cfg();
        c.estimators.push("magic".into());
        assert!(c.validate(Path::new("x.toml")).unwrap_err().to_string().contains("magic"));
    }

    #[test]
    fn status_follows_the_marker_and_the_checkpoint() {
        let dir = tempfile::tempdir().unwrap();
        let spec = cfg().runs()[0].clone();
        let run = dir.path().join("r");
        assert_eq!(status(&run, &spec, 100, 5), RunStatus::Missing);
        std::fs::create_dir_all(&run).unwrap();
        assert_eq!(status(&run, &spec, 100, 5), RunStatus::Broken);
        let marker = DoneMarker { spec: spec.clone(), steps: 100, eval_episodes: 5, seconds: 1.0 };
        std::fs::write(Layout::done_marker(&run), serde_json::to_string(&marker).unwrap()).unwrap();
        assert_eq!(status(&run, &spec, 100, 5), RunStatus::Done);
        assert_eq!(status(&run, &spec, 200, 5), RunStatus::Broken, "a changed experiment re-runs the run");
    }
}
