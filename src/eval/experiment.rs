//! The paper's study as a grid of runs: the experiment file
//! (`assets/experiments/*.toml`), the runs it expands to, where each run
//! lives, and whether it has finished. Running them is
//! [`crate::study::grid`]'s (each run is its own `una train` and `una eval`
//! process); reading the finished runs back is [`super::runs`], and the
//! figures and report are drawn from them.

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
    /// A dataset of demonstrations to fit every task's human model on (and
    /// to sample in the corrections' human-model updates) instead of
    /// recording the scripted drivers: drivers' own recordings from `una
    /// drive`, say. Only read. In the file, a path relative to the file's
    /// folder; `una experiment --demos DIR` sets it; the effective settings
    /// (`experiment.json`) hold its absolute path.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub demos: Option<PathBuf>,
    /// What the dataset given held when this invocation started, filled in
    /// by `una experiment` (not read from the file): a dataset that has
    /// changed since (drivers recorded more) fits the human models again
    /// and starts the runs with a human over.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub demos_version: Option<crate::dataset::DatasetVersion>,
    /// Test episodes per row and noise setting.
    pub eval_episodes: u32,
    /// Seed of the first test episode (the same for every method).
    pub eval_seed: u64,
    /// Noise settings of the evaluation.
    pub noise: Vec<String>,
    /// Noise standard deviation.
    #[serde(serialize_with = "crate::config::f32_shortest")]
    pub noise_std: f32,
    /// Hidden units of the networks [default: the paper's 256].
    #[serde(default)]
    pub hidden: Option<usize>,
    /// Minibatch size [default: the paper's 256].
    #[serde(default)]
    pub batch_size: Option<usize>,
    /// Trust's `κ` (`una train --trust`) for every run whose method's
    /// arbitration uses σ_h (`una-sac`, `una-k1`, `ula-sac`); 0, the
    /// default, is the paper's method.
    #[serde(default, skip_serializing_if = "crate::config::is_zero_f32")]
    pub trust: f32,
    /// The probe share `ε` (`una train --probe-share`) of the same runs.
    #[serde(default, skip_serializing_if = "crate::config::is_zero_f64")]
    pub probe_share: f64,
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

