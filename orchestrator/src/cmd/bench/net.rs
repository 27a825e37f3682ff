//! `cotrack bench net`: the distributed runtime's speed, and what locking it down costs.
//! One network per security mode (open, locked = passwords + access control, tls = that and
//! mutual TLS), run back to back in this one invocation, so that the ratios between them are
//! measured on the same machine under the same load. Round times come from the agents
//! themselves (each times its rounds); CPU from the reaped children; the plain one-hop zenoh
//! latency is measured through the same router while the network runs. With `--routers 1,2`
//! every mode also runs with two meshed routers, to measure what the second one costs.

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use cotrack_core::config::{Config, Profile};
use cotrack_core::world::World;
use cotrack_experiment::scenario::{Algorithm, ResolvedRun};
use cotrack_net::access::Identity;
use cotrack_net::keys::Keys;
use cotrack_net::ZenohResultExt;
use cotrack_runtime::lockstep::{network_run, NetworkOptions, NetworkRun};
use cotrack_runtime::security::Security;
use std::path::Path;
use std::time::{Duration, Instant};

#[derive(Args)]
pub struct NetBench {
    /// Network sizes; with several (or several --agents-per-process), a scale sweep: ticks per
    /// second and CPU against N and k, one network per pair, in the first of --modes.
    #[arg(long, value_delimiter = ',', default_value = "20")]
    pub agents: Vec<u32>,
    /// Edge probability [default: 0.3 for one network size; in a sweep, mean degree / (N - 1)].
    #[arg(long)]
    pub p: Option<f64>,
    /// The mean degree a sweep's p is chosen for.
    #[arg(long, default_value_t = 10.0)]
    pub mean_degree: f64,
    /// Agents per process (agent hosts); several values make a sweep.
    #[arg(long, value_delimiter = ',', default_value = "1")]
    pub agents_per_process: Vec<u32>,
    /// How a sweep places agents in hosts: graph or contiguous (see cotrack run --help).
    #[arg(long, default_value = "graph", value_parser = crate::args::placement())]
    pub placement: cotrack_core::placement::Placement,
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
    /// The security modes to measure, in this order (the first is the baseline of the ratios).
    #[arg(long, value_delimiter = ',', default_value = "open,locked,tls")]
    pub modes: Vec<Mode>,
    /// Runs of every mode, interleaved (open, locked, tls, open, ...); medians are reported,
    /// and the ratios of runs made side by side.
    #[arg(long, default_value_t = 3)]
    pub repeat: u32,
    /// Routers of each network, meshed (the clients use the first and fail over to the next);
    /// several values run every mode with each, interleaved, against the first.
    #[arg(long, value_delimiter = ',', default_value = "1", value_parser = clap::value_parser!(u32).range(1..=8))]
    pub routers: Vec<u32>,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// `--open`: no authentication, no access control.
    Open,
    /// The default: a password per process and the router's access control.
    Locked,
    /// `--tls`: that, and mutual TLS.
    Tls,
}

impl Mode {
    pub(super) fn security(self) -> Security {
        match self {
            Mode::Open => Security::Open,
            Mode::Locked => Security::Locked { tls: false },
            Mode::Tls => Security::Locked { tls: true },
        }
    }
}

pub(super) fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let index = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[index.min(sorted.len() - 1)]
}

fn median(values: &[f64]) -> f64 {
    cotrack_core::metrics::median(&mut values.to_vec()).unwrap_or(f64::NAN)
}

pub(super) fn children_cpu_s() -> f64 {
    nix::sys::resource::getrusage(nix::sys::resource::UsageWho::RUSAGE_CHILDREN).map_or(0.0, |u| {
        let t = |tv: nix::sys::time::TimeVal| tv.tv_sec() as f64 + tv.tv_usec() as f64 * 1e-6;
        t(u.user_time()) + t(u.system_time())
    })
}

