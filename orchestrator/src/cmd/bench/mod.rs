//! `cotrack bench sim` (in `sim.rs`): agent-rounds per second of the in-process simulator; `cotrack bench
//! net` (in `net.rs`): the distributed runtime; `cotrack bench watch` (in `watch.rs`): what the
//! dashboard costs a running network.

pub mod net;
mod scale;
mod sim;
pub mod watch;

use anyhow::Result;
use clap::{Args, Subcommand};

#[derive(Args)]
pub struct BenchArgs {
    #[command(subcommand)]
    pub what: BenchWhat,
}

#[derive(Subcommand)]
pub enum BenchWhat {
    /// The in-process simulator: its presets (20 agents at L = 20 and at L = 100, 1000 agents), or one custom size.
    Sim(SimBench),
    /// The distributed runtime: one agent process per agent on loopback, lockstep.
    Net(net::NetBench),
    /// What the dashboard costs a running network: CPU with and without `cotrack watch` and a page.
    Watch(watch::WatchBench),
}

#[derive(Args)]
pub struct SimBench {
    /// Agents (with --p, --rounds, --ticks: one custom run instead of the presets).
    #[arg(long)]
    pub agents: Option<u32>,
    #[arg(long, default_value_t = 0.5)]
    pub p: f64,
    #[arg(long, default_value_t = 20)]
    pub rounds: u32,
    #[arg(long, default_value_t = 200)]
    pub ticks: u32,
    /// Consensus step; must be below 1/max_degree.
    #[arg(long, default_value_t = 0.04)]
    pub eps: f64,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Repetitions of each measurement (the median is reported).
    #[arg(long, default_value_t = 3)]
    pub repeat: u32,
}

pub fn run(args: BenchArgs) -> Result<()> {
    match args.what {
        BenchWhat::Sim(b) => sim::run(b),
        BenchWhat::Net(n) => net::run(n),
        BenchWhat::Watch(w) => watch::run(w),
    }
}
