//! Fig. 4 (training curves), Fig. 5 (the estimator study) and Fig. 6
//! (UNA-SAC's values and similarities over σ_h).

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::{DrawResult, Figure, method_color, range_of};
use crate::eval::runs::{EvalStep, RunData, TrainEpisode};
use crate::eval::stats::{lowess, mean_std, resample};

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

/// The mesh of a chart over steps: its axis titles, integer step labels.
fn step_mesh<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    x: &str,
    y: &str,
) -> DrawResult {
    t!(chart.configure_mesh().x_desc(x).y_desc(y).x_label_formatter(&|x| format!("{x:.0}")).label_style(("sans-serif", 12)).draw());
    Ok(())
}

fn draw_curves<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, title: &str, y_label: &str, steps: u64, c: &Curves) -> DrawResult {
    let bins = c.first().map_or(1, |x| x.1.len()).max(1);
    let x_of = |b: usize| (b as f64 + 0.5) * steps as f64 / bins as f64;
    let (lo, hi) = range_of(c.iter().flat_map(|(_, v)| v.iter().flat_map(|(m, s)| [m - s, m + s])));
    let mut chart = t!(ChartBuilder::on(area)
        .caption(title, ("sans-serif", 16))
        .margin(8)
        // Room for the last step tick's label.
        .margin_right(28)
        .x_label_area_size(32)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..steps.max(1) as f64, lo..hi));
    step_mesh(&mut chart, "environment steps", y_label)?;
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
                .caption(format!("{task}: V_AI and V_h (episode 0)"), ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(32)
                .y_label_area_size(56)
                .build_cartesian_2d(0.0..n, lo..hi));
            step_mesh(&mut c, "step", "value")?;
            for (label, color, f) in [
                ("V_AI", method_color("sac"), (|s: &EvalStep| s.v_ai) as fn(&EvalStep) -> f64),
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
                .caption(format!("{task}: σ_h (episode 0)"), ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(32)
                .y_label_area_size(56)
                .build_cartesian_2d(0.0..n, lo..hi));
            step_mesh(&mut c, "step", "σ_h")?;
            let red = method_color("una-sac");
            t!(c.draw_series(LineSeries::new(
                ep.iter().map(|s| (f64::from(s.step), s.sigma_h)).filter(|p| p.1.is_finite()),
                red.stroke_width(2)
            )));
            // (c) similarities against σ_h, every noise-free episode.
            let all = &run.steps_log;
            let (xlo, xhi) = range_of(all.iter().map(|s| s.sigma_h));
            let mut c = t!(ChartBuilder::on(&cells[3 * i + 2])
                .caption(format!("{task}: similarity against σ_h"), ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(32)
                .y_label_area_size(56)
                .build_cartesian_2d(xlo..xhi, 0.0..1.05));
            t!(c.configure_mesh().x_desc("σ_h").y_desc("similarity").label_style(("sans-serif", 12)).draw());
            let grid: Vec<f64> = (0..40).map(|k| xlo + (xhi - xlo) * (f64::from(k) + 0.5) / 40.0).collect();
            // At most 1500 points per series, evenly strided (deterministic).
            let stride = (all.len() / 1500).max(1);
            for (label, trend, color, f) in [
                ("S-Human", "S-Human LOWESS, 95% band", method_color("human-only"), (|s: &EvalStep| s.s_human) as fn(&EvalStep) -> f64),
                ("S-AI", "S-AI LOWESS, 95% band", method_color("sac"), |s: &EvalStep| s.s_ai),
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
