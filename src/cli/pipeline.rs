//! `una pipeline`: the whole study headless on built-in defaults — record
//! the five scripted drivers, fit the human model, train `una-sac` (with
//! scripted online corrections) and `sac`, evaluate both with the same
//! frozen human under the four noise settings, print the comparison, and
//! draw the experiment's figures for the two runs.
//!
//! Each stage is the documented subcommand run with the arguments printed
//! before it, writing under one folder; a stage whose result is already
//! there is skipped, and an interrupted training resumes from its
//! checkpoint, so running the same command again continues where it stopped.

use std::path::{Path, PathBuf};

use clap::Args;

use crate::config::Assets;
use crate::eval::Row;

/// Arguments of `una pipeline`.
#[derive(Debug, Clone, Args)]
pub struct PipelineArgs {
    /// Output folder for datasets, models, runs and evaluations.
    #[arg(long, default_value = "runs/pipeline", value_name = "DIR")]
    out: PathBuf,
    /// The scenario.
    #[arg(long, default_value = "t1-straight")]
    scenario: String,
    /// Demonstrations per scripted driver.
    #[arg(long, default_value_t = 8)]
    demos_per_driver: u32,
    /// Fit the human model on this dataset (drivers' recordings from `una
    /// drive`, say) instead of recording the scripted drivers; it is only read.
    #[arg(long, value_name = "DIR", conflicts_with = "demos_per_driver")]
    demos: Option<PathBuf>,
    /// Training steps per method.
    #[arg(long, default_value_t = 6_000)]
    steps: u64,
    /// Steps before learning starts.
    #[arg(long, default_value_t = 1_000)]
    learning_starts: u64,
    /// Test episodes per row and noise setting.
    #[arg(long, default_value_t = 50)]
    eval_episodes: u32,
    /// Seed of recording, fitting and training.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The scripted driver who corrects una-sac online.
    #[arg(long, default_value = "steady")]
    corrector: String,
}

