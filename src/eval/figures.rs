//! The paper's figures from finished run folders: Fig. 4 (training curves),
//! Fig. 5 (the estimator study), Fig. 6 (V_ai, V_h, σ_h over an episode and
//! the similarities against σ_h with LOWESS trends and 95% bands), Fig. 7
//! (success heatmap), Fig. 8 (return per noise setting), Fig. 9 (survival
//! steps and smoothness box plots). Each is written as PNG and SVG with
//! `plotters`; text uses the DejaVu Sans font shipped in `assets/fonts/`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use super::Row;
use super::experiment::{DoneMarker, Layout, RunSpec};

const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// One finished training episode of a run's `metrics.csv`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainEpisode {
    /// Environment step at its end.
    pub step: u64,
    /// Return.
    pub ret: f64,
    /// Distance driven, m.
    pub distance_m: f64,
    /// Share of its steps the corrector drove (NaN where the metrics lack
    /// the column).
    pub takeover: f64,
}

/// One evaluation episode of a run's `eval/episodes.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalEpisode {
    /// Method, `human-only` or `ai-only`.
    pub row: String,
    /// Noise setting (`none`, `hn`, `an`, `han`).
    pub noise: String,
    /// Return.
    pub ret: f64,
    /// Success.
    pub success: bool,
    /// Control steps.
    pub steps: u32,
    /// Smoothness.
    pub smoothness: f64,
}

/// One step of an evaluation episode (`eval/steps.csv`), for Fig. 6.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalStep {
    /// Episode index.
    pub episode: u32,
    /// Step in the episode.
    pub step: u32,
    /// V_ai, V_h, σ_h, S-Human, S-AI (NaN where absent).
    pub v_ai: f64,
    /// V_h.
    pub v_h: f64,
    /// σ_h.
    pub sigma_h: f64,
    /// S-Human.
    pub s_human: f64,
    /// S-AI.
    pub s_ai: f64,
}

/// Everything a finished run contributes to the figures and the report.
#[derive(Debug, Clone)]
pub struct RunData {
    /// The run.
    pub spec: RunSpec,
    /// Its folder.
    pub dir: PathBuf,
    /// Training steps.
    pub steps: u64,
    /// Training episodes.
    pub train: Vec<TrainEpisode>,
    /// Evaluation table rows.
    pub rows: Vec<Row>,
    /// Evaluation episodes.
    pub episodes: Vec<EvalEpisode>,
    /// The method's own noise-free evaluation steps (UNA methods only).
    pub steps_log: Vec<EvalStep>,
    /// Where the car went in the method's first noise-free evaluation episode, m.
    pub trajectory: Vec<[f64; 2]>,
}

fn read(path: &Path) -> Result<String, String> {
    std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))
}

/// Parses a header-keyed CSV (no quoted fields) into rows of named columns.
fn csv(path: &Path) -> Result<(Vec<String>, Vec<Vec<String>>), String> {
    let text = read(path)?;
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().ok_or_else(|| format!("{}: empty", path.display()))?.split(',').map(str::to_owned).collect();
    let rows = lines.filter(|l| !l.is_empty()).map(|l| l.split(',').map(str::to_owned).collect()).collect();
    Ok((header, rows))
}

fn col(header: &[String], name: &str, path: &Path) -> Result<usize, String> {
    header.iter().position(|h| h == name).ok_or_else(|| format!("{}: no column '{name}'", path.display()))
}

fn num(v: Option<&String>) -> f64 {
    v.and_then(|s| s.parse::<f64>().ok()).unwrap_or(f64::NAN)
}

impl RunData {
    /// Reads a finished run folder (one with `done.json`).
    ///
    /// # Errors
    /// A message naming the file that is missing or malformed.
    pub fn load(dir: &Path) -> Result<Self, String> {
        let marker_path = Layout::done_marker(dir);
        let marker: DoneMarker = serde_json::from_str(&read(&marker_path)?).map_err(|e| format!("{}: {e}", marker_path.display()))?;
        Self::read(marker.spec, marker.steps, dir, &dir.join("eval"))
    }

