//! The statistics of the figures and the report: means, spreads and
//! intervals, training curves on step bins, LOWESS trends, quartiles, rank
//! correlations, and the table of evaluation rows over seeds.

use std::collections::BTreeMap;

use super::Row;
use super::runs::{RunData, TrainEpisode};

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

/// Student-t 97.5% quantiles for 1..=30 degrees of freedom (then 1.96).
fn t975(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101,
        2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
    ];
    if df == 0 { f64::INFINITY } else { T.get(df - 1).copied().unwrap_or(1.96) }
}

/// Mean and the half-width of its 95% t-interval.
#[must_use]
pub fn mean_ci(v: &[f64]) -> (f64, f64) {
    let f: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    let (m, s) = mean_std(&f);
    if f.len() < 2 {
        return (m, f64::INFINITY);
    }
    (m, t975(f.len() - 1) * s / (f.len() as f64).sqrt())
}

/// Spearman's rank correlation and its 95% interval (Fisher z).
#[must_use]
pub fn spearman(x: &[f64], y: &[f64]) -> Option<(f64, f64, f64)> {
    let pts: Vec<(f64, f64)> = x.iter().zip(y).filter(|(a, b)| a.is_finite() && b.is_finite()).map(|(a, b)| (*a, *b)).collect();
    let n = pts.len();
    if n < 4 {
        return None;
    }
    let ranks = |v: Vec<f64>| -> Vec<f64> {
        let mut idx: Vec<usize> = (0..v.len()).collect();
        idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
        let mut r = vec![0.0; v.len()];
        let mut i = 0;
        while i < idx.len() {
            let mut j = i;
            while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
                j += 1;
            }
            let avg = (i + j) as f64 / 2.0 + 1.0;
            for k in i..=j {
                r[idx[k]] = avg;
            }
            i = j + 1;
        }
        r
    };
    let rx = ranks(pts.iter().map(|p| p.0).collect());
    let ry = ranks(pts.iter().map(|p| p.1).collect());
    let (mx, my) = (rx.iter().sum::<f64>() / n as f64, ry.iter().sum::<f64>() / n as f64);
    let cov: f64 = rx.iter().zip(&ry).map(|(a, b)| (a - mx) * (b - my)).sum();
    let vx: f64 = rx.iter().map(|a| (a - mx).powi(2)).sum();
    let vy: f64 = ry.iter().map(|b| (b - my).powi(2)).sum();
    if vx <= 0.0 || vy <= 0.0 {
        return None;
    }
    let rho = (cov / (vx * vy).sqrt()).clamp(-0.999_999, 0.999_999);
    let z = rho.atanh();
    let se = 1.0 / ((n as f64 - 3.0).max(1.0)).sqrt();
    Some((rho, (z - 1.96 * se).tanh(), (z + 1.96 * se).tanh()))
}

/// Spearman's partial rank correlation of `x` and `y` at a given `z` (the
/// rank correlations combined: `(ρxy − ρxz·ρyz) / √((1 − ρxz²)(1 − ρyz²))`)
/// and its 95% interval (Fisher z with one variable controlled).
#[must_use]
pub fn partial_spearman(x: &[f64], y: &[f64], z: &[f64]) -> Option<(f64, f64, f64)> {
    let rows: Vec<(f64, f64, f64)> = x
        .iter()
        .zip(y)
        .zip(z)
        .map(|((a, b), c)| (*a, *b, *c))
        .filter(|(a, b, c)| a.is_finite() && b.is_finite() && c.is_finite())
        .collect();
    let n = rows.len();
    if n < 5 {
        return None;
    }
    let col = |f: fn(&(f64, f64, f64)) -> f64| rows.iter().map(f).collect::<Vec<_>>();
    let (x, y, z) = (col(|r| r.0), col(|r| r.1), col(|r| r.2));
    let (rxy, rxz, ryz) = (spearman(&x, &y)?.0, spearman(&x, &z)?.0, spearman(&y, &z)?.0);
    let rho = ((rxy - rxz * ryz) / ((1.0 - rxz * rxz) * (1.0 - ryz * ryz)).sqrt()).clamp(-0.999_999, 0.999_999);
    let zf = rho.atanh();
    let se = 1.0 / ((n as f64 - 4.0).max(1.0)).sqrt();
    Some((rho, (zf - 1.96 * se).tanh(), (zf + 1.96 * se).tanh()))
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::runs::TrainEpisode;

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

    #[test]
    fn intervals_and_rank_correlation() {
        let (m, h) = mean_ci(&[1.0, 2.0, 3.0]);
        assert!((m - 2.0).abs() < 1e-12 && (h - 4.303 / 3f64.sqrt()).abs() < 1e-9);
        let x: Vec<f64> = (0..50).map(f64::from).collect();
        let y: Vec<f64> = x.iter().map(|v| -v * v).collect();
        let (rho, lo, hi) = spearman(&x, &y).unwrap();
        assert!((rho + 1.0).abs() < 1e-5 && lo <= rho && hi >= rho && hi < 0.0);
        // y falls with x at a given z, though both rise with z: the marginal
        // correlation is positive, the partial one negative.
        let noise = |i: f64, k: f64| ((i * k).sin() * 43_758.545).fract() * 5.0;
        let z: Vec<f64> = (0..300).map(f64::from).collect();
        let x: Vec<f64> = z.iter().map(|&v| v + noise(v, 12.9898)).collect();
        let y: Vec<f64> = z.iter().zip(&x).map(|(&v, &xv)| v - (xv - v)).collect();
        assert!(spearman(&x, &y).unwrap().1 > 0.9);
        let (p, plo, phi) = partial_spearman(&x, &y, &z).unwrap();
        assert!(p < -0.5 && plo <= p && p <= phi && phi < 0.0, "{p} [{plo}, {phi}]");
        // With y's own noise, independent of x's, nothing is left at a given z.
        let y2: Vec<f64> = z.iter().map(|&v| v + noise(v, 78.233)).collect();
        let (p2, lo2, hi2) = partial_spearman(&x, &y2, &z).unwrap();
        assert!(p2.abs() < 0.2 && lo2 < 0.0 && hi2 > 0.0, "{p2} [{lo2}, {hi2}]");
        assert_eq!(partial_spearman(&x[..4], &y[..4], &z[..4]), None);
    }
}
