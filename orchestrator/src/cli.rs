//! The command line: one subcommand per file under `cmd/`.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "cotrack", version, about = "Resilient consensus-based target tracking under false data injection: simulate, report, benchmark.")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario in process: Monte Carlo over seeds, summary.json, ticks.csv and figures.
    Sim(crate::cmd::sim::SimArgs),
    /// Redraw the figures of a results directory from its ticks.csv and network.json.
    Report(crate::cmd::report::ReportArgs),
    /// Measure the simulator's speed.
    Bench(crate::cmd::bench::BenchArgs),
}

pub fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_env("COTRACK_LOG").unwrap_or_else(|_| "warn".into()))
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Sim(args) => crate::cmd::sim::run(args),
        Command::Report(args) => crate::cmd::report::run(args),
        Command::Bench(args) => crate::cmd::bench::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {error:#}");
            ExitCode::from(2)
        }
    }
}
