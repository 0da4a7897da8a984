//! What a run writes as it goes: one row per finished episode in
//! `metrics.csv` and `metrics.jsonl`, one per evaluation in `eval.csv`,
//! the same scalars for TensorBoard ([`super::events`]), and the sums of
//! the episode in progress that become its row.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::config::{TrainConfig, TrainError};
use super::events::{EVENTS_FILE, EventWriter};
use crate::session::corrections::SharedStep;
use crate::train::sac::UpdateStats;

/// One finished training episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// Environment steps so far.
    pub step: u64,
    /// Episode number.
    pub episode: u64,
    /// Sum of rewards (unshaped).
    pub episode_return: f64,
    /// Steps in the episode.
    pub length: u32,
    /// Success, where the task has it.
    pub success: Option<bool>,
    /// Distance driven, where the task has it, m.
    pub distance_m: Option<f64>,
    /// Mean losses and statistics over the episode's updates.
    pub updates: UpdateStats,
    /// Share of the episode's steps where the corrector took over.
    pub intervention_rate: f64,
    /// Takeover frames over the run so far.
    pub interventions_total: u64,
    /// Mean σ_h over the episode's steps (NaN without σ_h).
    pub sigma_h: f64,
    /// Share of the steps with σ_h at its lower clamp.
    pub sigma_h_at_min: f64,
    /// Share at its upper clamp.
    pub sigma_h_at_max: f64,
    /// Mean `V_ai` over the steps.
    pub v_ai: f64,
    /// Mean `V_h` over the steps.
    pub v_h: f64,
    /// Mean ULA `λ` over steps and dimensions (NaN for other methods).
    pub lambda: f64,
    /// Mean fused weights `w̃` over the steps (UNA).
    pub fused_weights: Vec<f64>,
    /// The human model's last Eq. 47 loss (NaN before any update).
    pub human_loss: f64,
    /// A probe episode (`--probe-share`): the AI's own action drove, the
    /// corrector was off; left out of training-return statistics and the
    /// takeover share.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub probe: bool,
    /// Environment steps per second since the run started (or resumed).
    pub steps_per_s: f64,
}

/// One evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EvalRecord {
    /// Environment steps so far.
    pub step: u64,
    /// Mean return of the deterministic policy.
    pub mean_return: f64,
    /// Standard deviation of the return.
    pub std_return: f64,
    /// Success rate, where the task has it.
    pub success_rate: Option<f64>,
    /// The human's mean weight in the executed action
    /// ([`Acted::human_weight`](crate::train::agent::Acted::human_weight)), where
    /// the method blends the human's Gaussian with the AI's.
    #[serde(default)]
    pub human_weight: Option<f64>,
}

/// What one call of [`Trainer::step`](super::Trainer::step) did.
#[derive(Debug, Clone, PartialEq)]
pub struct StepReport {
    /// The episode that ended with this step.
    pub episode: Option<EpisodeRecord>,
    /// The evaluation run after this step.
    pub eval: Option<EvalRecord>,
}

/// Sums over the steps and updates of the episode in progress.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct EpisodeSums {
    /// Summed update statistics and their count.
    pub updates: UpdateStats,
    /// Updates summed.
    pub update_count: u32,
    /// Takeover steps.
    pub interventions: u32,
    /// Σ σ_h, its count, clamp counts.
    pub sigma: (f64, u32, u32, u32),
    /// Σ V_ai, Σ V_h.
    pub variances: (f64, f64),
    /// Σ λ and its count.
    pub lambda: (f64, u32),
    /// Σ w̃ per component and the count.
    pub fused: (Vec<f64>, u32),
    /// Per step of the episode: the human's action, the AI's, whether a
    /// takeover happened (to restore the corrections recording on resume).
    pub steps: Vec<SharedStep>,
}

/// Updates to a row of `updates.csv`.
pub const UPDATE_ROW_EVERY: u32 = 100;

/// The updates since the last row of `updates.csv`: their summed
/// statistics and their number (kept in checkpoints, so that a resumed run
/// writes the rows one run in one go would).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct UpdateWindow {
    /// Summed statistics.
    pub sums: UpdateStats,
    /// Updates summed.
    pub count: u32,
}

/// `name_0,…,name_{k-1}`: a list's columns.
fn list_columns(name: &str, k: usize) -> String {
    (0..k).map(|i| format!("{name}_{i}")).collect::<Vec<_>>().join(",")
}

