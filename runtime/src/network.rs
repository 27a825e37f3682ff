//! One distributed network on loopback: its routers (meshed, when more than one), the
//! target-sim, the attacker and one process per agent or per group of agents (agent hosts,
//! [`Hosting`]), and for `cotrack up` a collector, all clients of the routers: each tries them
//! in order and goes to another when its router dies. Locked down unless asked otherwise: each
//! process gets its own credential file, the routers the dictionary and the access control
//! (`security.rs`).
//!
//! [`plan`] writes what the processes read and says how to start each ([`ProcessSpec`]);
//! [`start`] starts them with a [`Launcher`]; the supervisor of `cotrack up` starts the same
//! plan and restarts what dies.

use crate::launch::{self, Launcher};
use crate::security::{self, Locked, Security};
use anyhow::{Context, Result};
use cotrack_core::placement::{self, Placement};
use cotrack_net::access::Identity;
use cotrack_net::agent_ids::AgentIds;
use cotrack_net::deployment::Deployment;
use cotrack_net::ZenohArgs;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Duration;

pub struct Network {
    pub launcher: Launcher,
    /// The routers' client endpoints, in the order every client tries them.
    pub endpoints: Vec<String>,
    pub deployment_path: PathBuf,
    /// The run's credentials; `None` for an open run.
    pub locked: Option<Locked>,
}

impl Network {
    /// Client flags for the routers of this run, as `identity`.
    pub fn client(&self, identity: Identity) -> ZenohArgs {
        client_of(&self.endpoints, self.locked.as_ref(), identity)
    }
}

/// How the agents are spread over processes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Hosting {
    /// Agents per process (1: one process per agent, the default).
    pub per_process: u32,
    pub placement: Placement,
}

impl Default for Hosting {
    fn default() -> Hosting {
        Hosting { per_process: 1, placement: Placement::Graph }
    }
}

impl Hosting {
    /// The processes' agents, by the placement on the deployment's graph.
    pub fn groups(self, deployment: &Deployment) -> Result<Vec<Vec<u32>>> {
        Ok(placement::place(&deployment.graph()?, self.per_process.max(1) as usize, self.placement))
    }
}

/// How a network is started.
#[derive(Clone, Copy, Debug)]
pub struct StartOptions<'a> {
    /// Children get their own process group and outlive the launcher (`cotrack up`).
    pub detached: bool,
    /// Router 0's port on 127.0.0.1, router k's the k-th after it (`None`: free ones).
    pub port: Option<u16>,
    /// A collector process of its own (`cotrack up`; `cotrack run` collects in the CLI).
    pub collector_process: bool,
    pub security: Security,
    /// Identities besides the run's processes and the CLI that may use the routers (a probe).
    pub extra: &'a [Identity],
    pub hosting: Hosting,
    /// How many routers, meshed with each other.
    pub routers: u32,
    /// zenoh's lease and reconnection settings for every process (`cotrack_net::settings`);
    /// `None`: zenoh's defaults.
    pub lease_ms: Option<u64>,
    /// The collector process records every tick to this MCAP file (`cotrack up --record`).
    pub record: Option<&'a Path>,
    /// The collector process also records the wire, as the run's recorder (`--record-wire`;
    /// the recorder must then be among `extra`).
    pub record_wire: bool,
}

/// One process of a network: how to start it (again).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ProcessSpec {
    pub name: String,
    pub program: PathBuf,
    pub args: Vec<String>,
    /// A router's client port: what it listens on before the others start.
    pub listens_on: Option<u16>,
}

impl ProcessSpec {
    pub fn is_router(&self) -> bool {
        self.listens_on.is_some()
    }
}

/// What [`plan`] wrote and how to start the processes, routers first.
#[derive(Clone, Debug)]
pub struct NetworkPlan {
    pub processes: Vec<ProcessSpec>,
    pub endpoints: Vec<String>,
    pub deployment_path: PathBuf,
    pub locked: Option<Locked>,
}

/// The name router `k`'s process is launched and recorded under.
pub fn router_name(k: u32) -> String {
    format!("{}-{k}", launch::ROUTER)
}

pub fn client_of(endpoints: &[String], locked: Option<&Locked>, identity: Identity) -> ZenohArgs {
    ZenohArgs::client_of_any(endpoints).with_credentials(locked.map(|l| l.credential(identity)).as_deref())
}

