//! The experiment grid as a Slurm job array: `slurm/array.sbatch` (one
//! array task a run; the first makes the shared demonstrations and human
//! models under a lock, the others wait) and `slurm/commands.txt` (each
//! run's command line).

use std::path::{Path, PathBuf};

use super::{Grid, StudyError, io};

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// Writes the Slurm job-array script and the per-run command lines;
/// returns the script. `quick`: the grid is the file's `[quick]` one.
///
/// # Errors
/// When the files cannot be written.
pub fn emit_slurm(st: &Grid, quick: bool) -> Result<PathBuf, StudyError> {
    let runs = st.cfg.runs();
    let dir = st.layout.root.join("slurm");
    std::fs::create_dir_all(dir.join("logs")).map_err(io(&dir))?;
    let q = if quick { " --quick" } else { "" };
    let abs = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let demos = st.cfg.demos.as_ref().map_or(String::new(), |d| format!(" --demos '{}'", s(&abs(d))));
    let base = format!(
        "\"$UNA\" --assets '{}' experiment --config '{}'{q}{demos} --out '{}'",
        s(&abs(&st.assets)),
        s(&abs(&st.config_path)),
        s(&abs(&st.layout.root))
    );
    let mut commands = String::new();
    for (i, r) in runs.iter().enumerate() {
        commands.push_str(&format!("{i}\t{}\t{base} --run-index {i}\n", r.id));
    }
    crate::dataset::store::write_atomic(&dir.join("commands.txt"), commands.as_bytes())?;
    let script = format!(
        "#!/usr/bin/env bash\n\
         # {name}: {n} runs, one per array task. Submit with `sbatch {path}`;\n\
         # afterwards `una experiment --collect {root}` builds the figures and report (with the file experiment.json names).\n\
         #SBATCH --job-name=una-experiment\n\
         #SBATCH --array=0-{last}\n\
         # A run's updates use two threads.\n\
         #SBATCH --cpus-per-task=2\n\
         #SBATCH --mem=4G\n\
         #SBATCH --output={logs}/%A_%a.out\n\
         set -euo pipefail\n\
         UNA=\"${{UNA:-{exe}}}\"\n\
         # The demonstrations and human models are shared: the first task makes them, the others wait.\n\
         flock '{lock}' {base} --prepare-only\n\
         exec {base} --run-index \"$SLURM_ARRAY_TASK_ID\"\n",
        name = st.cfg.name.replace('\n', " "),
        n = runs.len(),
        path = s(&abs(&dir.join("array.sbatch"))),
        root = s(&abs(&st.layout.root)),
        last = runs.len().saturating_sub(1),
        logs = s(&abs(&dir.join("logs"))),
        exe = s(&st.exe),
        lock = s(&abs(&dir.join("prepare.lock"))),
    );
    let path = dir.join("array.sbatch");
    crate::dataset::store::write_atomic(&path, script.as_bytes())?;
    Ok(path)
}
