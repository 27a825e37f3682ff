//! `cotrack deploy`: a scenario as containers. `compose` writes a directory (compose.yaml,
//! deployment.json, zenoh.json5, router.json5, results.json, secrets/, results/); `up`, `down`,
//! `logs` and `status` wrap the compose tool on it (cotrack-compose does the work); `swarm`
//! writes the same as a stack (stack.yaml) that they drive with `docker stack`, and `k8s` as
//! Kubernetes manifests for kubectl.

use crate::args::ScenarioArgs;
use anyhow::{bail, Result};
use clap::{Args, Subcommand};
use cotrack_compose::project::{self, ComposeOptions, Written};
use cotrack_compose::sensor_start::SensorStart;
use cotrack_compose::spec;
use cotrack_core::config::MeasurementSource;
use cotrack_experiment::keys::Assignment;
use cotrack_net::deployment::TickMode;
use cotrack_runtime::client::{self, RunAddress};
use std::path::PathBuf;

#[derive(Subcommand)]
#[allow(clippy::large_enum_variant, reason = "parsed once per command line")]
pub enum DeployArgs {
    /// Write a compose deployment of a scenario: one container per agent and per process.
    Compose(ComposeArgs),
    /// Write the same deployment as a Docker Swarm stack (stack.yaml): an overlay network,
    /// credentials as swarm secrets, restart policies, agents spread over node groups.
    Swarm(SwarmArgs),
    /// Write the same deployment as Kubernetes manifests with a kustomization (kubectl apply
    /// -k DIR): a namespace, network policies, the router as a service, every other process a
    /// job, each credential a secret generated from its file.
    K8s(SwarmArgs),
    /// Start a compose deployment (docker compose up -d) or a stack (docker stack deploy); then
    /// status, attack, logs, down.
    Up(UpArgs),
    /// Stop a compose deployment or a stack and remove its containers and network.
    Down(FileArg),
    /// The containers' logs.
    Logs(LogsArgs),
    /// The containers (docker compose ps, docker stack ps) and the run's status.
    Status(FileArg),
}

#[derive(Args)]
pub struct ComposeArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Number of agents (sets the scenario key `agents`).
    #[arg(long)]
    pub agents: Option<u32>,
    /// The deployment's directory: compose.yaml and the other files go there
    /// (default: deployments/<scenario>-<N>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// lockstep: the scenario's ticks, then results and exit; realtime: a tick every dt
    /// [default: lockstep; realtime with external measurements].
    #[arg(long, value_enum)]
    pub mode: Option<TickMode>,
    /// realtime only: stop after this many ticks (default: run until `cotrack deploy down`).
    #[arg(long)]
    pub ticks: Option<u32>,
    /// The run id (default: <scenario>-<N>); the compose project is cotrack-<run>.
    #[arg(long = "run", value_name = "RUN")]
    pub run_id: Option<String>,
    /// The cotrack image (deploy/build-image.sh builds cotrack:local offline).
    #[arg(long, default_value = "cotrack:local")]
    pub image: String,
    /// How many routers, meshed with each other (services router-0, router-1, ...): every
    /// container fails over to another when its router dies, and the restart policy brings
    /// the dead one back.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=8))]
    pub routers: u32,
    /// Router 0's port on the host (see --bind), for `cotrack status|attack` from the host;
    /// router k's is the k-th after it.
    #[arg(long, default_value_t = spec::ROUTER_PORT)]
    pub port: u16,
    /// The host address the router's port is published on: 0.0.0.0 lets agents and routers
    /// on other hosts connect (docs/src/deployment.md, several hosts).
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: String,
    /// Do not publish the router on the host (use `docker compose exec collector cotrack ...`).
    #[arg(long, conflicts_with = "bind")]
    pub no_port: bool,
    /// A router on another host for this deployment's routers to connect to (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub peer_router: Vec<String>,
    /// How long a consensus stage waits for a live neighbour that stays silent [default: 2000
    /// in lockstep, far above a round's milliseconds, so that a loaded machine never closes a
    /// stage early and changes the numbers; two ticks, 2 dt, in realtime].
    #[arg(long)]
    pub round_timeout_ms: Option<u64>,
    /// zenoh's lease: how soon a silent process (killed, cut off) counts as gone.
    #[arg(long, default_value_t = 3000)]
    pub lease_ms: u64,
    /// Mutual TLS between every container and the router, with a private CA made for this
    /// deployment. The default when the router is reachable beyond loopback (--bind other than
    /// 127.0.0.1, or --peer-router).
    #[arg(long, conflicts_with_all = ["open", "insecure"])]
    pub tls: bool,
    /// Plaintext (still with passwords and access control) although the router is reachable
    /// beyond loopback (not with --peer-router: routers connect to each other over TLS).
    #[arg(long, conflicts_with = "open")]
    pub insecure: bool,
    /// No authentication, no access control, no TLS: for debugging only.
    #[arg(long)]
    pub open: bool,
    /// Another name (DNS name or IP address) the router's certificate is valid for: the
    /// address other hosts reach it at, e.g. 10.0.0.1 (repeatable).
    #[arg(long = "tls-name", value_name = "NAME")]
    pub tls_names: Vec<String>,
    /// Keep the credentials already in the directory (the same run written again, e.g. with
    /// --peer-router on a second host) instead of making fresh ones.
    #[arg(long)]
    pub keep_credentials: bool,
    /// The collector records every tick to results/recording.mcap as its telemetry goes out
    /// (compose and swarm).
    #[arg(long)]
    pub record: bool,
    /// And every message of the run's keys, raw, read by the collector through the run's
    /// recorder (an identity of its own that may read every channel and send on none).
    #[arg(long, requires = "record")]
    pub record_wire: bool,
    #[command(flatten)]
    pub ros2: crate::args::Ros2Args,
    #[command(flatten)]
    pub hosting: crate::args::HostingArgs,
    /// Take each agent's ranges from its own sensor on `cotrack/<run>/range/<i>` (JSON, with
    /// the credential secrets/sensor-<i>.json) instead of a target-sim container, ticking on the
    /// run's clock (as `measurement_source = "external"` in the scenario); realtime only, no
    /// ground truth (docs: "Real sensors").
    #[arg(long)]
    pub external_measurements: bool,
    /// With external measurements, when tick 1 begins: up+S, S seconds after `deploy up` starts
    /// the deployment (set again at each start); or a Unix time in seconds, the same for every
    /// host of a deployment spread over several, and needed by Kubernetes [default: up+20].
    #[arg(long, value_name = "up+S|UNIX_TIME")]
    pub sensor_start: Option<SensorStart>,
}

