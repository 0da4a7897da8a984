//! `una experiment`: the paper's grid of runs from one file (the grid, its
//! report and its Slurm array are [`crate::study`]'s). Each run is its own
//! `una train` and `una eval` process; `--jobs` of them at once. Finished
//! runs are skipped, half-trained ones resume from their checkpoint, broken
//! ones start over, so an interrupted experiment picks up where it stopped.
//! `--emit slurm` writes a job-array script instead; `--collect DIR` builds
//! the figures and the report from run folders wherever they ran.
//!
//! Ctrl-C (or SIGTERM) stops the grid without losing work: no new run
//! starts, each run in training writes a checkpoint at its step and ends
//! (the request is passed on to it), and the experiment ends with an error
//! that says to run the same command again. A second signal ends it at once.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, bail};
use clap::Args;

use crate::config::Assets;
use crate::eval::experiment::{ExperimentConfig, Layout};
use crate::study::grid::{Grid, prepare, run_grid, run_one};
use crate::study::report::build_report;
use crate::study::{StudyError, slurm};

/// Arguments of `una experiment`.
#[derive(Debug, Clone, Args)]
pub struct ExperimentArgs {
    /// The experiment file [default: assets/experiments/paper.toml].
    #[arg(long, value_name = "TOML")]
    config: Option<PathBuf>,
    /// The CI-sized version of the same grid (the file's [quick] settings).
    #[arg(long)]
    quick: bool,
    /// Runs at once on this machine.
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// The experiment folder [default: results/<file stem>, -quick with --quick].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Write a scheduler script for the grid instead of running it: `slurm`.
    #[arg(long, value_name = "SCHEDULER", value_parser = ["slurm"])]
    emit: Option<String>,
    /// Build the figures and the report from the finished run folders under DIR.
    #[arg(long, value_name = "DIR", conflicts_with = "emit")]
    collect: Option<PathBuf>,
    /// Run only the run with this index of the grid (a Slurm array task).
    #[arg(long, value_name = "K", conflicts_with_all = ["emit", "collect"])]
    run_index: Option<usize>,
    /// With --collect: write the report, and succeed, even where runs of the
    /// experiment file have not finished (the report names them).
    #[arg(long, requires = "collect")]
    allow_missing: bool,
    /// Only record the demonstrations and fit the human models.
    #[arg(long, conflicts_with_all = ["emit", "collect", "run_index"])]
    prepare_only: bool,
    /// A dataset of demonstrations (drivers' own recordings from `una drive`)
    /// to fit the human models on instead of recording the scripted drivers;
    /// only read. Overrides the file's `demos`.
    #[arg(long, value_name = "DIR", conflicts_with = "collect")]
    demos: Option<PathBuf>,
}
/// The error an experiment stopped by Ctrl-C or SIGTERM ends with.
fn interrupted(what: &str) -> anyhow::Error {
    anyhow::anyhow!(
        "interrupted: {what}; run the same una experiment command again to go on from there (runs in training resume from the checkpoint they wrote)"
    )
}

/// For `--collect DIR` without `--config`: the experiment file and
/// `--quick` that `DIR/experiment.json` records, where the file is still
/// there.
fn recorded_file(a: &ExperimentArgs) -> Option<(PathBuf, bool)> {
    let dir = a.collect.as_ref().filter(|_| a.config.is_none())?;
    let record: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("experiment.json")).ok()?).ok()?;
    let file = PathBuf::from(record["file"].as_str()?);
    file.is_file().then(|| (file, record["quick"].as_bool().unwrap_or(false)))
}