    /// Reads the run `spec` trained to `steps` in `dir` (its metrics) and
    /// evaluated into `eval_dir` (a run folder's `eval/`; `una pipeline`
    /// keeps its evaluations apart from its runs).
    ///
    /// # Errors
    /// A message naming the file that is missing or malformed.
    pub fn read(spec: RunSpec, steps: u64, dir: &Path, eval_dir: &Path) -> Result<Self, String> {
        let metrics = dir.join("metrics.csv");
        let (h, rows) = csv(&metrics)?;
        let (cs, cr, cd) = (col(&h, "step", &metrics)?, col(&h, "return", &metrics)?, col(&h, "distance_m", &metrics)?);
        let ci = h.iter().position(|c| c == "intervention_rate");
        // Probe episodes (the AI alone) are no training return of the method.
        let probe = h.iter().position(|c| c == "probe");
        let train = rows
            .iter()
            .filter(|r| probe.and_then(|c| r.get(c)).is_none_or(|p| p != "1"))
            .map(|r| TrainEpisode {
                step: r.get(cs).and_then(|s| s.parse().ok()).unwrap_or(0),
                ret: num(r.get(cr)),
                distance_m: num(r.get(cd)),
                takeover: num(ci.and_then(|c| r.get(c))),
            })
            .collect();
        let eval_json = eval_dir.join("eval.json");
        let v: serde_json::Value = serde_json::from_str(&read(&eval_json)?).map_err(|e| format!("{}: {e}", eval_json.display()))?;
        let eval_rows: Vec<Row> = serde_json::from_value(v["rows"].clone()).map_err(|e| format!("{}: {e}", eval_json.display()))?;
        let ep_path = eval_dir.join("episodes.csv");
        let (h, rows) = csv(&ep_path)?;
        let idx = |n| col(&h, n, &ep_path);
        let (ir, inn, iret, isu, ist, ism) =
            (idx("row")?, idx("noise")?, idx("return")?, idx("success")?, idx("steps")?, idx("smoothness")?);
        let episodes = rows
            .iter()
            .map(|r| EvalEpisode {
                row: r.get(ir).cloned().unwrap_or_default(),
                noise: r.get(inn).map(|n| n.to_lowercase()).unwrap_or_default(),
                ret: num(r.get(iret)),
                success: r.get(isu).is_some_and(|s| s == "1"),
                steps: r.get(ist).and_then(|s| s.parse().ok()).unwrap_or(0),
                smoothness: num(r.get(ism)),
            })
            .collect();
        let mut steps_log = Vec::new();
        let mut trajectory = Vec::new();
        let sp = eval_dir.join("steps.csv");
        let text = read(&sp)?;
        let mut lines = text.lines();
        let h: Vec<String> = lines.next().unwrap_or("").split(',').map(str::to_owned).collect();
        let idx = |n| col(&h, n, &sp);
        let (ie, is) = (idx("episode")?, idx("step")?);
        let (iva, ivh, isg, ish, isa, ix, iy) =
            (idx("v_ai")?, idx("v_h")?, idx("sigma_h")?, idx("s_human")?, idx("s_ai")?, idx("x_m")?, idx("y_m")?);
        // Only the method's own noise-free rows (a cheap prefix test: the file is large).
        let prefix = format!("{},none,", spec.method);
        let una = spec.method.starts_with("una");
        for line in lines.filter(|l| l.starts_with(&prefix)) {
            let r: Vec<String> = line.split(',').map(str::to_owned).collect();
            let episode = r.get(ie).and_then(|s| s.parse().ok()).unwrap_or(0);
            if episode == 0 {
                let (x, y) = (num(r.get(ix)), num(r.get(iy)));
                if x.is_finite() && y.is_finite() {
                    trajectory.push([x, y]);
                }
            }
            if una {
                steps_log.push(EvalStep {
                    episode,
                    step: r.get(is).and_then(|s| s.parse().ok()).unwrap_or(0),
                    v_ai: num(r.get(iva)),
                    v_h: num(r.get(ivh)),
                    sigma_h: num(r.get(isg)),
                    s_human: num(r.get(ish)),
                    s_ai: num(r.get(isa)),
                });
            }
        }
        Ok(Self { spec, dir: dir.to_path_buf(), steps, train, rows: eval_rows, episodes, steps_log, trajectory })
    }
}

/// Every finished run under `root` (found by their `done.json`), sorted by id.
///
/// # Errors
/// When a finished run cannot be read.
pub fn collect_runs(root: &Path) -> Result<Vec<RunData>, String> {
    let mut dirs = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else { continue };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.file_name().is_some_and(|n| n == "done.json") {
                dirs.push(d.clone());
            }
        }
    }
    let mut runs = dirs.iter().map(|d| RunData::load(d)).collect::<Result<Vec<_>, _>>()?;
    runs.sort_by(|a, b| a.spec.id.cmp(&b.spec.id));
    Ok(runs)
}

/// Mean and (sample) standard deviation of the finite values.
#[must_use]
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    let f: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if f.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = f.len() as f64;
    let m = f.iter().sum::<f64>() / n;
    let var = if f.len() > 1 { f.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0) } else { 0.0 };
    (m, var.sqrt())
}

/// A training curve resampled on `bins` equal step bins over `[0, steps]`:
/// each bin holds the mean of the episodes that ended in it, carried
/// forward over empty bins (NaN before the first episode).
#[must_use]
pub fn resample(train: &[TrainEpisode], steps: u64, bins: usize, value: fn(&TrainEpisode) -> f64) -> Vec<f64> {
    let mut sums = vec![(0.0, 0u32); bins];
    for e in train {
        let b = ((e.step as f64 / steps.max(1) as f64) * bins as f64).floor() as usize;
        let v = value(e);
        if v.is_finite() {
            let s = &mut sums[b.min(bins - 1)];
            s.0 += v;
            s.1 += 1;
        }
    }
    let mut last = f64::NAN;
    sums.iter()
        .map(|&(s, n)| {
            if n > 0 {
                last = s / f64::from(n);
            }
            last
        })
        .collect()
}

