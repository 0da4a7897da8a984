//! `report.md` of an experiment: the tables behind every figure and a
//! verdict on each claim of the paper's Section VII, with the numbers and the
//! interval or test behind it. Honest either way: a claim that our runs do
//! not support is reported as not reproduced.

use std::fmt::Write as _;

use super::figures::noise_label;
use super::pct;
use super::runs::RunData;
use super::stats::{
    EvalTable, mean_ci, mean_std, partial_spearman, resample, return_over_seeds, spearman, spread_words, success_rate, success_words,
};

/// A verdict on one claim.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Verdict {
    /// Every part holds.
    Reproduced,
    /// Some parts hold.
    Partly,
    /// None holds.
    NotReproduced,
    /// The runs needed are missing.
    NoData,
}

impl Verdict {
    fn of(held: usize, total: usize) -> Self {
        match (held, total) {
            (_, 0) => Verdict::NoData,
            (h, t) if h == t => Verdict::Reproduced,
            (0, _) => Verdict::NotReproduced,
            _ => Verdict::Partly,
        }
    }

    /// The word in the report.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Reproduced => "reproduced",
            Verdict::Partly => "partly",
            Verdict::NotReproduced => "not reproduced",
            Verdict::NoData => "no data",
        }
    }
}

/// One claim with its verdict and evidence.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Claim {
    /// Letter, (a)–(h).
    pub id: char,
    /// The claim as the paper makes it.
    pub text: &'static str,
    /// Our verdict.
    pub verdict: Verdict,
    /// The numbers behind it.
    pub evidence: String,
}

/// Final training return of a run: the mean return of the episodes in its
/// last 10% of steps (or its last episode).
fn final_value(r: &RunData, value: TrainValue) -> f64 {
    let from = r.steps - r.steps / 10;
    let tail: Vec<f64> = r.train.iter().filter(|e| e.step >= from).map(value).collect();
    if tail.is_empty() { r.train.last().map_or(f64::NAN, value) } else { mean_std(&tail).0 }
}

fn fmt_ci((m, h): (f64, f64)) -> String {
    if h.is_finite() { format!("{m:.1} ± {h:.1}") } else { format!("{m:.1}") }
}

/// The inputs of the report.
pub struct ReportInputs<'a> {
    /// Title.
    pub name: &'a str,
    /// Main-grid runs.
    pub main: Vec<&'a RunData>,
    /// Estimator-study runs.
    pub estimator: Vec<&'a RunData>,
    /// Methods, tasks, noises, estimators of the grid.
    pub methods: &'a [String],
    /// Tasks.
    pub scenarios: &'a [String],
    /// Noise settings.
    pub noises: &'a [String],
    /// Estimators of the Fig. 5 study.
    pub estimators: &'a [String],
    /// Main-grid evaluation table.
    pub table: &'a EvalTable<'a>,
    /// Figure files, relative to the report.
    pub figures: &'a [String],
    /// Where the runs with a human got their demonstrations (the human
    /// model is fitted on them, the corrections' updates sample them), one
    /// description each ([`demos_sources`]).
    pub demos: &'a [String],
    /// The runs of the experiment file that have not finished (no
    /// `done.json`), by id: named in the report's first lines.
    pub missing: &'a [String],
}

/// What the runs with a human were trained on, as their `training.json`
/// says: "the scripted drivers' recordings, N per driver and task", or a
/// dataset given with what it held. Distinct and sorted; empty where no run
/// says (a run of an older version, or none with a human).
#[must_use]
pub fn demos_sources(runs: &[&RunData]) -> Vec<String> {
    let mut out: Vec<String> = runs
        .iter()
        .filter(|r| r.spec.has_human())
        .filter_map(|r| std::fs::read_to_string(super::experiment::Layout::training_settings(&r.dir)).ok())
        .filter_map(|text| serde_json::from_str::<super::experiment::TrainingSettings>(&text).ok())
        .filter_map(|t| match (t.demos, t.demos_version, t.demos_per_driver) {
            (Some(d), Some(v), _) => Some(format!("`{}` ({v})", d.display())),
            (Some(d), None, _) => Some(format!("`{}`", d.display())),
            (None, _, Some(n)) => Some(format!("the scripted drivers' recordings, {n} per driver and task")),
            (None, _, None) => None,
        })
        .collect();
    out.sort();
    out.dedup();
    out
}

