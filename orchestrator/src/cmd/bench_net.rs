//! `cotrack bench net`: the distributed runtime's speed. Round times come from the agents
//! themselves (each times its rounds); CPU from the reaped children; the plain one-hop zenoh
//! latency is measured through the same router while the network runs.

use crate::cmd::run::network_run;
use crate::scenario::{Algorithm, ResolvedRun};
use anyhow::{Context, Result};
use clap::Args;
use cotrack_core::config::{Config, Profile};
use cotrack_core::world::World;
use cotrack_net::ZenohArgs;
use std::time::{Duration, Instant};

#[derive(Args)]
pub struct NetBench {
    #[arg(long, default_value_t = 20)]
    pub agents: u32,
    #[arg(long, default_value_t = 0.3)]
    pub p: f64,
    #[arg(long, default_value_t = 100)]
    pub rounds: u32,
    #[arg(long, default_value_t = 50)]
    pub ticks: u32,
    #[arg(long, default_value_t = 0.04)]
    pub eps: f64,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Pings for the one-hop latency.
    #[arg(long, default_value_t = 300)]
    pub pings: u32,
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let index = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[index.min(sorted.len() - 1)]
}

fn children_cpu_s() -> f64 {
    nix::sys::resource::getrusage(nix::sys::resource::UsageWho::RUSAGE_CHILDREN).map_or(0.0, |u| {
        let t = |tv: nix::sys::time::TimeVal| tv.tv_sec() as f64 + tv.tv_usec() as f64 * 1e-6;
        t(u.user_time()) + t(u.system_time())
    })
}

/// Round trips through the router between two client sessions; returns one-way times (RTT / 2) in ms.
async fn one_hop_latency(endpoint: &str, run: &str, pings: u32) -> Result<Vec<f64>> {
    let a = cotrack_net::open(&ZenohArgs::client_of(endpoint)).await?;
    let b = cotrack_net::open(&ZenohArgs::client_of(endpoint)).await?;
    let (ping_key, pong_key) = (format!("cotrack/{run}/bench/ping"), format!("cotrack/{run}/bench/pong"));
    let echo = b.declare_publisher(pong_key.clone()).await.map_err(|e| anyhow::anyhow!("{e}"))?;
    let pings_in = b.declare_subscriber(ping_key.clone()).await.map_err(|e| anyhow::anyhow!("{e}"))?;
    let pongs = a.declare_subscriber(pong_key).await.map_err(|e| anyhow::anyhow!("{e}"))?;
    let ping = a.declare_publisher(ping_key).await.map_err(|e| anyhow::anyhow!("{e}"))?;
    let echo_task = tokio::spawn(async move {
        while let Ok(sample) = pings_in.recv_async().await {
            if echo.put(sample.payload().to_bytes().to_vec()).await.is_err() {
                break;
            }
        }
    });
    // Let the declarations reach the router.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let mut one_way = Vec::new();
    for i in 0..pings {
        let sent = Instant::now();
        ping.put(i.to_le_bytes().to_vec()).await.map_err(|e| anyhow::anyhow!("{e}"))?;
        if let Ok(Ok(_)) = tokio::time::timeout(Duration::from_secs(1), pongs.recv_async()).await {
            one_way.push(sent.elapsed().as_secs_f64() * 1e3 / 2.0);
        }
        tokio::time::sleep(Duration::from_millis(3)).await;
    }
    echo_task.abort();
    let _ = a.close().await;
    let _ = b.close().await;
    Ok(one_way)
}

pub fn run(b: NetBench) -> Result<()> {
    let mut config = Config::default();
    config.agents = b.agents;
    config.p = b.p;
    config.rounds = b.rounds;
    config.ticks = b.ticks;
    config.eps = b.eps;
    config.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
    let world = World::draw(&config, b.seed).context("drawing the network")?;
    let run = ResolvedRun { label: "bench".into(), variant: None, algorithm: Algorithm::Alg2, config, profile: Profile::Stable };
    let dir = std::env::temp_dir().join(format!("cotrack-bench-net-{}", std::process::id()));
    let runtime = cotrack_net::runtime()?;
    let cpu_before = children_cpu_s();
    let (net, latency) = runtime.block_on(async {
        let network = network_run(&run, &world, "bench", &dir, 5000, Duration::from_secs(1800), false);
        // The latency probe needs the router's endpoint: the network writes it once the router is up.
        let probe = async {
            let (deployment, endpoint_file) = (dir.join("deployment.json"), dir.join("endpoint"));
            let deadline = Instant::now() + Duration::from_secs(60);
            while !endpoint_file.exists() && Instant::now() < deadline {
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
            tokio::time::sleep(Duration::from_millis(1500)).await;
            let endpoint = std::fs::read_to_string(&endpoint_file).unwrap_or_default();
            let run_id = serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(&deployment).unwrap_or_default())
                .ok()
                .and_then(|d| d["run"].as_str().map(str::to_string))
                .unwrap_or_default();
            one_hop_latency(&endpoint, &run_id, b.pings).await
        };
        let (net, latency) = tokio::join!(network, probe);
        (net, latency)
    });
    let net = net?;
    let cpu = children_cpu_s() - cpu_before;
    let _ = std::fs::remove_dir_all(&dir);
    let mut rounds: Vec<f64> = net.collected.reports.values().flat_map(|r| r.round_us.iter().map(|u| f64::from(*u) / 1e3)).collect();
    rounds.sort_by(f64::total_cmp);
    let mut rss: Vec<f64> = net.collected.reports.values().map(|r| r.max_rss_kib as f64 / 1024.0).collect();
    rss.sort_by(f64::total_cmp);
    let ticking_s = match (net.collected.first_truth_at, net.collected.last_report_at) {
        (Some(a), Some(z)) if z > a => (z - a).as_secs_f64(),
        _ => net.wall_s,
    };
    let mut latency = latency.unwrap_or_default();
    latency.sort_by(f64::total_cmp);
    println!(
        "N = {}, p = {}, L = {}, {} ticks; {} edges, max degree {}; {} agent processes + router, target-sim, attacker",
        b.agents, b.p, b.rounds, b.ticks, world.graph.edge_count(), world.graph.max_degree(), b.agents
    );
    println!("round time (per agent, start to close): median {:.3} ms, p99 {:.3} ms over {} rounds", percentile(&rounds, 0.5), percentile(&rounds, 0.99), rounds.len());
    println!("ticks per second: {:.2} ({} ticks in {:.2} s after start-up; {:.1} s wall with start-up)", f64::from(b.ticks) / ticking_s, b.ticks, ticking_s, net.wall_s);
    println!("CPU: {:.1} core-seconds, {:.2} cores on average over the run", cpu, cpu / net.wall_s);
    println!("agent RSS: median {:.1} MiB, max {:.1} MiB", percentile(&rss, 0.5), percentile(&rss, 1.0));
    println!(
        "zenoh one-hop latency (client -> router -> client, RTT/2, during the run): median {:.3} ms, p99 {:.3} ms over {} pings",
        percentile(&latency, 0.5),
        percentile(&latency, 0.99),
        latency.len()
    );
    println!("dead agents: {:?}; dropped messages: {}", net.dead, net.dropped);
    Ok(())
}