/// The header of `updates.csv` of a run whose actor has `k` components.
#[must_use]
pub fn updates_header(k: usize) -> String {
    let list = |name: &str| list_columns(name, k);
    format!(
        "step,updates,critic_loss,actor_loss,alpha_loss,variance_loss,entropy,alpha,{},{},sigma_h,sigma_h_at_min,sigma_h_at_max,v_ai,v_h,v_ai_zero,v_h_zero,{},trust_delta,trust_d",
        list("alpha"),
        list("weight"),
        list("sigma_k")
    )
}

pub(super) fn add_stats(acc: &mut UpdateStats, u: &UpdateStats) {
    acc.critic_loss += u.critic_loss;
    acc.actor_loss += u.actor_loss;
    acc.alpha_loss += u.alpha_loss;
    acc.entropy += u.entropy;
    acc.variance_loss += u.variance_loss;
    acc.sigma_h += u.sigma_h;
    acc.sigma_h_at_min += u.sigma_h_at_min;
    acc.sigma_h_at_max += u.sigma_h_at_max;
    acc.v_ai += u.v_ai;
    acc.v_h += u.v_h;
    acc.v_ai_zero += u.v_ai_zero;
    acc.v_h_zero += u.v_h_zero;
    for (a, x) in [(&mut acc.trust_delta, u.trust_delta), (&mut acc.trust_d, u.trust_d)] {
        if let Some(x) = x {
            *a = Some(a.unwrap_or(0.0) + x);
        }
    }
    acc.alpha = u.alpha;
    acc.alphas.clone_from(&u.alphas);
    add_each(&mut acc.weights, &u.weights);
    add_each(&mut acc.sigma_k, &u.sigma_k);
}

/// Adds `v` to the sums `acc` entry by entry (starting them at 0 when
/// their number changes).
fn add_each(acc: &mut Vec<f64>, v: &[f64]) {
    if acc.len() != v.len() {
        *acc = vec![0.0; v.len()];
    }
    for (a, x) in acc.iter_mut().zip(v) {
        *a += x;
    }
}

/// The means over an episode's `n` updates; with none (before learning
/// starts) every statistic is NaN (blank in `metrics.csv`, null in
/// `metrics.jsonl`), not a loss or temperature of 0.
pub(super) fn mean_stats(acc: &UpdateStats, n: u32) -> UpdateStats {
    if n == 0 {
        let nan = f64::NAN;
        return UpdateStats {
            critic_loss: nan,
            actor_loss: nan,
            alpha_loss: nan,
            alpha: nan,
            entropy: nan,
            variance_loss: nan,
            sigma_h: nan,
            sigma_h_at_min: nan,
            sigma_h_at_max: nan,
            v_ai: nan,
            v_h: nan,
            v_ai_zero: nan,
            v_h_zero: nan,
            ..UpdateStats::default()
        };
    }
    let nf = f64::from(n);
    UpdateStats {
        critic_loss: acc.critic_loss / nf,
        actor_loss: acc.actor_loss / nf,
        alpha_loss: acc.alpha_loss / nf,
        alpha: acc.alpha,
        entropy: acc.entropy / nf,
        variance_loss: acc.variance_loss / nf,
        alphas: acc.alphas.clone(),
        weights: acc.weights.iter().map(|w| w / nf).collect(),
        sigma_h: acc.sigma_h / nf,
        sigma_h_at_min: acc.sigma_h_at_min / nf,
        sigma_h_at_max: acc.sigma_h_at_max / nf,
        v_ai: acc.v_ai / nf,
        v_h: acc.v_h / nf,
        v_ai_zero: acc.v_ai_zero / nf,
        v_h_zero: acc.v_h_zero / nf,
        sigma_k: acc.sigma_k.iter().map(|s| s / nf).collect(),
        trust_delta: acc.trust_delta.map(|x| x / nf),
        trust_d: acc.trust_d.map(|x| x / nf),
    }
}

pub(super) fn ratio(sum: f64, n: u32) -> f64 {
    if n == 0 { f64::NAN } else { sum / f64::from(n) }
}

/// A list as `k` cells, one per component (blank past the list's end).
fn cells(v: &[f64], k: usize) -> String {
    (0..k).map(|i| v.get(i).map_or(String::new(), |x| format!("{x:.5}"))).collect::<Vec<_>>().join(",")
}