/// The experiment file `a` names (or the one a collected folder records), checked (its datasets, tasks and
/// corrector), with `--quick`'s settings applied.
fn load_config(assets: &Assets, a: &ExperimentArgs) -> anyhow::Result<(PathBuf, ExperimentConfig)> {
    let (config_path, quick) = match recorded_file(a) {
        Some((file, quick)) => {
            eprintln!(
                "--collect: the experiment file {}{} (from experiment.json)",
                file.display(),
                if quick { " with --quick" } else { "" }
            );
            (file, quick || a.quick)
        }
        None => (a.config.clone().unwrap_or_else(|| assets.root().join("experiments/paper.toml")), a.quick),
    };
    let mut full: ExperimentConfig = crate::config::load_toml(&config_path)?;
    full.validate(&config_path)?;
    // The dataset given, as an absolute path (the file's is relative to the
    // file's folder), checked before anything is recorded or trained.
    let given = match (&a.demos, &full.demos) {
        (Some(d), _) => Some(("--demos".to_owned(), d.clone())),
        (None, Some(d)) => Some((format!("{}: demos", config_path.display()), config_path.parent().unwrap_or(Path::new("")).join(d))),
        (None, None) => None,
    };
    (full.demos, full.demos_version) = (None, None);
    if let Some((what, d)) = given.filter(|_| a.collect.is_none()) {
        full.demos_version = Some(super::args::check_demos_dataset(&what, &d, &full.scenarios)?);
        full.demos = Some(std::fs::canonicalize(&d).with_context(|| format!("{what} {}", d.display()))?);
    }
    // Names that only the assets know, checked before anything is recorded
    // or trained (a wrong one would otherwise fail every run that uses it).
    for scenario in &full.scenarios {
        assets.task(scenario).with_context(|| config_path.display().to_string())?;
    }
    if full.corrector != "none" {
        assets.persona(&full.corrector).with_context(|| format!("{}: corrector", config_path.display()))?;
    }
    anyhow::ensure!(a.jobs >= 1, "--jobs must be at least 1 (runs at once)");
    Ok((config_path, if quick { full.quick() } else { full }))
}

/// `--collect SRC`: the figures and report from the finished runs under
/// `src`; an error naming the runs of the file not finished, unless
/// `--allow-missing`.
fn collect(assets: &Assets, a: &ExperimentArgs, cfg: &ExperimentConfig, src: &Path) -> anyhow::Result<()> {
    anyhow::ensure!(src.is_dir(), "{}: not a folder", src.display());
    let out = a.out.clone().unwrap_or_else(|| src.to_path_buf());
    // The report goes beside the runs it reads, or into a folder of its own.
    if out != src && !out.join("experiment.json").is_file() {
        super::args::check_results_folder(&out, "an experiment's report", |n| matches!(n, "figures" | "report.md" | "claims.json"))?;
    }
    let report = build_report(assets, cfg, src, &out, None, &|l| eprintln!("{l}"))?;
    println!("report: {}", report.path.display());
    if let Some(first) = report.missing.first().filter(|_| !a.allow_missing) {
        let more = if report.missing.len() > 1 { format!(" (and {} more)", report.missing.len() - 1) } else { String::new() };
        bail!(
            "{} of the {} runs of the experiment file have not finished: {first}{more}; the report ({}) names them; pass --allow-missing to accept it",
            report.missing.len(),
            report.grid,
            report.path.display()
        );
    }
    Ok(())
}

/// Writes `experiment.json`, the grid's record, unless it holds that
/// already. A job array's tasks share the folder: none replaces the record
/// (the file another task may be reading), and none rewrites it for
/// another experiment.
fn write_record(st: &Grid, a: &ExperimentArgs, out: &Path) -> anyhow::Result<()> {
    // The file as its canonical path: the array's tasks name it however
    // they were started.
    let file =
        std::fs::canonicalize(&st.config_path).or_else(|_| std::path::absolute(&st.config_path)).unwrap_or_else(|_| st.config_path.clone());
    let record = serde_json::json!({ "config": st.cfg, "file": file, "quick": a.quick, "runs": st.cfg.runs() });
    let record = serde_json::to_string_pretty(&record)?;
    let record_path = out.join("experiment.json");
    let before = std::fs::read_to_string(&record_path).ok();
    if before.as_deref() != Some(record.as_str()) {
        anyhow::ensure!(
            before.is_none() || (a.run_index.is_none() && !a.prepare_only),
            "{}: made for other settings than this array task's ({} changed since `--emit slurm`): emit the array again",
            record_path.display(),
            first_difference(before.as_deref().unwrap_or(""), &record)
        );
        crate::dataset::store::write_atomic(&record_path, record.as_bytes())?;
    }
    Ok(())
}

/// What differs first between two records of `experiment.json`: the
/// experiment file's path, `--quick`, or a setting of the file (by name).
fn first_difference(before: &str, now: &str) -> String {
    let (Ok(a), Ok(b)) = (serde_json::from_str::<serde_json::Value>(before), serde_json::from_str::<serde_json::Value>(now)) else {
        return "the record".to_owned();
    };
    if a["file"] != b["file"] {
        return format!("the experiment file ({} then, {} now)", a["file"], b["file"]);
    }
    if a["quick"] != b["quick"] {
        return "--quick".to_owned();
    }
    let (Some(x), Some(y)) = (a["config"].as_object(), b["config"].as_object()) else { return "the experiment's settings".to_owned() };
    x.keys().chain(y.keys()).find(|k| x.get(*k) != y.get(*k)).map_or_else(|| "the grid's runs".to_owned(), |k| format!("its setting `{k}`"))
}

