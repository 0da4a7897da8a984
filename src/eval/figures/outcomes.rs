//! Fig. 7 (success heatmap), Fig. 8 (return per noise setting) and Fig. 9
//! (survival steps and smoothness box plots).

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{DrawResult, Figure, FigureError, method_color, noise_label, range_of};
use crate::eval::runs::RunData;
use crate::eval::stats::{EvalTable, box_stats, return_over_seeds, spread_words, success_rate, success_words};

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
) -> Result<ChartContext<'a, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>>, FigureError>
{
    let mut c = t!(ChartBuilder::on(area)
        .caption(title, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..noises.len() as f64, lo..hi));
    t!(c.configure_mesh()
        .disable_x_mesh()
        .x_labels(noises.len() * 2 + 1)
        .x_label_formatter(&|x| {
            let k = x.floor() as usize;
            if (x - x.floor() - 0.5).abs() < 0.26 && k < noises.len() { noise_label(&noises[k]).to_owned() } else { String::new() }
        })
        .x_desc("noise setting")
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
