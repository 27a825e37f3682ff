//! `cotrack report DIR`: redraws the figures of a results directory from its files alone.

use anyhow::Result;
use clap::Args;
use cotrack_experiment::report::{draw, first_seed};
use std::path::PathBuf;

#[derive(Args)]
pub struct ReportArgs {
    /// A directory written by `cotrack sim` (summary.json, ticks.csv, network.json).
    pub dir: PathBuf,
    /// The seed to draw (default: the first in the results).
    #[arg(long)]
    pub seed: Option<u64>,
}

pub fn run(args: ReportArgs) -> Result<()> {
    let seed = match args.seed {
        Some(s) => s,
        None => first_seed(&args.dir)?,
    };
    for f in draw(&args.dir, seed)? {
        println!("figure: {}", f.display());
    }
    Ok(())
}
