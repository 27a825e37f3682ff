//! A network that keeps running: `cotrack up` starts it (realtime ticks), `cotrack status`,
//! `cotrack attack start|stop` and `cotrack down` talk to it over zenoh from another terminal;
//! `cotrack collect` (cmd/collect.rs) is the process that answers `status`.

use crate::launch;
use crate::network;
use crate::security::SecurityArgs;
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use cotrack_core::config::{Level, Shape};
use cotrack_net::access::Identity;
use cotrack_net::deployment::{Deployment, TickMode};
use cotrack_net::keys::Keys;
use cotrack_net::messages::{self, AttackCommand, Control, Status};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// What `cotrack up` leaves for the other commands.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct UpState {
    pub run: String,
    pub endpoint: String,
    pub dir: PathBuf,
    pub agents: u32,
    pub pids: Vec<(String, u32)>,
    /// A compose deployment's file (`cotrack deploy up`), which owns no PIDs of ours.
    #[serde(default)]
    pub compose: Option<PathBuf>,
    /// The CLI's credential file (a path: the state file holds no secret); `None` for `--open`.
    #[serde(default)]
    pub credentials: Option<PathBuf>,
}

/// `COTRACK_STATE`, or `cotrack-up.json` in the temporary directory.
pub fn state_path() -> PathBuf {
    std::env::var_os("COTRACK_STATE").map_or_else(|| std::env::temp_dir().join("cotrack-up.json"), PathBuf::from)
}