impl RunSpec {
    /// Whether its method has a human (the human model, demonstrations and
    /// corrections).
    #[must_use]
    pub fn has_human(&self) -> bool {
        crate::train::Method::parse(&self.method).is_ok_and(|m| m.has_human())
    }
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
                return bad(e.to_string());
            }
        }
        for e in self.estimators.iter().chain(std::iter::once(&self.uncertainty)) {
            if let Err(e) = crate::train::method::Uncertainty::parse(e) {
                return bad(e.to_string());
            }
        }
        for n in &self.noise {
            if let Err(e) = super::Noise::parse(n) {
                return bad(e.to_string());
            }
        }
        if self.methods.is_empty() || self.scenarios.is_empty() || self.seeds.is_empty() {
            return bad("methods, scenarios and seeds must not be empty".into());
        }
        // A list that names one twice would give two runs one folder (or
        // one evaluation two rows).
        let noises: Vec<_> = self.noise.iter().filter_map(|n| super::Noise::parse(n).ok()).collect();
        let seeds = [&self.seeds, &self.quick.seeds].map(|s| s.iter().map(u64::to_string).collect::<Vec<_>>());
        for (list, items) in [
            ("methods", self.methods.clone()),
            ("scenarios", self.scenarios.clone()),
            ("seeds", seeds[0].clone()),
            ("[quick] seeds", seeds[1].clone()),
            ("estimator_methods", self.estimator_methods.clone()),
            ("estimators", self.estimators.clone()),
            ("noise", noises.iter().map(|n| n.as_str().to_owned()).collect()),
        ] {
            // One pass with a set: a list of 200,000 seeds is checked at once.
            let mut seen = std::collections::HashSet::with_capacity(items.len());
            if let Some(twice) = items.iter().find(|x| !seen.insert(*x)) {
                return bad(format!("{list} names {twice} twice"));
            }
        }
        if self.steps <= self.learning_starts || self.quick.steps <= self.quick.learning_starts {
            return bad("steps must exceed learning_starts (also in [quick])".into());
        }
        if self.eval_episodes == 0 || self.quick.eval_episodes == 0 || self.demos_per_driver == 0 || self.quick.seeds.is_empty() {
            return bad("eval_episodes, demos_per_driver and the quick seeds must be at least 1".into());
        }
        if !(self.noise_std.is_finite() && (0.0..=10.0).contains(&self.noise_std)) {
            return bad(format!("noise_std must be a number in 0 … 10 (actions span −1 … 1), not {}", self.noise_std));
        }
        let trust = crate::train::SharedControlConfig { trust: self.trust, probe_share: self.probe_share, ..Default::default() };
        if let Err(e) = trust.check_trust(crate::train::Method::UnaSac) {
            return bad(e.to_string());
        }
        if [self.hidden, self.batch_size, self.quick.hidden, self.quick.batch_size].contains(&Some(0)) {
            return bad("hidden and batch_size must be at least 1 (also in [quick])".into());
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

    /// A free folder under `replaced/` for what was at `rel` (relative to
    /// the root) before it was started over: `replaced/REL/N`, the first
    /// free `N` from 1.
    #[must_use]
    pub fn replaced(&self, rel: &Path) -> PathBuf {
        let base = self.root.join("replaced").join(rel);
        (1_u64..).map(|n| base.join(n.to_string())).find(|p| !p.exists()).unwrap_or(base)
    }

    /// The run's [`TrainingSettings`] (written before it first trains).
    #[must_use]
    pub fn training_settings(run: &Path) -> PathBuf {
        run.join("training.json")
    }

    /// What the demonstrations of a task were recorded with (written once they are complete).
    #[must_use]
    pub fn demos_marker(&self, scenario: &str) -> PathBuf {
        self.demos(scenario).with_extension("done")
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
    /// Trained to the end; the evaluation is missing, incomplete or made
    /// with other settings.
    Trained,
    /// Trained and evaluated, with the marker that says so for this spec.
    Done,
    /// Something is there that cannot be continued: start it over.
    Broken,
}

/// What a run's training depends on besides its spec and budget: the
/// experiment file's settings as `una train` applies them (defaults filled
/// in), kept in the run's folder so that a change in the file starts the run
/// over instead of resuming or skipping it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingSettings {
    /// Steps before learning starts.
    pub learning_starts: u64,
    /// Hidden units of the networks.
    pub hidden: usize,
    /// Minibatch size.
    pub batch_size: usize,
    /// The scripted corrector (`none` for none); only for methods with a human.
    pub corrector: Option<String>,
    /// Demonstrations per scripted driver behind the human model; only for
    /// methods with a human, on the scripted drivers' recording.
    pub demos_per_driver: Option<u32>,
    /// The dataset given instead of the scripted drivers' recording
    /// ([`ExperimentConfig::demos`]); only for methods with a human (absent
    /// in the settings of older versions, which recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub demos: Option<PathBuf>,
    /// What that dataset held ([`ExperimentConfig::demos_version`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub demos_version: Option<crate::dataset::DatasetVersion>,
    /// Trust's `κ`; only for methods whose arbitration uses σ_h (absent at 0).
    #[serde(default, skip_serializing_if = "crate::config::is_zero_f32")]
    pub trust: f32,
    /// The probe share `ε`; the same methods (absent at 0).
    #[serde(default, skip_serializing_if = "crate::config::is_zero_f64")]
    pub probe_share: f64,
}

impl TrainingSettings {
    /// The options of `una train` that say this: the networks' sizes, and
    /// trust and probes where they are on.
    #[must_use]
    pub fn train_args(&self) -> Vec<String> {
        let mut a = vec!["--hidden".into(), self.hidden.to_string(), "--batch-size".into(), self.batch_size.to_string()];
        if self.trust > 0.0 || self.probe_share > 0.0 {
            a.extend(["--trust".into(), self.trust.to_string(), "--probe-share".into(), self.probe_share.to_string()]);
        }
        a
    }
}

/// What a run's evaluation depends on besides its test-episode count.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalSettings {
    /// Seed of the first test episode.
    pub seed: u64,
    /// Noise settings.
    pub noise: Vec<String>,
    /// Noise standard deviation.
    #[serde(serialize_with = "crate::config::f32_shortest")]
    pub noise_std: f32,
}

/// Everything the experiment file decides about one run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSettings {
    /// Training steps.
    pub steps: u64,
    /// How it trains.
    pub training: TrainingSettings,
    /// Test episodes per row and noise setting.
    pub eval_episodes: u32,
    /// How it is evaluated.
    pub evaluation: EvalSettings,
}

impl ExperimentConfig {
    /// What this experiment file decides about the run `spec`.
    #[must_use]
    pub fn settings(&self, spec: &RunSpec) -> RunSettings {
        let human = spec.has_human();
        let sigma_h = crate::train::Method::parse(&spec.method).is_ok_and(crate::train::Method::uses_uncertainty);
        let defaults = crate::train::SacConfig::default();
        RunSettings {
            steps: self.steps,
            training: TrainingSettings {
                learning_starts: self.learning_starts,
                hidden: self.hidden.unwrap_or(defaults.hidden),
                batch_size: self.batch_size.unwrap_or(defaults.batch_size),
                corrector: human.then(|| self.corrector.clone()),
                demos_per_driver: (human && self.demos.is_none()).then_some(self.demos_per_driver),
                demos: self.demos.clone().filter(|_| human),
                demos_version: self.demos_version.clone().filter(|_| human && self.demos.is_some()),
                trust: if sigma_h { self.trust } else { 0.0 },
                probe_share: if sigma_h { self.probe_share } else { 0.0 },
            },
            eval_episodes: self.eval_episodes,
            evaluation: EvalSettings { seed: self.eval_seed, noise: self.noise.clone(), noise_std: self.noise_std },
        }
    }
}

