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
use crate::study::pipeline::{PipelineSettings, claim_folder, comparison_rows, evaluates, read_eval, trained_to, write_figures};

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

/// The study `a` asks for, on a given dataset that holds `demos_version`
/// (what [`check`] found there).
fn settings_of(a: &PipelineArgs, demos_version: Option<crate::dataset::DatasetVersion>) -> PipelineSettings {
    PipelineSettings {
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
    let settings = settings_of(a, demos_version);
    claim_folder(out, &settings)?;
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
    let figures = write_figures(out, &settings, &runs)?;
    println!("figures: {}", figures.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(", "));
    println!("written to {}", out.display());
    Ok(())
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
        claim_folder(out, &settings_of(&args(out, 1), None)).unwrap();
        claim_folder(out, &settings_of(&args(out, 2), None)).unwrap();
        assert_eq!(read_settings(out).seed, 2, "settings no stage used are replaced");
        std::fs::create_dir_all(out.join("demos")).unwrap();
        let e = claim_folder(out, &settings_of(&args(out, 3), None)).unwrap_err().to_string();
        assert!(e.contains("--seed 2, not 3"), "{e}");
        assert_eq!(read_settings(out).seed, 2, "the folder's settings are kept");
        let mut more = args(out, 2);
        more.steps = 800;
        more.eval_episodes = 5;
        claim_folder(out, &settings_of(&more, None)).unwrap();
        assert_eq!(read_settings(out), settings_of(&more, None), "more steps and other test episodes are the same study");
        // Demonstrations given instead of recorded are another study.
        let mut given = args(out, 2);
        given.demos = Some(out.join("mine"));
        let e = claim_folder(out, &settings_of(&given, None)).unwrap_err().to_string();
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

    fn read_settings(out: &Path) -> PipelineSettings {
        serde_json::from_str(&std::fs::read_to_string(out.join("pipeline.json")).unwrap()).unwrap()
    }
}