/// A LOWESS fit (local linear, tricube weights, `frac` of the points in each
/// window) evaluated on `grid`, with the half-width of its pointwise 95%
/// confidence band (±1.96 standard errors of the local fit).
#[must_use]
pub fn lowess(x: &[f64], y: &[f64], grid: &[f64], frac: f64) -> Vec<(f64, f64)> {
    let pts: Vec<(f64, f64)> = x.iter().zip(y).filter(|(a, b)| a.is_finite() && b.is_finite()).map(|(a, b)| (*a, *b)).collect();
    let n = pts.len();
    if n < 3 {
        return grid.iter().map(|_| (f64::NAN, f64::NAN)).collect();
    }
    let k = ((frac * n as f64).ceil() as usize).clamp(3, n);
    // Fit at x0: weights l_i of the linear smoother, so that ŷ = Σ l_i y_i.
    let fit = |x0: f64| -> (f64, Vec<f64>) {
        let mut d: Vec<f64> = pts.iter().map(|p| (p.0 - x0).abs()).collect();
        d.sort_by(f64::total_cmp);
        let h = d[k - 1].max(1e-12);
        let w: Vec<f64> = pts.iter().map(|p| (1.0 - ((p.0 - x0).abs() / h).min(1.0).powi(3)).powi(3)).collect();
        let sw: f64 = w.iter().sum();
        let xm = pts.iter().zip(&w).map(|(p, w)| w * p.0).sum::<f64>() / sw;
        let sxx: f64 = pts.iter().zip(&w).map(|(p, w)| w * (p.0 - xm).powi(2)).sum();
        let l: Vec<f64> =
            pts.iter().zip(&w).map(|(p, w)| if sxx > 1e-12 { w / sw + w * (p.0 - xm) * (x0 - xm) / sxx } else { w / sw }).collect();
        (pts.iter().zip(&l).map(|(p, l)| l * p.1).sum(), l)
    };
    // Residual variance from the fit at the data points.
    let rss: f64 = pts.iter().map(|p| (p.1 - fit(p.0).0).powi(2)).sum();
    let sigma2 = rss / (n as f64 - 2.0).max(1.0);
    grid.iter()
        .map(|&g| {
            let (yhat, l) = fit(g);
            (yhat, 1.96 * (sigma2 * l.iter().map(|v| v * v).sum::<f64>()).sqrt())
        })
        .collect()
}

/// The colour of a method (and of the reference rows) in every figure.
#[must_use]
pub fn method_color(method: &str) -> RGBColor {
    match method {
        "una-sac" => RGBColor(214, 39, 40),
        "una-k1" => RGBColor(255, 127, 14),
        "sac" => RGBColor(31, 119, 180),
        "ula-sac" => RGBColor(44, 160, 44),
        "hil-sac" => RGBColor(148, 103, 189),
        "rpl-sac" => RGBColor(140, 86, 75),
        "human-only" => RGBColor(127, 127, 127),
        _ => RGBColor(30, 30, 30),
    }
}

/// The label of a noise setting.
#[must_use]
pub fn noise_label(noise: &str) -> &'static str {
    match noise {
        "hn" => "HN",
        "an" => "AN",
        "han" => "HAN",
        _ => "none",
    }
}

type DrawResult = Result<(), String>;

macro_rules! t {
    ($e:expr) => {
        $e.map_err(|e| e.to_string())?
    };
}

/// A figure that can draw itself on any plotters backend.
pub trait Figure {
    /// File stem (`fig4-training`).
    fn name(&self) -> &'static str;
    /// Size in pixels.
    fn size(&self) -> (u32, u32);
    /// Draws on `root`.
    ///
    /// # Errors
    /// A plotting failure, as text.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult;
}

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_err() {
            tracing::warn!("the figure font could not be registered; text will be missing");
        }
    });
}

/// Writes `fig` as `DIR/NAME.png` and `DIR/NAME.svg`; returns both paths.
///
/// # Errors
/// A message naming the file that could not be drawn or written.
pub fn save<F: Figure>(fig: &F, dir: &Path) -> Result<Vec<PathBuf>, String> {
    register_font();
    let (w, h) = fig.size();
    let svg = dir.join(format!("{}.svg", fig.name()));
    {
        let root = SVGBackend::new(&svg, (w, h)).into_drawing_area();
        t!(root.fill(&WHITE));
        fig.draw(&root).map_err(|e| format!("{}: {e}", svg.display()))?;
        t!(root.present());
    }
    let mut buf = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        t!(root.fill(&WHITE));
        fig.draw(&root)?;
        t!(root.present());
    }
    let png = dir.join(format!("{}.png", fig.name()));
    write_png(&png, w, h, &buf)?;
    Ok(vec![png, svg])
}

fn write_png(path: &Path, w: u32, h: u32, rgb: &[u8]) -> Result<(), String> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc.write_header().map_err(|e| format!("{}: {e}", path.display()))?;
        wr.write_image_data(rgb).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    crate::dataset::store::write_atomic(path, &out).map_err(|e| e.to_string())
}

/// Curves of one panel: label → (mean, std) per bin.
type Curves = Vec<(String, Vec<(f64, f64)>)>;

fn curves(runs: &[&RunData], methods: &[String], bins: usize, value: fn(&TrainEpisode) -> f64) -> Curves {
    methods
        .iter()
        .filter_map(|m| {
            let seeds: Vec<Vec<f64>> =
                runs.iter().filter(|r| &r.spec.method == m).map(|r| resample(&r.train, r.steps, bins, value)).collect();
            if seeds.is_empty() {
                return None;
            }
            let c = (0..bins).map(|b| mean_std(&seeds.iter().map(|s| s[b]).collect::<Vec<_>>())).collect();
            Some((m.clone(), c))
        })
        .collect()
}

