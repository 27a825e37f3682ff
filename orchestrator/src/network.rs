//! One distributed network on loopback: a zenoh router, the target-sim, the attacker and one
//! process per agent (and, for `cotrack up`, a collector), all clients of the router.

use crate::launch::{self, Launcher};
use anyhow::{Context, Result};
use cotrack_net::deployment::Deployment;
use cotrack_net::ZenohArgs;
use std::path::{Path, PathBuf};
use std::time::Duration;

pub struct Network {
    pub launcher: Launcher,
    pub endpoint: String,
    pub deployment_path: PathBuf,
}

/// Writes the deployment to `dir` and starts every process of it.
pub fn start(dir: &Path, deployment: &Deployment, detached: bool, port: Option<u16>, collector_process: bool) -> Result<Network> {
    let mut launcher = Launcher::new(&dir.join("logs"), detached)?;
    let deployment_path = dir.join("deployment.json");
    deployment.save(&deployment_path)?;
    let port = match port {
        Some(p) => p,
        None => launch::free_port()?,
    };
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let cotrack = launch::binary("cotrack")?;
    launcher.spawn("router", &cotrack, &["router".into(), "--listen".into(), endpoint.clone()])?;
    launch::wait_for_port(port, Duration::from_secs(10)).context("the zenoh router did not start")?;
    std::fs::write(dir.join("endpoint"), &endpoint)?;
    let client = ZenohArgs::client_of(&endpoint).to_args();
    let with = |extra: &[String]| -> Vec<String> {
        let mut args = vec!["--deployment".to_string(), deployment_path.display().to_string()];
        args.extend_from_slice(extra);
        args.extend(client.iter().cloned());
        args
    };
    launcher.spawn("attacker", &launch::binary("cotrack-attacker")?, &with(&[]))?;
    launcher.spawn("target-sim", &launch::binary("cotrack-target-sim")?, &with(&[]))?;
    let agent = launch::binary("cotrack-agent")?;
    for i in 0..deployment.agents() {
        launcher.spawn(&format!("agent-{i}"), &agent, &with(&["--id".into(), i.to_string()]))?;
    }
    if collector_process {
        let mut args = vec!["collect".to_string()];
        args.extend(with(&[]));
        launcher.spawn("collector", &cotrack, &args)?;
    }
    let pids: Vec<serde_json::Value> =
        launcher.pids().into_iter().map(|(name, pid)| serde_json::json!({"name": name, "pid": pid})).collect();
    std::fs::write(dir.join("processes.json"), serde_json::to_string_pretty(&pids)?)?;
    Ok(Network { launcher, endpoint, deployment_path })
}