#[derive(Args)]
pub struct SwarmArgs {
    #[command(flatten)]
    pub compose: ComposeArgs,
    /// Spread the agents' containers over this many node groups, graph neighbours together:
    /// group g runs only on nodes labelled cotrack-group-<g>=true (swarm: docker node update
    /// --label-add cotrack-group-0=true NODE; Kubernetes: kubectl label node NODE
    /// cotrack-group-0=true; one node may carry several groups). Default: no constraint, the
    /// scheduler spreads them.
    #[arg(long, value_name = "M")]
    pub node_groups: Option<u32>,
}

#[derive(Args)]
pub struct FileArg {
    /// The deployment's compose.yaml or its directory (default: the one `deploy up` started).
    pub compose: Option<PathBuf>,
}

#[derive(Args)]
pub struct UpArgs {
    #[command(flatten)]
    pub file: FileArg,
    /// Only these services, e.g. router,agent-4,agent-5 on a second host (default: all).
    #[arg(long, value_delimiter = ',')]
    pub services: Vec<String>,
}

#[derive(Args)]
pub struct LogsArgs {
    #[command(flatten)]
    pub file: FileArg,
    /// Only these services (e.g. agent-3 target-sim).
    #[arg(long, value_delimiter = ',')]
    pub services: Vec<String>,
    #[arg(long, short)]
    pub follow: bool,
    /// Lines from the end of each log.
    #[arg(long)]
    pub tail: Option<u32>,
}