/// Runs `una experiment`.
pub fn run(assets: &Assets, a: &ExperimentArgs) -> anyhow::Result<()> {
    let (config_path, cfg) = load_config(assets, a)?;
    let stem = config_path.file_stem().map_or("experiment".to_owned(), |s| s.to_string_lossy().into_owned());
    if let Some(src) = &a.collect {
        return collect(assets, a, &cfg, src);
    }
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from("results").join(if a.quick { format!("{stem}-quick") } else { stem }));
    // The experiment moves what it starts over aside (its own recordings
    // among them): a dataset given from inside its folder could be moved
    // from under it.
    if let (Some(d), Ok(root)) = (&cfg.demos, std::fs::canonicalize(&out)) {
        anyhow::ensure!(
            !d.starts_with(&root),
            "the demonstrations given ({}) are inside the experiment folder {}, which the experiment rearranges: give a dataset outside it",
            d.display(),
            out.display()
        );
    }
    if let Some(k) = a.run_index {
        let n = cfg.runs().len();
        anyhow::ensure!(k < n, "--run-index {k}: the grid has {n} runs (0..{})", n.saturating_sub(1));
    }
    if !out.join("experiment.json").is_file() {
        super::args::check_results_folder(&out, "an experiment's (that folder has no experiment.json)", |n| n == "experiment.json")?;
    }
    // The whole grid here holds the folder; a job array's tasks (each one
    // run, `--run-index`) share it, each run under its own lock.
    let _lock = if a.run_index.is_none() && !a.prepare_only && a.emit.is_none() {
        Some(super::args::lock_folder(&out, "experiment")?)
    } else {
        std::fs::create_dir_all(&out).with_context(|| out.display().to_string())?;
        None
    };
    let exe = std::env::current_exe().context("locating the una binary")?;
    let st = Arc::new(Grid {
        cfg,
        config_path,
        layout: Layout { root: out.clone() },
        exe,
        assets: assets.root().to_path_buf(),
        stop: Arc::default(),
        say: Box::new(|l| eprintln!("{l}")),
    });
    write_record(&st, a, &out)?;
    if a.emit.is_some() {
        let path = slurm::emit_slurm(&st, a.quick)?;
        println!("{} array tasks: sbatch {}", st.cfg.runs().len(), path.display());
        return Ok(());
    }
    let runs = st.cfg.runs();
    // Checked above.
    let one = a.run_index.and_then(|k| runs.get(k));
    let interrupt = super::interrupt::Interrupt::arm_on(Arc::clone(&st.stop)).context("catching Ctrl-C")?;
    let stopped = |e: StudyError| match e {
        StudyError::Stopped(s) => interrupted(&s.to_string()),
        e => e.into(),
    };
    prepare(&st).map_err(stopped)?;
    if a.prepare_only {
        return Ok(());
    }
    if let Some(spec) = one {
        let took = run_one(&st, spec).map_err(stopped)?;
        println!("{} finished in {:.1} s", spec.id, took.now);
        return Ok(());
    }
    let end = run_grid(&st, a.jobs);
    drop(interrupt);
    if st.stopping() {
        // The report waits for the next invocation: it is rebuilt then.
        let mut what = format!("{} of {} runs finished, {} stopped", end.done, runs.len(), end.stopped.len());
        if let Some(first) = end.stopped.first() {
            what.push_str(&format!(" ({first}{})", if end.stopped.len() > 1 { ", …" } else { "" }));
        }
        if !end.failures.is_empty() {
            what.push_str(&format!(", {} failed (above)", end.failures.len()));
        }
        return Err(interrupted(&what));
    }
    let failures = end.failures;
    let report = build_report(assets, &st.cfg, &out.join("runs"), &out, Some(&runs), &|l| eprintln!("{l}"))?;
    println!("report: {}", report.path.display());
    if !failures.is_empty() {
        // Each failure has had its own line (`FAILED`) as it happened.
        let more = if failures.len() > 1 { format!(" (and {} more above)", failures.len() - 1) } else { String::new() };
        bail!("{} run(s) failed (the report covers the others): {}{more}", failures.len(), failures[0]);
    }
    Ok(())
}