fn stage(args: &[String], assets: &Assets) -> anyhow::Result<()> {
    eprintln!("\n$ una {}", args.join(" "));
    let mut argv = vec!["una".to_owned(), "--assets".to_owned(), assets.root().display().to_string()];
    argv.extend_from_slice(args);
    let cli = super::parse_from(&argv).map_err(|e| anyhow::anyhow!("pipeline stage 'una {}': {e}", args.join(" ")))?;
    super::run(cli).map_err(|e| {
        if let Some(i) = e.downcast_ref::<super::interrupt::Interrupted>() {
            // The pipeline resumes by itself: no --resume to pass.
            anyhow::anyhow!(
                "interrupted at step {}: a checkpoint is written in {}; run the same una pipeline command again to go on from there",
                i.step,
                i.checkpoint.display()
            )
        } else if let Some(r) = e.downcast_ref::<super::record::RecordingInterrupted>() {
            anyhow::anyhow!(
                "interrupted while recording the demonstrations ({} episodes saved in {}); run the same una pipeline command again to go on from there (the recording starts over)",
                r.saved,
                r.dataset.display()
            )
        } else {
            e
        }
    })
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// The step a run's checkpoint is at; `None` when it has none yet (a run
/// that never reached its first checkpoint starts over). A checkpoint that
/// cannot be read is an error: the run is left as it is.
fn trained_to(run: &Path) -> anyhow::Result<Option<u64>> {
    let dir = run.join("checkpoint");
    if !dir.exists() {
        return Ok(None);
    }
    let meta =
        crate::train::checkpoint::read_meta(&dir).map_err(|e| anyhow::anyhow!("{e} (remove {} to train it afresh)", run.display()))?;
    Ok(Some(meta.step))
}

/// What a pipeline folder's results were made with (`pipeline.json`). A
/// rerun must ask for the same study — scenario, demonstrations, seed,
/// learning start and corrector — or it would skip stages whose results
/// belong to another; `steps` may grow (training resumes) and
/// `eval_episodes` change (the evaluations are redone).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
struct Settings {
    scenario: String,
    demos_per_driver: u32,
    /// The dataset given with `--demos` (its absolute path); absent when
    /// the scripted drivers were recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    demos: Option<PathBuf>,
    /// What that dataset held when the study first used it: one that has
    /// changed since (drivers recorded more) is another study.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    demos_version: Option<crate::dataset::DatasetVersion>,
    learning_starts: u64,
    seed: u64,
    corrector: String,
    steps: u64,
    eval_episodes: u32,
}

impl Settings {
    /// The study `a` asks for, on a given dataset that holds `demos_version`
    /// (what [`check`] found there).
    fn of(a: &PipelineArgs, demos_version: Option<crate::dataset::DatasetVersion>) -> Self {
        Self {
            scenario: a.scenario.clone(),
            demos_per_driver: a.demos_per_driver,
            // Checked to be a dataset before: the same folder however named.
            demos: a.demos.as_ref().map(|d| std::fs::canonicalize(d).unwrap_or_else(|_| d.clone())),
            demos_version,
            learning_starts: a.learning_starts,
            seed: a.seed,
            corrector: a.corrector.clone(),
            steps: a.steps,
            eval_episodes: a.eval_episodes,
        }
    }

    /// The first setting of the study that differs from `other`'s, as
    /// `(option, this, other)`.
    fn differs_from(&self, other: &Self) -> Option<(&'static str, String, String)> {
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
fn holds_results(out: &Path) -> bool {
    ["demos", "models", "runs", "eval"].iter().any(|d| out.join(d).exists())
}

/// Checks that `out` holds no results or this study's (its
/// `pipeline.json`), and records the settings `now` there. Settings that no
/// stage got to use (a first invocation that failed at once, say on a
/// misspelt scenario) are simply replaced.
fn claim_folder(out: &Path, now: &Settings) -> anyhow::Result<()> {
    let path = out.join("pipeline.json");
    if path.is_file() && holds_results(out) {
        let text = std::fs::read_to_string(&path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        let before: Settings =
            serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("{}: not a pipeline's settings: {e}", path.display()))?;
        if let Some((opt, was, asked)) = before.differs_from(now) {
            anyhow::bail!(
                "{} holds a study made with {opt} {was}, not {asked} ({}): pass --out to another folder, or remove this one to start over",
                out.display(),
                path.display()
            );
        }
    }
    crate::dataset::store::write_atomic(&path, serde_json::to_string_pretty(now)?.as_bytes())?;
    Ok(())
}

/// An evaluation's `eval.json`.
fn read_eval(json: &Path) -> anyhow::Result<serde_json::Value> {
    let text = std::fs::read_to_string(json).map_err(|e| anyhow::anyhow!("{}: {e}", json.display()))?;
    serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", json.display()))
}

/// Whether an `eval.json` is of a run at `step` with `episodes` episodes a row.
fn evaluates(v: &serde_json::Value, step: u64, episodes: u32) -> bool {
    v["step"].as_u64() == Some(step) && v["spec"]["episodes"].as_u64() == Some(u64::from(episodes))
}

/// Checks the arguments before any stage runs, so that a bad one fails at
/// once, named as the pipeline's option, rather than a stage minutes in.
/// Returns what the dataset given with `--demos` holds.
fn check(assets: &Assets, a: &PipelineArgs) -> anyhow::Result<Option<crate::dataset::DatasetVersion>> {
    anyhow::ensure!(a.steps > a.learning_starts, "--steps must exceed --learning-starts");
    anyhow::ensure!(a.demos_per_driver >= 1, "--demos-per-driver must be at least 1");
    anyhow::ensure!(a.eval_episodes >= 1, "--eval-episodes must be at least 1");
    assets.task(&a.scenario)?;
    assets.persona(&a.corrector).map_err(|e| anyhow::anyhow!("--corrector: {e}"))?;
    let version =
        a.demos.as_ref().map(|d| super::args::check_demos_dataset("--demos", d, std::slice::from_ref(&a.scenario))).transpose()?;
    anyhow::ensure!(!a.out.exists() || a.out.is_dir(), "--out {}: not a folder", a.out.display());
    // Its stages start over what they find unfinished (a recording without
    // its marker, a run without a checkpoint): only in its own folder.
    if !a.out.join("pipeline.json").is_file() {
        super::args::check_results_folder(&a.out, "a study of `una pipeline` (that folder has no pipeline.json)", |n| {
            n == "pipeline.json"
        })?;
    }
    Ok(version)
}

/// Runs `una pipeline`.
pub fn run(assets: &Assets, a: &PipelineArgs) -> anyhow::Result<()> {
    let demos_version = check(assets, a)?;
    let out = &a.out;
    let _lock = super::args::lock_folder(out, "pipeline")?;
    claim_folder(out, &Settings::of(a, demos_version))?;
    let demos = a.demos.clone().unwrap_or_else(|| out.join("demos"));
    let human = out.join("models/human");
    let seed = a.seed.to_string();

    // 1. Demonstrations of the five scripted drivers, or the dataset given.
    // The marker says the recording finished; the dataset must be there too.
    let done = out.join(".recorded");
    if a.demos.is_some() {
        eprintln!("demonstrations: {} (--demos: read, not recorded)", demos.display());
    } else if done.is_file() && demos.join("meta/info.json").is_file() {
        eprintln!("demonstrations: already recorded in {}", demos.display());
    } else {
        if demos.exists() {
            // An interrupted recording: start the dataset over (it is cheap).
            std::fs::remove_dir_all(&demos).map_err(|e| anyhow::anyhow!("{}: {e}", demos.display()))?;
        }
        let mut args = vec!["record", "--headless", "--driver", "all", "--scenario"].into_iter().map(String::from).collect::<Vec<_>>();
        args.extend([a.scenario.clone(), "--episodes".into(), a.demos_per_driver.to_string(), "--seed".into(), seed.clone()]);
        args.extend(["--out".into(), s(&demos)]);
        stage(&args, assets)?;
        std::fs::write(&done, b"").map_err(|e| anyhow::anyhow!("{}: {e}", done.display()))?;
    }

    // 2. The human model.
    if human.join("meta.json").is_file() {
        eprintln!("human model: already fitted in {}", human.display());
    } else {
        stage(&["fit-human".into(), "--demos".into(), s(&demos), "--seed".into(), seed.clone(), "--out".into(), s(&human)], assets)?;
    }

    // 3. Training: una-sac with scripted corrections, and sac.
    let mut runs = Vec::new();
    for method in ["una-sac", "sac"] {
        let run = out.join("runs").join(method);
        runs.push((method, run.clone()));
        let at = trained_to(&run)?;
        if at == Some(a.steps) {
            eprintln!("{method}: already trained to {} steps in {}", a.steps, run.display());
            continue;
        }
        let mut args: Vec<String> = ["train", "--method", method, "--scenario", &a.scenario].into_iter().map(String::from).collect();
        args.extend(["--steps".into(), a.steps.to_string(), "--seed".into(), seed.clone()]);
        args.extend(["--learning-starts".into(), a.learning_starts.to_string(), "--eval-every".into(), "0".into()]);
        args.extend(["--eval-episodes".into(), "5".into(), "--checkpoint-every".into(), "1000".into(), "--out".into(), s(&run)]);
        if method != "sac" {
            args.extend(["--human".into(), s(&human), "--demos".into(), s(&demos)]);
            args.extend(["--corrections".into(), format!("scripted:{}", a.corrector)]);
        }
        if at.is_some() {
            args.push("--resume".into());
        } else if run.exists() {
            std::fs::remove_dir_all(&run).map_err(|e| anyhow::anyhow!("{}: {e}", run.display()))?;
        }
        stage(&args, assets)?;
    }

    // 4. Evaluation with the same frozen human.
    let mut all_rows: Vec<Row> = Vec::new();
    for (method, run) in &runs {
        let eval_dir = out.join("eval").join(method);
        let json = eval_dir.join("eval.json");
        // Every run is at `a.steps` by now (trained or found so above).
        let v = match read_eval(&json).ok().filter(|v| evaluates(v, a.steps, a.eval_episodes)) {
            Some(v) => {
                eprintln!("{method}: already evaluated in {}", eval_dir.display());
                v
            }
            None => {
                let mut args: Vec<String> = vec!["eval".into(), "--run".into(), s(run), "--episodes".into(), a.eval_episodes.to_string()];
                args.extend(["--human".into(), s(&human), "--out".into(), s(&eval_dir)]);
                stage(&args, assets)?;
                read_eval(&json)?
            }
        };
        let rows: Vec<Row> = serde_json::from_value(v["rows"].clone()).map_err(|e| anyhow::anyhow!("{}: {e}", json.display()))?;
        all_rows.extend(comparison_rows(method, rows));
    }
    all_rows.sort_by_key(|r| r.noise as u8);
    let md = crate::eval::table(&all_rows);
    crate::dataset::store::write_atomic(&out.join("comparison.md"), md.as_bytes())?;
    println!("\n{md}");

    // 5. The figures of the two runs (redrawn each time: they take a second).
    let figures = write_figures(out, a, &runs)?;
    println!("figures: {}", figures.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(", "));
    println!("written to {}", out.display());
    Ok(())
}

/// The experiment's figures for the pipeline's two runs, into `figures/`:
/// training curves (Fig. 4), UNA-SAC's σ_h, V_ai, V_h and similarities
/// over a test episode (Fig. 6), success rates (Fig. 7), returns (Fig. 8),
/// and survival steps and smoothness (Fig. 9) under each noise setting.
/// Returns the PNGs (each has an SVG beside it).
fn write_figures(out: &Path, a: &PipelineArgs, runs: &[(&str, PathBuf)]) -> anyhow::Result<Vec<PathBuf>> {
    use crate::eval::experiment::RunSpec;
    use crate::eval::figures::{self, Fig4, Fig6, Fig7, Fig8, Fig9, RunData};
    let data = runs
        .iter()
        .map(|(method, run)| {
            let spec = RunSpec {
                id: format!("{}/{method}/s{}", a.scenario, a.seed),
                scenario: a.scenario.clone(),
                method: (*method).to_owned(),
                uncertainty: "moment".into(),
                seed: a.seed,
                estimator_study: false,
            };
            RunData::read(spec, a.steps, run, &out.join("eval").join(method))
        })
        .collect::<Result<Vec<_>, _>>()
        .map_err(anyhow::Error::msg)?;
    let runs: Vec<&RunData> = data.iter().collect();
    let dir = out.join("figures");
    std::fs::create_dir_all(&dir).map_err(|e| anyhow::anyhow!("{}: {e}", dir.display()))?;
    let methods: Vec<String> = data.iter().map(|r| r.spec.method.clone()).collect();
    let scenarios = vec![a.scenario.clone()];
    // `una eval`'s default settings, which the evaluation stage runs.
    let noises: Vec<String> = ["none", "hn", "an", "han"].map(String::from).to_vec();
    let table = figures::eval_table(&runs);
    let una: Vec<&RunData> = runs.iter().copied().filter(|r| r.spec.method == "una-sac").collect();
    let mut files = Vec::new();
    let err = anyhow::Error::msg;
    files.extend(figures::save(&Fig4 { runs: runs.clone(), methods: methods.clone(), scenarios: scenarios.clone() }, &dir).map_err(err)?);
    files.extend(figures::save(&Fig6 { runs: una }, &dir).map_err(err)?);
    let (m, sc, n) = (&methods, &scenarios, &noises);
    files.extend(figures::save(&Fig7 { table: &table, methods: m.clone(), scenarios: sc.clone(), noises: n.clone() }, &dir).map_err(err)?);
    files.extend(figures::save(&Fig8 { table: &table, methods: m.clone(), scenarios: sc.clone(), noises: n.clone() }, &dir).map_err(err)?);
    files.extend(figures::save(&Fig9 { runs, methods: m.clone(), scenarios: sc.clone(), noises: n.clone() }, &dir).map_err(err)?);
    Ok(files.into_iter().filter(|f| f.extension().is_some_and(|e| e == "png")).collect())
}

/// One method's evaluation rows as the comparison shows them: the
/// human-only row is the same for every method (the same frozen human and
/// seeds) and is kept with `una-sac`'s only; the AI-only row is named after
/// its method (`ai-only (una-sac)`: the method's actor driving alone), and
/// left out for a method without a human, where it is the method's own row.
fn comparison_rows(method: &str, rows: Vec<Row>) -> Vec<Row> {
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

#[cfg(test)]
mod tests {
    use super::*;

    fn args(out: &Path, seed: u64) -> PipelineArgs {
        PipelineArgs {
            out: out.to_path_buf(),
            scenario: "t1-straight".into(),
            demos_per_driver: 1,
            demos: None,
            steps: 400,
            learning_starts: 200,
            eval_episodes: 2,
            seed,
            corrector: "steady".into(),
        }
    }

    #[test]
    fn a_folder_is_refused_to_another_study_once_a_stage_has_left_results_there() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path();
        claim_folder(out, &Settings::of(&args(out, 1), None)).unwrap();
        claim_folder(out, &Settings::of(&args(out, 2), None)).unwrap();
        assert_eq!(read_settings(out).seed, 2, "settings no stage used are replaced");
        std::fs::create_dir_all(out.join("demos")).unwrap();
        let e = claim_folder(out, &Settings::of(&args(out, 3), None)).unwrap_err().to_string();
        assert!(e.contains("--seed 2, not 3"), "{e}");
        assert_eq!(read_settings(out).seed, 2, "the folder's settings are kept");
        let mut more = args(out, 2);
        more.steps = 800;
        more.eval_episodes = 5;
        claim_folder(out, &Settings::of(&more, None)).unwrap();
        assert_eq!(read_settings(out), Settings::of(&more, None), "more steps and other test episodes are the same study");
        // Demonstrations given instead of recorded are another study.
        let mut given = args(out, 2);
        given.demos = Some(out.join("mine"));
        let e = claim_folder(out, &Settings::of(&given, None)).unwrap_err().to_string();
        assert!(e.contains("--demos the scripted drivers' recording, not "), "{e}");
    }

    #[test]
    fn a_bad_option_is_refused_before_any_stage_or_folder() {
        let dir = tempfile::tempdir().unwrap();
        let assets = Assets::locate(None).unwrap();
        let out = dir.path().join("study");
        type Spoil = fn(&mut PipelineArgs);
        let cases: [(Spoil, &str); 6] = [
            (|a| a.demos_per_driver = 0, "--demos-per-driver must be at least 1"),
            (|a| a.demos = Some("nowhere".into()), "--demos nowhere: not a dataset (no meta/info.json)"),
            (|a| a.eval_episodes = 0, "--eval-episodes must be at least 1"),
            (|a| a.learning_starts = a.steps, "--steps must exceed --learning-starts"),
            (|a| a.scenario = "nowhere".into(), "unknown scenario 'nowhere'"),
            (|a| a.corrector = "ghost".into(), "--corrector: unknown driver 'ghost'"),
        ];
        for (spoil, says) in cases {
            let mut a = args(&out, 1);
            spoil(&mut a);
            let e = format!("{:#}", run(&assets, &a).unwrap_err());
            assert!(e.contains(says), "{e}");
            assert!(!out.exists(), "{says}: the folder is not made");
        }
        // A dataset with no episode in it: nothing to fit the human on.
        let empty = dir.path().join("empty");
        let spec = crate::session::dataset_spec(&[assets.task("t1-straight").unwrap()]).unwrap();
        crate::dataset::Recorder::open(&empty, &spec).unwrap().finish().unwrap();
        let mut a = args(&out, 1);
        a.demos = Some(empty.clone());
        let e = format!("{:#}", run(&assets, &a).unwrap_err());
        assert!(e.contains("empty: holds no episode to fit the human model on"), "{e}");
        assert!(!out.exists(), "the folder is not made");
        std::fs::write(&out, "").unwrap();
        let e = format!("{:#}", run(&assets, &args(&out, 1)).unwrap_err());
        assert!(e.ends_with("study: not a folder"), "{e}");
    }

    fn read_settings(out: &Path) -> Settings {
        serde_json::from_str(&std::fs::read_to_string(out.join("pipeline.json")).unwrap()).unwrap()
    }
}