fn opt_num(x: f64) -> String {
    if x.is_finite() { format!("{x:.6}") } else { String::new() }
}

/// The header of `metrics.csv` of a run whose actor has `k` components
/// (the wall-clock column last): each list — α_k, the mixture weights w_k,
/// the fused weights w̃_k, σ_k — as `k` columns (`alpha_0`, …), blank where
/// a method has no such list.
#[must_use]
pub fn metrics_header(k: usize) -> String {
    let list = |name: &str| list_columns(name, k);
    format!(
        "step,episode,return,length,success,distance_m,critic_loss,actor_loss,variance_loss,entropy,alpha,{},{},{},sigma_h,sigma_h_at_min,sigma_h_at_max,v_ai,v_h,lambda,intervention_rate,interventions_total,human_loss,v_ai_zero,v_h_zero,{},trust_delta,trust_d,probe,steps_per_s",
        list("alpha"),
        list("weight"),
        list("fused_weight"),
        list("sigma_k")
    )
}

/// The rows of a metrics file whose step (first CSV field, or the JSON
/// record's `step`) is at most `step`, without the header. A CSV file
/// (`header`: the header it is written with now) written with another
/// header (by an older build, with fewer columns) has its rows put in this
/// header's columns by name, a column it did not have left blank. A row
/// cut short (fewer fields than the file's own header, or JSON that does
/// not parse) is left out; a file that is not there has none.
///
/// # Errors
/// When the file is there but cannot be read: its rows are not to be
/// replaced by none.
fn keep_rows_up_to(path: &Path, step: u64, header: Option<&str>) -> Result<String, TrainError> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(String::new()),
        Err(e) => return Err(io_err(path)(e)),
    };
    let text = String::from_utf8_lossy(&bytes);
    let own: Vec<&str> = text.lines().next().map(|h| h.split(',').collect()).unwrap_or_default();
    // Where each column of `header` is in the file's own rows.
    let columns: Option<Vec<Option<usize>>> = header
        .filter(|h| h.split(',').ne(own.iter().copied()))
        .map(|h| h.split(',').map(|name| own.iter().position(|o| *o == name)).collect());
    let mut out = String::new();
    for line in text.lines().skip(usize::from(header.is_some())) {
        let row_step = if header.is_some() {
            let cells: Vec<&str> = line.split(',').collect();
            cells.first().filter(|_| cells.len() == own.len()).and_then(|v| v.parse::<u64>().ok())
        } else {
            serde_json::from_str::<serde_json::Value>(line).ok().and_then(|v| v["record"]["step"].as_u64())
        };
        if row_step.is_none_or(|s| s > step) {
            continue;
        }
        match &columns {
            Some(columns) => {
                let cells: Vec<&str> = line.split(',').collect();
                let row: Vec<&str> = columns.iter().map(|c| c.map_or("", |i| cells[i])).collect();
                out.push_str(&row.join(","));
            }
            None => out.push_str(line),
        }
        out.push('\n');
    }
    Ok(out)
}

pub(in crate::train) struct Metrics {
    dir: PathBuf,
    /// The actor's components: the columns of each list.
    components: usize,
    csv: std::io::BufWriter<std::fs::File>,
    /// A row every [`UPDATE_ROW_EVERY`] updates.
    updates: std::io::BufWriter<std::fs::File>,
    jsonl: std::io::BufWriter<std::fs::File>,
    eval: std::io::BufWriter<std::fs::File>,
    /// TensorBoard's copy of the same scalars.
    events: EventWriter,
}