fn range_of(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-9 {
        return (lo - 1.0, hi + 1.0);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

fn draw_curves<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, title: &str, y_label: &str, steps: u64, c: &Curves) -> DrawResult {
    let bins = c.first().map_or(1, |x| x.1.len()).max(1);
    let x_of = |b: usize| (b as f64 + 0.5) * steps as f64 / bins as f64;
    let (lo, hi) = range_of(c.iter().flat_map(|(_, v)| v.iter().flat_map(|(m, s)| [m - s, m + s])));
    let mut chart = t!(ChartBuilder::on(area)
        .caption(title, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(32)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..steps.max(1) as f64, lo..hi));
    t!(chart.configure_mesh().x_desc("environment steps").y_desc(y_label).label_style(("sans-serif", 12)).draw());
    for (label, v) in c {
        let color = method_color(label);
        let pts: Vec<(f64, f64, f64)> =
            v.iter().enumerate().filter(|(_, (m, _))| m.is_finite()).map(|(b, (m, s))| (x_of(b), *m, *s)).collect();
        if pts.len() >= 2 {
            let mut band: Vec<(f64, f64)> = pts.iter().map(|p| (p.0, p.1 + p.2)).collect();
            band.extend(pts.iter().rev().map(|p| (p.0, p.1 - p.2)));
            t!(chart.draw_series(std::iter::once(Polygon::new(band, color.mix(0.18).filled()))));
        }
        t!(chart
            .draw_series(LineSeries::new(pts.iter().map(|p| (p.0, p.1)), color.stroke_width(2)))
            .map(|s| s.label(label.clone()).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2)))));
    }
    t!(chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 12))
        .position(SeriesLabelPosition::LowerRight)
        .draw());
    Ok(())
}

const BINS: usize = 40;

/// Fig. 4: training curves per task (return and driving distance), mean ± std over seeds.
pub struct Fig4<'a> {
    /// Main-grid runs.
    pub runs: Vec<&'a RunData>,
    /// Methods in legend order.
    pub methods: Vec<String>,
    /// Tasks (rows).
    pub scenarios: Vec<String>,
}

impl Figure for Fig4<'_> {
    fn name(&self) -> &'static str {
        "fig4-training"
    }
    fn size(&self) -> (u32, u32) {
        (1200, 420 * self.scenarios.len().max(1) as u32)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let cells = root.split_evenly((self.scenarios.len().max(1), 2));
        for (i, task) in self.scenarios.iter().enumerate() {
            let runs: Vec<&RunData> = self.runs.iter().copied().filter(|r| &r.spec.scenario == task).collect();
            let steps = runs.iter().map(|r| r.steps).max().unwrap_or(1);
            let ret = curves(&runs, &self.methods, BINS, |e| e.ret);
            let dist = curves(&runs, &self.methods, BINS, |e| e.distance_m);
            draw_curves(&cells[2 * i], &format!("{task}: episode return"), "return", steps, &ret)?;
            draw_curves(&cells[2 * i + 1], &format!("{task}: driving distance"), "distance (m)", steps, &dist)?;
        }
        Ok(())
    }
}

/// Fig. 5: training return of the estimator study, per task and estimator.
pub struct Fig5<'a> {
    /// Estimator-study runs.
    pub runs: Vec<&'a RunData>,
    /// Methods.
    pub methods: Vec<String>,
    /// Tasks (rows).
    pub scenarios: Vec<String>,
    /// Estimators (columns).
    pub estimators: Vec<String>,
}

impl Figure for Fig5<'_> {
    fn name(&self) -> &'static str {
        "fig5-estimators"
    }
    fn size(&self) -> (u32, u32) {
        (600 * self.estimators.len().max(1) as u32, 420 * self.scenarios.len().max(1) as u32)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let cols = self.estimators.len().max(1);
        let cells = root.split_evenly((self.scenarios.len().max(1), cols));
        for (i, task) in self.scenarios.iter().enumerate() {
            for (j, est) in self.estimators.iter().enumerate() {
                let runs: Vec<&RunData> =
                    self.runs.iter().copied().filter(|r| &r.spec.scenario == task && &r.spec.uncertainty == est).collect();
                let steps = runs.iter().map(|r| r.steps).max().unwrap_or(1);
                let c = curves(&runs, &self.methods, BINS, |e| e.ret);
                draw_curves(&cells[i * cols + j], &format!("{task}, {est}: episode return"), "return", steps, &c)?;
            }
        }
        Ok(())
    }
}

/// Fig. 6: per task, V_ai and V_h over one evaluation episode, σ_h over it,
/// and S-Human and S-AI against σ_h with LOWESS trends and 95% bands.
pub struct Fig6<'a> {
    /// One UNA-SAC run per task (the first seed).
    pub runs: Vec<&'a RunData>,
}

