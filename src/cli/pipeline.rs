//! `una pipeline`: the whole study headless on built-in defaults — record
//! the five scripted drivers, fit the human model, train `una-sac` (with
//! scripted online corrections) and `sac`, evaluate both with the same
//! frozen human under the four noise settings, and print the comparison.
//!
//! Each stage is the documented subcommand run with the arguments printed
//! before it, writing under one folder; a stage whose result is already
//! there is skipped, and an interrupted training resumes from its
//! checkpoint, so running the same command again continues where it stopped.

use std::path::{Path, PathBuf};

use clap::{Args, Parser};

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
    let cli = super::Cli::try_parse_from(&argv).map_err(|e| anyhow::anyhow!("pipeline stage 'una {}': {e}", args.join(" ")))?;
    super::run(cli)
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

fn trained_to(run: &Path) -> Option<u64> {
    let meta = crate::train::checkpoint::read_meta(&run.join("checkpoint")).ok()?;
    Some(meta.step)
}

/// Runs `una pipeline`.
pub fn run(assets: &Assets, a: &PipelineArgs) -> anyhow::Result<()> {
    anyhow::ensure!(a.steps > a.learning_starts, "--steps must exceed --learning-starts");
    let out = &a.out;
    std::fs::create_dir_all(out).map_err(|e| anyhow::anyhow!("{}: {e}", out.display()))?;
    let demos = out.join("demos");
    let human = out.join("models/human");
    let seed = a.seed.to_string();

    // 1. Demonstrations of the five scripted drivers.
    let done = out.join(".recorded");
    if done.is_file() {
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
        let at = trained_to(&run);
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
        if !json.is_file() {
            let mut args: Vec<String> = vec!["eval".into(), "--run".into(), s(run), "--episodes".into(), a.eval_episodes.to_string()];
            args.extend(["--human".into(), s(&human), "--out".into(), s(&eval_dir)]);
            stage(&args, assets)?;
        }
        let text = std::fs::read_to_string(&json).map_err(|e| anyhow::anyhow!("{}: {e}", json.display()))?;
        let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", json.display()))?;
        let rows: Vec<Row> = serde_json::from_value(v["rows"].clone()).map_err(|e| anyhow::anyhow!("{}: {e}", json.display()))?;
        // The human-only row is the same for both methods: keep it once.
        all_rows.extend(rows.into_iter().filter(|r| *method == "una-sac" || r.row != "human-only"));
    }
    all_rows.sort_by_key(|r| r.noise as u8);
    let md = crate::eval::table(&all_rows);
    crate::dataset::store::write_atomic(&out.join("comparison.md"), md.as_bytes())?;
    println!("\n{md}\nwritten to {}", out.display());
    Ok(())
}
