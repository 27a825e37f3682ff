//! `cotrack bench net --agents 20,50,100,200 --agents-per-process 1,10,20`: ticks per second
//! and CPU against the network's size N and the agents per process k, one lockstep network per
//! (N, k), all in this one invocation so that the rows compare on the same machine and load.
//! A sweep's p is mean degree / (N - 1) unless --p says otherwise, so that N grows the network,
//! not each agent's neighbourhood.

use super::net::{children_cpu_s, percentile, round_ms, ticking_s, NetBench};
use anyhow::{bail, Context, Result};
use cotrack_core::config::{Config, Profile};
use cotrack_core::placement;
use cotrack_core::world::World;
use cotrack_experiment::scenario::{Algorithm, ResolvedRun};
use cotrack_runtime::lockstep::{network_run, NetworkOptions};
use cotrack_runtime::network::Hosting;
use std::time::Duration;

struct Row {
    agents: u32,
    p: f64,
    edges: usize,
    per_process: u32,
    processes: usize,
    cut: usize,
    ticks_per_s: f64,
    cores: f64,
    round_ms: f64,
    dead: usize,
}

pub fn sweep(b: &NetBench) -> Result<()> {
    let mode = b.modes[0];
    if b.agents.iter().any(|&n| n < 2) || b.agents_per_process.contains(&0) {
        bail!("--agents must be at least 2 and --agents-per-process at least 1");
    }
    println!(
        "sweep: N in {:?}, agents per process in {:?} ({} placement), L = {}, {} ticks, {mode:?}, one network each",
        b.agents,
        b.agents_per_process,
        b.placement.name(),
        b.rounds,
        b.ticks
    );
    let mut rows = Vec::new();
    for &agents in &b.agents {
        let p = b.p.unwrap_or_else(|| (b.mean_degree / f64::from(agents - 1)).min(1.0));
        let mut config = Config::default();
        config.agents = agents;
        config.p = p;
        config.rounds = b.rounds;
        config.ticks = b.ticks;
        config.eps = b.eps;
        config.validate().with_context(|| format!("the sweep's network of {agents} agents"))?;
        let world = World::draw(&config, b.seed).with_context(|| format!("drawing the network of {agents} agents"))?;
        let run = ResolvedRun {
            label: "bench".into(),
            variant: None,
            algorithm: Algorithm::Alg2,
            config,
            profile: Profile::Stable,
        };
        let mut done = Vec::new();
        for &k in &b.agents_per_process {
            let k = k.min(agents);
            if done.contains(&k) {
                continue;
            }
            done.push(k);
            let hosting = Hosting { per_process: k, placement: b.placement };
            let groups = placement::place(&world.graph, k as usize, b.placement);
            let dir = std::env::temp_dir().join(format!("cotrack-bench-scale-{}-{agents}-{k}", std::process::id()));
            let options = NetworkOptions {
                round_timeout_ms: cotrack_net::deployment::LOCKSTEP_ROUND_TIMEOUT_MS,
                timeout: Duration::from_secs(1800),
                quiet: false,
                security: mode.security(),
                extra: &[],
                hosting,
                routers: 1,
                record_wire: false,
            };
            let cpu_before = children_cpu_s();
            let net = cotrack_net::runtime()?.block_on(network_run(&run, &world, "scale", &dir, options));
            let cpu_s = children_cpu_s() - cpu_before;
            let _ = std::fs::remove_dir_all(&dir);
            let net = net.with_context(|| format!("N = {agents}, k = {k}"))?;
            let (ticking_s, round_ms) = (ticking_s(&net), round_ms(&net));
            let row = Row {
                agents,
                p,
                edges: world.graph.edge_count(),
                per_process: k,
                processes: groups.len(),
                cut: placement::cut_edges(&world.graph, &groups),
                ticks_per_s: f64::from(b.ticks) / ticking_s,
                cores: cpu_s / net.wall_s,
                round_ms: percentile(&round_ms, 0.5),
                dead: net.dead.len(),
            };
            println!(
                "N = {agents}, k = {k}: {} agent processes, {} of {} edges across processes, {:.2} ticks/s, {:.2} cores, round median {:.3} ms",
                row.processes, row.cut, row.edges, row.ticks_per_s, row.cores, row.round_ms
            );
            rows.push(row);
        }
    }
    println!("\n| N | p | edges | agents per process | agent processes | edges across processes | ticks/s | CPU (cores) | round median (ms) | agents gone |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for r in &rows {
        println!(
            "| {} | {:.3} | {} | {} | {} | {} | {:.2} | {:.2} | {:.3} | {} |",
            r.agents, r.p, r.edges, r.per_process, r.processes, r.cut, r.ticks_per_s, r.cores, r.round_ms, r.dead
        );
    }
    Ok(())
}