impl Figure for Fig6<'_> {
    fn name(&self) -> &'static str {
        "fig6-uncertainty"
    }
    fn size(&self) -> (u32, u32) {
        (1500, 420 * self.runs.len().max(1) as u32)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let cells = root.split_evenly((self.runs.len().max(1), 3));
        for (i, run) in self.runs.iter().enumerate() {
            let task = &run.spec.scenario;
            let ep: Vec<&EvalStep> = run.steps_log.iter().filter(|s| s.episode == 0).collect();
            let n = ep.len().max(2) as f64;
            // (a) V_ai, V_h.
            let (lo, hi) = range_of(ep.iter().flat_map(|s| [s.v_ai, s.v_h]));
            let mut c = t!(ChartBuilder::on(&cells[3 * i])
                .caption(format!("{task}: V_ai and V_h (episode 0)"), ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(32)
                .y_label_area_size(56)
                .build_cartesian_2d(0.0..n, lo..hi));
            t!(c.configure_mesh().x_desc("step").y_desc("value").label_style(("sans-serif", 12)).draw());
            for (label, color, f) in [
                ("V_ai", method_color("sac"), (|s: &EvalStep| s.v_ai) as fn(&EvalStep) -> f64),
                ("V_h", method_color("human-only"), |s: &EvalStep| s.v_h),
            ] {
                t!(c.draw_series(LineSeries::new(
                    ep.iter().map(|s| (f64::from(s.step), f(s))).filter(|p| p.1.is_finite()),
                    color.stroke_width(2)
                ))
                .map(|s| s.label(label).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2)))));
            }
            t!(c.configure_series_labels().background_style(WHITE.mix(0.85)).border_style(BLACK).label_font(("sans-serif", 12)).draw());
            // (b) σ_h.
            let (lo, hi) = range_of(ep.iter().map(|s| s.sigma_h));
            let mut c = t!(ChartBuilder::on(&cells[3 * i + 1])
                .caption(format!("{task}: sigma_h (episode 0)"), ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(32)
                .y_label_area_size(56)
                .build_cartesian_2d(0.0..n, lo..hi));
            t!(c.configure_mesh().x_desc("step").y_desc("sigma_h").label_style(("sans-serif", 12)).draw());
            let red = method_color("una-sac");
            t!(c.draw_series(LineSeries::new(
                ep.iter().map(|s| (f64::from(s.step), s.sigma_h)).filter(|p| p.1.is_finite()),
                red.stroke_width(2)
            )));
            // (c) similarities against σ_h, every noise-free episode.
            let all = &run.steps_log;
            let (xlo, xhi) = range_of(all.iter().map(|s| s.sigma_h));
            let mut c = t!(ChartBuilder::on(&cells[3 * i + 2])
                .caption(format!("{task}: similarity vs sigma_h"), ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(32)
                .y_label_area_size(56)
                .build_cartesian_2d(xlo..xhi, 0.0..1.05));
            t!(c.configure_mesh().x_desc("sigma_h").y_desc("similarity").label_style(("sans-serif", 12)).draw());
            let grid: Vec<f64> = (0..40).map(|k| xlo + (xhi - xlo) * (f64::from(k) + 0.5) / 40.0).collect();
            // At most 1500 points per series, evenly strided (deterministic).
            let stride = (all.len() / 1500).max(1);
            for (label, trend, color, f) in [
                ("S-Human", "T-Human", method_color("human-only"), (|s: &EvalStep| s.s_human) as fn(&EvalStep) -> f64),
                ("S-AI", "T-AI", method_color("sac"), |s: &EvalStep| s.s_ai),
            ] {
                let pts: Vec<(f64, f64)> =
                    all.iter().step_by(stride).map(|s| (s.sigma_h, f(s))).filter(|p| p.0.is_finite() && p.1.is_finite()).collect();
                t!(c.draw_series(pts.iter().map(|p| Circle::new(*p, 2, color.mix(0.35).filled())))
                    .map(|s| s.label(label).legend(move |(x, y)| Circle::new((x + 8, y), 3, color.filled()))));
                let (xs, ys): (Vec<f64>, Vec<f64>) = pts.iter().copied().unzip();
                let fit = lowess(&xs, &ys, &grid, 0.5);
                let ok: Vec<(f64, f64, f64)> =
                    grid.iter().zip(&fit).filter(|(_, f)| f.0.is_finite()).map(|(g, f)| (*g, f.0, f.1)).collect();
                if ok.len() >= 2 {
                    let mut band: Vec<(f64, f64)> = ok.iter().map(|p| (p.0, p.1 + p.2)).collect();
                    band.extend(ok.iter().rev().map(|p| (p.0, p.1 - p.2)));
                    t!(c.draw_series(std::iter::once(Polygon::new(band, color.mix(0.25).filled()))));
                }
                t!(c.draw_series(LineSeries::new(ok.iter().map(|p| (p.0, p.1)), color.stroke_width(3)))
                    .map(|s| s.label(trend).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(3)))));
            }
            t!(c.configure_series_labels().background_style(WHITE.mix(0.85)).border_style(BLACK).label_font(("sans-serif", 12)).draw());
        }
        Ok(())
    }
}

/// Per (task, method, noise): the evaluation rows of every seed.
pub type EvalTable<'a> = BTreeMap<(String, String, String), Vec<&'a Row>>;

/// Gathers the method's own rows (not the reference rows) of the runs.
#[must_use]
pub fn eval_table<'a>(runs: &[&'a RunData]) -> EvalTable<'a> {
    let mut t: EvalTable<'a> = BTreeMap::new();
    for r in runs {
        for row in r.rows.iter().filter(|row| row.row == r.spec.method) {
            t.entry((r.spec.scenario.clone(), r.spec.method.clone(), row.noise.name().to_owned())).or_default().push(row);
        }
    }
    t
}

