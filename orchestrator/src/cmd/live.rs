//! A network that keeps running: `cotrack up` starts it (realtime ticks), `cotrack status`,
//! `cotrack attack start|stop` and `cotrack down` talk to it over zenoh from another terminal.

use crate::args::{HostingArgs, Ros2Args, ScenarioArgs, SecurityArgs, Target};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use cotrack_core::config::{default_injection, Level, Lie, Shape, Strategy};
use cotrack_core::ids::AgentId;
use cotrack_net::messages::{AttackCommand, ByzantineCommand};
use cotrack_runtime::client;
use cotrack_runtime::live::{self, UpOptions};
use cotrack_runtime::running::Running;
use std::path::PathBuf;

#[derive(Args)]
pub struct UpArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Router 0's port on 127.0.0.1, router k's the k-th after it (default: free ones).
    #[arg(long)]
    pub port: Option<u16>,
    /// How many routers, meshed with each other: every process fails over to another when its
    /// router dies, and the supervisor restarts the dead one on its endpoint.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=8))]
    pub routers: u32,
    /// Where the deployment, the credentials and the logs go (default: results/<scenario>-up).
    #[arg(long, alias = "dir", value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// How long a consensus stage waits for a live neighbour that stays silent [default: two
    /// ticks, 2 dt: a silent neighbour costs at most the next tick].
    #[arg(long)]
    pub round_timeout_ms: Option<u64>,
    /// Record every tick to an MCAP file as the collector sees it (what `cotrack status` and
    /// the dashboard show), until the network is stopped: Foxglove opens it, `cotrack watch`
    /// plays it.
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// Also record every message on the run's keys, raw, from when the collector joins: the
    /// collector reads them as the run's recorder, an identity of its own that may read every
    /// channel and send on none; needs --record.
    #[arg(long, requires = "record")]
    pub record_wire: bool,
    /// Take each agent's ranges from its own sensor on `cotrack/<run>/range/<i>` (JSON, with
    /// the credential secrets/sensor-<i>.json) instead of the target-sim, ticking on the run's
    /// clock from a start time in the deployment (as `measurement_source = "external"` in the
    /// scenario); examples/sensor.py plays a CSV of ranges into it.
    #[arg(long)]
    pub external_measurements: bool,
    #[command(flatten)]
    pub ros2: Ros2Args,
    #[command(flatten)]
    pub security: SecurityArgs,
    #[command(flatten)]
    pub hosting: HostingArgs,
}

pub fn up(args: UpArgs) -> Result<()> {
    let (plan, mut run, world) = args.scenario.one_run(&[])?;
    if args.external_measurements {
        run.config.measurement_source = cotrack_core::config::MeasurementSource::External;
    }
    let dir = args.out.clone().unwrap_or_else(|| PathBuf::from("results").join(format!("{}-up", plan.name)));
    let round_timeout_ms =
        args.round_timeout_ms.unwrap_or_else(|| cotrack_net::deployment::realtime_round_timeout_ms(run.config.dt));
    let options = UpOptions {
        dir: dir.clone(),
        port: args.port,
        round_timeout_ms,
        security: args.security.security(),
        hosting: args.hosting.hosting(),
        routers: args.routers,
        // The collector runs in the network's directory: the path as this shell means it.
        record: match &args.record {
            Some(path) => Some(std::env::current_dir().context("the current directory")?.join(path)),
            None => None,
        },
        record_wire: args.record_wire,
        ros2_domain: args.ros2.domain(),
    };
    let (state, status) = live::up(&plan.name, &run, &world, &options)?;
    let processes = if args.hosting.agents_per_process > 1 {
        let hosts = match &state {
            Running::Processes { pids, .. } => pids.iter().filter(|(name, _)| name.starts_with("agent-host-")).count(),
            Running::Compose { .. } => 0,
        };
        format!("agents in {hosts} host processes")
    } else {
        "agent processes".to_string()
    };
    let routers = state.endpoints().len();
    println!(
        "network {} is up: {} {processes}, {routers} router{} on {}, tick {}",
        state.run(),
        status.agents,
        if routers == 1 { "" } else { "s" },
        state.endpoints().join(" and "),
        status.tick
    );
    println!("  supervised: a process that crashes is restarted (logs/supervisor.log)");
    println!("  cotrack status | cotrack attack start --agents 5,17 --level high | cotrack attack stop | cotrack down");
    println!("  logs: {}", dir.join("logs").display());
    if let Some(warning) = live::behind(&status, &run.config) {
        eprintln!("warning: {warning}");
    }
    match state.credentials() {
        Some(cli) => println!(
            "  locked down{}: one credential per process in {} (the CLI's: {})",
            if args.security.tls { ", mutual TLS" } else { "" },
            dir.join(cotrack_runtime::secrets::SECRETS).display(),
            cli.display()
        ),
        None => println!("  OPEN: no credentials, no access control"),
    }
    Ok(())
}

