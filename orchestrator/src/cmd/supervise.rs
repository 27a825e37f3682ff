//! `cotrack supervise`: `cotrack up`'s supervisor (see `cotrack_runtime::supervisor`).

use anyhow::Result;
use clap::Args;
use std::path::PathBuf;

#[derive(Args)]
pub struct SuperviseArgs {
    /// The network's directory (its launch.json, logs and secrets).
    #[arg(long)]
    pub dir: PathBuf,
    /// The state file whose PIDs it keeps current.
    #[arg(long)]
    pub state: Option<PathBuf>,
}

pub fn run(args: SuperviseArgs) -> Result<()> {
    cotrack_runtime::supervisor::supervise(&args.dir, args.state)
}