/// Mean success rate over seeds of a (task, method, noise) cell (the one
/// seed's where it has one), if any.
#[must_use]
pub fn success_rate(t: &EvalTable<'_>, task: &str, method: &str, noise: &str) -> Option<f64> {
    t.get(&(task.to_owned(), method.to_owned(), noise.to_owned()))
        .map(|rows| mean_std(&rows.iter().map(|r| r.success_rate.unwrap_or(f64::NAN)).collect::<Vec<_>>()).0)
        .filter(|x| x.is_finite())
}

/// Mean evaluation return of a cell and its spread (NaN when empty): over
/// seeds (the std of the runs' mean returns) where the table has a cell of
/// two or more seeds, else over the one run's test episodes (its return
/// std), as [`spread_words`] names it. A run of one seed would otherwise
/// draw a std of 0 and call it the spread over seeds.
#[must_use]
pub fn return_over_seeds(t: &EvalTable<'_>, task: &str, method: &str, noise: &str) -> (f64, f64) {
    let rows = t.get(&(task.to_owned(), method.to_owned(), noise.to_owned())).map_or(&[][..], Vec::as_slice);
    match rows {
        [one] if !several_seeds(t) => (one.return_mean, one.return_std),
        _ => mean_std(&rows.iter().map(|r| r.return_mean).collect::<Vec<_>>()),
    }
}

/// Whether some cell of the table holds runs of two or more seeds.
#[must_use]
pub fn several_seeds(t: &EvalTable<'_>) -> bool {
    t.values().any(|rows| rows.len() > 1)
}

/// What a table's returns are averaged over and their ± is the std of
/// (see [`return_over_seeds`]), for captions and headings.
#[must_use]
pub fn spread_words(t: &EvalTable<'_>) -> &'static str {
    if several_seeds(t) { "mean ± std over seeds" } else { "mean ± std over test episodes, one seed" }
}

/// What a table's success rates are averaged over, for captions and
/// headings.
#[must_use]
pub fn success_words(t: &EvalTable<'_>) -> &'static str {
    if several_seeds(t) { "mean over seeds" } else { "one seed" }
}

/// Fig. 7: success-rate heatmap, methods × (task, noise).
pub struct Fig7<'a> {
    /// Main-grid evaluation table.
    pub table: &'a EvalTable<'a>,
    /// Methods (rows).
    pub methods: Vec<String>,
    /// Tasks.
    pub scenarios: Vec<String>,
    /// Noise settings.
    pub noises: Vec<String>,
}

impl Figure for Fig7<'_> {
    fn name(&self) -> &'static str {
        "fig7-success"
    }
    fn size(&self) -> (u32, u32) {
        (260 + 110 * (self.scenarios.len() * self.noises.len()) as u32, 120 + 50 * self.methods.len() as u32)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let cols: Vec<(String, String)> =
            self.scenarios.iter().flat_map(|s| self.noises.iter().map(move |n| (s.clone(), n.clone()))).collect();
        let (w, h) = root.dim_in_pixel();
        let (left, top) = (150i32, 70i32);
        let cw = ((w as i32 - left - 20) / cols.len().max(1) as i32).max(1);
        let ch = ((h as i32 - top - 20) / self.methods.len().max(1) as i32).max(1);
        t!(root.draw(&Text::new(format!("Success rate ({})", success_words(self.table)), (left, 10), ("sans-serif", 18))));
        for (j, (s, n)) in cols.iter().enumerate() {
            let x = left + j as i32 * cw;
            t!(root.draw(&Text::new(s.clone(), (x + 6, top - 44), ("sans-serif", 12))));
            t!(root.draw(&Text::new(noise_label(n), (x + 6, top - 24), ("sans-serif", 14))));
        }
        for (i, m) in self.methods.iter().enumerate() {
            let y = top + i as i32 * ch;
            t!(root.draw(&Text::new(m.clone(), (8, y + ch / 2 - 8), ("sans-serif", 14))));
            for (j, (s, n)) in cols.iter().enumerate() {
                let x = left + j as i32 * cw;
                let (fill, text) = match success_rate(self.table, s, m, n) {
                    Some(r) => {
                        let k = r.clamp(0.0, 1.0);
                        (
                            RGBColor((255.0 - 200.0 * k) as u8, (255.0 - 90.0 * k) as u8, (255.0 - 200.0 * k) as u8),
                            format!("{:.0}%", 100.0 * r),
                        )
                    }
                    _ => (RGBColor(235, 235, 235), "–".to_owned()),
                };
                t!(root.draw(&Rectangle::new([(x, y), (x + cw - 2, y + ch - 2)], fill.filled())));
                t!(root.draw(&Text::new(text, (x + cw / 2 - 16, y + ch / 2 - 8), ("sans-serif", 14))));
            }
        }
        Ok(())
    }
}