/// Round trips through the router between two client sessions (the probe's credential when
/// locked down); returns one-way times (RTT / 2) in ms.
async fn one_hop_latency(args: &cotrack_net::ZenohArgs, keys: &Keys, pings: u32) -> Result<Vec<f64>> {
    let a = cotrack_net::open(args).await?;
    let b = cotrack_net::open(args).await?;
    let (ping_key, pong_key) = (keys.probe("ping"), keys.probe("pong"));
    let echo = b.declare_publisher(pong_key.clone()).await.doing(|| format!("the probe's publisher on {pong_key}"))?;
    let pings_in =
        b.declare_subscriber(ping_key.clone()).await.doing(|| format!("the probe's subscriber on {ping_key}"))?;
    let pongs =
        a.declare_subscriber(pong_key.clone()).await.doing(|| format!("the probe's subscriber on {pong_key}"))?;
    let ping = a.declare_publisher(ping_key.clone()).await.doing(|| format!("the probe's publisher on {ping_key}"))?;
    let echo_task = tokio::spawn(async move {
        while let Ok(sample) = pings_in.recv_async().await {
            if echo.put(sample.payload().to_bytes().to_vec()).await.is_err() {
                break;
            }
        }
    });
    // Warm up until a ping comes back, i.e. both subscriptions reached the router: a put
    // before that is lost and would count as a missed ping.
    let warm_until = Instant::now() + Duration::from_secs(5);
    loop {
        ping.put(u32::MAX.to_le_bytes().to_vec()).await.doing(|| format!("warm-up ping on {ping_key}"))?;
        if let Ok(Ok(_)) = tokio::time::timeout(Duration::from_millis(50), pongs.recv_async()).await {
            break;
        }
        if Instant::now() > warm_until {
            bail!("no ping came back through the router within 5 s ({ping_key} -> {pong_key})");
        }
    }
    while pongs.try_recv().ok().flatten().is_some() {}
    let mut one_way = Vec::new();
    for i in 0..pings {
        let sent = Instant::now();
        ping.put(i.to_le_bytes().to_vec()).await.doing(|| format!("ping {i} on {ping_key}"))?;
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

/// The probe's client flags, once the network's router is up and has written its endpoint.
async fn probe_args(dir: &Path, security: Security) -> Result<(cotrack_net::ZenohArgs, Keys)> {
    let endpoint_file = dir.join("endpoint");
    let deadline = Instant::now() + Duration::from_secs(60);
    while !endpoint_file.exists() {
        if Instant::now() > deadline {
            bail!("the network's router did not start within 60 s ({} missing)", endpoint_file.display());
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let endpoint =
        std::fs::read_to_string(&endpoint_file).with_context(|| format!("cannot read {}", endpoint_file.display()))?;
    let deployment = cotrack_net::deployment::Deployment::load(&dir.join("deployment.json"))?;
    let keys = Keys::new(&deployment.run)?;
    let credentials = (security != Security::Open)
        .then(|| cotrack_runtime::secrets::RunSecrets::of(dir, security.tls()).credential(Identity::Probe));
    let endpoints: Vec<String> = endpoint.lines().map(str::to_string).collect();
    Ok((cotrack_net::ZenohArgs::client_of_any(&endpoints).with_credentials(credentials.as_deref()), keys))
}

/// Every agent's round times of the run, ms, sorted.
pub(super) fn round_ms(net: &NetworkRun) -> Vec<f64> {
    let mut round_ms: Vec<f64> =
        net.collected.reports.values().flat_map(|r| r.round_us.iter().map(|u| f64::from(*u) / 1e3)).collect();
    round_ms.sort_by(f64::total_cmp);
    round_ms
}

/// From the first tick's truth to the last report: the time the network ticked (the run's
/// wall time where either is missing).
pub(super) fn ticking_s(net: &NetworkRun) -> f64 {
    match (net.collected.first_truth_at, net.collected.last_report_at) {
        (Some(a), Some(z)) if z > a => (z - a).as_secs_f64(),
        _ => net.wall_s,
    }
}

fn config_p(b: &NetBench) -> f64 {
    b.p.unwrap_or(0.3)
}

/// One mode's run with some routers, measured.
struct Measured {
    mode: Mode,
    routers: u32,
    round_ms: Vec<f64>,
    ticks_per_s: f64,
    startup_s: f64,
    cpu_s: f64,
    wall_s: f64,
    rss_mib: Vec<f64>,
    latency_ms: Vec<f64>,
    net: NetworkRun,
}

fn measure(
    b: &NetBench,
    run: &ResolvedRun,
    world: &World,
    (mode, routers): (Mode, u32),
    index: u32,
) -> Result<Measured> {
    let dir = std::env::temp_dir().join(format!("cotrack-bench-net-{}-{index}", std::process::id()));
    let security = mode.security();
    let runtime = cotrack_net::runtime()?;
    let cpu_before = children_cpu_s();
    let (net, latency) = runtime.block_on(async {
        let hosting = cotrack_runtime::network::Hosting {
            per_process: b.agents_per_process.first().copied().unwrap_or(1),
            placement: b.placement,
        };
        let options = NetworkOptions {
            round_timeout_ms: cotrack_net::deployment::LOCKSTEP_ROUND_TIMEOUT_MS,
            timeout: Duration::from_secs(1800),
            quiet: false,
            security,
            extra: &[Identity::Probe],
            hosting,
            routers,
            record_wire: false,
        };
        let network = network_run(run, world, "bench", &dir, options);
        let probe = async {
            let (args, keys) = probe_args(&dir, security).await?;
            // Start-up over, the network is ticking.
            tokio::time::sleep(Duration::from_millis(1500)).await;
            // Bounded: a run shorter than the probe ends with its router, and the probe's
            // session would wait for a router that is gone.
            tokio::time::timeout(Duration::from_secs(60), one_hop_latency(&args, &keys, b.pings)).await.map_err(
                |_| anyhow::anyhow!("no latency within 60 s: the run probably ended first (more --ticks or --rounds)"),
            )?
        };
        tokio::join!(network, probe)
    });
    let cpu_s = children_cpu_s() - cpu_before;
    let _ = std::fs::remove_dir_all(&dir);
    let net = net?;
    let mut latency_ms = latency.with_context(|| format!("{}: the latency probe", label(mode, routers)))?;
    latency_ms.sort_by(f64::total_cmp);
    let round_ms = round_ms(&net);
    let mut rss_mib: Vec<f64> = net.collected.reports.values().map(|r| r.max_rss_kib as f64 / 1024.0).collect();
    rss_mib.sort_by(f64::total_cmp);
    let ticking_s = ticking_s(&net);
    Ok(Measured {
        mode,
        routers,
        round_ms,
        ticks_per_s: f64::from(b.ticks) / ticking_s,
        startup_s: net.startup_s,
        cpu_s,
        wall_s: net.wall_s,
        rss_mib,
        latency_ms,
        net,
    })
}

/// A variant's name: the mode, and the routers where there are several.
fn label(mode: Mode, routers: u32) -> String {
    let mode = format!("{mode:?}").to_lowercase();
    if routers == 1 {
        mode
    } else {
        format!("{mode}/{routers}r")
    }
}

pub fn run(b: NetBench) -> Result<()> {
    if b.modes.is_empty() {
        bail!("--modes: name at least one of open, locked, tls");
    }
    if b.routers.is_empty() {
        bail!("--routers: give at least one number of routers");
    }
    let variants: Vec<(Mode, u32)> = b.modes.iter().flat_map(|&m| b.routers.iter().map(move |&r| (m, r))).collect();
    if b.agents.len() > 1 || b.agents_per_process.len() > 1 {
        return super::scale::sweep(&b);
    }
    let agents = b.agents.first().copied().unwrap_or(20);
    let mut config = Config::default();
    config.agents = agents;
    config.p = b.p.unwrap_or(0.3);
    config.rounds = b.rounds;
    config.ticks = b.ticks;
    config.eps = b.eps;
    config.validate().context("the benchmark's network")?;
    let world = World::draw(&config, b.seed).context("drawing the network")?;
    let run = ResolvedRun {
        label: "bench".into(),
        variant: None,
        algorithm: Algorithm::Alg2,
        config,
        profile: Profile::Stable,
    };
    println!(
        "N = {}, p = {}, L = {}, {} ticks; {} edges, max degree {}; {} agent processes + routers, target-sim, attacker; {} x {}",
        agents,
        config_p(&b),
        b.rounds,
        b.ticks,
        world.graph.edge_count(),
        world.graph.max_degree(),
        agents,
        variants.iter().map(|&(m, r)| label(m, r)).collect::<Vec<_>>().join(", "),
        b.repeat
    );
    let mut all: Vec<Measured> = Vec::new();
    for r in 0..b.repeat {
        for (m, &variant) in variants.iter().enumerate() {
            let one = measure(&b, &run, &world, variant, r * 100 + m as u32)?;
            println!(
                "{:<9} round median {:.3} ms, p99 {:.3} ms ({} rounds); {:.2} ticks/s; start-up {:.2} s; CPU {:.1} core-s ({:.2} cores); agent RSS median {:.1} MiB; one-hop latency median {:.3} ms, p99 {:.3} ms; dead {:?}, dropped {}",
                label(variant.0, variant.1),
                percentile(&one.round_ms, 0.5),
                percentile(&one.round_ms, 0.99),
                one.round_ms.len(),
                one.ticks_per_s,
                one.startup_s,
                one.cpu_s,
                one.cpu_s / one.wall_s,
                percentile(&one.rss_mib, 0.5),
                percentile(&one.latency_ms, 0.5),
                percentile(&one.latency_ms, 0.99),
                one.net.dead,
                one.net.dropped
            );
            all.push(one);
        }
    }
    let per_mode = |(mode, routers): (Mode, u32), f: &dyn Fn(&Measured) -> f64| {
        median(&all.iter().filter(|m| m.mode == mode && m.routers == routers).map(f).collect::<Vec<_>>())
    };
    let round_of = |m: &Measured| percentile(&m.round_ms, 0.5);
    let base = variants[0];
    let base_round = per_mode(base, &round_of);
    println!("against {}, over {} run(s) of each:", label(base.0, base.1), b.repeat);
    for (index, &variant) in variants.iter().enumerate().skip(1) {
        let round = per_mode(variant, &round_of);
        // Each repeat ran the variants back to back: their ratio there is the least noisy figure.
        let mut paired: Vec<f64> = all.chunks(variants.len()).map(|r| round_of(&r[index]) / round_of(&r[0])).collect();
        paired.sort_by(f64::total_cmp);
        println!(
            "  {:<9} median round {:.3} ms / {:.3} ms = {:.3}; side by side: median {:.3} (from {:.3} to {:.3}); ticks/s ratio {:.3}; start-up {:.2} s against {:.2} s",
            label(variant.0, variant.1),
            round,
            base_round,
            round / base_round,
            percentile(&paired, 0.5),
            paired[0],
            paired[paired.len() - 1],
            per_mode(variant, &|m| m.ticks_per_s) / per_mode(base, &|m| m.ticks_per_s),
            per_mode(variant, &|m| m.startup_s),
            per_mode(base, &|m| m.startup_s)
        );
    }
    Ok(())
}
