//! `cotrack replay FILE.mcap`: a recording run again from the inputs it recorded (never drawn
//! again from its seed); a lockstep run gives the same `ticks.csv`, byte for byte.

use anyhow::{Context, Result};
use clap::Args;
use cotrack_experiment::plan;
use cotrack_experiment::recording::{self, Written};
use std::path::PathBuf;

#[derive(Args)]
pub struct ReplayArgs {
    /// An MCAP recording written by `--record` (of sim or run).
    pub recording: PathBuf,
    /// Results directory (default: results/<scenario name>-replay).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long)]
    pub no_plots: bool,
    #[arg(long, short)]
    pub quiet: bool,
}

pub fn run(args: ReplayArgs) -> Result<()> {
    let recorded = recording::read(&args.recording)?;
    let (plan, results) =
        recording::replay::replay(&recorded).with_context(|| format!("cannot replay {}", args.recording.display()))?;
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("results").join(format!("{}-replay", plan.name)));
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let figures = plan::write_results(&out, &plan, &results, if args.no_plots { None } else { Some(plan.seeds[0]) })?;
    if !args.quiet {
        print!("{}", plan::table(&plan, &results));
        println!("results: {}", out.display());
        for f in figures {
            println!("figure:  {}", f.display());
        }
    }
    Ok(())
}

/// The line a command prints for a recording it wrote.
pub fn describe(written: &Written) -> String {
    let per_tick = written.bytes as f64 / written.ticks.max(1) as f64 / 1000.0;
    let wire = match written.wire_messages {
        0 => String::new(),
        n => format!(", {n} of them the wire's"),
    };
    format!(
        "recording: {} ({} messages{wire}, {:.1} kB, {per_tick:.2} kB per run-tick)",
        written.path.display(),
        written.messages,
        written.bytes as f64 / 1000.0
    )
}
