//! One distributed network on loopback: a zenoh router, the target-sim, the attacker and one
//! process per agent or per group of agents (agent hosts, [`Hosting`]), and for `cotrack up` a
//! collector, all clients of the router. Locked
//! down unless asked otherwise: each process gets its own credential file, the router the
//! dictionary and the access control (`security.rs`).

use crate::launch::{self, Launcher};
use crate::security::{self, Locked, Security};
use anyhow::{Context, Result};
use cotrack_net::access::Identity;
use cotrack_net::deployment::Deployment;
use cotrack_core::placement::{self, Placement};
use cotrack_net::agent_ids::AgentIds;
use cotrack_net::ZenohArgs;
use std::path::{Path, PathBuf};
use std::time::Duration;

pub struct Network {
    pub launcher: Launcher,
    pub endpoint: String,
    pub deployment_path: PathBuf,
    /// The run's credentials; `None` for an open run.
    pub locked: Option<Locked>,
}

impl Network {
    /// Client flags for the router of this run, as `identity`.
    pub fn client(&self, identity: Identity) -> ZenohArgs {
        client_of(&self.endpoint, self.locked.as_ref(), identity)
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

pub fn client_of(endpoint: &str, locked: Option<&Locked>, identity: Identity) -> ZenohArgs {
    ZenohArgs::client_of(endpoint).with_credentials(locked.map(|l| l.credential(identity)).as_deref())
}

/// Writes the deployment (and, locked down, the secrets) to `dir` and starts every process of it.
/// `extra` are identities besides the processes and the CLI that may use the router.
pub fn start(dir: &Path, deployment: &Deployment, detached: bool, port: Option<u16>, collector_process: bool, security: Security, extra: &[Identity], hosting: Hosting) -> Result<Network> {
    let mut launcher = Launcher::new(&dir.join("logs"), detached)?;
    let deployment_path = dir.join("deployment.json");
    deployment.save(&deployment_path)?;
    let locked = security::prepare(dir, deployment, security, extra)?;
    let port = match port {
        Some(p) => p,
        None => launch::free_port()?,
    };
    let endpoint = format!("{}/127.0.0.1:{port}", security.scheme());
    security.warn_if_open(&endpoint);
    let cotrack = launch::binary("cotrack")?;
    let mut router = vec!["router".to_string(), "--listen".into(), endpoint.clone()];
    if let Some(l) = &locked {
        router.extend(["--config".into(), l.router_config.display().to_string()]);
        router.extend(["--credentials".into(), l.credential(Identity::Router).display().to_string()]);
    }
    launcher.spawn(launch::ROUTER, &cotrack, &router)?;
    launch::wait_for_port(port, Duration::from_secs(10)).context("the zenoh router did not start")?;
    std::fs::write(dir.join("endpoint"), &endpoint)?;
    let with = |identity: Identity, extra: &[String]| -> Vec<String> {
        let mut args = vec!["--deployment".to_string(), deployment_path.display().to_string()];
        args.extend_from_slice(extra);
        args.extend(client_of(&endpoint, locked.as_ref(), identity).to_args());
        args
    };
    launcher.spawn("attacker", &launch::binary("cotrack-attacker")?, &with(Identity::Attacker, &[]))?;
    launcher.spawn("target-sim", &launch::binary("cotrack-target-sim")?, &with(Identity::TargetSim, &[]))?;
    let agent = launch::binary("cotrack-agent")?;
    if hosting.per_process <= 1 {
        for i in 0..deployment.agents() {
            launcher.spawn(&format!("agent-{i}"), &agent, &with(Identity::Agent(i), &["--id".into(), i.to_string()]))?;
        }
    } else {
        let groups = hosting.groups(deployment)?;
        for (h, group) in groups.iter().enumerate() {
            let ids = AgentIds::new(group.clone()).context("placing the agents")?;
            let mut args = vec!["--deployment".to_string(), deployment_path.display().to_string(), "--ids".into(), ids.to_string()];
            // A host's agents each prove their own identity: it gets their directory.
            args.extend(ZenohArgs::client_of(&endpoint).with_credentials(locked.as_ref().map(|l| l.secrets.dir.as_path())).to_args());
            launcher.spawn(&format!("agent-host-{h}"), &agent, &args)?;
        }
        let cut = placement::cut_edges(&deployment.graph()?, &groups);
        tracing::info!(hosts = groups.len(), per_process = hosting.per_process, placement = hosting.placement.name(), cut, "agents placed in host processes");
        std::fs::write(dir.join("placement.json"), serde_json::to_string_pretty(&serde_json::json!({ "placement": hosting.placement, "per_process": hosting.per_process, "hosts": groups, "edges_across_processes": cut }))?)?;
    }
    if collector_process {
        let mut args = vec!["collect".to_string()];
        args.extend(with(Identity::Collector, &[]));
        launcher.spawn("collector", &cotrack, &args)?;
    }
    let pids: Vec<serde_json::Value> =
        launcher.pids().into_iter().map(|(name, pid)| serde_json::json!({"name": name, "pid": pid})).collect();
    std::fs::write(dir.join("processes.json"), serde_json::to_string_pretty(&pids)?)?;
    Ok(Network { launcher, endpoint, deployment_path, locked })
}
