//! `cotrack bench sim`: the in-process simulator's speed, one row per algorithm and size:
//! agent-rounds and messages per second, and the process's peak memory while the row ran.

use super::SimBench;
use anyhow::{Context, Result};
use cotrack_core::config::Config;
use cotrack_core::sim::{self, Algorithm, Delivery};
use cotrack_core::world::World;
use std::time::Instant;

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

/// The runs of each size: every distributed algorithm, and Algorithm 2 delivering one message
/// at a time (the simulator before phases, which large networks are delivered by).
const RUNS: [(&str, Algorithm, Delivery); 4] = [
    ("alg1", Algorithm::Alg1, Delivery::Fifo),
    ("alg2", Algorithm::Alg2, Delivery::Fifo),
    ("dkf", Algorithm::Dkf, Delivery::Fifo),
    ("alg2 one by one", Algorithm::Alg2, Delivery::OneByOne),
];

/// Linux's peak resident set of this process since the last [`reset_peak`], MiB; `None`
/// elsewhere.
fn peak_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// Starts the peak resident set afresh (Linux: writing 5 to clear_refs), so that each row's
/// peak is its own, not the largest of the rows before it.
fn reset_peak() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

pub fn run(b: SimBench) -> Result<()> {
    let cases = match b.agents {
        Some(n) => vec![case("custom", n, b.p, b.rounds, b.ticks, b.eps)],
        None => vec![
            case("N=20 p=0.5 L=20, 200 ticks", 20, 0.5, 20, 200, 0.04),
            case("N=20 p=0.3 L=100, 200 ticks", 20, 0.3, 100, 200, 0.04),
            case("N=1000 p=0.01 L=100, 200 ticks", 1000, 0.01, 100, 200, 0.03),
        ],
    };
    let repeat = b.repeat.max(1);
    println!(
        "{:<32} {:<16} {:>6} {:>6} {:>9} {:>9} {:>14} {:>12} {:>14}",
        "case", "run", "edges", "maxdeg", "world (s)", "run (s)", "agent-rounds/s", "messages/s", "peak RSS (MiB)"
    );
    for c in cases {
        let t0 = Instant::now();
        let world = World::draw(&c.config, b.seed).with_context(|| format!("{}: drawing the world", c.name))?;
        let world_s = t0.elapsed().as_secs_f64();
        let agent_rounds = f64::from(c.config.agents) * f64::from(c.config.ticks) * f64::from(c.config.rounds + 1);
        // Every run on the same world in the same invocation, so that the rows share the machine's state.
        for (label, algorithm, delivery) in RUNS {
            reset_peak();
            let mut times = Vec::new();
            let mut deliveries = 0;
            for _ in 0..repeat {
                let t = Instant::now();
                deliveries = sim::run_consensus(&world, &c.config, algorithm, delivery)
                    .with_context(|| format!("{} ({label})", c.name))?
                    .deliveries;
                times.push(t.elapsed().as_secs_f64());
            }
            times.sort_by(f64::total_cmp);
            let median = times[times.len() / 2];
            let peak = peak_mib().map_or("-".to_string(), |m| format!("{m:.1}"));
            println!(
                "{:<32} {:<16} {:>6} {:>6} {:>9.3} {:>9.3} {:>14.3e} {:>12.3e} {:>14}",
                c.name,
                label,
                world.graph.edge_count(),
                world.graph.max_degree(),
                world_s,
                median,
                agent_rounds / median,
                deliveries as f64 / median,
                peak
            );
        }
    }
    println!(
        "agent-rounds: agents x ticks x (L consensus rounds + 1 range exchange); messages: deliveries to a neighbour; \
         run: median of {repeat}; peak RSS: the whole process's (the world included) while that row ran"
    );
    Ok(())
}