fn runs_of<'a>(runs: &[&'a RunData], task: &str, method: &str) -> Vec<&'a RunData> {
    runs.iter().copied().filter(|r| r.spec.scenario == task && r.spec.method == method).collect()
}

/// The checks behind one claim: how many held, of how many, and the numbers.
#[derive(Default)]
struct Tally {
    held: usize,
    total: usize,
    evidence: String,
}

impl Tally {
    /// One check, with the numbers that decided it.
    fn check(&mut self, ok: bool, evidence: std::fmt::Arguments<'_>) {
        self.total += 1;
        self.held += usize::from(ok);
        let _ = write!(self.evidence, "{evidence}; ");
    }

    fn claim(self, id: char, text: &'static str) -> Claim {
        Claim { id, text, verdict: Verdict::of(self.held, self.total), evidence: self.evidence }
    }
}

/// Mean and 95% t-interval over seeds of the runs' final training values.
fn final_over_seeds(runs: &[&RunData], task: &str, method: &str, value: TrainValue) -> (f64, f64) {
    mean_ci(&runs_of(runs, task, method).iter().map(|r| final_value(r, value)).collect::<Vec<_>>())
}

type TrainValue = fn(&super::runs::TrainEpisode) -> f64;

/// The methods of the report other than `m`.
fn others(inp: &ReportInputs<'_>, m: &str) -> Vec<String> {
    inp.methods.iter().filter(|x| x.as_str() != m).cloned().collect()
}

/// A training episode's return.
const RET: TrainValue = |e| e.ret;

/// Every claim with its verdict.
#[must_use]
pub fn claims(inp: &ReportInputs<'_>) -> Vec<Claim> {
    let [e, f] = claims_e_f(inp);
    vec![claim_a(inp), claim_b(inp), claim_c(inp), claim_d(inp), e, f, claim_g(inp), claim_h(inp)]
}

/// Claim (a): best final reward and distance on both tasks.
fn claim_a(inp: &ReportInputs<'_>) -> Claim {
    let mut t = Tally::default();
    for task in inp.scenarios {
        for (what, f) in [("return", RET), ("distance", |e: &super::runs::TrainEpisode| e.distance_m)] {
            let una = final_over_seeds(&inp.main, task, "una-sac", f);
            let best = others(inp, "una-sac")
                .iter()
                .map(|m| (m.clone(), final_over_seeds(&inp.main, task, m, f)))
                .filter(|(_, v)| v.0.is_finite())
                .max_by(|a, b| a.1.0.total_cmp(&b.1.0));
            if let Some((bm, bv)) = best
                && una.0.is_finite()
            {
                t.check(una.0 > bv.0, format_args!("{task} final {what}: una-sac {} vs best other {bm} {}", fmt_ci(una), fmt_ci(bv)));
            }
        }
    }
    t.evidence.push_str("(final = mean over the last 10% of training steps; mean ± 95% t-interval over seeds)");
    t.claim('a', "UNA-SAC has the best final reward and driving distance on both tasks")
}

/// Claim (b): K = 1 faster early, less stable later.
fn claim_b(inp: &ReportInputs<'_>) -> Claim {
    let mut t = Tally::default();
    for task in inp.scenarios {
        let early = |m: &str| {
            mean_std(&runs_of(&inp.main, task, m).iter().map(|r| mean_std(&resample(&r.train, r.steps, 4, RET)[..1]).0).collect::<Vec<_>>())
                .0
        };
        let late_std = |m: &str| {
            mean_std(
                &runs_of(&inp.main, task, m)
                    .iter()
                    .map(|r| {
                        let from = r.steps - r.steps / 4;
                        let late: Vec<f64> = r.train.iter().filter(|e| e.step >= from).map(|e| e.ret).collect();
                        if late.len() >= 2 { mean_std(&late).1 } else { f64::NAN }
                    })
                    .collect::<Vec<_>>(),
            )
            .0
        };
        let (ek, eu, sk, su) = (early("una-k1"), early("una-sac"), late_std("una-k1"), late_std("una-sac"));
        if ek.is_finite() && eu.is_finite() {
            t.check(ek > eu, format_args!("{task} first-quarter return: una-k1 {ek:.1} vs una-sac {eu:.1}"));
        }
        if sk.is_finite() && su.is_finite() {
            t.check(sk > su, format_args!("{task} last-quarter return std: una-k1 {sk:.1} vs una-sac {su:.1}"));
        }
    }
    t.claim('b', "UNA with K = 1 learns faster early but is less stable later")
}

