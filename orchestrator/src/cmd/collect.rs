//! `cotrack collect`: the collector process of `cotrack up` and of compose deployments.

use anyhow::Result;
use clap::Args;
use cotrack_runtime::collector_process::{self, CollectOptions};
use std::path::PathBuf;

#[derive(Args)]
pub struct CollectArgs {
    /// Write summary.json, ticks.csv, runtime.json and figures here when the run is over
    /// (deployments with a fixed number of ticks), then shut the run down.
    #[arg(long, value_name = "DIR")]
    pub results: Option<PathBuf>,
    /// The scenario and run label for the results (default: results.json next to the deployment).
    #[arg(long, value_name = "FILE")]
    pub spec: Option<PathBuf>,
    #[arg(long)]
    pub no_plots: bool,
    /// Give up waiting for the last tick after this long.
    #[arg(long, default_value_t = 3600)]
    pub timeout_s: u64,
    /// Write every tick to this MCAP recording as its telemetry goes out (beside an earlier
    /// file of that name, never over it).
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// Also record every message on the run's keys into it, through a session of the run's
    /// recorder.
    #[arg(long, requires = "record")]
    pub record_wire: bool,
    /// The recorder's credential (a locked-down run).
    #[arg(long, value_name = "FILE", requires = "record_wire")]
    pub recorder_credentials: Option<PathBuf>,
    #[command(flatten)]
    pub process: cotrack_net::ProcessArgs,
}

pub fn collect(args: CollectArgs) -> Result<()> {
    if args.process.die_with_parent {
        cotrack_net::process::die_with_parent();
    }
    let options = CollectOptions {
        results: args.results,
        spec: args.spec,
        no_plots: args.no_plots,
        timeout_s: args.timeout_s,
        record: args.record,
        record_wire: args
            .record_wire
            .then(|| args.process.zenoh.clone().with_credentials(args.recorder_credentials.as_deref())),
    };
    collector_process::collect(&args.process.deployment, &args.process.zenoh, options)
}