/// Writes the deployment, the zenoh settings and (locked down) the secrets to `dir`, and says
/// how to start every process of the network.
pub fn plan(dir: &Path, deployment: &Deployment, options: &StartOptions) -> Result<NetworkPlan> {
    let routers = options.routers.max(1);
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let deployment_path = dir.join("deployment.json");
    deployment.save(&deployment_path)?;
    let locked = security::prepare(dir, deployment, options.security, options.extra, routers, options.lease_ms)?;
    let settings = match options.lease_ms {
        Some(lease) => {
            let path = dir.join("zenoh.json5");
            std::fs::write(&path, cotrack_net::settings::zenoh_config(lease)?)
                .with_context(|| format!("cannot write {}", path.display()))?;
            Some(path)
        }
        None => None,
    };
    let port_of = |k: u32| -> Result<u16> {
        match options.port {
            Some(p) => u16::try_from(u32::from(p) + k).context("--port: the routers' ports must stay below 65536"),
            None => launch::free_port(),
        }
    };
    let ports: Vec<u16> = (0..routers).map(port_of).collect::<Result<_>>()?;
    let scheme = options.security.scheme();
    let endpoints: Vec<String> = ports.iter().map(|p| format!("{scheme}/127.0.0.1:{p}")).collect();
    options.security.warn_if_open(&endpoints.join(", "));
    // Routers mesh over mutual TLS when locked down (they know each other by certificate only).
    let mesh_scheme = if options.security == Security::Open { "tcp" } else { "tls" };
    let mesh: Vec<String> = if routers > 1 {
        (0..routers)
            .map(|_| launch::free_port().map(|p| format!("{mesh_scheme}/127.0.0.1:{p}")))
            .collect::<Result<_>>()?
    } else {
        Vec::new()
    };
    let cotrack = launch::binary("cotrack")?;
    let mut processes = Vec::new();
    for k in 0..routers {
        let mut args = vec!["router".to_string(), "--listen".into(), endpoints[k as usize].clone()];
        if let Some(own) = mesh.get(k as usize) {
            args.extend(["--listen".into(), own.clone()]);
            // Each dials those before it: one link per pair, re-dialled by whichever of the two
            // comes back from a restart or finds the other gone.
            for earlier in &mesh[..k as usize] {
                args.extend(["--connect".into(), earlier.clone()]);
            }
        }
        match (&locked, &settings) {
            (Some(l), _) => args.extend(["--config".into(), l.router_config.display().to_string()]),
            (None, Some(s)) => args.extend(["--config".into(), s.display().to_string()]),
            (None, None) => {}
        }
        if let Some(l) = &locked {
            args.extend(["--credentials".into(), l.credential(Identity::Router(k)).display().to_string()]);
        }
        processes.push(ProcessSpec {
            name: router_name(k),
            program: cotrack.clone(),
            args,
            listens_on: Some(ports[k as usize]),
        });
    }
    let client_flags = |credentials: Option<&Path>| -> Vec<String> {
        let mut flags = ZenohArgs::client_of_any(&endpoints).with_credentials(credentials);
        flags.config = settings.as_ref().map(|s| s.display().to_string());
        flags.to_args()
    };
    let with = |identity: Identity, extra: &[String]| -> Vec<String> {
        let mut args = vec!["--deployment".to_string(), deployment_path.display().to_string()];
        args.extend_from_slice(extra);
        args.extend(client_flags(locked.as_ref().map(|l| l.credential(identity)).as_deref()));
        args
    };
    let spec = |name: &str, program: PathBuf, args: Vec<String>| ProcessSpec {
        name: name.to_string(),
        program,
        args,
        listens_on: None,
    };
    processes.push(spec("attacker", launch::binary("cotrack-attacker")?, with(Identity::Attacker, &[])));
    // With external measurements the sensors measure and the clock ticks: no target-sim.
    if deployment.sensor_clock().is_none() {
        processes.push(spec("target-sim", launch::binary("cotrack-target-sim")?, with(Identity::TargetSim, &[])));
    }
    let agent = launch::binary("cotrack-agent")?;
    if options.hosting.per_process <= 1 {
        for i in 0..deployment.agents() {
            processes.push(spec(
                &format!("agent-{i}"),
                agent.clone(),
                with(Identity::Agent(i), &["--id".into(), i.to_string()]),
            ));
        }
    } else {
        let groups = options.hosting.groups(deployment)?;
        for (h, group) in groups.iter().enumerate() {
            let ids = AgentIds::new(group.clone()).context("placing the agents")?;
            let mut args = vec![
                "--deployment".to_string(),
                deployment_path.display().to_string(),
                "--ids".into(),
                ids.to_string(),
            ];
            // A host's agents each prove their own identity: it gets their directory.
            args.extend(client_flags(locked.as_ref().map(|l| l.secrets.dir.as_path())));
            processes.push(spec(&format!("agent-host-{h}"), agent.clone(), args));
        }
        let cut = placement::cut_edges(&deployment.graph()?, &groups);
        let hosting = options.hosting;
        tracing::info!(
            hosts = groups.len(),
            per_process = hosting.per_process,
            placement = hosting.placement.name(),
            cut,
            "agents placed in host processes"
        );
        std::fs::write(
            dir.join("placement.json"),
            serde_json::to_string_pretty(
                &serde_json::json!({ "placement": hosting.placement, "per_process": hosting.per_process, "hosts": groups, "edges_across_processes": cut }),
            )?,
        )?;
    }
    if options.collector_process {
        let mut args = vec!["collect".to_string()];
        if let Some(path) = &options.record {
            args.extend(["--record".to_string(), path.display().to_string()]);
        }
        if options.record_wire {
            args.push("--record-wire".into());
            if let Some(l) = &locked {
                args.extend(["--recorder-credentials".into(), l.credential(Identity::Recorder).display().to_string()]);
            }
        }
        args.extend(with(Identity::Collector, &[]));
        processes.push(spec("collector", cotrack.clone(), args));
    }
    Ok(NetworkPlan { processes, endpoints, deployment_path, locked })
}