/// Claim (c): SAC lowest; < 30% success in AN/HAN on T1; failing in AN/HAN on T2.
fn claim_c(inp: &ReportInputs<'_>) -> Claim {
    let mut t = Tally::default();
    for (ti, task) in inp.scenarios.iter().enumerate() {
        for noise in ["an", "han"] {
            let Some(s) = success_rate(inp.table, task, "sac", noise) else { continue };
            let bar = if ti == 0 { 0.3 } else { 0.1 };
            t.check(s < bar, format_args!("{task} {}: sac {:.0}% (bar {:.0}%)", noise_label(noise), 100.0 * s, 100.0 * bar));
        }
        let sac = final_over_seeds(&inp.main, task, "sac", RET).0;
        let rest: Vec<f64> =
            others(inp, "sac").iter().map(|m| final_over_seeds(&inp.main, task, m, RET).0).filter(|v| v.is_finite()).collect();
        if sac.is_finite() && !rest.is_empty() {
            let lowest = rest.iter().all(|&v| v >= sac);
            t.check(
                lowest,
                format_args!("{task}: sac final return {sac:.1} {} of all methods", if lowest { "lowest" } else { "not the lowest" }),
            );
        }
    }
    t.claim('c', "SAC is lowest, under 30% success in AN/HAN on T1 and failing (here: under 10%) in AN/HAN on T2")
}

/// Claim (d): UNA-SAC highest success in every noise setting.
fn claim_d(inp: &ReportInputs<'_>) -> Claim {
    let mut t = Tally::default();
    for task in inp.scenarios {
        for noise in inp.noises {
            let Some(u) = success_rate(inp.table, task, "una-sac", noise) else { continue };
            // Only against methods that were evaluated here: with none, there is nothing to be highest among.
            let Some(best_other) = others(inp, "una-sac").iter().filter_map(|m| success_rate(inp.table, task, m, noise)).reduce(f64::max)
            else {
                continue;
            };
            t.check(
                u >= best_other,
                format_args!("{task} {}: una-sac {:.0}% vs best other {:.0}%", noise_label(noise), 100.0 * u, 100.0 * best_other),
            );
        }
    }
    t.evidence.push_str("(ties count as highest)");
    t.claim('d', "UNA-SAC has the highest success rate in every noise setting")
}

