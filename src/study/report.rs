//! An experiment's report: every figure, `report.md` and `claims.json`,
//! from finished run folders wherever they ran.

use std::path::{Path, PathBuf};

use super::StudyError;
use crate::config::Assets;
use crate::eval::experiment::{ExperimentConfig, RunSpec};
use crate::eval::figures::{self, Fig4, Fig5, Fig6, Fig7, Fig8, Fig9};
use crate::eval::report::{self, ReportInputs};
use crate::eval::runs::{RunData, collect_runs};
use crate::eval::stats::eval_table;

/// What [`build_report`] wrote.
#[derive(Debug, Clone)]
pub struct Report {
    /// `report.md`.
    pub path: PathBuf,
    /// The ids of the experiment file's runs that have not finished.
    pub missing: Vec<String>,
    /// The runs the experiment file names.
    pub grid: usize,
}

/// Builds every figure and `report.md` in `out` from the runs under
/// `runs_root`: all of them for `--collect`, only those of the grid (`only`)
/// after running it, so that runs a changed experiment file no longer names
/// (a seed, method or task taken out) stay out of its report.
///
/// The runs of the experiment file (`cfg`'s grid) that have not finished
/// are named in the report's first lines and in what it returns. `say`
/// gets a line about runs left out.
///
/// # Errors
/// When no run has finished, a run folder cannot be read, or a file
/// cannot be written.
pub fn build_report(
    assets: &Assets,
    cfg: &ExperimentConfig,
    runs_root: &Path,
    out: &Path,
    only: Option<&[RunSpec]>,
    say: &dyn Fn(&str),
) -> Result<Report, StudyError> {
    #[cfg(not(feature = "render"))]
    let _ = assets;
    let mut runs = collect_runs(runs_root)?;
    if let Some(grid) = only {
        let found = runs.len();
        runs.retain(|r| grid.contains(&r.spec));
        if runs.len() < found {
            say(&format!(
                "report: {} finished run(s) under {} that the experiment file does not name left out",
                found - runs.len(),
                runs_root.display()
            ));
        }
    }
    if runs.is_empty() {
        return Err(StudyError::NoRuns(runs_root.to_owned()));
    }
    let grid = cfg.runs();
    let missing: Vec<String> = grid.iter().filter(|spec| !runs.iter().any(|r| r.spec == **spec)).map(|spec| spec.id.clone()).collect();
    let main: Vec<&RunData> = runs.iter().filter(|r| !r.spec.estimator_study).collect();
    let estimator: Vec<&RunData> = runs.iter().filter(|r| r.spec.estimator_study).collect();
    let table = eval_table(&main);
    let dir = out.join("figures");
    std::fs::create_dir_all(&dir).map_err(super::io(&dir))?;
    let m = cfg.methods.clone();
    let sc = cfg.scenarios.clone();
    let mut files = Vec::new();
    files.extend(figures::save(&Fig4 { runs: main.clone(), methods: m.clone(), scenarios: sc.clone() }, &dir)?);
    files.extend(figures::save(
        &Fig5 {
            runs: estimator.clone(),
            methods: cfg.estimator_methods.clone(),
            scenarios: sc.clone(),
            estimators: cfg.estimators.clone(),
        },
        &dir,
    )?);
    let fig6_runs: Vec<&RunData> = sc
        .iter()
        .filter_map(|t| main.iter().copied().filter(|r| &r.spec.scenario == t && r.spec.method == "una-sac").min_by_key(|r| r.spec.seed))
        .collect();
    files.extend(figures::save(&Fig6 { runs: fig6_runs }, &dir)?);
    files.extend(figures::save(&Fig7 { table: &table, methods: m.clone(), scenarios: sc.clone(), noises: cfg.noise.clone() }, &dir)?);
    files.extend(figures::save(&Fig8 { table: &table, methods: m.clone(), scenarios: sc.clone(), noises: cfg.noise.clone() }, &dir)?);
    files.extend(figures::save(&Fig9 { runs: main.clone(), methods: m.clone(), scenarios: sc.clone(), noises: cfg.noise.clone() }, &dir)?);
    #[cfg(feature = "render")]
    files.extend(trajectory_overlays(assets, &main, &sc, &dir));
    let rel: Vec<String> = files.iter().filter_map(|f| f.strip_prefix(out).ok()).map(|p| p.display().to_string()).collect();
    let inputs = ReportInputs {
        name: &cfg.name,
        main,
        estimator,
        methods: &cfg.methods,
        scenarios: &cfg.scenarios,
        noises: &cfg.noise,
        estimators: &cfg.estimators,
        table: &table,
        figures: &rel,
        demos: &report::demos_sources(&runs.iter().collect::<Vec<_>>()),
        missing: &missing,
    };
    let claims = report::claims(&inputs);
    let md = report::render(&inputs, &claims);
    let path = out.join("report.md");
    crate::dataset::store::write_atomic(&path, md.as_bytes())?;
    crate::dataset::store::write_atomic(&out.join("claims.json"), serde_json::to_string_pretty(&claims)?.as_bytes())?;
    Ok(Report { path, missing, grid: grid.len() })
}

/// Bird's-eye pictures of each task with every method's first noise-free
/// evaluation episode (lowest seed) as a trail in the method's colour, drawn
/// by the renderer. Optional: without a graphics adapter they are skipped
/// with a warning.
#[cfg(feature = "render")]
fn trajectory_overlays(assets: &Assets, main: &[&RunData], scenarios: &[String], dir: &Path) -> Vec<PathBuf> {
    use crate::render::{FrameState, Gpu, Offscreen, View};
    let linear = |c: u8| (f32::from(c) / 255.0).powf(2.2);
    let mut target = match Gpu::headless().and_then(|gpu| Offscreen::new(gpu, 1280, 720)) {
        Ok(t) => t,
        Err(e) => {
            tracing::warn!("trajectory overlays skipped: {e}");
            return Vec::new();
        }
    };
    let mut files = Vec::new();
    for task_name in scenarios {
        let mut runs: Vec<&RunData> = main.iter().copied().filter(|r| &r.spec.scenario == task_name && r.trajectory.len() >= 2).collect();
        runs.sort_by_key(|r| r.spec.seed);
        if runs.is_empty() {
            continue;
        }
        let task = match assets.task(task_name) {
            Ok(t) => t,
            Err(e) => {
                tracing::warn!("trajectory overlay of {task_name} skipped: {e}");
                continue;
            }
        };
        let mut frame = FrameState::at_start(&task, 0);
        frame.traffic.clear();
        frame.ego = task.start_pose;
        let mut seen = std::collections::BTreeSet::new();
        for r in runs.iter().filter(|r| seen.insert(r.spec.method.clone())) {
            let c = figures::method_color(&r.spec.method);
            frame.trails.push((r.trajectory.clone(), [linear(c.0), linear(c.1), linear(c.2)]));
        }
        let path = dir.join(format!("trajectories-{task_name}.png"));
        match target.render(&task, View::Bev, &frame).and_then(|(img, _)| img.save_png(&path)) {
            Ok(()) => files.push(path),
            Err(e) => tracing::warn!("{}: {e}", path.display()),
        }
    }
    files
}