/// Where a task's demonstrations come from (their marker, written once
/// they are complete): the scripted drivers' recording of this many
/// episodes each, or a dataset given.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct DemosMarker {
    /// Demonstrations per scripted driver (recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub demos_per_driver: Option<u32>,
    /// The dataset given ([`ExperimentConfig::demos`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dataset: Option<PathBuf>,
    /// What it held ([`ExperimentConfig::demos_version`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub version: Option<crate::dataset::DatasetVersion>,
}

impl ExperimentConfig {
    /// The marker a task's demonstrations have under this file.
    #[must_use]
    pub fn demos_marker(&self) -> DemosMarker {
        match &self.demos {
            Some(d) => DemosMarker { demos_per_driver: None, dataset: Some(d.clone()), version: self.demos_version.clone() },
            None => DemosMarker { demos_per_driver: Some(self.demos_per_driver), dataset: None, version: None },
        }
    }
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
    /// How it was evaluated (absent in the markers of older versions,
    /// which are taken to match).
    #[serde(default)]
    pub evaluation: Option<EvalSettings>,
    /// Seconds the training and evaluation took, over every invocation
    /// that worked on it (a continued run's include its first budget's).
    pub seconds: f64,
}

/// The status of the run `spec` in `dir` under the experiment's `settings`.
///
/// A run trained with other [`TrainingSettings`] (its `training.json`), or
/// finished for a larger budget, is [`RunStatus::Broken`]: it starts over. A
/// run finished for a smaller budget continues from its last checkpoint. A
/// run evaluated otherwise is [`RunStatus::Trained`]: only its evaluation is
/// redone. A folder without `training.json` (made by an older version) is
/// taken to match.
#[must_use]
pub fn status(dir: &Path, spec: &RunSpec, settings: &RunSettings) -> RunStatus {
    if !dir.exists() {
        return RunStatus::Missing;
    }
    match std::fs::read_to_string(Layout::training_settings(dir)) {
        Ok(text) => match serde_json::from_str::<TrainingSettings>(&text) {
            Ok(t) if t == settings.training => {}
            _ => return RunStatus::Broken,
        },
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(_) => return RunStatus::Broken,
    }
    if let Ok(text) = std::fs::read_to_string(Layout::done_marker(dir)) {
        match serde_json::from_str::<DoneMarker>(&text) {
            Ok(m) if m.spec == *spec && m.steps == settings.steps => {
                let evaluated =
                    m.eval_episodes == settings.eval_episodes && m.evaluation.as_ref().is_none_or(|e| *e == settings.evaluation);
                if evaluated {
                    return RunStatus::Done;
                }
                // Trained as this experiment asks, evaluated otherwise: the
                // checkpoint rule below finds it trained.
            }
            // A finished run of a smaller budget is a half-trained one of
            // this budget: it continues from its last checkpoint (the
            // trainer has no schedule tied to the total).
            Ok(m) if m.spec == *spec && m.steps < settings.steps => {}
            _ => return RunStatus::Broken,
        }
    }
    match crate::train::trainer::checkpoint::read_meta(&dir.join("checkpoint")) {
        Ok(meta) if meta.step == settings.steps => RunStatus::Trained,
        Ok(meta) if meta.step < settings.steps => RunStatus::Partial(meta.step),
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
        for (change, want) in [
            (&(|c: &mut ExperimentConfig| c.noise_std = -0.1) as &dyn Fn(&mut ExperimentConfig), "noise_std must be"),
            (&|c: &mut ExperimentConfig| c.noise_std = f32::NAN, "noise_std must be"),
            (&|c: &mut ExperimentConfig| c.quick.hidden = Some(0), "hidden and batch_size"),
            (&|c: &mut ExperimentConfig| c.batch_size = Some(0), "hidden and batch_size"),
            (&|c: &mut ExperimentConfig| c.seeds = vec![1, 2, 1], "seeds names 1 twice"),
            (&|c: &mut ExperimentConfig| c.methods.push("sac".into()), "methods names sac twice"),
            (&|c: &mut ExperimentConfig| c.noise = vec!["hn".into(), "HN".into()], "noise names HN twice"),
        ] {
            let mut c = cfg();
            change(&mut c);
            let e = c.validate(Path::new("x.toml")).unwrap_err().to_string();
            assert!(e.starts_with("x.toml: ") && e.contains(want), "{e}");
        }
    }

    #[test]
    fn status_follows_the_marker_and_the_checkpoint() {
        let dir = tempfile::tempdir().unwrap();
        let c = cfg();
        let spec = c.runs()[0].clone();
        let settings = c.settings(&spec);
        let run = dir.path().join("r");
        assert_eq!(status(&run, &spec, &settings), RunStatus::Missing);
        std::fs::create_dir_all(&run).unwrap();
        assert_eq!(status(&run, &spec, &settings), RunStatus::Broken);
        let marker = DoneMarker {
            spec: spec.clone(),
            steps: settings.steps,
            eval_episodes: settings.eval_episodes,
            evaluation: Some(settings.evaluation.clone()),
            seconds: 1.0,
        };
        std::fs::write(Layout::done_marker(&run), serde_json::to_string(&marker).unwrap()).unwrap();
        assert_eq!(status(&run, &spec, &settings), RunStatus::Done, "a folder without training.json is taken to match");
        std::fs::write(Layout::training_settings(&run), serde_json::to_string(&settings.training).unwrap()).unwrap();
        assert_eq!(status(&run, &spec, &settings), RunStatus::Done);
        let more = RunSettings { steps: settings.steps * 2, ..settings.clone() };
        assert_eq!(status(&run, &spec, &more), RunStatus::Broken, "no checkpoint to continue from");
        // Other training settings start it over; other evaluation settings
        // redo the evaluation of what is trained (here no checkpoint, so
        // nothing is).
        let mut wider = settings.clone();
        wider.training.hidden *= 2;
        assert_eq!(status(&run, &spec, &wider), RunStatus::Broken);
        let mut noisier = settings.clone();
        noisier.evaluation.noise_std *= 2.0;
        assert_eq!(status(&run, &spec, &noisier), RunStatus::Broken, "not Done, and no checkpoint");
        // An older version's marker (no evaluation settings) matches.
        let old = serde_json::json!({ "spec": spec, "steps": settings.steps, "eval_episodes": settings.eval_episodes, "seconds": 1.0 });
        std::fs::write(Layout::done_marker(&run), old.to_string()).unwrap();
        assert_eq!(status(&run, &spec, &noisier), RunStatus::Done);
    }

    #[test]
    fn a_run_s_settings_name_the_human_s_only_where_it_has_one() {
        let mut c = cfg();
        let runs = c.runs();
        let sac = runs.iter().find(|r| r.method == "sac").unwrap();
        let una = runs.iter().find(|r| r.method == "una-sac").unwrap();
        let (s0, u0) = (c.settings(sac), c.settings(una));
        assert_eq!(s0.training.corrector, None);
        assert_eq!(u0.training.corrector.as_deref(), Some(c.corrector.as_str()));
        assert_eq!(u0.training.hidden, crate::train::SacConfig::default().hidden, "defaults filled in");
        c.corrector = "none".into();
        c.demos_per_driver += 1;
        assert_eq!(c.settings(sac), s0, "sac has no human: nothing changed for it");
        assert_ne!(c.settings(una).training, u0.training);
        // A dataset given: the runs with a human name it instead of a count.
        let u1 = c.settings(una).training;
        c.demos = Some("/data/live".into());
        let u2 = c.settings(una).training;
        assert_eq!((u2.demos.as_deref(), u2.demos_per_driver), (Some(Path::new("/data/live")), None));
        assert_ne!(u2, u1);
        assert_eq!(c.settings(sac), s0, "nor for a dataset");
        assert_eq!(c.demos_marker(), DemosMarker { demos_per_driver: None, dataset: Some("/data/live".into()), version: None });
        // The same dataset holding more: another human model, una-sac over.
        let v = |episodes| crate::dataset::DatasetVersion { episodes, frames: 400 * episodes, digest: format!("{episodes:08x}") };
        c.demos_version = Some(v(4));
        let (u4, m4) = (c.settings(una).training, c.demos_marker());
        c.demos_version = Some(v(6));
        assert_ne!(c.settings(una).training, u4);
        assert_ne!(c.demos_marker(), m4);
        assert_eq!(c.settings(sac), s0);
        // Settings and markers written before the dataset option read as
        // the scripted drivers' recording.
        let old: TrainingSettings =
            serde_json::from_str(r#"{"learning_starts":1000,"hidden":256,"batch_size":256,"corrector":"steady","demos_per_driver":2}"#)
                .unwrap();
        assert_eq!(old.demos, None);
        let marker: DemosMarker = serde_json::from_str(r#"{"demos_per_driver":2}"#).unwrap();
        assert_eq!(marker, DemosMarker { demos_per_driver: Some(2), dataset: None, version: None });
    }
}