/// Claims (e) and (f), from the UNA-SAC evaluation steps.
fn claims_e_f(inp: &ReportInputs<'_>) -> [Claim; 2] {
    let steps: Vec<&super::runs::EvalStep> =
        inp.main.iter().filter(|r| r.spec.method == "una-sac").flat_map(|r| r.steps_log.iter()).collect();
    let col = |f: fn(&super::runs::EvalStep) -> f64| steps.iter().map(|s| f(s)).collect::<Vec<_>>();
    let sigma = col(|s| s.sigma_h);
    let fmt = |r: Option<(f64, f64, f64)>| r.map_or("n/a".to_owned(), |(r, lo, hi)| format!("{r:.2} [{lo:.2}, {hi:.2}]"));
    let (v_ai, v_h) = (col(|s| s.v_ai), col(|s| s.v_h));
    let e = spearman(&v_ai, &sigma);
    // Eq. 22 lowers σ_h as V_ai rises at a given V_h; where the two
    // variances rise and fall together, σ_h (∝ √v_h) can follow them up.
    let at_v_h = partial_spearman(&v_ai, &sigma, &v_h);
    let together = spearman(&v_ai, &v_h);
    let below = |r: Option<(f64, f64, f64)>| r.is_some_and(|r| r.2 < 0.0);
    let e = Claim {
        id: 'e',
        text: "σ_h shrinks when V_ai is high",
        verdict: match e {
            None => Verdict::NoData,
            Some(_) if below(e) => Verdict::Reproduced,
            Some(_) if below(at_v_h) => Verdict::Partly,
            Some(_) => Verdict::NotReproduced,
        },
        evidence: format!(
            "Spearman ρ(V_ai, σ_h) = {} over {} noise-free evaluation steps of una-sac (95% interval, Fisher z; reproduced when below 0); partial ρ(V_ai, σ_h) at a given V_h = {} (partly when only this is below 0); ρ(V_ai, V_h) = {}: Eq. 22's σ_h² = σ_ref²·v_h·exp(−β·v_ai/v_h) grows with v_h, so where the two variances move together σ_h follows them",
            fmt(e),
            steps.len(),
            fmt(at_v_h),
            fmt(together)
        ),
    };
    let fh = spearman(&sigma, &col(|s| s.s_human));
    let fa = spearman(&sigma, &col(|s| s.s_ai));
    let held = usize::from(fh.is_some_and(|r| r.2 < 0.0)) + usize::from(fa.is_some_and(|r| r.1 > 0.0));
    let f = Claim {
        id: 'f',
        text: "arbitration follows the human when σ_h is small and the AI when it is large",
        verdict: Verdict::of(held, usize::from(fh.is_some()) + usize::from(fa.is_some())),
        evidence: format!("Spearman ρ(σ_h, S-Human) = {} (expected < 0), ρ(σ_h, S-AI) = {} (expected > 0)", fmt(fh), fmt(fa)),
    };
    [e, f]
}

/// Claim (g): fewest steps (successful episodes) and smoothness near 1.
fn claim_g(inp: &ReportInputs<'_>) -> Claim {
    let mut t = Tally::default();
    for task in inp.scenarios {
        let surv = |m: &str| {
            let v: Vec<f64> = runs_of(&inp.main, task, m)
                .iter()
                .flat_map(|r| r.episodes.iter().filter(|e| e.row == m && e.success).map(|e| f64::from(e.steps)))
                .collect();
            mean_std(&v).0
        };
        let u = surv("una-sac");
        let rest: Vec<f64> = others(inp, "una-sac").iter().map(|m| surv(m)).filter(|v| v.is_finite()).collect();
        if u.is_finite() && !rest.is_empty() {
            let fewest = rest.iter().all(|&v| v >= u);
            t.check(
                fewest,
                format_args!("{task}: una-sac {u:.0} steps per successful episode ({})", if fewest { "fewest" } else { "not the fewest" }),
            );
        }
        let smooth: Vec<f64> = runs_of(&inp.main, task, "una-sac")
            .iter()
            .flat_map(|r| r.episodes.iter().filter(|e| e.row == "una-sac").map(|e| e.smoothness))
            .collect();
        let (m, _) = mean_std(&smooth);
        if m.is_finite() {
            t.check(m >= 0.95, format_args!("{task}: una-sac smoothness {m:.3} (near 1: ≥ 0.95)"));
        }
    }
    t.claim('g', "UNA-SAC needs the fewest steps and has smoothness near 1.0")
}

/// Claim (h): the advantage holds under the other estimators.
fn claim_h(inp: &ReportInputs<'_>) -> Claim {
    let mut t = Tally::default();
    for task in inp.scenarios {
        for est in inp.estimators {
            let runs: Vec<&RunData> = inp.estimator.iter().copied().filter(|r| &r.spec.uncertainty == est).collect();
            let u = final_over_seeds(&runs, task, "una-sac", RET);
            for m in ["una-k1", "ula-sac"] {
                let o = final_over_seeds(&runs, task, m, RET);
                if u.0.is_finite() && o.0.is_finite() {
                    t.check(u.0 > o.0, format_args!("{task}, {est}: una-sac {} vs {m} {}", fmt_ci(u), fmt_ci(o)));
                }
            }
        }
    }
    t.claim('h', "the advantage holds under the ensemble and double-Q estimators")
}

