//! `una bench methods`: the training cost per environment step (acting +
//! one update at the paper's sizes) of every method, relative to `sac`
//! measured in the same run.

use clap::Args;

use super::args::JsonArgs;
use crate::train::{Method, Uncertainty};

/// Arguments of `una bench methods`.
#[derive(Debug, Clone, Args)]
pub struct MethodsBenchArgs {
    /// Environment steps timed per method (after 10 of warm-up), spread over the rounds.
    #[arg(long, default_value_t = 100)]
    steps: usize,
    /// Rounds: every method is timed in each, one after another.
    #[arg(long, default_value_t = 5)]
    rounds: usize,
    /// The uncertainty estimator of the methods with σ_h.
    #[arg(long, default_value = "moment", value_parser = ["moment", "ensemble", "double-q", "variance-td"])]
    uncertainty: String,
    /// The methods to time, comma-separated (all by default); `sac`, the
    /// baseline, is timed in every run whether named or not.
    #[arg(long, value_delimiter = ',', value_parser = Method::parse)]
    methods: Vec<Method>,
    #[command(flatten)]
    json: JsonArgs,
}

/// Runs `una bench methods` ([`crate::bench::methods`]).
pub fn run(b: &MethodsBenchArgs) -> anyhow::Result<()> {
    anyhow::ensure!(b.steps > 0, "--steps must be at least 1");
    anyhow::ensure!(b.rounds > 0, "--rounds must be at least 1");
    let uncertainty = Uncertainty::parse(&b.uncertainty).map_err(anyhow::Error::msg)?;
    let rows = crate::bench::methods::measure(b.steps, b.rounds, uncertainty, &b.methods)?;
    if b.json.json {
        println!("{}", serde_json::to_string(&serde_json::json!({ "uncertainty": b.uncertainty, "rounds": b.rounds, "rows": rows }))?);
    } else {
        println!(
            "training cost per environment step (act + 1 update, batch 256, 2x256), uncertainty {}, medians of {} rounds:",
            b.uncertainty, b.rounds
        );
        println!(
            "{:<9} {:>9} {:>10} {:>9} {:>8} {:>15} {:>9} {:>11} {:>12}",
            "method", "act ms", "update ms", "step ms", "vs sac", "range vs sac", "work ms", "cores busy", "work vs sac"
        );
        for r in &rows {
            println!(
                "{:<9} {:>9.2} {:>10.2} {:>9.2} {:>7.2}x {:>7.2}–{:.2}x {:>9.2} {:>11.2} {:>11.2}x",
                r.method,
                r.act_ms,
                r.update_ms,
                r.step_ms,
                r.ratio_vs_sac,
                r.ratio_min,
                r.ratio_max,
                r.work_ms,
                r.cores_busy,
                r.work_vs_sac
            );
        }
        println!("work: both update threads' CPU time without their waits for each other; cores busy: work / update time (of 2)");
    }
    Ok(())
}