/// Starts `spec` with `launcher`; a router is waited for until it listens.
pub fn launch_one(launcher: &mut Launcher, spec: &ProcessSpec) -> Result<u32> {
    let pid = launcher.spawn(&spec.name, &spec.program, &spec.args)?;
    if let Some(port) = spec.listens_on {
        launch::wait_for_port(port, Duration::from_secs(10)).with_context(|| format!("{} did not start", spec.name))?;
    }
    Ok(pid)
}

/// Writes `dir/processes.json`: every process's name and PID now.
pub fn record_pids(dir: &Path, pids: &[(String, u32)]) -> Result<()> {
    let list: Vec<serde_json::Value> =
        pids.iter().map(|(name, pid)| serde_json::json!({"name": name, "pid": pid})).collect();
    let path = dir.join("processes.json");
    // Written whole and renamed: a reader never sees half a list.
    let partial = dir.join("processes.json.partial");
    std::fs::write(&partial, serde_json::to_string_pretty(&list)?)
        .with_context(|| format!("cannot write {}", partial.display()))?;
    std::fs::rename(&partial, &path).with_context(|| format!("cannot write {}", path.display()))
}

/// Writes `dir/endpoint`: the routers' endpoints, one a line, no trailing newline (a single
/// router's file is just its endpoint), once they listen.
pub fn record_endpoints(dir: &Path, endpoints: &[String]) -> Result<()> {
    let path = dir.join("endpoint");
    std::fs::write(&path, endpoints.join("\n")).with_context(|| format!("cannot write {}", path.display()))
}

/// Plans the network of `deployment` in `dir` and starts every process of it.
pub fn start(dir: &Path, deployment: &Deployment, options: &StartOptions) -> Result<Network> {
    let routers = start_routers(dir, deployment, options)?;
    start_clients(dir, routers)
}

/// A network whose routers listen and whose clients have not started.
pub struct RoutersUp {
    launcher: Launcher,
    plan: NetworkPlan,
}

impl RoutersUp {
    /// Client flags for the routers of this run, as `identity`.
    pub fn client(&self, identity: Identity) -> ZenohArgs {
        client_of(&self.plan.endpoints, self.plan.locked.as_ref(), identity)
    }
}

/// Plans the network and starts its routers: once they all listen, their endpoints are
/// recorded for the clients.
pub fn start_routers(dir: &Path, deployment: &Deployment, options: &StartOptions) -> Result<RoutersUp> {
    let mut launcher = Launcher::new(&dir.join("logs"), options.detached)?;
    let plan = plan(dir, deployment, options)?;
    for spec in plan.processes.iter().filter(|s| s.is_router()) {
        launch_one(&mut launcher, spec)?;
    }
    record_endpoints(dir, &plan.endpoints)?;
    Ok(RoutersUp { launcher, plan })
}

/// Starts every client process of a network whose routers are up.
pub fn start_clients(dir: &Path, up: RoutersUp) -> Result<Network> {
    let RoutersUp { mut launcher, plan } = up;
    for spec in plan.processes.iter().filter(|s| !s.is_router()) {
        launch_one(&mut launcher, spec)?;
    }
    record_pids(dir, &launcher.pids())?;
    Ok(Network { launcher, endpoints: plan.endpoints, deployment_path: plan.deployment_path, locked: plan.locked })
}