/// A chart whose x axis is the noise settings, one group of method slots each.
fn grouped_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    title: &str,
    y_label: &str,
    noises: &[String],
    (lo, hi): (f64, f64),
) -> Result<ChartContext<'a, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>>, String> {
    let mut c = t!(ChartBuilder::on(area)
        .caption(title, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(32)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..noises.len() as f64, lo..hi));
    t!(c.configure_mesh()
        .disable_x_mesh()
        .x_labels(noises.len() * 2 + 1)
        .x_label_formatter(&|x| {
            let k = x.floor() as usize;
            if (x - x.floor() - 0.5).abs() < 0.26 && k < noises.len() { noise_label(&noises[k]).to_owned() } else { String::new() }
        })
        .y_desc(y_label)
        .label_style(("sans-serif", 12))
        .draw());
    Ok(c)
}

/// Grouped bars or boxes: x groups are noise settings, one slot per method.
fn group_x(noise_i: usize, method_i: usize, methods: usize) -> (f64, f64) {
    let slot = 0.8 / methods.max(1) as f64;
    let x0 = noise_i as f64 + 0.1 + method_i as f64 * slot;
    (x0 + 0.1 * slot, x0 + 0.9 * slot)
}

/// Fig. 8: mean evaluation return with its std (over seeds, or over the
/// test episodes of a one-seed study), per method, task and noise.
pub struct Fig8<'a> {
    /// Main-grid evaluation table.
    pub table: &'a EvalTable<'a>,
    /// Methods.
    pub methods: Vec<String>,
    /// Tasks (rows).
    pub scenarios: Vec<String>,
    /// Noise settings (groups).
    pub noises: Vec<String>,
}

impl Figure for Fig8<'_> {
    fn name(&self) -> &'static str {
        "fig8-return"
    }
    fn size(&self) -> (u32, u32) {
        (1100, 400 * self.scenarios.len().max(1) as u32)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let cells = root.split_evenly((self.scenarios.len().max(1), 1));
        for (i, task) in self.scenarios.iter().enumerate() {
            let stats: Vec<Vec<(f64, f64)>> =
                self.noises.iter().map(|n| self.methods.iter().map(|m| return_over_seeds(self.table, task, m, n)).collect()).collect();
            let (lo, hi) = range_of(stats.iter().flatten().flat_map(|(m, s)| [m - s, m + s, 0.0]));
            let mut c = grouped_chart(
                &cells[i],
                &format!("{task}: evaluation return ({})", spread_words(self.table)),
                "return",
                &self.noises,
                (lo, hi),
            )?;
            for (mi, m) in self.methods.iter().enumerate() {
                let color = method_color(m);
                for (ni, _) in self.noises.iter().enumerate() {
                    let (mean, std) = stats[ni][mi];
                    if !mean.is_finite() {
                        continue;
                    }
                    let (x0, x1) = group_x(ni, mi, self.methods.len());
                    t!(c.draw_series(std::iter::once(Rectangle::new([(x0, 0.0), (x1, mean)], color.filled()))));
                    let xm = 0.5 * (x0 + x1);
                    t!(c.draw_series(std::iter::once(PathElement::new(vec![(xm, mean - std), (xm, mean + std)], BLACK.stroke_width(1)))));
                }
                t!(c.draw_series(std::iter::once(Rectangle::new([(0.0, 0.0), (0.0, 0.0)], color.filled())))
                    .map(|s| s.label(m.clone()).legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], color.filled()))));
            }
            t!(c.configure_series_labels().background_style(WHITE.mix(0.85)).border_style(BLACK).label_font(("sans-serif", 12)).draw());
        }
        Ok(())
    }
}

/// Quartiles and whiskers (1.5 IQR, clamped to the data) of finite values.
#[must_use]
pub fn box_stats(v: &[f64]) -> Option<[f64; 5]> {
    let mut f: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if f.is_empty() {
        return None;
    }
    f.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let i = p * (f.len() - 1) as f64;
        let (a, b) = (i.floor() as usize, i.ceil() as usize);
        f[a] + (f[b] - f[a]) * (i - a as f64)
    };
    let (q1, q2, q3) = (q(0.25), q(0.5), q(0.75));
    let iqr = q3 - q1;
    let lo = f.iter().copied().find(|x| *x >= q1 - 1.5 * iqr).unwrap_or(f[0]);
    let hi = f.iter().rev().copied().find(|x| *x <= q3 + 1.5 * iqr).unwrap_or(f[f.len() - 1]);
    Some([lo, q1, q2, q3, hi])
}

/// Fig. 9: survival steps of successful episodes and smoothness, box plots
/// per method and noise setting, per task.
pub struct Fig9<'a> {
    /// Main-grid runs.
    pub runs: Vec<&'a RunData>,
    /// Methods.
    pub methods: Vec<String>,
    /// Tasks (rows).
    pub scenarios: Vec<String>,
    /// Noise settings (groups).
    pub noises: Vec<String>,
}