#[derive(Args)]
pub struct StatusArgs {
    #[command(flatten)]
    pub target: Target,
    /// Print the status as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn status(args: StatusArgs) -> Result<()> {
    let target = args.target.resolve()?;
    let status = cotrack_net::runtime()?.block_on(client::query_status(&target))?;
    // What this machine's supervisor restarted (a network of `cotrack up` only).
    let restarts = match Running::load() {
        Ok(Running::Processes { dir, run, .. }) if run == status.run => {
            Some(cotrack_runtime::supervisor::restarts(&dir))
        }
        _ => None,
    };
    if args.json {
        let mut value = serde_json::to_value(&status)?;
        if let Some(restarts) = &restarts {
            value["restarts"] = serde_json::to_value(restarts)?;
        }
        println!("{}", serde_json::to_string(&value)?);
        return Ok(());
    }
    println!("run {} ({}), tick {}", status.run, status.mode, status.tick);
    println!("alive:    {} of {} agents {:?}", status.alive.len(), status.agents, status.alive);
    println!("flagged:  {}", since(&status.flagged, &status.flagged_since));
    println!("attacked: {} (ground truth, from the attacker's log)", since(&status.attacked, &status.attacked_since));
    println!("suspected: {} (by a neighbour, in its latest report)", since(&status.suspected, &status.suspected_since));
    if !status.byzantine.is_empty() {
        println!(
            "compromised: {} (ground truth, from their own reports)",
            since(&status.byzantine, &status.byzantine_since)
        );
    }
    if !status.ground_truth {
        println!("no ground truth: the ranges come from sensors outside the project, so no error or MSEE can be known; the estimates, flags and suspicion above are the agents' own");
    }
    match status.running_msee_pos {
        _ if !status.ground_truth => {}
        Some(m) => println!("running average position MSEE: {m:.4} m²"),
        None => println!("running average position MSEE: -"),
    }
    match status.recent_msee_pos {
        _ if !status.ground_truth => {}
        Some(m) => println!(
            "position MSEE of the last {} ticks (honest agents): {m:.4} m²",
            cotrack_runtime::collector::RECENT_TICKS
        ),
        None => {
            println!("position MSEE of the last {} ticks (honest agents): -", cotrack_runtime::collector::RECENT_TICKS)
        }
    }
    println!("dropped messages: {}", status.dropped_messages);
    if status.ticks_unmeasured > 0 {
        println!(
            "ticks without the agent's own range: {} (over every agent; each predicted and went on with its neighbours)",
            status.ticks_unmeasured
        );
    }
    let behind = status.network_tick.saturating_sub(status.tick);
    if behind > 2 {
        println!("behind: the target-sim is at tick {}, the agents' latest report is of tick {} ({behind} ticks behind: they cannot keep up with dt)", status.network_tick, status.tick);
    }
    if let Some(ms) = status.consensus_ms {
        println!("consensus: {ms:.1} ms per tick (median over agents of their latest tick)");
    }
    if !status.skipped.is_empty() {
        let list: Vec<String> = status.skipped.iter().map(|(a, n)| format!("{a}: {n}")).collect();
        println!("ticks skipped (agent: ticks): {}", list.join(", "));
    }
    match restarts.as_deref() {
        Some([]) => println!("restarts: none (the supervisor restarts a process that crashes)"),
        Some(list) => {
            let now =
                std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64());
            let named: Vec<String> = list
                .iter()
                .map(|r| {
                    let ago = r
                        .last_restart_unix_s
                        .map(|t| format!(", last {:.0} s ago", (now - t).max(0.0)))
                        .unwrap_or_default();
                    let down = if r.down { ", down now" } else { "" };
                    format!("{} {}x{ago}{down}", r.name, r.restarts)
                })
                .collect();
            println!("restarts: {} (by the supervisor; logs/supervisor.log)", named.join("; "));
        }
        None => {}
    }
    Ok(())
}

/// `[5 (since tick 27), 17]`: the agents, each with the first tick of its run where known.
fn since(agents: &[u32], first: &[(u32, u32)]) -> String {
    let named: Vec<String> = agents
        .iter()
        .map(|a| match first.iter().find(|(b, _)| b == a) {
            Some((_, tick)) => format!("{a} (since tick {tick})"),
            None => a.to_string(),
        })
        .collect();
    format!("[{}]", named.join(", "))
}