pub fn load_state() -> Result<UpState> {
    let path = state_path();
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("no running network: {} is missing (start one with cotrack up, or pass --run and --connect)", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{} is not a cotrack up state file", path.display()))
}

/// Which network to talk to: `--run`/`--connect`, else the one `cotrack up` started.
#[derive(Args, Clone, Debug)]
pub struct Target {
    /// The run id (default: from the state file of `cotrack up` / `cotrack deploy up`).
    #[arg(long, env = "COTRACK_RUN")]
    pub run: Option<String>,
    /// The router to connect to (default: from the state file).
    #[arg(short = 'e', long = "connect", value_name = "ENDPOINT", env = "COTRACK_CONNECT")]
    pub connect: Option<String>,
    /// The CLI's credential file of the run (default: from the state file; it is the run's
    /// secrets/cli.json).
    #[arg(long, value_name = "FILE", env = "COTRACK_CREDENTIALS")]
    pub credentials: Option<PathBuf>,
}

/// A network to talk to, resolved.
pub struct Reached {
    pub run: String,
    pub endpoint: String,
    pub credentials: Option<PathBuf>,
}

impl Target {
    pub fn resolve(&self) -> Result<Reached> {
        match (&self.run, &self.connect) {
            (Some(run), Some(endpoint)) => Ok(Reached { run: run.clone(), endpoint: endpoint.clone(), credentials: self.credentials.clone() }),
            _ => {
                let state = load_state()?;
                // The state's credential belongs to the state's run and router only.
                let same = self.run.as_ref().is_none_or(|r| *r == state.run) && self.connect.as_ref().is_none_or(|c| *c == state.endpoint);
                let credentials = self.credentials.clone().or(if same { state.credentials } else { None });
                Ok(Reached { run: self.run.clone().unwrap_or(state.run), endpoint: self.connect.clone().unwrap_or(state.endpoint), credentials })
            }
        }
    }
}

/// A live command could not get a session with the run's router (exit code 1).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct Unreachable(String);

/// A session with the router of `target`, as the CLI; a refusal says what to do about it.
pub async fn connect(target: &Reached) -> Result<zenoh::Session> {
    let mut args = cotrack_net::ZenohArgs::client_of(&target.endpoint).with_credentials(target.credentials.as_deref());
    // The router of a running network is there: a refused session need not be retried for long.
    args.cfg.push("connect/timeout_ms:{ router: -1, peer: -1, client: 3000 }".into());
    let config = args.to_config()?;
    zenoh::open(config).await.map_err(|_refused| {
        let (run, endpoint) = (&target.run, &target.endpoint);
        let why = if !listening(endpoint) {
            format!("nothing listens at {endpoint} (is run {run} up? cotrack status shows what the state file names)")
        } else {
            match &target.credentials {
                None => format!("the router at {endpoint} refused a session without credentials: run {run} is locked down; pass the CLI's credential with --credentials FILE (the run's secrets/cli.json; cotrack up and deploy up record it in the state file)"),
                Some(file) => format!("the router at {endpoint} refused the credential {} (wrong, or of another run)", file.display()),
            }
        };
        anyhow::Error::new(Unreachable(why))
    })
}

/// Whether something accepts TCP connections at a `tcp/` or `tls/` endpoint (others: assumed so).
fn listening(endpoint: &str) -> bool {
    use std::net::ToSocketAddrs;
    let Some(address) = endpoint.strip_prefix("tcp/").or_else(|| endpoint.strip_prefix("tls/")) else { return true };
    let address = address.split('#').next().unwrap_or(address);
    address.to_socket_addrs().is_ok_and(|mut all| all.any(|a| std::net::TcpStream::connect_timeout(&a, Duration::from_secs(1)).is_ok()))
}

#[derive(Args)]
pub struct UpArgs {
    #[command(flatten)]
    pub run: crate::cmd::one_run::OneRunArgs,
    /// The router's port on 127.0.0.1 (default: a free one).
    #[arg(long)]
    pub port: Option<u16>,
    /// Where the deployment and the logs go (default: results/<scenario>-up).
    #[arg(long)]
    pub dir: Option<PathBuf>,
    #[arg(long, default_value_t = 200)]
    pub round_timeout_ms: u64,
    #[command(flatten)]
    pub security: SecurityArgs,
}

pub fn up(args: UpArgs) -> Result<()> {
    if let Ok(state) = load_state() {
        if state.pids.iter().any(|(_, pid)| launch::alive(*pid)) {
            bail!("a network is already up (run {}); cotrack down first, or set COTRACK_STATE for another", state.run);
        }
    }
    let (plan, run, world) = args.run.resolve(&[])?;
    let algorithm = run.algorithm;
    let run_id = format!("{}-up-{}", plan.name.replace(|c: char| !c.is_ascii_alphanumeric(), "-"), std::process::id());
    let deployment = Deployment::of_world(&run_id, algorithm.name(), TickMode::Realtime, None, args.round_timeout_ms, &run.config, &world)?;
    let dir = args.dir.clone().unwrap_or_else(|| PathBuf::from("results").join(format!("{}-up", plan.name)));
    let net = network::start(&dir, &deployment, true, args.port, true, args.security.security(), &[])?;
    let endpoint = net.endpoint.clone();
    let credentials = net.locked.as_ref().map(|l| l.credential(Identity::Cli));
    let state = UpState { run: run_id.clone(), endpoint: endpoint.clone(), dir: dir.clone(), agents: deployment.agents(), pids: net.launcher.pids(), compose: None, credentials: credentials.clone() };
    std::fs::write(state_path(), serde_json::to_string_pretty(&state)?)?;
    let target = Reached { run: run_id.clone(), endpoint: endpoint.clone(), credentials };
    // Wait for the first ticks, so that `up` returning means the network runs.
    let runtime = cotrack_net::runtime()?;
    let ticking = runtime.block_on(async {
        let deadline = Instant::now() + Duration::from_secs(60);
        while Instant::now() < deadline {
            if let Ok(status) = query_status(&target).await {
                if status.tick >= 1 {
                    return Ok(status);
                }
            }
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
        bail!("the network did not start ticking within 60 s; see {}", dir.join("logs").display())
    });
    match ticking {
        Ok(status) => {
            net.launcher.detach();
            println!("network {run_id} is up: {} agent processes on {endpoint}, tick {}", status.agents, status.tick);
            println!("  cotrack status | cotrack attack start --agents 5,17 --level high | cotrack attack stop | cotrack down");
            println!("  logs: {}", dir.join("logs").display());
            match &target.credentials {
                Some(cli) => println!("  locked down{}: one credential per process in {} (the CLI's: {})", if args.security.tls { ", mutual TLS" } else { "" }, dir.join(crate::secrets::SECRETS).display(), cli.display()),
                None => println!("  OPEN: no credentials, no access control"),
            }
            Ok(())
        }
        Err(e) => {
            drop(net);
            let _ = std::fs::remove_file(state_path());
            crate::secrets::RunSecrets::of(&dir, false).remove();
            Err(e)
        }
    }
}

pub async fn query_status(target: &Reached) -> Result<Status> {
    let run = target.run.as_str();
    let keys = Keys::new(run).map_err(anyhow::Error::msg)?;
    let session = connect(target).await?;
    let replies = session.get(keys.status()).timeout(Duration::from_secs(2)).await.map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut status = None;
    while let Ok(reply) = replies.recv_async().await {
        if let Ok(sample) = reply.result() {
            status = Some(messages::decode::<Status>(run, &sample.payload().to_bytes())?);
        }
    }
    let _ = session.close().await;
    status.with_context(|| format!("no collector of run {run} answered on {} (is its collector up? a credential other than the CLI's may not ask)", target.endpoint))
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
    let status = cotrack_net::runtime()?.block_on(query_status(&target))?;
    if args.json {
        println!("{}", serde_json::to_string(&status)?);
        return Ok(());
    }
    println!("run {} ({}), tick {}", status.run, status.mode, status.tick);
    println!("alive:    {} of {} agents {:?}", status.alive.len(), status.agents, status.alive);
    println!("flagged:  {:?}", status.flagged);
    println!("attacked: {:?} (ground truth, from the attacker's log)", status.attacked);
    match status.running_msee_pos {
        Some(m) => println!("running average position MSEE: {m:.4} m²"),
        None => println!("running average position MSEE: -"),
    }
    println!("dropped messages: {}", status.dropped_messages);
    Ok(())
}

#[derive(Subcommand)]
pub enum AttackArgs {
    /// Inject false data on agents' measurement channels from the next tick on.
    Start {
        /// Victims, e.g. 5,17 (0-based ids).
        #[arg(long, value_delimiter = ',', required = true)]
        agents: Vec<u32>,
        /// low (3 m), medium (8 m), high (25 m), or metres.
        #[arg(long, default_value = "high")]
        level: String,
        #[arg(long, default_value = "bias", value_parser = |s: &str| Shape::parse(s).ok_or_else(|| format!("expected bias | ramp | random, found {s}")))]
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
    /// End live attacks (on these agents, or all).
    Stop {
        #[arg(long, value_delimiter = ',')]
        agents: Vec<u32>,
        #[command(flatten)]
        target: Target,
    },
}

pub fn attack(args: AttackArgs) -> Result<()> {
    let (command, target) = match args {
        AttackArgs::Start { agents, level, shape, direction, ticks, target } => {
            let magnitude = Level::parse(&level).with_context(|| format!("--level {level}: low | medium | high or metres"))?.0;
            let direction = match direction {
                Some(d) if d.len() == 3 && d.iter().any(|v| *v != 0.0) => Some([d[0], d[1], d[2]]),
                Some(_) => bail!("--direction needs three numbers x,y,z, not all zero"),
                None => None,
            };
            (AttackCommand::Start { agents, magnitude, shape, direction, ticks }, target)
        }
        AttackArgs::Stop { agents, target } => (AttackCommand::Stop { agents }, target),
    };
    let target = target.resolve()?;
    let run = target.run.clone();
    cotrack_net::runtime()?.block_on(async {
        let keys = Keys::new(&run).map_err(anyhow::Error::msg)?;
        let session = connect(&target).await?;
        session.put(keys.attack_control(), messages::encode(&run, &command)).await.map_err(|e| anyhow::anyhow!("{e}"))?;
        // Let the put leave before the session closes.
        tokio::time::sleep(Duration::from_millis(100)).await;
        let _ = session.close().await;
        println!("sent to {run}: {command:?}");
        Ok(())
    })
}

#[derive(Args)]
pub struct DownArgs {
    #[command(flatten)]
    pub target: Target,
}

pub fn down(args: DownArgs) -> Result<()> {
    let state = load_state().ok();
    if let Some(file) = state.as_ref().and_then(|s| s.compose.clone()).filter(|_| args.target.run.is_none()) {
        return crate::cmd::deploy::down(&crate::cmd::deploy::Written::load(&file)?);
    }
    let target = args.target.resolve()?;
    let run = target.run.clone();
    let sent = cotrack_net::runtime()?.block_on(async {
        let keys = Keys::new(&run).map_err(anyhow::Error::msg)?;
        let session = connect(&target).await?;
        session.put(keys.control(), messages::encode(&run, &Control::Shutdown)).await.map_err(|e| anyhow::anyhow!("{e}"))?;
        tokio::time::sleep(Duration::from_millis(200)).await;
        let _ = session.close().await;
        anyhow::Ok(())
    });
    if let Err(e) = &sent {
        eprintln!("could not send the shutdown over zenoh ({e:#}); stopping by PID");
    }
    let Some(state) = state.filter(|s| s.run == run) else {
        println!("shutdown sent to {run}");
        return Ok(());
    };
    // Everything but the router exits on the shutdown message; the router gets SIGTERM.
    let deadline = Instant::now() + Duration::from_secs(5);
    while Instant::now() < deadline && state.pids.iter().any(|(name, pid)| name != "router" && launch::alive(*pid)) {
        std::thread::sleep(Duration::from_millis(50));
    }
    for (name, pid) in &state.pids {
        if name == "router" {
            launch::terminate(*pid);
        }
    }
    std::thread::sleep(Duration::from_millis(300));
    let mut killed = Vec::new();
    for (name, pid) in &state.pids {
        if launch::alive(*pid) {
            launch::kill(*pid);
            killed.push(name.clone());
        }
    }
    let _ = std::fs::remove_file(state_path());
    crate::secrets::RunSecrets::of(&state.dir, false).remove();
    if killed.is_empty() {
        println!("network {run} is down ({} processes stopped)", state.pids.len());
    } else {
        println!("network {run} is down; killed {} that did not stop: {killed:?}", killed.len());
    }
    Ok(())
}