/// The report's title and first lines: the runs it has not got, what it
/// covers, what the human models were fitted on.
fn head(inp: &ReportInputs<'_>) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# {}\n", inp.name);
    if !inp.missing.is_empty() {
        let _ = writeln!(
            md,
            "**Incomplete: {} run(s) of the experiment file have not finished** (no `done.json`), and the tables and verdicts below leave them out: {}.\n",
            inp.missing.len(),
            inp.missing.join(", ")
        );
    }
    let _ = writeln!(
        md,
        "{} main-grid runs ({} methods × {} tasks × seeds) and {} estimator-study runs. Every run folder under `runs/` keeps its config, seed, metrics, checkpoint and evaluation.\n",
        inp.main.len(),
        inp.methods.len(),
        inp.scenarios.len(),
        inp.estimator.len()
    );
    if !inp.demos.is_empty() {
        let _ =
            writeln!(md, "The human models were fitted on, and the corrections' human-model updates sampled, {}.\n", inp.demos.join("; "));
    }
    md
}

/// The report as Markdown.
#[must_use]
pub fn render(inp: &ReportInputs<'_>, claims: &[Claim]) -> String {
    let mut md = head(inp);
    let _ = writeln!(md, "## Claims of Section VII\n\n| claim | verdict | evidence |\n|---|---|---|");
    for c in claims {
        let evidence = c.evidence.trim().trim_end_matches(';');
        let evidence = if evidence.is_empty() { "the runs hold no data for it" } else { evidence };
        let _ = writeln!(md, "| ({}) {} | **{}** | {} |", c.id, c.text, c.verdict.as_str(), evidence.replace('|', "/"));
    }
    let _ = writeln!(
        md,
        "\nA claim that does not reproduce here may still hold in the paper's setting: our town, traffic, reward scale, training length and scripted humans differ from CARLA and five people at a wheel. The numbers say what our runs show.\n"
    );
    let _ = writeln!(md, "## Figures\n");
    for f in inp.figures.iter().filter(|f| f.ends_with(".png")) {
        let _ = writeln!(md, "![{f}]({f})\n");
    }
    if inp.figures.iter().any(|f| f.contains("trajectories-")) {
        let _ = writeln!(
            md,
            "The trajectory pictures show each method's first noise-free evaluation episode of its lowest seed, in the charts' colours: una-sac red, una-k1 orange, sac blue, ula-sac green, hil-sac purple, rpl-sac brown.\n"
        );
    }
    // Tables behind the figures.
    let _ = writeln!(md, "## Success rate (Fig. 7), {}\n", success_words(inp.table));
    let mut header = "| method |".to_owned();
    let mut rule = "|---|".to_owned();
    for t in inp.scenarios {
        for n in inp.noises {
            let _ = write!(header, " {t} {} |", noise_label(n));
            rule.push_str("---|");
        }
    }
    let _ = writeln!(md, "{header}\n{rule}");
    for m in inp.methods {
        let mut line = format!("| {m} |");
        for t in inp.scenarios {
            for n in inp.noises {
                let cell = success_rate(inp.table, t, m, n).map_or("–".to_owned(), |s| format!("{:.0}%", 100.0 * s));
                let _ = write!(line, " {cell} |");
            }
        }
        let _ = writeln!(md, "{line}");
    }
    let _ = writeln!(md, "\n## Evaluation return (Fig. 8), {}\n\n{header}\n{rule}", spread_words(inp.table));
    for m in inp.methods {
        let mut line = format!("| {m} |");
        for t in inp.scenarios {
            for n in inp.noises {
                let (mean, std) = return_over_seeds(inp.table, t, m, n);
                let cell = if mean.is_finite() { format!("{mean:.1} ± {std:.1}") } else { "–".into() };
                let _ = write!(line, " {cell} |");
            }
        }
        let _ = writeln!(md, "{line}");
    }
    let _ = writeln!(md, "\n## Survival steps and smoothness (Fig. 9), all evaluation episodes\n\n{header}\n{rule}");
    for m in inp.methods {
        let mut line = format!("| {m} |");
        for t in inp.scenarios {
            for n in inp.noises {
                let eps: Vec<&super::runs::EvalEpisode> =
                    runs_of(&inp.main, t, m).into_iter().flat_map(|r| r.episodes.iter().filter(|e| &e.row == m && &e.noise == n)).collect();
                let surv = mean_std(&eps.iter().filter(|e| e.success).map(|e| f64::from(e.steps)).collect::<Vec<_>>()).0;
                let smooth = mean_std(&eps.iter().map(|e| e.smoothness).collect::<Vec<_>>()).0;
                let s = if surv.is_finite() { format!("{surv:.0}") } else { "–".into() };
                let _ = write!(line, " {s} / {smooth:.3} |");
            }
        }
        let _ = writeln!(md, "{line}");
    }
    let _ = writeln!(
        md,
        "\n## Final training return and distance (Fig. 4, 5), mean ± 95% t-interval over seeds\n\n| task | method | estimator | seeds | final return | final distance m | noise-free success | final takeover share |\n|---|---|---|---|---|---|---|---|"
    );
    let mut groups: Vec<(String, String, String)> = inp
        .main
        .iter()
        .chain(&inp.estimator)
        .map(|r| (r.spec.scenario.clone(), r.spec.method.clone(), r.spec.uncertainty.clone()))
        .collect();
    groups.sort();
    groups.dedup();
    for (t, m, e) in groups {
        let runs: Vec<&RunData> = inp
            .main
            .iter()
            .chain(&inp.estimator)
            .copied()
            .filter(|r| r.spec.scenario == t && r.spec.method == m && r.spec.uncertainty == e)
            .collect();
        let ret = mean_ci(&runs.iter().map(|r| final_value(r, |x| x.ret)).collect::<Vec<_>>());
        let dist = mean_ci(&runs.iter().map(|r| final_value(r, |x| x.distance_m)).collect::<Vec<_>>());
        let share = pct(corrected(&m)
            .then(|| mean_std(&runs.iter().map(|r| final_value(r, |x| x.takeover)).collect::<Vec<_>>()).0)
            .filter(|s| s.is_finite()));
        // The evaluation next to training: the mean over seeds of the
        // method's noise-free success (the estimator study's runs have no
        // other table of it).
        let success: Vec<f64> = runs.iter().filter_map(|r| row_success(r, &m)).collect();
        let success = pct((!success.is_empty()).then(|| mean_std(&success).0));
        let _ = writeln!(md, "| {t} | {m} | {e} | {} | {} | {} | {success} | {share} |", runs.len(), fmt_ci(ret), fmt_ci(dist));
    }
    md.push_str(&per_seed_section(inp));
    md.push_str(&corrections_section(inp));
    md
}