pub fn run(args: DeployArgs) -> Result<()> {
    match args {
        DeployArgs::Compose(a) => write(a, project::Target::Compose),
        DeployArgs::Swarm(a) => {
            if a.compose.bind != "127.0.0.1" {
                bail!("--bind is for compose: a swarm publishes the router's port on every address of the manager it runs on (--no-port not to publish it)");
            }
            if a.node_groups == Some(0) {
                bail!("--node-groups 0: give at least 1 (or leave it out: swarm's scheduler places the agents)");
            }
            write(a.compose, project::Target::Swarm { node_groups: a.node_groups.unwrap_or(0) })
        }
        DeployArgs::K8s(a) => {
            if a.compose.record {
                bail!("--record is for compose and swarm: a Kubernetes deployment's results volume is read through its results-reader pod, which a live recording does not fit yet");
            }
            if a.compose.bind != "127.0.0.1" || a.compose.no_port || !a.compose.peer_router.is_empty() {
                bail!("--bind, --no-port and --peer-router are for compose and swarm: in Kubernetes the router is a cluster service (kubectl port-forward reaches it)");
            }
            if a.node_groups == Some(0) {
                bail!("--node-groups 0: give at least 1 (or leave it out: the scheduler places the agents)");
            }
            write(a.compose, project::Target::Kubernetes { node_groups: a.node_groups.unwrap_or(0) })
        }
        DeployArgs::Up(a) => project::up(&Written::find(a.file.compose.as_deref())?, &a.services),
        DeployArgs::Down(f) => project::down(&Written::find(f.compose.as_deref())?),
        DeployArgs::Logs(a) => {
            let w = Written::find(a.file.compose.as_deref())?;
            w.logs(a.follow, a.tail, &a.services)
        }
        DeployArgs::Status(f) => {
            let w = Written::find(f.compose.as_deref())?;
            w.ps()?;
            let endpoints = w.endpoints();
            let status = if !endpoints.is_empty() {
                let target = RunAddress { run: w.run.clone(), endpoints, credentials: w.credentials() };
                cotrack_net::runtime()?.block_on(client::query_status(&target)).map(|s| {
                    println!(
                        "run {} ({}), tick {}; alive {:?}; flagged {:?}; attacked {:?}",
                        s.run, s.mode, s.tick, s.alive, s.flagged, s.attacked
                    );
                })
            } else if w.swarm {
                Err(anyhow::anyhow!("the stack publishes no port (written with --no-port): its status is in docker service logs {}_collector", w.project))
            } else {
                w.compose(&["run".into(), "--rm".into(), "-T".into(), "cli".into(), "status".into()])
            };
            let summary = w.dir.join("results").join("summary.json");
            match status {
                Err(_) if summary.is_file() => {
                    println!(
                        "the run is over: results in {}",
                        summary.parent().map_or_else(String::new, |p| p.display().to_string())
                    );
                    Ok(())
                }
                other => other,
            }
        }
    }
}

fn write(args: ComposeArgs, target: project::Target) -> Result<()> {
    let agents: Vec<Assignment> =
        args.agents.iter().map(|n| Assignment { key: "agents".into(), value: (*n).into() }).collect();
    // Refuse contradictory security flags before anything is resolved or written.
    if let Some(out) =
        args.out.as_deref().filter(|o| o.extension().is_some_and(|e| e == "yaml" || e == "yml" || e == "json"))
    {
        bail!(
            "--out {}: --out is the deployment's directory (compose.yaml goes inside it): --out {}",
            out.display(),
            out.parent().map_or_else(|| ".".to_string(), |p| p.display().to_string())
        );
    }
    let mut options = ComposeOptions {
        dir: args.out.clone(),
        mode: args.mode.unwrap_or(TickMode::Lockstep),
        ticks: args.ticks,
        run_id: args.run_id.clone(),
        image: args.image.clone(),
        routers: args.routers,
        port: args.port,
        bind: args.bind.clone(),
        no_port: args.no_port,
        peer_routers: args.peer_router.clone(),
        round_timeout_ms: args.round_timeout_ms,
        lease_ms: args.lease_ms,
        tls: args.tls,
        insecure: args.insecure,
        open: args.open,
        tls_names: args.tls_names.clone(),
        keep_credentials: args.keep_credentials,
        agents_per_process: args.hosting.agents_per_process,
        placement: args.hosting.placement,
        target,
        record: args.record,
        record_wire: args.record_wire,
        ros2_domain: args.ros2.domain(),
        sensor_start: args.sensor_start.unwrap_or_default(),
    };
    options.security()?;
    let (plan, mut run, world) = args.scenario.one_run(&agents)?;
    if args.external_measurements {
        run.config.measurement_source = MeasurementSource::External;
    }
    let external = run.config.measurement_source == MeasurementSource::External;
    if args.sensor_start.is_some() && !external {
        bail!("--sensor-start is for a run fed by sensors: add --external-measurements (or set measurement_source = \"external\")");
    }
    if external && args.mode.is_none() {
        options.mode = TickMode::Realtime;
    }
    let report = project::write(&plan, &run, &world, &options)?;
    println!("{}", report.summary);
    match report.written {
        Some(w) => println!(
            "  cotrack deploy up {}    (image {}: deploy/build-image.sh builds it offline{})",
            w.file.display(),
            args.image,
            if w.swarm { ", on every node" } else { "" }
        ),
        None => {
            let dir = args.out.clone().unwrap_or_default();
            let dir = if dir.as_os_str().is_empty() { "DIR".to_string() } else { dir.display().to_string() };
            println!(
                "  kubectl apply -k {dir}    (image {} on every node, or in a registry the cluster reaches: --image)",
                args.image
            );
            println!(
                "  results: kubectl apply -f {dir}/{} && kubectl cp <namespace>/results-reader:{} ./results",
                cotrack_compose::k8s::RESULTS_READER,
                spec::RESULTS
            );
        }
    }
    Ok(())
}