#[derive(Subcommand)]
pub enum AttackArgs {
    /// Inject false data on agents' measurement channels from the next tick on, or (with
    /// --byzantine) compromise agents: they send lies in their own messages.
    Start {
        /// Victims, e.g. 5,17 (0-based ids).
        #[arg(long, value_delimiter = ',', required_unless_present = "byzantine")]
        agents: Vec<u32>,
        /// Compromise these agents instead, e.g. 3 (they run --strategy from their next tick).
        #[arg(long, value_delimiter = ',', conflicts_with = "agents")]
        byzantine: Vec<u32>,
        /// What a compromised agent sends: offset | noise | pull | hull | equivocate.
        #[arg(long, default_value = Lie::default().strategy.name(), value_parser = crate::args::named(Strategy::NAMES, Strategy::parse))]
        strategy: Strategy,
        /// A compromised agent's lie, metres (docs/src/byzantine.md).
        #[arg(long, default_value_t = Lie::default().magnitude)]
        magnitude: f64,
        /// Ticks over which `pull` reaches its full offset.
        #[arg(long, default_value_t = Lie::default().pull_ticks)]
        pull_ticks: u32,
        /// low (3 m), medium (8 m), high (25 m), or metres.
        #[arg(long, default_value_t = default_injection().0, value_parser = parse_level)]
        level: Level,
        /// How the injection evolves: a constant bias, a ramp, random, or stealthy.
        #[arg(long, default_value = default_injection().1.name(), value_parser = crate::args::named(Shape::NAMES, Shape::parse))]
        shape: Shape,
        /// The spoofed direction x,y,z (default: a random one).
        #[arg(long, value_delimiter = ',', num_args = 3, allow_hyphen_values = true)]
        direction: Option<Vec<f64>>,
        /// Stop by itself after this many ticks.
        #[arg(long)]
        ticks: Option<u32>,
        #[command(flatten)]
        target: Target,
    },
    /// End live attacks (on these agents, or all), or the compromise of --byzantine agents.
    Stop {
        #[arg(long, value_delimiter = ',')]
        agents: Vec<u32>,
        #[arg(long, value_delimiter = ',', conflicts_with = "agents")]
        byzantine: Vec<u32>,
        #[command(flatten)]
        target: Target,
    },
}

pub fn attack(args: AttackArgs) -> Result<()> {
    let (command, target) = match args {
        AttackArgs::Start { byzantine, strategy, magnitude, pull_ticks, target, .. } if !byzantine.is_empty() => {
            let lie = Lie { strategy, magnitude, pull_ticks };
            lie.check().context("--magnitude or --pull-ticks")?;
            return compromise(target, &byzantine, ByzantineCommand::Start(lie));
        }
        AttackArgs::Stop { byzantine, target, .. } if !byzantine.is_empty() => {
            return compromise(target, &byzantine, ByzantineCommand::Stop)
        }
        AttackArgs::Start { agents, level, shape, direction, ticks, target, .. } => {
            let magnitude = level.0;
            let direction = match direction {
                Some(d) if d.len() == 3 && d.iter().any(|v| *v != 0.0) => Some([d[0], d[1], d[2]]),
                Some(_) => bail!("--direction needs three numbers x,y,z, not all zero"),
                None => None,
            };
            (AttackCommand::Start { agents: agent_ids(&agents), magnitude, shape, direction, ticks }, target)
        }
        AttackArgs::Stop { agents, target, .. } => (AttackCommand::Stop { agents: agent_ids(&agents) }, target),
    };
    let target = target.resolve()?;
    cotrack_net::runtime()?.block_on(client::send_attack(&target, &command))?;
    println!("sent to {}: {command:?}", target.run);
    Ok(())
}

fn compromise(target: Target, agents: &[u32], command: ByzantineCommand) -> Result<()> {
    let target = target.resolve()?;
    cotrack_net::runtime()?.block_on(client::send_byzantine(&target, agents, &command))?;
    println!("sent to agents {agents:?} of {}: {command:?}", target.run);
    Ok(())
}

#[derive(Args)]
pub struct DownArgs {
    #[command(flatten)]
    pub target: Target,
}

pub fn down(args: DownArgs) -> Result<()> {
    let state = Running::load().ok();
    if let (Some(Running::Compose { file, .. }), None) = (&state, &args.target.run) {
        return cotrack_compose::project::down(&cotrack_compose::project::Written::load(file)?);
    }
    let target = args.target.resolve()?;
    let ours = state.filter(|s| s.run() == target.run);
    match live::down(&target, ours.as_ref())? {
        None => println!("shutdown sent to {}", target.run),
        Some(stopped) if stopped.killed.is_empty() => {
            println!("network {} is down ({} processes stopped)", target.run, stopped.processes)
        }
        Some(stopped) => println!(
            "network {} is down; killed {} that did not stop: {:?}",
            target.run,
            stopped.killed.len(),
            stopped.killed
        ),
    }
    Ok(())
}

/// `--level`: a level's name or metres, a finite number >= 0.
fn parse_level(text: &str) -> Result<Level, String> {
    Level::parse(text).ok_or_else(|| format!("{text:?}: low | medium | high or metres, a finite number >= 0"))
}

fn agent_ids(agents: &[u32]) -> Vec<AgentId> {
    agents.iter().copied().map(AgentId).collect()
}