/// The noise-free evaluation success of one row (`method`, `ai-only`, …) of a run.
fn row_success(r: &RunData, row: &str) -> Option<f64> {
    r.rows.iter().find(|x| x.row == row && x.noise == crate::eval::Noise::None).and_then(|x| x.success_rate)
}

/// Each run on its own: the noise-free evaluation success of the method, of
/// its trained actor alone (the AI-only row) and, for a method with a
/// corrector, the final takeover share. A mean over seeds can hide seeds that
/// all succeed next to seeds that all fail, and shared control that only
/// passes its AI through.
fn per_seed_section(inp: &ReportInputs<'_>) -> String {
    let runs: Vec<&RunData> = inp.main.iter().chain(&inp.estimator).copied().collect();
    let mut seeds: Vec<u64> = runs.iter().map(|r| r.spec.seed).collect();
    seeds.sort_unstable();
    seeds.dedup();
    if seeds.is_empty() {
        return String::new();
    }
    let mut md = "\n## Per seed: noise-free evaluation success / its AI alone / final takeover share\n\nEach cell: the method's success, the success of its trained actor driving alone (AI-only row), and the final takeover share of training (methods with a human; `sac` is its AI alone).\n\n| task | method | estimator |".to_owned();
    for s in &seeds {
        let _ = write!(md, " seed {s} |");
    }
    md.push_str("\n|---|---|---|");
    md.push_str(&"---|".repeat(seeds.len()));
    md.push('\n');
    let mut groups: Vec<(&str, &str, &str)> =
        runs.iter().map(|r| (r.spec.scenario.as_str(), r.spec.method.as_str(), r.spec.uncertainty.as_str())).collect();
    groups.sort_unstable();
    groups.dedup();
    let mut rescue = Vec::new();
    for &(t, m, e) in &groups {
        let _ = write!(md, "| {t} | {m} | {e} |");
        let of_group: Vec<&RunData> =
            runs.iter().copied().filter(|r| r.spec.scenario == t && r.spec.method == m && r.spec.uncertainty == e).collect();
        for &seed in &seeds {
            let cell = of_group.iter().find(|r| r.spec.seed == seed).map_or_else(
                || "–".to_owned(),
                |r| {
                    let success = pct(row_success(r, m));
                    if !corrected(m) {
                        return success;
                    }
                    let share = final_value(r, |x| x.takeover);
                    format!("{success} / {} / {}", pct(row_success(r, "ai-only")), pct(share.is_finite().then_some(share)))
                },
            );
            let _ = write!(md, " {cell} |");
        }
        md.push('\n');
        if corrected(m) {
            let pairs: Vec<(f64, f64)> = of_group.iter().filter_map(|r| Some((row_success(r, m)?, row_success(r, "ai-only")?))).collect();
            let failing: Vec<f64> = pairs.iter().filter(|p| p.1 < 0.5).map(|p| p.0).collect();
            if !failing.is_empty() {
                rescue.push(format!(
                    "- {t}, {m} ({e}): its AI alone failed (under 50%) in {} of {} runs; shared control succeeded (90% or more) in {} of those",
                    failing.len(),
                    pairs.len(),
                    failing.iter().filter(|&&v| v >= 0.9).count()
                ));
            }
        }
    }
    if !rescue.is_empty() {
        let _ = write!(
            md,
            "\nWhere the AI alone fails, shared control with a good human should still succeed; a method whose success follows its AI-only row passes its AI through:\n\n{}\n",
            rescue.join("\n")
        );
    }
    md
}

