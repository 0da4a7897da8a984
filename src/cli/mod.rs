//! The `una` command line: argument definitions and one module per
//! subcommand. This is the only layer that uses `anyhow` and prints.

pub mod args;
mod bench;
mod bench_input;
mod bench_methods;
#[cfg(feature = "render")]
mod bench_render;
mod dataset;
#[cfg(feature = "app")]
mod drive;
mod eval;
mod experiment;
mod fit_human;
mod interrupt;
mod pipeline;
mod record;
#[cfg(feature = "render")]
mod render;
mod script;
mod sim;
mod train;

use std::path::PathBuf;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

/// `una`: human–AI shared control of a car — simulate, record, train, evaluate.
#[derive(Debug, Parser)]
#[command(name = "una", version, about, long_about = None, propagate_version = true)]
pub struct Cli {
    /// Assets folder with scenarios/, drivers/, towns/, vehicles/ [default: $UNA_ASSETS, ./assets, the source tree's].
    #[arg(long, global = true, value_name = "DIR")]
    pub assets: Option<PathBuf>,

    /// More log output on stderr (-v info, -vv debug).
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,

    /// The subcommand.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Drive scenarios with scripted drivers and print what happened.
    Sim(sim::SimArgs),
    /// Record demonstrations into a dataset (`--headless`: the scripted drivers).
    Record(record::RecordArgs),
    /// Inspect datasets: `info`, `validate`, `stats`.
    Dataset(dataset::DatasetArgs),
    /// Train an agent of any method (`--env pendulum` for the known-answer check).
    Train(train::TrainArgs),
    /// Evaluate a trained run with the paper's protocol.
    Eval(eval::EvalArgs),
    /// The whole study headless: record, fit the human, train una-sac and sac, evaluate, plot.
    Pipeline(pipeline::PipelineArgs),
    /// The paper's grid of runs, figures and report from one experiment file.
    Experiment(experiment::ExperimentArgs),
    /// Fit the human model on demonstrations.
    FitHuman(fit_human::FitHumanArgs),
    /// A PNG of a scenario at its start or of a recorded dataset frame.
    #[cfg(feature = "render")]
    Render(render::RenderArgs),
    /// Record demonstrations at a wheel, gamepad or keyboard in the app's window.
    #[cfg(feature = "app")]
    Drive(drive::DriveArgs),
    /// Map a wheel's axes and buttons and save its profile.
    #[cfg(feature = "app")]
    Calibrate(drive::CalibrateArgs),
    /// Play back a recorded episode in the 3D view with its inputs.
    #[cfg(feature = "app")]
    Replay(drive::ReplayArgs),
    /// Co-drive with a trained run at the wheel: take over to correct it while it keeps training.
    #[cfg(feature = "app")]
    Codrive(drive::CodriveArgs),
    /// A recorded episode as a replay script of raw wheel events (for `--input script:FILE`).
    Script(script::ScriptArgs),
    /// Measure speed: `una bench sim`, `record`, `update`, `methods`, `render`.
    Bench(bench::BenchArgs),
}

impl Command {
    /// Whether this command opens the app's window (`drive`, `calibrate`,
    /// `replay`, `codrive`).
    #[must_use]
    pub fn opens_a_window(&self) -> bool {
        #[cfg(feature = "app")]
        if matches!(self, Self::Drive(_) | Self::Calibrate(_) | Self::Replay(_) | Self::Codrive(_)) {
            return true;
        }
        false
    }
}

/// Parses a command line (the program's name first), as `Cli::try_parse_from`
/// does, and also notes which of `una train`'s options it names: a
/// `--resume` takes the rest from the run it continues.
///
/// # Errors
/// A command line clap refuses (or `--help` and `--version`, which clap
/// reports as errors to print).
pub fn parse_from<I, T>(argv: I) -> Result<Cli, clap::Error>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let cmd = Cli::command();
    let matches = cmd.clone().try_get_matches_from(argv)?;
    let mut cli = Cli::from_arg_matches(&matches)?;
    if let (Command::Train(a), Some(("train", sub)), Some(train)) = (&mut cli.command, matches.subcommand(), cmd.find_subcommand("train")) {
        // The options, not the groups their flattened structs make.
        a.given = train
            .get_arguments()
            .map(|arg| arg.get_id().as_str())
            .filter(|id| sub.value_source(id) == Some(clap::parser::ValueSource::CommandLine))
            .map(str::to_owned)
            .collect();
    }
    Ok(cli)
}

/// Runs the parsed command.
///
/// # Errors
/// Any failure, as one chain of context that `main` prints on one line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    crate::study::die_with_experiment()?;
    if !cli.command.opens_a_window() {
        interrupt::end_quietly_on_closed_pipe().map_err(|e| anyhow::anyhow!("SIGPIPE: {e}"))?;
    }
    let assets = crate::config::Assets::locate(cli.assets.as_deref())?;
    match cli.command {
        Command::Sim(a) => sim::run(&assets, &a),
        Command::Record(a) => record::run(&assets, &a),
        Command::Dataset(a) => dataset::run(&a),
        Command::Train(a) => train::run(&assets, &a),
        Command::Eval(a) => eval::run(&assets, &a),
        Command::Pipeline(a) => pipeline::run(&assets, &a),
        Command::Experiment(a) => experiment::run(&assets, &a),
        Command::FitHuman(a) => fit_human::run(&a),
        #[cfg(feature = "render")]
        Command::Render(a) => render::run(&assets, &a),
        #[cfg(feature = "app")]
        Command::Drive(a) => drive::run(&assets, &a),
        #[cfg(feature = "app")]
        Command::Calibrate(a) => drive::run_calibrate(&assets, &a),
        #[cfg(feature = "app")]
        Command::Replay(a) => drive::run_replay(&assets, &a),
        #[cfg(feature = "app")]
        Command::Codrive(a) => drive::run_codrive(&assets, &a),
        Command::Script(a) => script::run(&assets, &a),
        Command::Bench(a) => bench::run(&assets, &a),
    }
}