impl Figure for Fig9<'_> {
    fn name(&self) -> &'static str {
        "fig9-survival-smoothness"
    }
    fn size(&self) -> (u32, u32) {
        (1400, 400 * self.scenarios.len().max(1) as u32)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let cells = root.split_evenly((self.scenarios.len().max(1), 2));
        for (i, task) in self.scenarios.iter().enumerate() {
            for (k, (title, y_label)) in
                [("survival steps of successful episodes", "steps"), ("smoothness", "smoothness")].iter().enumerate()
            {
                let values = |m: &str, n: &str| -> Vec<f64> {
                    self.runs
                        .iter()
                        .filter(|r| &r.spec.scenario == task && r.spec.method == m)
                        .flat_map(|r| r.episodes.iter().filter(|e| e.row == m && e.noise == n))
                        .filter(|e| k == 1 || e.success)
                        .map(|e| if k == 0 { f64::from(e.steps) } else { e.smoothness })
                        .collect()
                };
                let boxes: Vec<Vec<Option<[f64; 5]>>> =
                    self.noises.iter().map(|n| self.methods.iter().map(|m| box_stats(&values(m, n))).collect()).collect();
                let (lo, hi) = range_of(boxes.iter().flatten().flatten().flat_map(|b| [b[0], b[4]]));
                let mut c = grouped_chart(&cells[2 * i + k], &format!("{task}: {title}"), y_label, &self.noises, (lo, hi))?;
                for (mi, m) in self.methods.iter().enumerate() {
                    let color = method_color(m);
                    for (ni, _) in self.noises.iter().enumerate() {
                        let Some([w0, q1, q2, q3, w1]) = boxes[ni][mi] else { continue };
                        let (x0, x1) = group_x(ni, mi, self.methods.len());
                        let xm = 0.5 * (x0 + x1);
                        t!(c.draw_series(std::iter::once(PathElement::new(vec![(xm, w0), (xm, w1)], color.stroke_width(1)))));
                        t!(c.draw_series(std::iter::once(Rectangle::new([(x0, q1), (x1, q3)], color.mix(0.6).filled()))));
                        t!(c.draw_series(std::iter::once(PathElement::new(vec![(x0, q2), (x1, q2)], BLACK.stroke_width(2)))));
                    }
                    if k == 0 {
                        t!(c.draw_series(std::iter::once(Rectangle::new([(0.0, lo), (0.0, lo)], color.filled()))).map(|s| s
                            .label(m.clone())
                            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], color.filled()))));
                    }
                }
                if k == 0 {
                    t!(c.configure_series_labels()
                        .background_style(WHITE.mix(0.85))
                        .border_style(BLACK)
                        .label_font(("sans-serif", 12))
                        .draw());
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lowess_recovers_a_line_and_its_band_covers_it() {
        let x: Vec<f64> = (0..200).map(|i| f64::from(i) / 200.0).collect();
        // A line plus deterministic zero-mean wiggle.
        let y: Vec<f64> = x.iter().enumerate().map(|(i, x)| 2.0 * x + 1.0 + 0.05 * ((i * 7919 % 13) as f64 - 6.0) / 6.0).collect();
        let grid = [0.2, 0.5, 0.8];
        for (g, (fit, half)) in grid.iter().zip(lowess(&x, &y, &grid, 0.5)) {
            assert!((fit - (2.0 * g + 1.0)).abs() < 0.02, "{g}: {fit}");
            assert!(half > 0.0 && half < 0.05 && (fit - (2.0 * g + 1.0)).abs() < half * 2.0);
        }
    }

    #[test]
    fn resample_carries_forward_and_box_stats_are_quartiles() {
        let e = |step, ret| TrainEpisode { step, ret, distance_m: 0.0, takeover: 0.0 };
        let c = resample(&[e(150, 1.0), e(160, 3.0), e(550, 5.0)], 1000, 10, |e| e.ret);
        assert!(c[0].is_nan());
        assert_eq!((c[1], c[4], c[5], c[9]), (2.0, 2.0, 5.0, 5.0));
        let b = box_stats(&[1.0, 2.0, 3.0, 4.0, 5.0, 100.0]).unwrap();
        assert_eq!((b[1], b[2], b[3]), (2.25, 3.5, 4.75));
        assert_eq!((b[0], b[4]), (1.0, 5.0), "100 is an outlier beyond the whisker");
        assert_eq!(mean_std(&[1.0, 3.0, f64::NAN]), (2.0, 2f64.sqrt()));
    }

    #[test]
    fn a_one_seed_table_spreads_returns_over_test_episodes_and_says_so() {
        let row = |ret: f64, std: f64| crate::eval::Row {
            row: "una-sac".into(),
            noise: crate::eval::Noise::Hn,
            episodes: 50,
            success_rate: Some(0.9),
            return_mean: ret,
            return_std: std,
            distance_mean_m: None,
            survival_steps: None,
            smoothness: 0.9,
            sigma_h: None,
            s_human: None,
            s_ai: None,
            human_weight: None,
            results: Vec::new(),
        };
        let (a, b) = (row(280.0, 30.0), row(260.0, 10.0));
        let key = ("t1-straight".to_owned(), "una-sac".to_owned(), "hn".to_owned());
        let one: EvalTable<'_> = BTreeMap::from([(key.clone(), vec![&a])]);
        assert_eq!(return_over_seeds(&one, "t1-straight", "una-sac", "hn"), (280.0, 30.0), "the one run's episode std");
        assert_eq!(spread_words(&one), "mean ± std over test episodes, one seed");
        assert_eq!(success_words(&one), "one seed");
        let two: EvalTable<'_> = BTreeMap::from([(key, vec![&a, &b])]);
        assert_eq!(return_over_seeds(&two, "t1-straight", "una-sac", "hn"), (270.0, 200f64.sqrt()), "the std of the seeds' means");
        assert_eq!(spread_words(&two), "mean ± std over seeds");
        assert!(return_over_seeds(&two, "t1-straight", "sac", "hn").0.is_nan(), "an empty cell");
    }
}