/// An episode's scalars as TensorBoard shows them: by tag, grouped by the
/// part before the `/`, with one tag per component of a list. A probe
/// episode's return, length, success and distance go under `probe/`,
/// apart from training's.
fn episode_scalars(r: &EpisodeRecord) -> Vec<(String, f64)> {
    let u = &r.updates;
    let run = if r.probe { "probe" } else { "train" };
    let mut out: Vec<(String, f64)> = vec![
        (format!("{run}/return"), r.episode_return),
        (format!("{run}/length"), f64::from(r.length)),
        (format!("{run}/success"), r.success.map_or(f64::NAN, |s| f64::from(u8::from(s)))),
        (format!("{run}/distance_m"), r.distance_m.unwrap_or(f64::NAN)),
        ("train/intervention_rate".into(), if r.probe { f64::NAN } else { r.intervention_rate }),
        ("train/steps_per_s".into(), r.steps_per_s),
        ("loss/critic".into(), u.critic_loss),
        ("loss/actor".into(), u.actor_loss),
        ("loss/variance".into(), u.variance_loss),
        ("loss/human".into(), r.human_loss),
        ("policy/entropy".into(), u.entropy),
        ("policy/alpha".into(), u.alpha),
        ("shared/sigma_h".into(), r.sigma_h),
        ("shared/sigma_h_at_min".into(), r.sigma_h_at_min),
        ("shared/sigma_h_at_max".into(), r.sigma_h_at_max),
        ("shared/v_ai".into(), r.v_ai),
        ("shared/v_h".into(), r.v_h),
        ("shared/v_ai_zero".into(), u.v_ai_zero),
        ("shared/v_h_zero".into(), u.v_h_zero),
        ("shared/lambda".into(), r.lambda),
        ("trust/delta".into(), u.trust_delta.unwrap_or(f64::NAN)),
        ("trust/d".into(), u.trust_d.unwrap_or(f64::NAN)),
    ];
    for (name, v) in [("alpha", &u.alphas), ("weight", &u.weights), ("fused_weight", &r.fused_weights), ("sigma_k", &u.sigma_k)] {
        if v.len() > 1 || name == "sigma_k" {
            out.extend(v.iter().enumerate().map(|(k, x)| (format!("components/{name}_{k}"), *x)));
        }
    }
    out
}

/// Writes the run's `config.json` in `dir` (atomically: a resume rewrites it).
pub(super) fn write_config(dir: &Path, cfg: &TrainConfig) -> Result<(), TrainError> {
    let p = dir.join("config.json");
    let text = serde_json::to_string_pretty(cfg).unwrap_or_default();
    crate::dataset::store::write_atomic(&p, text.as_bytes()).map_err(|e| dataset_io_err(&p, e))
}

/// A failed [`crate::dataset::store::write_atomic`] of `path` as a training error.
pub(in crate::train) fn dataset_io_err(path: &Path, e: crate::dataset::DatasetError) -> TrainError {
    TrainError::Io {
        path: path.to_owned(),
        message: match e {
            crate::dataset::DatasetError::Io { message, .. } => message,
            other => other.to_string(),
        },
    }
}

pub(super) fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> TrainError + '_ {
    move |e| TrainError::Io { path: path.to_owned(), message: e.to_string() }
}

impl Metrics {
    /// Opens the metrics files; when `resume_at` is given, keeps the rows up
    /// to that step (written before the checkpoint) and appends after them.
    /// The kept rows are written aside and renamed over the file, so that a
    /// resume that fails or is killed there leaves the run's history whole.
    /// `cfg`: the run's, for the actor's components (one column each in
    /// the lists).
    pub(super) fn create(dir: &Path, resume_at: Option<u64>, cfg: &TrainConfig) -> Result<Self, TrainError> {
        let components = cfg.method.components(&cfg.shared);
        let header = metrics_header(components.max(1));
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        let open = |name: &str, header: Option<&str>| -> Result<std::io::BufWriter<std::fs::File>, TrainError> {
            let p = dir.join(name);
            let mut start = header.map(|h| format!("{h}\n")).unwrap_or_default();
            let file = match resume_at {
                Some(step) => {
                    start.push_str(&keep_rows_up_to(&p, step, header)?);
                    crate::dataset::store::write_atomic(&p, start.as_bytes()).map_err(|e| dataset_io_err(&p, e))?;
                    std::fs::OpenOptions::new().append(true).open(&p).map_err(io_err(&p))?
                }
                None => {
                    let mut f = std::fs::File::create(&p).map_err(io_err(&p))?;
                    f.write_all(start.as_bytes()).map_err(io_err(&p))?;
                    f
                }
            };
            Ok(std::io::BufWriter::new(file))
        };
        Ok(Self {
            dir: dir.to_owned(),
            components: components.max(1),
            csv: open("metrics.csv", Some(&header))?,
            updates: open("updates.csv", Some(&updates_header(components.max(1))))?,
            jsonl: open("metrics.jsonl", None)?,
            eval: open("eval.csv", Some("step,mean_return,std_return,success_rate"))?,
            events: EventWriter::create(dir, resume_at).map_err(io_err(&dir.join(EVENTS_FILE)))?,
        })
    }

