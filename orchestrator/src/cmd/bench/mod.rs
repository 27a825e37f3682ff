//! `cotrack bench sim`: agent-rounds per second of the in-process simulator; `cotrack bench
//! net` (in `net.rs`): the distributed runtime; `cotrack bench watch` (in `watch.rs`): what the
//! dashboard costs a running network.

pub mod net;
mod scale;
pub mod watch;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use cotrack_core::config::Config;
use cotrack_core::sim::{self, Algorithm, Delivery};
use cotrack_core::world::World;
use std::time::Instant;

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

struct Case {
    name: String,
    config: Config,
}

fn case(name: &str, agents: u32, p: f64, rounds: u32, ticks: u32, eps: f64) -> Case {
    let mut config = Config::default();
    config.agents = agents;
    config.p = p;
    config.rounds = rounds;
    config.ticks = ticks;
    config.eps = eps;
    Case { name: name.to_string(), config }
}

pub fn run(args: BenchArgs) -> Result<()> {
    let b = match args.what {
        BenchWhat::Sim(b) => b,
        BenchWhat::Net(n) => return net::run(n),
        BenchWhat::Watch(w) => return watch::run(w),
    };
    let cases = match b.agents {
        Some(n) => vec![case("custom", n, b.p, b.rounds, b.ticks, b.eps)],
        None => vec![
            case("N=20 p=0.5 L=20, 200 ticks", 20, 0.5, 20, 200, 0.04),
            case("N=20 p=0.3 L=100, 200 ticks", 20, 0.3, 100, 200, 0.04),
            case("N=1000 p=0.01 L=100, 200 ticks", 1000, 0.01, 100, 200, 0.03),
        ],
    };
    println!(
        "{:<34} {:>7} {:>6} {:>10} {:>12} {:>16} {:>14} {:>11} {:>9} {:>15} {:>8}",
        "case",
        "edges",
        "maxdeg",
        "world (s)",
        "alg2 run (s)",
        "agent-rounds/s",
        "messages/s",
        "dkf run (s)",
        "dkf/alg2",
        "one-by-one (s)",
        "speed-up"
    );
    for c in cases {
        let t0 = Instant::now();
        let world = World::draw(&c.config, b.seed).with_context(|| format!("{}: drawing the world", c.name))?;
        let world_time = t0.elapsed().as_secs_f64();
        // Every run on the same world in the same invocation, so that the ratios share the machine's state.
        let timed = |algorithm: Algorithm, delivery: Delivery, what: &str| -> Result<(f64, u64)> {
            let mut times = Vec::new();
            let mut deliveries = 0;
            for _ in 0..b.repeat.max(1) {
                let t = Instant::now();
                deliveries = sim::run_consensus(&world, &c.config, algorithm, delivery)
                    .with_context(|| format!("{} ({what})", c.name))?
                    .deliveries;
                times.push(t.elapsed().as_secs_f64());
            }
            times.sort_by(f64::total_cmp);
            Ok((times[times.len() / 2], deliveries))
        };
        let (median, deliveries) = timed(Algorithm::Alg2, Delivery::Fifo, "alg2")?;
        let (dkf_median, _) = timed(Algorithm::Dkf, Delivery::Fifo, "dkf")?;
        // One message at a time, serially: the simulator as it was before phases.
        let (serial_median, _) = timed(Algorithm::Alg2, Delivery::OneByOne, "alg2 one by one")?;
        let agent_rounds = f64::from(c.config.agents) * f64::from(c.config.ticks) * f64::from(c.config.rounds + 1);
        println!(
            "{:<34} {:>7} {:>6} {:>10.3} {:>12.3} {:>16.3e} {:>14.3e} {:>11.3} {:>9.2} {:>15.3} {:>8.2}",
            c.name,
            world.graph.edge_count(),
            world.graph.max_degree(),
            world_time,
            median,
            agent_rounds / median,
            deliveries as f64 / median,
            dkf_median,
            dkf_median / median,
            serial_median,
            serial_median / median
        );
    }
    println!("agent-rounds: agents x ticks x (L consensus rounds + 1 range exchange); median of {} run(s); one-by-one: alg2 delivering one message at a time, serially (the simulator before phases)", b.repeat.max(1));
    Ok(())
}