/// Whether a method's training runs had the corrector (every method with a human).
fn corrected(method: &str) -> bool {
    crate::train::Method::parse(method).is_ok_and(crate::train::Method::has_human)
}

/// The runs of `task` with a corrector: `(final takeover share, noise-free
/// evaluation success of the method's own row)` for each.
fn takeover_and_success(runs: &[&RunData], task: &str) -> Vec<(f64, f64)> {
    runs.iter()
        .filter(|r| r.spec.scenario == task && corrected(&r.spec.method))
        .filter_map(|r| {
            let success = row_success(r, &r.spec.method)?;
            let share = final_value(r, |x| x.takeover);
            share.is_finite().then_some((share, success))
        })
        .collect()
}

/// Training ran with online corrections and evaluation without: how far the
/// final training numbers lean on the corrector, per task.
fn corrections_section(inp: &ReportInputs<'_>) -> String {
    let mut lines = Vec::new();
    for task in inp.scenarios {
        let pairs = takeover_and_success(&inp.main, task);
        if !pairs.iter().any(|p| p.0 > 0.0) {
            continue;
        }
        let (x, y): (Vec<f64>, Vec<f64>) = pairs.iter().copied().unzip();
        let rho = spearman(&x, &y).map_or_else(
            || "too few runs for a rank correlation".to_owned(),
            |(r, lo, hi)| format!("Spearman ρ = {r:.2} [{lo:.2}, {hi:.2}]"),
        );
        lines.push(format!(
            "- {task}: over the {} runs with a corrector, the final takeover share and the noise-free evaluation success: {rho}",
            pairs.len()
        ));
    }
    if lines.is_empty() {
        return String::new();
    }
    format!(
        "\n## Corrections in training, none in evaluation\n\nEvery method with a human trains with the scripted corrector taking over when the car leaves its comfort envelope, and is evaluated without it (SPEC.md). The training returns and distances above include the steps the corrector drove: the final takeover share is the mean, over the episodes of the last 10% of training, of the share of their steps the corrector drove. A run that still leans on the corrector there can look good in training and fail in evaluation.\n\n{}\n",
        lines.join("\n")
    )
}