    pub(super) fn episode(&mut self, r: &EpisodeRecord) -> Result<(), TrainError> {
        let p = self.dir.join("metrics.csv");
        let success = r.success.map_or(String::new(), |s| u8::from(s).to_string());
        let u = &r.updates;
        writeln!(
            self.csv,
            "{},{},{:.6},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{:.4},{},{},{},{},{},{},{},{},{:.1}",
            r.step,
            r.episode,
            r.episode_return,
            r.length,
            success,
            r.distance_m.map_or(String::new(), |d| format!("{d:.2}")),
            opt_num(u.critic_loss),
            opt_num(u.actor_loss),
            opt_num(u.variance_loss),
            opt_num(u.entropy),
            opt_num(u.alpha),
            cells(&u.alphas, self.components),
            cells(&u.weights, self.components),
            cells(&r.fused_weights, self.components),
            opt_num(r.sigma_h),
            opt_num(r.sigma_h_at_min),
            opt_num(r.sigma_h_at_max),
            opt_num(r.v_ai),
            opt_num(r.v_h),
            opt_num(r.lambda),
            r.intervention_rate,
            r.interventions_total,
            opt_num(r.human_loss),
            opt_num(u.v_ai_zero),
            opt_num(u.v_h_zero),
            cells(&u.sigma_k, self.components),
            opt_num(u.trust_delta.unwrap_or(f64::NAN)),
            opt_num(u.trust_d.unwrap_or(f64::NAN)),
            u8::from(r.probe),
            r.steps_per_s
        )
        .and_then(|()| self.csv.flush())
        .map_err(io_err(&p))?;
        let line = serde_json::to_string(&serde_json::json!({ "kind": "episode", "record": r })).unwrap_or_default();
        writeln!(self.jsonl, "{line}").and_then(|()| self.jsonl.flush()).map_err(io_err(&self.dir.join("metrics.jsonl")))?;
        let scalars = episode_scalars(r);
        let tagged: Vec<(&str, f64)> = scalars.iter().map(|(t, v)| (t.as_str(), *v)).collect();
        let p = self.events.path().to_owned();
        self.events.write(r.step, &tagged).map_err(io_err(&p))
    }

    /// The row of `UPDATE_ROW_EVERY` updates ending at update `updates`, in
    /// environment step `step`: their means (`u`).
    pub(super) fn updates(&mut self, step: u64, updates: u64, u: &UpdateStats) -> Result<(), TrainError> {
        let p = self.dir.join("updates.csv");
        let k = self.components;
        let opt = |x: Option<f64>| opt_num(x.unwrap_or(f64::NAN));
        writeln!(
            self.updates,
            "{step},{updates},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            opt_num(u.critic_loss),
            opt_num(u.actor_loss),
            opt_num(u.alpha_loss),
            opt_num(u.variance_loss),
            opt_num(u.entropy),
            opt_num(u.alpha),
            cells(&u.alphas, k),
            cells(&u.weights, k),
            opt_num(u.sigma_h),
            opt_num(u.sigma_h_at_min),
            opt_num(u.sigma_h_at_max),
            opt_num(u.v_ai),
            opt_num(u.v_h),
            opt_num(u.v_ai_zero),
            opt_num(u.v_h_zero),
            cells(&u.sigma_k, k),
            opt(u.trust_delta),
            opt(u.trust_d)
        )
        .and_then(|()| self.updates.flush())
        .map_err(io_err(&p))?;
        let mut scalars: Vec<(String, f64)> = [
            ("critic_loss", u.critic_loss),
            ("actor_loss", u.actor_loss),
            ("alpha_loss", u.alpha_loss),
            ("variance_loss", u.variance_loss),
            ("entropy", u.entropy),
            ("alpha", u.alpha),
            ("sigma_h", u.sigma_h),
            ("sigma_h_at_min", u.sigma_h_at_min),
            ("sigma_h_at_max", u.sigma_h_at_max),
            ("v_ai", u.v_ai),
            ("v_h", u.v_h),
            ("v_ai_zero", u.v_ai_zero),
            ("v_h_zero", u.v_h_zero),
            ("trust_delta", u.trust_delta.unwrap_or(f64::NAN)),
            ("trust_d", u.trust_d.unwrap_or(f64::NAN)),
        ]
        .into_iter()
        .map(|(t, v)| (format!("updates/{t}"), v))
        .collect();
        for (name, v) in [("alpha", &u.alphas), ("weight", &u.weights), ("sigma_k", &u.sigma_k)] {
            scalars.extend(v.iter().enumerate().map(|(i, x)| (format!("updates/{name}_{i}"), *x)));
        }
        let tagged: Vec<(&str, f64)> = scalars.iter().map(|(t, v)| (t.as_str(), *v)).collect();
        let p = self.events.path().to_owned();
        self.events.write(step, &tagged).map_err(io_err(&p))
    }

