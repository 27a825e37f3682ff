//! One distributed network on loopback: a zenoh router, the target-sim, the attacker and one
//! process per agent (and, for `cotrack up`, a collector), all clients of the router. Locked
//! down unless asked otherwise: each process gets its own credential file, the router the
//! dictionary and the access control (`security.rs`).

use crate::launch::{self, Launcher};
use crate::security::{self, Locked, Security};
use anyhow::{Context, Result};
use cotrack_net::access::Identity;
use cotrack_net::deployment::Deployment;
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

pub fn client_of(endpoint: &str, locked: Option<&Locked>, identity: Identity) -> ZenohArgs {
    ZenohArgs::client_of(endpoint).with_credentials(locked.map(|l| l.credential(identity)).as_deref())
}

/// Writes the deployment (and, locked down, the secrets) to `dir` and starts every process of it.
/// `extra` are identities besides the processes and the CLI that may use the router.
pub fn start(dir: &Path, deployment: &Deployment, detached: bool, port: Option<u16>, collector_process: bool, security: Security, extra: &[Identity]) -> Result<Network> {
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
    launcher.spawn("router", &cotrack, &router)?;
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
    for i in 0..deployment.agents() {
        launcher.spawn(&format!("agent-{i}"), &agent, &with(Identity::Agent(i), &["--id".into(), i.to_string()]))?;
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