#[cfg(test)]
mod tests {
    use super::super::runs::TrainEpisode;
    use super::*;

    #[test]
    fn a_verdict_counts_the_parts_that_hold() {
        assert_eq!(Verdict::of(2, 2), Verdict::Reproduced);
        assert_eq!(Verdict::of(1, 2), Verdict::Partly);
        assert_eq!(Verdict::of(0, 2), Verdict::NotReproduced);
        assert_eq!(Verdict::of(0, 0), Verdict::NoData);
    }

    fn run(method: &str, seed: u64, success: f64, ai: f64) -> RunData {
        let spec = crate::eval::experiment::RunSpec {
            id: format!("t1-straight/{method}-moment/s{seed}"),
            scenario: "t1-straight".into(),
            method: method.into(),
            uncertainty: "moment".into(),
            seed,
            estimator_study: false,
        };
        let row = crate::eval::Row {
            row: method.into(),
            noise: crate::eval::Noise::None,
            episodes: 10,
            success_rate: Some(success),
            return_mean: 100.0 * success,
            return_std: 1.0,
            distance_mean_m: Some(190.0),
            survival_steps: Some(400.0),
            smoothness: 0.99,
            sigma_h: None,
            s_human: None,
            s_ai: None,
            human_weight: None,
            results: Vec::new(),
        };
        let train = (1..=10).map(|i| TrainEpisode { step: 100 * i, ret: 10.0 * success, distance_m: 190.0, takeover: 0.25 }).collect();
        RunData {
            spec,
            dir: std::path::PathBuf::new(),
            steps: 1000,
            train,
            rows: vec![row.clone(), crate::eval::Row { row: "ai-only".into(), success_rate: Some(ai), ..row }],
            episodes: Vec::new(),
            steps_log: Vec::new(),
            trajectory: Vec::new(),
        }
    }

    fn report_of(runs: &[RunData]) -> (Vec<Claim>, String) {
        let main: Vec<&RunData> = runs.iter().collect();
        let table = crate::eval::stats::eval_table(&main);
        let (methods, scenarios) = (["una-sac".to_owned(), "sac".to_owned()], ["t1-straight".to_owned()]);
        let noises = ["none".to_owned()];
        let inp = ReportInputs {
            name: "t",
            main,
            estimator: Vec::new(),
            methods: &methods,
            scenarios: &scenarios,
            noises: &noises,
            estimators: &[],
            table: &table,
            figures: &[],
            missing: &[],
            demos: &[],
        };
        let claims = claims(&inp);
        let md = render(&inp, &claims);
        (claims, md)
    }

    #[test]
    fn a_claim_against_no_other_method_has_no_data() {
        let verdict = |c: &[Claim], id: char| c.iter().find(|c| c.id == id).unwrap().verdict;
        // una-sac alone: "highest success" and "best final return" compare with nothing.
        let (alone, _) = report_of(&[run("una-sac", 1, 0.5, 0.0)]);
        assert_eq!(verdict(&alone, 'd'), Verdict::NoData);
        assert_eq!(verdict(&alone, 'a'), Verdict::NoData);
        // With sac better, una-sac is not the highest.
        let (both, md) = report_of(&[run("una-sac", 1, 0.5, 0.4), run("una-sac", 2, 0.0, 0.0), run("sac", 1, 1.0, 1.0)]);
        assert_eq!(verdict(&both, 'd'), Verdict::NotReproduced);
        assert_eq!(verdict(&both, 'a'), Verdict::NotReproduced);
        // The per-seed table shows what the mean hides, with the takeover
        // share for the corrected method only.
        assert!(md.contains("| t1-straight | una-sac | moment | 50% / 40% / 25% | 0% / 0% / 25% |"), "{md}");
        assert!(md.contains("| t1-straight | sac | moment | 100% | – |"), "{md}");
        assert!(
            md.contains("- t1-straight, una-sac (moment): its AI alone failed (under 50%) in 2 of 2 runs; shared control succeeded (90% or more) in 0 of those"),
            "{md}"
        );
        assert!(!md.contains("- t1-straight, sac"), "sac has no shared control: {md}");
    }
}