    pub(super) fn evaluation(&mut self, r: &EvalRecord) -> Result<(), TrainError> {
        let p = self.dir.join("eval.csv");
        let rate = r.success_rate.map_or(String::new(), |s| format!("{s:.4}"));
        writeln!(self.eval, "{},{:.6},{:.6},{rate}", r.step, r.mean_return, r.std_return)
            .and_then(|()| self.eval.flush())
            .map_err(io_err(&p))?;
        let line = serde_json::to_string(&serde_json::json!({ "kind": "eval", "record": r })).unwrap_or_default();
        writeln!(self.jsonl, "{line}").and_then(|()| self.jsonl.flush()).map_err(io_err(&self.dir.join("metrics.jsonl")))?;
        let scalars = [
            ("eval/mean_return", r.mean_return),
            ("eval/std_return", r.std_return),
            ("eval/success_rate", r.success_rate.unwrap_or(f64::NAN)),
            ("eval/human_weight", r.human_weight.unwrap_or(f64::NAN)),
        ];
        let p = self.events.path().to_owned();
        self.events.write(r.step, &scalars).map_err(io_err(&p))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::expect_used, clippy::unwrap_used)]

    use super::{cells, keep_rows_up_to, metrics_header};

    #[test]
    fn each_list_is_one_column_per_component() {
        let h = metrics_header(3);
        for list in ["alpha", "weight", "fused_weight", "sigma_k"] {
            let cols: Vec<&str> = h.split(',').filter(|c| c.strip_prefix(list).is_some_and(|r| r.starts_with('_'))).collect();
            assert_eq!(cols, ["0", "1", "2"].map(|i| format!("{list}_{i}")), "{h}");
        }
        assert!(h.ends_with(",steps_per_s") && !h.contains(';'));
        // A shorter list (a method without fused weights) leaves its cells blank.
        assert_eq!(cells(&[0.5, 0.25], 3), "0.50000,0.25000,");
        assert_eq!(cells(&[], 2), ",");
    }

    #[test]
    fn a_resume_keeps_the_whole_rows_up_to_its_checkpoint() {
        let dir = tempfile::tempdir().expect("tempdir");
        let csv = dir.path().join("eval.csv");
        let header = "step,mean_return,std_return,success_rate";
        std::fs::write(&csv, format!("{header}\n100,1.0,0.5,0.2\n200,2.0,0.5,\n250,3.0\n300,4.0,0.5,0.9\n")).expect("write");
        assert_eq!(keep_rows_up_to(&csv, 250, Some(header)).expect("read"), "100,1.0,0.5,0.2\n200,2.0,0.5,\n", "the cut row is left out");
        // Whole is as long as the file's own header (an older build's, say),
        // and its rows go into today's columns by name, blank where it had none.
        let older = dir.path().join("older.csv");
        std::fs::write(&older, "step,mean_return\n100,1.0\n300,2.0\n").expect("write");
        assert_eq!(keep_rows_up_to(&older, 250, Some(header)).expect("read"), "100,1.0,,\n");
        let reordered = dir.path().join("reordered.csv");
        std::fs::write(&reordered, "step,success_rate,mean_return\n100,0.5,1.0\n").expect("write");
        assert_eq!(keep_rows_up_to(&reordered, 250, Some(header)).expect("read"), "100,1.0,,0.5\n");
        let jsonl = dir.path().join("metrics.jsonl");
        let row = |step: u64| format!("{{\"kind\":\"episode\",\"record\":{{\"step\":{step}}}}}\n");
        std::fs::write(&jsonl, format!("{}{}{{\"kind\":\"epis\n{}", row(100), row(200), row(300))).expect("write");
        assert_eq!(keep_rows_up_to(&jsonl, 250, None).expect("read"), row(100) + &row(200));
        assert_eq!(keep_rows_up_to(&dir.path().join("none.csv"), 250, Some(header)).expect("no file: no rows"), "");
        // A file that cannot be read is an error, not a history of no rows.
        assert!(keep_rows_up_to(dir.path(), 250, Some(header)).is_err());
    }
}
